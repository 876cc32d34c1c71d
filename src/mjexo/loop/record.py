"""Stage `account`, its recording half: one tick of an episode into its trace window.

A batch made with record=True holds a window of ticks per episode (all of it for figures, or a
window streamed to a recording: mjexo.simulate.Batch.stream); the loop writes one row of it per tick, `row`.
"""

from __future__ import annotations

import numba

from mjexo.controllers.spec import OUT
from mjexo.loop.columns import TRACE


@numba.njit(cache=True, nogil=True, inline="always")
def record_tick(row, e, w):
    """The platform's signals, the controller's own (at their trace columns, e.signals) and every
    joint's angle (the state at the tick's start) into trace row `row`. e: EpisodeRows; w: Tick."""
    tr, out = e.traces, w.out
    for j in range(w.q.shape[0]):
        tr[row, j, TRACE.q], tr[row, j, TRACE.qd] = w.q[j], w.qd[j]
        tr[row, j, TRACE.q_reference], tr[row, j, TRACE.q_reference_dot] = w.ref[j, 0], w.ref[j, 1]
        tr[row, j, TRACE.q_desired], tr[row, j, TRACE.q_desired_dot] = out[j, OUT.q_desired], out[j, OUT.q_desired_dot]
        tr[row, j, TRACE.tau_human], tr[row, j, TRACE.tau_hat] = w.tau_human[j], out[j, OUT.tau_hat]
        tr[row, j, TRACE.tau], tr[row, j, TRACE.tau_gravity] = w.applied[j], w.gravity[j]
        tr[row, j, TRACE.tau_strap], tr[row, j, TRACE.q_human] = w.tau_strap[j], w.qh[j]
        tr[row, j, TRACE.tau_interaction] = w.tau_int[j]
        tr[row, j, TRACE.stable], tr[row, j, TRACE.breach] = out[j, OUT.stable], w.breach[j]
        for s in range(e.signals.shape[0]):
            if e.signals[s] >= 0:
                tr[row, j, e.signals[s]] = w.sig[j, s]
    for x in range(min(e.qpos.shape[0], e.qpos_traces.shape[1])):
        e.qpos_traces[row, x] = e.qpos[x]


@numba.njit(cache=True, nogil=True, inline="always")
def record_cuff(row, e, c, reading):
    """Cuff c's force and torque (metrics.cuff_reading) into trace row `row` of the cuff traces."""
    for x in range(6):
        e.cuff_traces[row, c, x] = reading[x]
