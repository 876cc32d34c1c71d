"""MuJoCo's C API for compiled code: the functions the loop calls and raw access to mjData fields.

The compiled loop (mjexo.loop) calls MuJoCo's own C functions, linked by symbol from the
libmujoco that the mujoco package ships; pointers (mjModel*, mjData*, mjtNum*) cross as integer
addresses. `f64` turns such an address into a float64 array view inside compiled code, so the loop
reads `subtree_com`, `xanchor`, `M`, ... of an mjData without a Python object in between.
tests/test_mj.py checks each declaration against the installed header.
"""

from __future__ import annotations

import os

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

_DIR = os.path.dirname(mujoco.__file__)
LIBMUJOCO = os.path.join(_DIR, sorted(f for f in os.listdir(_DIR) if f.startswith("libmujoco.so"))[0])
llvmlite.binding.load_library_permanently(LIBMUJOCO)

_MD = types.void(types.intp, types.intp)
mj_step = types.ExternalFunction("mj_step", _MD)
mj_step1 = types.ExternalFunction("mj_step1", _MD)
mj_step2 = types.ExternalFunction("mj_step2", _MD)
mj_kinematics = types.ExternalFunction("mj_kinematics", _MD)
mj_comPos = types.ExternalFunction("mj_comPos", _MD)
mj_crb = types.ExternalFunction("mj_crb", _MD)
mj_factorM = types.ExternalFunction("mj_factorM", _MD)
# mj_solveM(m, d, x, y, n): x = M^-1 y for n vectors, with the factorization in d
mj_solveM = types.ExternalFunction("mj_solveM", types.void(types.intp, types.intp, types.intp, types.intp, types.int32))
mj_setState = types.ExternalFunction("mj_setState", types.void(types.intp, types.intp, types.intp, types.int32))
mj_getState = types.ExternalFunction("mj_getState", types.void(types.intp, types.intp, types.intp, types.int32))
# the muscle stage's (mjexo.muscles): MuJoCo's own muscle model
# mju_muscleGain(len, vel, lengthrange[2], acc0, prm[9]), mju_muscleBias(len, lengthrange[2], acc0, prm[9])
mju_muscleGain = types.ExternalFunction("mju_muscleGain", types.float64(types.float64, types.float64, types.intp,
                                                                        types.float64, types.intp))
mju_muscleBias = types.ExternalFunction("mju_muscleBias", types.float64(types.float64, types.intp, types.float64,
                                                                        types.intp))

STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART)
"""What the loop saves between ticks: the full physics state and the solver's warm start, so that
saving and restoring it is invisible to the trajectory (bit for bit)."""

SPLIT_INTEGRATORS = (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
                     mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
"""Integrators with a split step (mj_step1 / mj_step2). RK4 has none (MuJoCo's documentation)."""


def _pointer_intrinsic(element):
    """An intrinsic: an integer address as a pointer to `element`."""
    ptr = types.CPointer(element)

    @intrinsic
    def cast(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(ptr))
        return ptr(types.intp), codegen
    return cast


_f64_pointer = _pointer_intrinsic(types.float64)
_i64_pointer = _pointer_intrinsic(types.int64)
_i32_pointer = _pointer_intrinsic(types.int32)


@numba.njit(cache=True, nogil=True, inline="always")
def f64(address, n):
    """A float64 array of n values at `address` (a field of an mjData or mjModel)."""
    return numba.carray(_f64_pointer(address), n)


@numba.njit(cache=True, nogil=True, inline="always")
def f64_view(address, shape):
    """A C-contiguous float64 array of `shape` at `address`, without a reference count (the
    memory belongs to an array the caller keeps alive)."""
    return numba.carray(_f64_pointer(address), shape)


@numba.njit(cache=True, nogil=True, inline="always")
def i64_view(address, shape):
    """A C-contiguous int64 array of `shape` at `address`, without a reference count."""
    return numba.carray(_i64_pointer(address), shape)


@numba.njit(cache=True, nogil=True, inline="always")
def i32_view(address, shape):
    """A C-contiguous int32 array of `shape` at `address` (MuJoCo's int fields), without a reference count."""
    return numba.carray(_i32_pointer(address), shape)


def address(array: np.ndarray) -> int:
    """The address of a field array of an mjData or mjModel (a view into MuJoCo's own memory)."""
    return int(array.ctypes.data)
