"""A controller of your own, at the loop's compiled speed: compliant PD about a smoothed reference.

    theta_d = the exercise's reference through a critically damped 2nd-order filter (the paper's
              admittance block, mjexo.control.admittance, fed no torque: a prefilter)
    tau     = tau_G(theta) + K (theta_d - theta) + D (theta_d' - theta')

a joint-space impedance with gravity compensation and no admittance to the person (who pushes
against the spring K), with the paper's ESO (mjexo.control.eso) reporting the interaction torque
it sees. It reuses two of the compiled blocks the paper's controllers are built from. Run it, beside nothing or beside the paper's three:

    mjexo run --scenario isotonic --controller experiments/compliant_pd.py:CompliantPD
    mjexo run --scenario isotonic --controller experiments/compliant_pd.py:CompliantPD --set stiffness=[50,30]
    mjexo paper --controller experiments/compliant_pd.py:CompliantPD --out results/with_mine

or in a sweep file: `controllers = ["haipc", "compliant_pd.py:CompliantPD"]` (relative to the file).
The README's "Write your own controller" walks through this file.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjexo.control.admittance import admittance_update, zoh_transition
from mjexo.control.eso import eso_gains, eso_update
from mjexo.controllers import MEAS, OUT, REF, ControllerSpec, Packed, compiled_commit, compiled_step, fields
from mjexo.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class CompliantPDConfig:
    """Every field is a `--set` key. Per-joint fields take one value per joint, None a default."""

    stiffness: tuple[float, ...] | None = None   # K, Nm/rad; None: 100 at every joint
    damping_ratio: float = 1.0                   # D = 2 ratio sqrt(K M_ii(q0))
    observer_bandwidth_rad_s: float = 100.0      # the ESO's w_obs
    prefilter_rad_s: float = 3.0                 # the reference prefilter's natural frequency

    def validate(self) -> None:
        for name in ("damping_ratio", "observer_bandwidth_rad_s", "prefilter_rad_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}")


PARAM = fields("k", "d", "l1", "l2", "l3", "phi00", "phi01", "phi10", "phi11", "gamma0", "gamma1", "ka")
"""Parameter columns, per joint: the impedance, the ESO's gains, the prefilter's transition."""
STATE = fields("z1", "z2", "z3", "accel_in", "xd", "vd")
"""State columns: the ESO, its next input, the prefiltered reference theta_d, theta_d'."""
SIGNALS = ("tau_spring",)                     # this controller's own trace signal


def pack(config: CompliantPDConfig, ctx) -> Packed:
    """Config + arm -> arrays: runs once per episode, in Python (numpy is fine here)."""
    config.validate()
    m = np.diagonal(ctx.rest_mass_matrix)  # the joint's own inertia at rest
    k = np.full(ctx.ndof, 100.0) if config.stiffness is None else np.asarray(config.stiffness, dtype=float)
    if k.shape != (ctx.ndof,) or np.any(k <= 0):
        raise ConfigError(f"stiffness must have {ctx.ndof} positive values (one per joint)")
    params = np.zeros((ctx.ndof, len(PARAM)))
    params[:, PARAM.k] = k
    params[:, PARAM.d] = 2.0 * config.damping_ratio * np.sqrt(k * m)
    params[:, PARAM.l1], params[:, PARAM.l2], params[:, PARAM.l3] = eso_gains(np.full(ctx.ndof, config.observer_bandwidth_rad_s), ctx.dt)
    w = config.prefilter_rad_s  # theta_d'' + 2 w theta_d' + w^2 (theta_d - theta_r) = 0
    for name, value in zoh_transition(1.0, 2.0 * w, w * w, ctx.dt).items():
        params[:, getattr(PARAM, name)] = value
    params[:, PARAM.ka] = w * w
    state = np.zeros((ctx.ndof, len(STATE)))
    state[:, STATE.z1], state[:, STATE.z2] = ctx.theta0, ctx.theta_dot0
    state[:, STATE.xd], state[:, STATE.vd] = ctx.theta0, ctx.theta_dot0
    return Packed(params=params, state=state, hold_damping=params[:, PARAM.d], needs=("mass",))  # reads M_ii, no M^-1


@compiled_step
def step(k, inputs, params, state, out, signals):
    """One 1 ms tick: compiled by numba, so plain loops over joints are fast."""
    meas, ref = inputs.meas, inputs.ref
    for j in range(meas.shape[0]):
        theta, theta_dot = meas[j, MEAS.theta], meas[j, MEAS.theta_dot]
        state[j, STATE.z1], state[j, STATE.z2], state[j, STATE.z3] = eso_update(
            state[j, STATE.z1], state[j, STATE.z2], state[j, STATE.z3], theta, state[j, STATE.accel_in],
            params[j, PARAM.l1], params[j, PARAM.l2], params[j, PARAM.l3], inputs.dt)
        theta_d, theta_d_dot = state[j, STATE.xd], state[j, STATE.vd]
        spring = params[j, PARAM.k] * (theta_d - theta) + params[j, PARAM.d] * (theta_d_dot - theta_dot)
        out[j, OUT.command] = inputs.gravity[j] + spring
        out[j, OUT.tau_hat] = inputs.mass[j, j] * state[j, STATE.z3]
        out[j, OUT.q_desired], out[j, OUT.q_desired_dot] = theta_d, theta_d_dot
        out[j, OUT.stable] = 1.0  # constant positive impedance
        signals[j, 0] = spring
        state[j, STATE.xd], state[j, STATE.vd] = admittance_update(  # the prefilter, fed no torque
            theta_d, theta_d_dot, ref[j, REF.theta], 0.0, params[j, PARAM.phi00], params[j, PARAM.phi01],
            params[j, PARAM.phi10], params[j, PARAM.phi11], params[j, PARAM.gamma0], params[j, PARAM.gamma1], params[j, PARAM.ka])


@compiled_commit
def commit(tau, inputs, params, state):
    """The torque the motors were commanded (after saturation or a protective stop): the ESO's input."""
    for j in range(tau.shape[0]):
        state[j, STATE.accel_in] = (tau[j] - inputs.gravity[j]) / inputs.mass[j, j]


CompliantPD = ControllerSpec(name="compliant_pd", config_type=CompliantPDConfig, pack=pack, step=step,
                             commit=commit, signals=SIGNALS,
                             description="impedance about the reference with gravity compensation, ESO estimate")
