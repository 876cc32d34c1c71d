"""The paper's three controllers' compiled step and commit: one inline body (Eq. 10, Figures 2 and
4) specialized by two compile-time flags, `adaptive` (HAIPC) and `switched` (HIPC_SW)."""

from __future__ import annotations

import numba

from exosim.control.admittance import admittance_update
from exosim.control.eso import eso_update
from exosim.control.impedance import NO_IMPEDANCE, adaptive_impedance_update, impedance_torque, stability_state
from exosim.control.pd import pd_torque
from exosim.controllers.hybrid.pack import P, S, SIG
from exosim.controllers.spec import MEAS, OUT, REF, compiled_commit, compiled_step


@numba.njit(cache=True, nogil=True, inline="always")
def _hybrid_step(k, inputs, params, state, out, signals, adaptive, switched):
    """One tick of the stack; `adaptive` (HAIPC) and `switched` (HIPC_SW) are compile-time flags."""
    dt, meas, ref, gravity, mass = inputs.dt, inputs.meas, inputs.ref, inputs.gravity, inputs.mass
    ndof = meas.shape[0]
    # control.eso (Eqs. 23-29, current form) for every joint first: the coupled estimate needs all of z3
    for j in range(ndof):
        state[j, S.z1], state[j, S.z2], state[j, S.z3] = eso_update(
            state[j, S.z1], state[j, S.z2], state[j, S.z3], meas[j, MEAS.theta], state[j, S.accel_in],
            params[j, P.l1], params[j, P.l2], params[j, P.l3], dt)
    coupled = params[0, P.coupled] != 0.0
    impedance_phase = switched and (k % int(params[0, P.period])) < int(params[0, P.impedance_steps])
    for j in range(ndof):
        if coupled:  # tau_hat = M z3
            tau_hat = 0.0
            for x in range(ndof):
                tau_hat += mass[j, x] * state[x, S.z3]
        else:  # tau_hat = M_ii z3
            tau_hat = mass[j, j] * state[j, S.z3]
        theta, theta_dot = meas[j, MEAS.theta], meas[j, MEAS.theta_dot]
        theta_r, theta_r_dot = ref[j, REF.theta], ref[j, REF.theta_dot]
        if impedance_phase and params[j, P.switch_reset] != 0.0:  # HIPC_SW resets the admittance state
            theta_d, theta_d_dot = theta, theta_dot
        else:
            theta_d, theta_d_dot = state[j, S.xd], state[j, S.vd]
        e, e_dot = theta_d - theta, theta_d_dot - theta_dot
        if params[j, P.target_reference] != 0.0 and not switched:  # the series impedance about theta_r
            e_imp, e_imp_dot = theta_r - theta, theta_r_dot - theta_dot
        else:
            e_imp, e_imp_dot = e, e_dot
        if adaptive:  # control.impedance: RLS (Eqs. 34-39), rate limit, bounds
            damping, stiffness, b11, b12, b22 = adaptive_impedance_update(
                state[j, S.d_hat], state[j, S.k_hat], state[j, S.b11], state[j, S.b12], state[j, S.b22],
                e_imp, e_imp_dot, tau_hat, params[j, P.rls_p], params[j, P.rls_q], params[j, P.d_max],
                params[j, P.k_max], params[j, P.d_rate], params[j, P.k_rate], dt)
            state[j, S.b11], state[j, S.b12], state[j, S.b22] = b11, b12, b22
            state[j, S.d_hat], state[j, S.k_hat] = damping, stiffness
        else:
            damping, stiffness = params[j, P.d_fixed], params[j, P.k_fixed]
        tau_pd = pd_torque(e, e_dot, params[j, P.kp], params[j, P.kd])  # Eq. 11
        ff = params[j, P.feedforward]  # Eq. 10's -tau_hat (1.0) or not (0.0)
        if switched:
            if impedance_phase:  # the impedance law about the reference (or the admittance's theta_d)
                if params[j, P.switch_target_desired] != 0.0:
                    tau_imp = impedance_torque(state[j, S.xd] - theta, state[j, S.vd] - theta_dot, damping, stiffness)
                else:
                    tau_imp = impedance_torque(theta_r - theta, theta_r_dot - theta_dot, damping, stiffness)
                tau_pd = 0.0
                ff = ff * params[j, P.switch_cancel]
            else:
                tau_imp = 0.0
        else:
            tau_imp = impedance_torque(e_imp, e_imp_dot, damping, stiffness)  # Eq. 32
        out[j, OUT.command] = tau_pd + tau_imp - ff * tau_hat + gravity[j]  # Eq. 10 + tau_G
        out[j, OUT.tau_hat] = tau_hat
        if switched:  # HIPC_SW's position error: against the never-reset admittance trajectory
            out[j, OUT.q_desired], out[j, OUT.q_desired_dot] = state[j, S.xs], state[j, S.vs]
            state[j, S.xs], state[j, S.vs] = admittance_update(
                state[j, S.xs], state[j, S.vs], theta_r, tau_hat, params[j, P.phi00], params[j, P.phi01],
                params[j, P.phi10], params[j, P.phi11], params[j, P.gamma0], params[j, P.gamma1], params[j, P.ka])
        else:
            out[j, OUT.q_desired], out[j, OUT.q_desired_dot] = theta_d, theta_d_dot
        # control.impedance.stability_state (Section 4.4), with the impedance inertia Mi
        k_rate = (stiffness - state[j, S.prev_k]) / dt
        d_rate = (damping - state[j, S.prev_d]) / dt
        if switched and not impedance_phase:
            out[j, OUT.stable] = NO_IMPEDANCE  # the admittance phase applies no impedance
        else:
            out[j, OUT.stable] = stability_state(stiffness, k_rate, damping, d_rate, params[j, P.mi])
        state[j, S.prev_d], state[j, S.prev_k] = damping, stiffness
        # control.admittance (Eq. 14, zero-order hold)
        state[j, S.xd], state[j, S.vd] = admittance_update(
            theta_d, theta_d_dot, theta_r, tau_hat, params[j, P.phi00], params[j, P.phi01],
            params[j, P.phi10], params[j, P.phi11], params[j, P.gamma0], params[j, P.gamma1], params[j, P.ka])
        signals[j, SIG.tau_pd], signals[j, SIG.tau_impedance] = tau_pd, tau_imp
        signals[j, SIG.damping], signals[j, SIG.stiffness] = damping, stiffness
        signals[j, SIG.switch_state] = 1.0 if impedance_phase else 0.0
        signals[j, SIG.q_desired_applied] = theta_d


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
    coupled = params[0, P.coupled] != 0.0
    for j in range(ndof):
        if coupled:
            a = 0.0
            for x in range(ndof):
                a += mass_inv[j, x] * (tau[x] - gravity[x])
            state[j, S.accel_in] = a
        else:
            state[j, S.accel_in] = (tau[j] - gravity[j]) / mass[j, j]
