"""The paper's controllers as arrays: their parameter and state columns, and `pack`."""

from __future__ import annotations

import math

import numpy as np

from exosim.control.admittance import zoh_transition
from exosim.control.eso import eso_gains
from exosim.controllers.hybrid.config import ControllerConfig
from exosim.controllers.spec import PackContext, Packed, fields


P = fields("kp", "kd", "phi00", "phi01", "phi10", "phi11", "gamma0", "gamma1", "ka", "l1", "l2", "l3",
           "d_fixed", "k_fixed", "rls_p", "rls_q", "d_max", "k_max", "d_rate", "k_rate",
           "coupled", "period", "impedance_steps", "feedforward", "target_reference",
           "switch_reset", "switch_target_desired", "switch_cancel", "mi", "dt")
"""Parameter columns, per joint (coupled, period, impedance_steps and dt, s, are per episode,
repeated at every joint)."""
S = fields("z1", "z2", "z3", "xd", "vd", "d_hat", "k_hat", "b11", "b12", "b22", "accel_in", "prev_d", "prev_k",
           "xs", "vs")
"""State columns: the ESO's z, the admittance's theta_d and theta_d', the projected RLS estimate
(D_hat, K_hat, in use) and its information matrix, the ESO's next input, the last impedance, and
HIPC_SW's shadow admittance state (Eq. 14 driven by the same theta_r and tau_hat, never reset)."""
SIGNALS = ("tau_pd", "tau_impedance", "damping", "stiffness", "switch_state", "q_desired_applied")
UNBOUNDED = 1e12  # rls_bounds = "none": a bound no estimate reaches (params must be finite)
SIG = fields(*SIGNALS)


def pack(c: ControllerConfig, ctx: PackContext, adaptive: bool) -> Packed:
    """The parameter and state arrays of one episode (see `P`, `S`); `adaptive`: HAIPC's (the RLS
    estimate starts at 0; HIPC and HIPC_SW start at their fixed impedance)."""
    c.validate()
    ndof, m0 = ctx.ndof, ctx.rest_mass_matrix
    kp, kd = c.per_joint("kp", m0), c.per_joint("kd", m0)
    da = c.admittance_damping if c.admittance_damping is not None else 2.0 * math.sqrt(c.admittance_mass * c.admittance_stiffness)
    one = np.ones(ndof)
    adm = zoh_transition(c.admittance_mass * one, da * one, c.admittance_stiffness * one, ctx.dt)
    l1, l2, l3 = eso_gains(c.observer_bandwidth(m0), ctx.dt)
    scale = c.impedance_scale(m0)
    period = max(1, round(c.switch_period_s / ctx.dt))
    p = np.zeros((ndof, len(P)))
    columns = {
        P.kp: kp, P.kd: kd, P.ka: c.admittance_stiffness, P.l1: l1, P.l2: l2, P.l3: l3,
        P.d_fixed: c.impedance_damping * scale, P.k_fixed: c.impedance_stiffness * scale,
        P.rls_p: c.rls_forgetting, P.rls_q: c.rls_regularization,
        P.d_max: UNBOUNDED if c.rls_bounds == "none" else (c.damping_max if c.damping_max is not None else c.impedance_damping) * scale,
        P.k_max: UNBOUNDED if c.rls_bounds == "none" else (c.stiffness_max if c.stiffness_max is not None else c.impedance_stiffness) * scale,
        P.feedforward: float(c.feedforward_estimate), P.target_reference: float(c.impedance_target == "reference"),
        P.switch_reset: float(c.switch_reset), P.switch_target_desired: float(c.switch_impedance_target == "desired"),
        P.switch_cancel: float(c.switch_cancels_human), P.mi: c.impedance_inertia,
        P.d_rate: c.damping_rate_max * scale, P.k_rate: c.stiffness_rate_max * scale,
        P.coupled: float(c.observer_model == "coupled"), P.period: period, P.dt: ctx.dt,
        P.impedance_steps: round(c.switch_duty * period),
        **{getattr(P, name): value for name, value in adm.items()},
    }
    for col, value in columns.items():
        p[:, col] = value
    s = np.zeros((ndof, len(S)))
    s[:, S.z1], s[:, S.z2] = ctx.theta0, ctx.theta_dot0
    s[:, S.xd], s[:, S.vd] = ctx.theta0, ctx.theta_dot0
    s[:, S.xs], s[:, S.vs] = ctx.theta0, ctx.theta_dot0
    beta0 = c.rls_beta0 if c.rls_beta0 is not None else c.rls_regularization
    s[:, S.b11], s[:, S.b22] = beta0, beta0
    s[:, S.prev_d] = 0.0 if adaptive else p[:, P.d_fixed]
    s[:, S.prev_k] = 0.0 if adaptive else p[:, P.k_fixed]
    # the joint observer reads M_ii only; the coupled one M (tau_hat = M z3) and M^-1 (b0 = M^-1)
    needs = ("mass", "mass_inv") if c.observer_model == "coupled" else ("mass",)
    return Packed(params=p, state=s, hold_damping=kd, hold_stiffness=kp, needs=needs)
