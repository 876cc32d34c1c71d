"""Stage `check` of the loop: a diverging episode is detected after each step, before MuJoCo sees
its state again (it would warn and, with auto-reset on, silently reset it)."""

from __future__ import annotations

import math

import numba
import numpy as np

from mjexo.loop.columns import EPISODE_INT, R_NONE, R_SPEED, R_STATE


@numba.njit(cache=True, nogil=True, inline="always")
def check_state(k, e, w, speed_limit):
    """After the step of tick k: the injected numerical fault (mjexo.faults, `nan_state_at_s`) at its
    tick, then R_STATE for a non-finite position, speed, actuator state or warm start, R_SPEED for
    a joint speed above `speed_limit`, else R_NONE. e: EpisodeRows; w: Tick."""
    if k + 1 == e.ep[EPISODE_INT.nan_state]:
        e.qpos[w.pq[0]] = np.nan
    for arr, n in ((e.qpos, e.ep[EPISODE_INT.nq]), (e.qvel, e.ep[EPISODE_INT.nv]),
                   (e.act, e.ep[EPISODE_INT.na]), (e.warm, e.ep[EPISODE_INT.nv])):
        for x in range(n):
            if not math.isfinite(arr[x]):
                return R_STATE
    for x in range(e.ep[EPISODE_INT.nv]):
        if abs(e.qvel[x]) > speed_limit:
            return R_SPEED
    return R_NONE
