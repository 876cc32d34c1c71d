"""Impedance control, Eqs. 31-34, fixed (HIPC) and RLS-adaptive (HAIPC), and its stability monitor.

With Mi = 0 (Section 5.2) the impedance torque is Eq. 32,

    tau_i = D e' + K e,   e = theta_d - theta,  e' = theta_d' - theta'.

HAIPC adapts sigma = [D, K] by RLS (module rls) so that D e' + K e matches the ESO's estimate of
the interaction torque (Eq. 34: the paper writes phi = [e, e'] against sigma = [D, K]; the
regressor here is ordered [e', e] to match). Tracking errors are a few mrad, so an unbounded
K = tau / e reaches thousands of Nm/rad: the estimates are projected onto bounds and rate-limited
(defaults in controllers.hybrid.ControllerConfig, reasons in docs/fidelity.md).

Stability (Section 4.4, after Kronander & Billard, IEEE T-RO 2016): with the constant impedance
inertia Mi of Eq. 31, the varying impedance is stable if some alpha > 0 gives alpha Mi - D < 0 and
K' + alpha D' - 2 alpha K <= 0 (the paper's Eq. 46 asks for a negative semidefinite V', "K
decreasing or constant"; Kronander & Billard's strict form would call a constant pure damper
unstable). Per joint (scalars) the second condition is linear in alpha on the admissible
(0, D/Mi), so it holds iff it holds at an end: K' <= 0, or K' + (D/Mi)(D' - 2K) <= 0. The paper
sets Mi = 0 (Section 5.2): alpha is then unbounded and the condition is K' <= 0 or D' < 2K.
`stability_state` evaluates it; where D = 0 there is no damping to assess it with (HAIPC's passive
mode, HIPC_SW's admittance phase): it reports NO_IMPEDANCE there, neither stable nor unstable.
"""

from __future__ import annotations

import numba

from mjexo.control.rls import rls_update


@numba.njit(cache=True, nogil=True, inline="always")
def impedance_torque(error, error_rate, damping, stiffness):
    """Eq. 32: D e' + K e, Nm."""
    return damping * error_rate + stiffness * error


@numba.njit(cache=True, nogil=True, inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@numba.njit(cache=True, nogil=True, inline="always")
def adaptive_impedance_update(damping, stiffness, b11, b12, b22, error, error_rate, tau_hat, forgetting,
                              regularization, damping_max, stiffness_max, damping_rate_max,
                              stiffness_rate_max, dt):
    """RLS on tau_hat = D e' + K e (Eqs. 34-39, prior 0), then a rate limit and projection onto
    [0, max]. The projected estimate is what the RLS continues from (projected RLS).

    Returns (damping, stiffness, b11, b12, b22): D_hat in Nm s/rad, K_hat in Nm/rad, beta.
    """
    raw_d, raw_k, b11, b12, b22 = rls_update(damping, stiffness, b11, b12, b22, error_rate, error, tau_hat,
                                             forgetting, regularization, 0.0, 0.0)
    step_d, step_k = damping_rate_max * dt, stiffness_rate_max * dt
    d = _clip(damping + _clip(raw_d - damping, -step_d, step_d), 0.0, damping_max)
    k = _clip(stiffness + _clip(raw_k - stiffness, -step_k, step_k), 0.0, stiffness_max)
    return d, k, b11, b12, b22


STABLE, UNSTABLE, NO_IMPEDANCE = 1.0, 0.0, -1.0
"""The three values of `stability_state` (the loop's `stable` output)."""


@numba.njit(cache=True, nogil=True, inline="always")
def stability_state(stiffness, stiffness_rate, damping, damping_rate, inertia):
    """Section 4.4's condition for one joint (module doc) with the impedance inertia Mi >= 0:
    STABLE, UNSTABLE, or NO_IMPEDANCE where D = 0."""
    if damping <= 0.0:
        return NO_IMPEDANCE
    if stiffness_rate <= 0.0:
        return STABLE
    if inertia > 0.0:
        holds = stiffness_rate + (damping / inertia) * (damping_rate - 2.0 * stiffness) <= 0.0
    else:  # Mi = 0: any alpha > 0 is admissible
        holds = damping_rate - 2.0 * stiffness < 0.0
    return STABLE if holds else UNSTABLE
