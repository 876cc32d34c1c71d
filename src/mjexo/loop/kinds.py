"""Kernels specialised per kind of batch: only the stages a batch can use are compiled.

A batch's kind is a bit set of the optional stages its episodes have (`kind_of`): a drive train,
a muscle-driven person, cuffs. `run_chunk` takes it as a compile-time constant (numba's
`literally`), and each optional stage is called through `optional_stage(flag, stage)`: in a kernel
whose kind lacks `flag` the call is compiled as nothing, so a plain batch (the paper's arm) never
compiles the muscle stage's static optimisation or the drive's friction. Each kind is compiled
once, when a batch of it first runs, and cached on disk like the rest.
"""

from __future__ import annotations

from numba import types
from numba.extending import overload

DRIVE = 1
"""A drive train (mjexo.drive): its friction before the step, its accounting after."""
MUSCLES = 2
"""A muscle-driven person (mjexo.muscles.stage)."""
CUFFS = 4
"""Cuffs with force sensors: their sums and traces after the step."""
ALL = DRIVE | MUSCLES | CUFFS


def kind_of(drive: bool, muscles: bool, cuffs: bool) -> int:
    """The kind bits of an episode, or of a batch (the union of its episodes')."""
    return (DRIVE if drive else 0) | (MUSCLES if muscles else 0) | (CUFFS if cuffs else 0)


def names(kind: int) -> list[str]:
    """The optional stages of `kind`, by name."""
    return [name for bit, name in ((DRIVE, "a drive"), (MUSCLES, "muscles"), (CUFFS, "cuffs")) if kind & bit]


def optional_stage(flag: int, stage):
    """`call(kind, *args)`: `stage(*args)` in a kernel whose (literal) kind has `flag`, nothing in
    one whose kind lacks it. A kind that is not a compile-time constant keeps the stage."""

    def call(kind, *args):  # pragma: no cover - only its compiled overload runs
        raise NotImplementedError("optional stages run in compiled code only")

    @overload(call, prefer_literal=True, inline="always")
    def _call(kind, *args):
        if isinstance(kind, types.IntegerLiteral) and not kind.literal_value & flag:
            return lambda kind, *args: None
        return lambda kind, *args: stage(*args)

    call.__name__ = call.__qualname__ = f"optional_{stage.__name__}"
    return call
