"""The paper's three controllers' compiled step and commit: one inline body (Eq. 10, Figures 2 and
4) specialized by two compile-time flags, `adaptive` (HAIPC) and `switched` (HIPC_SW)."""

from __future__ import annotations

import numba

from mjexo.control.admittance import admittance_update
from mjexo.control.eso import eso_update
from mjexo.control.impedance import NO_IMPEDANCE, adaptive_impedance_update, impedance_torque, stability_state
from mjexo.control.pd import pd_torque
from mjexo.controllers.hybrid.pack import PARAM, SIGNAL, STATE
from mjexo.controllers.spec import MEAS, OUT, REF, compiled_commit, compiled_step


@numba.njit(cache=True, nogil=True, inline="always")
def _hybrid_step(k, inputs, params, state, out, signals, adaptive, switched):
    """One tick of the stack; `adaptive` (HAIPC) and `switched` (HIPC_SW) are compile-time flags."""
    dt, meas, ref, gravity, mass = inputs.dt, inputs.meas, inputs.ref, inputs.gravity, inputs.mass
    ndof = meas.shape[0]
    # control.eso (Eqs. 23-29, current form) for every joint first: the coupled estimate needs all of z3
    for j in range(ndof):
        state[j, STATE.z1], state[j, STATE.z2], state[j, STATE.z3] = eso_update(
            state[j, STATE.z1], state[j, STATE.z2], state[j, STATE.z3], meas[j, MEAS.theta], state[j, STATE.accel_in],
            params[j, PARAM.l1], params[j, PARAM.l2], params[j, PARAM.l3], dt)
    coupled = params[0, PARAM.coupled] != 0.0
    impedance_phase = switched and (k % int(params[0, PARAM.period])) < int(params[0, PARAM.impedance_steps])
    for j in range(ndof):
        if coupled:  # tau_hat = M z3
            tau_hat = 0.0
            for x in range(ndof):
                tau_hat += mass[j, x] * state[x, STATE.z3]
        else:  # tau_hat = M_ii z3
            tau_hat = mass[j, j] * state[j, STATE.z3]
        theta, theta_dot = meas[j, MEAS.theta], meas[j, MEAS.theta_dot]
        theta_r, theta_r_dot = ref[j, REF.theta], ref[j, REF.theta_dot]
        if impedance_phase and params[j, PARAM.switch_reset] != 0.0:  # HIPC_SW resets the admittance state
            theta_d, theta_d_dot = theta, theta_dot
        else:
            theta_d, theta_d_dot = state[j, STATE.xd], state[j, STATE.vd]
        e, e_dot = theta_d - theta, theta_d_dot - theta_dot
        if params[j, PARAM.target_reference] != 0.0 and not switched:  # the series impedance about theta_r
            e_imp, e_imp_dot = theta_r - theta, theta_r_dot - theta_dot
        else:
            e_imp, e_imp_dot = e, e_dot
        if adaptive:  # control.impedance: RLS (Eqs. 34-39), rate limit, bounds
            damping, stiffness, b11, b12, b22 = adaptive_impedance_update(
                state[j, STATE.d_hat], state[j, STATE.k_hat], state[j, STATE.b11], state[j, STATE.b12], state[j, STATE.b22],
                e_imp, e_imp_dot, tau_hat, params[j, PARAM.rls_p], params[j, PARAM.rls_q], params[j, PARAM.d_max],
                params[j, PARAM.k_max], params[j, PARAM.d_rate], params[j, PARAM.k_rate], dt)
            state[j, STATE.b11], state[j, STATE.b12], state[j, STATE.b22] = b11, b12, b22
            state[j, STATE.d_hat], state[j, STATE.k_hat] = damping, stiffness
        else:
            damping, stiffness = params[j, PARAM.d_fixed], params[j, PARAM.k_fixed]
        tau_pd = pd_torque(e, e_dot, params[j, PARAM.kp], params[j, PARAM.kd])  # Eq. 11
        ff = params[j, PARAM.feedforward]  # Eq. 10's -tau_hat (1.0) or not (0.0)
        if switched:
            if impedance_phase:  # the impedance law about the reference (or the admittance's theta_d)
                if params[j, PARAM.switch_target_desired] != 0.0:
                    tau_imp = impedance_torque(state[j, STATE.xd] - theta, state[j, STATE.vd] - theta_dot, damping, stiffness)
                else:
                    tau_imp = impedance_torque(theta_r - theta, theta_r_dot - theta_dot, damping, stiffness)
                tau_pd = 0.0
                ff = ff * params[j, PARAM.switch_cancel]
            else:
                tau_imp = 0.0
        else:
            tau_imp = impedance_torque(e_imp, e_imp_dot, damping, stiffness)  # Eq. 32
        out[j, OUT.command] = tau_pd + tau_imp - ff * tau_hat + gravity[j]  # Eq. 10 + tau_G
        out[j, OUT.tau_hat] = tau_hat
        if switched:  # HIPC_SW's position error: against the never-reset admittance trajectory
            out[j, OUT.q_desired], out[j, OUT.q_desired_dot] = state[j, STATE.xs], state[j, STATE.vs]
            state[j, STATE.xs], state[j, STATE.vs] = admittance_update(
                state[j, STATE.xs], state[j, STATE.vs], theta_r, tau_hat, params[j, PARAM.phi00], params[j, PARAM.phi01],
                params[j, PARAM.phi10], params[j, PARAM.phi11], params[j, PARAM.gamma0], params[j, PARAM.gamma1], params[j, PARAM.ka])
        else:
            out[j, OUT.q_desired], out[j, OUT.q_desired_dot] = theta_d, theta_d_dot
        # control.impedance.stability_state (Section 4.4), with the impedance inertia Mi
        k_rate = (stiffness - state[j, STATE.prev_k]) / dt
        d_rate = (damping - state[j, STATE.prev_d]) / dt
        if switched and not impedance_phase:
            out[j, OUT.stable] = NO_IMPEDANCE  # the admittance phase applies no impedance
        else:
            out[j, OUT.stable] = stability_state(stiffness, k_rate, damping, d_rate, params[j, PARAM.mi])
        state[j, STATE.prev_d], state[j, STATE.prev_k] = damping, stiffness
        # control.admittance (Eq. 14, zero-order hold)
        state[j, STATE.xd], state[j, STATE.vd] = admittance_update(
            theta_d, theta_d_dot, theta_r, tau_hat, params[j, PARAM.phi00], params[j, PARAM.phi01],
            params[j, PARAM.phi10], params[j, PARAM.phi11], params[j, PARAM.gamma0], params[j, PARAM.gamma1], params[j, PARAM.ka])
        signals[j, SIGNAL.tau_pd], signals[j, SIGNAL.tau_impedance] = tau_pd, tau_imp
        signals[j, SIGNAL.damping], signals[j, SIGNAL.stiffness] = damping, stiffness
        signals[j, SIGNAL.switch_state] = 1.0 if impedance_phase else 0.0
        signals[j, SIGNAL.q_desired_applied] = theta_d


