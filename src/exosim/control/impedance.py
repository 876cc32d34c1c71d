"""Impedance control, Eqs. 31-34, fixed (HIPC) and RLS-adaptive (HAIPC), and its stability monitor.

With Mi = 0 (Section 5.2) the impedance torque is Eq. 32,

    tau_i = D e' + K e,   e = theta_d - theta,  e' = theta_d' - theta'.

HAIPC adapts sigma = [D, K] by RLS (module rls) so that D e' + K e matches the ESO's estimate of
the interaction torque (Eq. 34: the paper writes phi = [e, e'] against sigma = [D, K]; the
regressor here is ordered [e', e] to match). Tracking errors are a few mrad, so an unbounded
K = tau / e reaches thousands of Nm/rad: the estimates are projected onto bounds and rate-limited
(defaults in hybrid.ControllerConfig, reasons in docs/fidelity.md).

Stability (Section 4.4, after Kronander & Billard, IEEE T-RO 2016): with constant inertia M, the
varying impedance is stable if some alpha > 0 gives alpha M - D < 0 and K' + alpha D' - 2 alpha K < 0.
Per joint (scalars) the condition is linear in alpha on (0, D/M), so it holds iff it holds at an end:
K' < 0, or K' + (D/M)(D' - 2K) < 0. `stability_condition` evaluates it with M = M_ii(theta); the
paper's own, stricter reading (Eq. 46) is "K non-increasing".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from exosim.control.rls import RLSParams, RLSState, rls_step


def impedance_torque(error: np.ndarray, error_rate: np.ndarray, damping: np.ndarray,
                     stiffness: np.ndarray) -> np.ndarray:
    """Eq. 32: D e' + K e, all (nbatch, ndof); Nm."""
    return damping * error_rate + stiffness * error


class AdaptiveImpedanceState(NamedTuple):
    rls: RLSState
    damping: np.ndarray    # (nbatch, ndof) D_hat, Nm s/rad
    stiffness: np.ndarray  # (nbatch, ndof) K_hat, Nm/rad


def adaptive_impedance_step(state: AdaptiveImpedanceState, error: np.ndarray, error_rate: np.ndarray,
                            tau_hat: np.ndarray, params: RLSParams, damping_max: np.ndarray,
                            stiffness_max: np.ndarray, damping_rate_max: np.ndarray,
                            stiffness_rate_max: np.ndarray, dt: float) -> AdaptiveImpedanceState:
    """RLS on tau_hat = D e' + K e (Eqs. 34-39), then projection onto [0, max] and a rate limit.

    The projected estimate is written back into the RLS state, so the estimator continues from
    the value actually used (projected RLS).
    """
    updated = rls_step(state.rls, error_rate, error, tau_hat, params)
    raw = updated.sigma
    d = state.damping + np.clip(raw[..., 0] - state.damping, -damping_rate_max * dt, damping_rate_max * dt)
    k = state.stiffness + np.clip(raw[..., 1] - state.stiffness, -stiffness_rate_max * dt, stiffness_rate_max * dt)
    d = np.clip(d, 0.0, damping_max)
    k = np.clip(k, 0.0, stiffness_max)
    return AdaptiveImpedanceState(updated._replace(sigma=np.stack([d, k], -1)), d, k)


def stability_condition(stiffness, stiffness_rate, damping, damping_rate, inertia) -> np.ndarray:
    """Kronander-Billard condition per joint (see module doc). Returns a bool (nbatch, ndof)."""
    at_upper = stiffness_rate + (damping / inertia) * (damping_rate - 2.0 * stiffness)
    return (damping > 0.0) & ((stiffness_rate < 0.0) | (at_upper < 0.0))
