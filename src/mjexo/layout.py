"""Named columns for the arrays that cross into compiled code.

`fields("kp", "kd")` is a namedtuple of column indices (`.kp == 0`, `.kd == 1`); compiled code
reads a module-level one as constants, so `params[j, PARAM.kp]` costs what `params[j, 0]` does and
says what it reads.
"""

from __future__ import annotations

import collections


def fields(*names: str):
    """Named column indices, in the order given."""
    return collections.namedtuple("Fields", names)(*range(len(names)))
