"""The paper's controllers as arrays: their parameter and state columns, and `pack`."""

from __future__ import annotations

import math

import numpy as np

from mjexo.control.admittance import zoh_transition
from mjexo.control.eso import eso_gains
from mjexo.controllers.hybrid.config import ControllerConfig
from mjexo.controllers.spec import PackContext, Packed, fields


PARAM = fields("kp", "kd", "phi00", "phi01", "phi10", "phi11", "gamma0", "gamma1", "ka", "l1", "l2", "l3",
           "d_fixed", "k_fixed", "rls_p", "rls_q", "d_max", "k_max", "d_rate", "k_rate",
           "coupled", "period", "impedance_steps", "feedforward", "target_reference",
           "switch_reset", "switch_target_desired", "switch_cancel", "mi", "dt")
"""Parameter columns, per joint (coupled, period, impedance_steps and dt, s, are per episode,
repeated at every joint)."""
STATE = fields("z1", "z2", "z3", "xd", "vd", "d_hat", "k_hat", "b11", "b12", "b22", "accel_in", "prev_d", "prev_k",
           "xs", "vs")
"""State columns: the ESO's z, the admittance's theta_d and theta_d', the projected RLS estimate
(D_hat, K_hat, in use) and its information matrix, the ESO's next input, the last impedance, and
HIPC_SW's shadow admittance state (Eq. 14 driven by the same theta_r and tau_hat, never reset)."""
SIGNALS = ("tau_pd", "tau_impedance", "damping", "stiffness", "switch_state", "q_desired_applied")
UNBOUNDED = 1e12  # rls_bounds = "none": a bound no estimate reaches (params must be finite)
SIGNAL = fields(*SIGNALS)


def pack(c: ControllerConfig, ctx: PackContext, adaptive: bool) -> Packed:
    """The parameter and state arrays of one episode (see `PARAM`, `STATE`); `adaptive`: HAIPC's (the RLS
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
    p = np.zeros((ndof, len(PARAM)))
    columns = {
        PARAM.kp: kp, PARAM.kd: kd, PARAM.ka: c.admittance_stiffness, PARAM.l1: l1, PARAM.l2: l2, PARAM.l3: l3,
        PARAM.d_fixed: c.impedance_damping * scale, PARAM.k_fixed: c.impedance_stiffness * scale,
        PARAM.rls_p: c.rls_forgetting, PARAM.rls_q: c.rls_regularization,
        PARAM.d_max: UNBOUNDED if c.rls_bounds == "none" else (c.damping_max if c.damping_max is not None else c.impedance_damping) * scale,
        PARAM.k_max: UNBOUNDED if c.rls_bounds == "none" else (c.stiffness_max if c.stiffness_max is not None else c.impedance_stiffness) * scale,
        PARAM.feedforward: float(c.feedforward_estimate), PARAM.target_reference: float(c.impedance_target == "reference"),
        PARAM.switch_reset: float(c.switch_reset), PARAM.switch_target_desired: float(c.switch_impedance_target == "desired"),
        PARAM.switch_cancel: float(c.switch_cancels_human), PARAM.mi: c.impedance_inertia,
        PARAM.d_rate: c.damping_rate_max * scale, PARAM.k_rate: c.stiffness_rate_max * scale,
        PARAM.coupled: float(c.observer_model == "coupled"), PARAM.period: period, PARAM.dt: ctx.dt,
        PARAM.impedance_steps: round(c.switch_duty * period),
        **{getattr(PARAM, name): value for name, value in adm.items()},
    }
    for col, value in columns.items():
        p[:, col] = value
    s = np.zeros((ndof, len(STATE)))
    s[:, STATE.z1], s[:, STATE.z2] = ctx.theta0, ctx.theta_dot0
    s[:, STATE.xd], s[:, STATE.vd] = ctx.theta0, ctx.theta_dot0
    s[:, STATE.xs], s[:, STATE.vs] = ctx.theta0, ctx.theta_dot0
    beta0 = c.rls_beta0 if c.rls_beta0 is not None else c.rls_regularization
    s[:, STATE.b11], s[:, STATE.b22] = beta0, beta0
    s[:, STATE.prev_d] = 0.0 if adaptive else p[:, PARAM.d_fixed]
    s[:, STATE.prev_k] = 0.0 if adaptive else p[:, PARAM.k_fixed]
    # the joint observer reads M_ii only; the coupled one M (tau_hat = M z3) and M^-1 (b0 = M^-1)
    needs = ("mass", "mass_inv") if c.observer_model == "coupled" else ("mass",)
    return Packed(params=p, state=s, hold_damping=kd, hold_stiffness=kp, needs=needs)
