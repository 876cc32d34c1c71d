"""Plug-ins as compiled functions the loop calls by address, and their packing.

A plug-in (a controller's step and commit, a reference, a human) is a numba function compiled for
one fixed signature. The loop receives, per episode, the two addresses numba keeps for it (its
native entry and its C wrapper) and rebuilds a first-class function from them inside compiled
code (`as_function`), so one batch mixes plug-ins freely, nothing is retyped or recompiled when a
batch holds new ones, and the loop itself stays cached on disk. Passing the functions themselves
would make numba resolve every one of them with the GIL held, at each call of the loop.

References and humans share one protocol (`Plugin`): `pack(...) -> (params (ndof, n), table
(rows, ndof, width) sampled at the loop's 1 kHz or None, state (ndof, m))`, and one compiled

  fn(k, inputs, params, table, state, out)

with `inputs` a `PluginInputs` record read by name (an input added to it changes no plug-in; it
arrives by its address, mjexo.record_pointer):
the control period `dt`, s, the person's true joint state `q`, `qd` (ndof,) (the person feels the
real arm) and this tick's reference `ref` (ndof, 2) (written by the reference plug-in first).
`out` is the plug-in's output: the reference's [theta_r, theta_r'] (ndof, 2), the person's torque
(ndof,). Tables are pooled per batch, one copy per distinct table (`TablePool`). A controller is a plug-in of the
same shape with a commit and ports (mjexo.controllers.spec).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any, Callable

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.experimental.function_type import _get_jit_address, _get_wrapper_address
from numba.extending import intrinsic

from mjexo.controllers.spec import OUT
from mjexo.record_pointer import RecordPointer


PluginInputs = collections.namedtuple("PluginInputs", "dt q qd ref")
"""What the platform hands a reference or a person at every tick (the module doc)."""
INPUTS_TYPE = types.NamedTuple((types.float64, types.float64[::1], types.float64[::1], types.float64[:, ::1]),
                               PluginInputs)


def signature(table_ndim: int, out_ndim: int):
    """The compiled signature fn(k, inputs, params, table, state, out) of a plug-in kind."""
    array = {1: types.float64[::1], 2: types.float64[:, ::1], 3: types.float64[:, :, ::1]}
    return types.void(types.int64, RecordPointer(INPUTS_TYPE), array[2], array[table_ndim], array[2], array[out_ndim])


@dataclasses.dataclass(frozen=True, eq=False)
class Plugin:
    """One kind of reference or human: its name, compiled function and `pack` (the module doc)."""

    name: str
    fn: Any
    pack: Callable[..., tuple[np.ndarray, np.ndarray | None, np.ndarray]]
    description: str = ""


_ADDRESSES: dict = {}


def addresses(fn, signature) -> tuple[int, int]:
    """(C wrapper address, native address) of a function compiled for `signature` (looked up
    once per function: numba's lookup costs tens of microseconds)."""
    key = (id(fn), id(signature))
    found = _ADDRESSES.get(key)
    if found is None or found[0] is not fn:
        found = _ADDRESSES[key] = (fn, _get_wrapper_address(fn, signature), _get_jit_address(fn, signature))
    return found[1], found[2]


def as_function(signature):
    """An intrinsic (c_address, jit_address) -> first-class function of `signature`."""
    fntype = types.FunctionType(signature)

    @intrinsic
    def make(typingctx, c_address, jit_address):
        def codegen(context, builder, sig, args):
            voidptr = context.get_value_type(types.voidptr)
            f = cgutils.create_struct_proxy(fntype)(context, builder)
            f.c_addr = builder.inttoptr(args[0], voidptr)
            f.py_addr = voidptr(None)
            f.jit_addr = builder.inttoptr(args[1], voidptr)
            return f._getvalue()
        return fntype(types.intp, types.intp), codegen
    return make


class TablePool:
    """The batch's distinct tables of one plug-in kind (`shape_tail`: the shape of one row), stacked
    and padded to the longest with its last row (`array`, what the loop reads), and each
    episode's index into them. Tables are shared by identity or equal contents, so an
    environment's restarts with the same exercise add nothing; a restart with a new table adds it
    (before, a restarted episode silently read the table of the episode it replaced)."""

    def __init__(self, shape_tail):
        self.shape_tail = tuple(shape_tail)
        self._distinct: list[np.ndarray] = []
        self._array: np.ndarray | None = None

    def index(self, table: np.ndarray | None) -> int:
        """The pool's row of `table` (added if new); -1 for none."""
        if table is None:
            return -1
        for n, d in enumerate(self._distinct):
            if d is table or (d.shape == table.shape and np.array_equal(d, table)):
                return n
        self._distinct.append(table)
        self._array = None
        return len(self._distinct) - 1

    @property
    def array(self) -> np.ndarray:
        """(max(1, ntable), longest rows) + shape_tail, stacked once after tables were added."""
        if self._array is None:
            rows = max([len(t) for t in self._distinct], default=1)
            self._array = np.zeros((max(1, len(self._distinct)), rows) + self.shape_tail)
            for n, t in enumerate(self._distinct):
                self._array[n, :len(t)] = t
                self._array[n, len(t):] = t[-1]
        return self._array


@numba.njit(cache=True, nogil=True, inline="always")
def run_plugins(k, e, w, reference, human, step):
    """Stage `plug-ins` of the loop (mjexo.loop): the reference into w.ref, the person's torque into
    w.tau_human, the controller's step into w.out and w.sig. False if the controller's torque
    estimate or desired trajectory is not finite: a NaN would blind the supervisor and every
    metric, so the episode ends there with nothing applied. e: EpisodeRows; w: Tick."""
    reference(k, w.plugin_inputs, e.rp, e.rtab, e.rs, w.ref)
    human(k, w.plugin_inputs, e.hp, e.htab, e.hs, w.tau_human)
    step(k, w.inputs, e.cp, e.cs, w.out, w.sig)
    for j in range(w.out.shape[0]):
        if not (math.isfinite(w.out[j, OUT.tau_hat]) and math.isfinite(w.out[j, OUT.q_desired])
                and math.isfinite(w.out[j, OUT.q_desired_dot])):
            return False
    return True
