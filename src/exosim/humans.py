"""Human plug-ins: the torque the person applies at the controller's joints, at each 1 ms tick.

  windows  the scripted torque of the paper: constant torques on [start, end) windows (Eq. 47 and
           Section 5.2.2), times `scenario.human_torque_scale`
  spring   state-dependent: inside each window the person pulls toward an intended pose with a
           spring-damper, tau = K (theta_int - theta) - D theta', capped at the window's torque
           (the person's strength in that window); outside the windows, nothing
  table    a torque profile from a CSV file (`scenario.human_torque_csv`), linearly interpolated to
           1 kHz; after the file's end it holds its last value

Each is `fn(k, dt, q (ndof,), qd (ndof,), params (ndof, n), table (rows, ndof), out (ndof,))`,
compiled; q and qd are the true joint state (the person feels the real arm, not the sensors).
The torque enters MuJoCo as `qfrc_applied` at those joints: the human never acts through the motors.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types

from exosim.layout import fields
from exosim.plugins import Plugin
from exosim.scenarios import Scenario, read_profile_csv, resample

SIGNATURE = types.void(types.int64, types.float64, types.float64[::1], types.float64[::1],
                       types.float64[:, ::1], types.float64[:, ::1], types.float64[::1])
H = fields("stiffness", "damping", "intent", "rows")
WINDOW = fields("start", "end", "torque")
"""After the columns of H, each window takes three columns: start and end tick, torque (Nm)."""


@numba.njit(cache=True, nogil=True, inline="always")
def _windows(k, q, qd, params, out, spring):
    """Per joint, the sum over the windows that contain tick k of the window's torque (`spring`
    False) or of the spring's pull capped at it (`spring` True, a compile-time flag)."""
    nwin = (params.shape[1] - len(H)) // len(WINDOW)
    for j in range(out.shape[0]):
        tau = 0.0
        for w in range(nwin):
            c = len(H) + w * len(WINDOW)
            if params[j, c + WINDOW.start] <= k and k < params[j, c + WINDOW.end]:
                if spring:
                    cap = abs(params[j, c + WINDOW.torque])
                    pull = params[j, H.stiffness] * (params[j, H.intent] - q[j]) - params[j, H.damping] * qd[j]
                    tau += min(max(pull, -cap), cap)
                else:
                    tau += params[j, c + WINDOW.torque]
        out[j] = tau


@numba.njit(SIGNATURE, cache=True, nogil=True)
def window_torque(k, dt, q, qd, params, table, out):
    """The sum of the torques of the windows that contain tick k."""
    _windows(k, q, qd, params, out, False)


@numba.njit(SIGNATURE, cache=True, nogil=True)
def spring_torque(k, dt, q, qd, params, table, out):
    """In a window: K (theta_int - theta) - D theta', clipped to +-|window torque|; else 0."""
    _windows(k, q, qd, params, out, True)


@numba.njit(SIGNATURE, cache=True, nogil=True)
def table_torque(k, dt, q, qd, params, table, out):
    """Row k of the 1 kHz table (the last row after the table's end)."""
    row = min(k, int(params[0, H.rows]) - 1)
    for j in range(out.shape[0]):
        out[j] = table[row, j]


def _window_params(s: Scenario, ndof: int, dt: float) -> np.ndarray:
    p = np.zeros((ndof, len(H) + len(WINDOW) * len(s.human_torque)))
    for w, win in enumerate(s.human_torque):
        c = len(H) + w * len(WINDOW)
        # windows as integer tick ranges [start, end), so membership is exact at 1 kHz
        p[:, c + WINDOW.start] = round(win.start_s / dt)
        p[:, c + WINDOW.end] = round(win.end_s / dt)
        p[:, c + WINDOW.torque] = s.human_torque_scale * np.broadcast_to(np.asarray(win.torque_nm, dtype=float), (ndof,))
    return p


def _pack_windows(s: Scenario, joint_names, nstep: int, dt: float):
    return _window_params(s, len(joint_names), dt), None


def _pack_spring(s: Scenario, joint_names, nstep: int, dt: float):
    p = _window_params(s, len(joint_names), dt)
    p[:, H.stiffness] = s.human_stiffness_nm_per_rad
    p[:, H.damping] = s.human_damping_nm_s_per_rad
    p[:, H.intent] = s.human_intent_rad
    return p, None


def _pack_table(s: Scenario, joint_names, nstep: int, dt: float):
    t, v = read_profile_csv(s.human_torque_csv, joint_names)
    p = np.zeros((len(joint_names), len(H)))
    p[:, H.rows] = nstep
    return p, s.human_torque_scale * resample(t, v, nstep, dt)


PLUGINS = {"windows": Plugin("windows", window_torque, _pack_windows, "scripted torque windows"),
           "spring": Plugin("spring", spring_torque, _pack_spring, "spring toward an intended pose, in the windows"),
           "table": Plugin("table", table_torque, _pack_table, "CSV torque profile at 1 kHz")}


def plugin_for(s: Scenario) -> Plugin:
    if s.human_torque_csv is not None:
        return PLUGINS["table"]
    return PLUGINS[s.human_model]