@compiled_step
def haipc_step(k, inputs, params, state, out, signals):
    """HAIPC: series hybrid with RLS-adapted impedance (Eq. 10, Eqs. 34-39)."""
    _hybrid_step(k, inputs, params, state, out, signals, True, False)


@compiled_step
def hipc_step(k, inputs, params, state, out, signals):
    """HIPC: series hybrid with fixed impedance Ki, Di."""
    _hybrid_step(k, inputs, params, state, out, signals, False, False)


@compiled_step
def hipcsw_step(k, inputs, params, state, out, signals):
    """HIPC_SW: impedance about the reference and admittance, switched in time."""
    _hybrid_step(k, inputs, params, state, out, signals, False, True)


@compiled_commit
def hybrid_commit(tau, inputs, params, state):
    """The ESO's input for the next tick: b0 u with u = tau - tau_G the torque commanded without
    gravity compensation; b0 u = u / M_ii (joint observer) or M^-1 u (coupled)."""
    gravity, mass, mass_inv = inputs.gravity, inputs.mass, inputs.mass_inv
    ndof = tau.shape[0]
    coupled = params[0, PARAM.coupled] != 0.0
    for j in range(ndof):
        if coupled:
            a = 0.0
            for x in range(ndof):
                a += mass_inv[j, x] * (tau[x] - gravity[x])
            state[j, STATE.accel_in] = a
        else:
            state[j, STATE.accel_in] = (tau[j] - gravity[j]) / mass[j, j]
