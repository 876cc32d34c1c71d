"""The compiled closed loop: model terms, exercise, the whole controller stack and MuJoCo's step.

This is the fast path of `simulate`. `run_block` advances every episode of a batch through a block
of 1 ms ticks without returning to Python: per episode and tick it evaluates the model terms, the
exercise and the controller stack (numba), then calls MuJoCo's own C `mj_setState`, `mj_step` and
`mj_getState` (linked by symbol from the libmujoco that the mujoco package ships). Episodes are
independent, so the batch is split into one contiguous chunk per thread (numba `prange`), each
with its own mjData; an episode's result does not depend on its chunk, its thread or the batch.
The stored state includes MuJoCo's warm start, so stepping equals a plain `mj_step` loop bit for
bit.

The numpy modules (arm.py, scenarios.py, control/*) are the reference: `tests/test_kernel.py`
runs both on mixed batches and requires the same trajectories. Each block below names the module
and equation it implements; change both together.

Layouts (nbatch episodes, ndof joints):
  params  (nbatch, ndof, NPARAM) float64   per-joint parameters, columns P_*
  flags   (nbatch, NFLAG) int64            per-episode integers, columns F_*
  cstate  (nbatch, ndof, NCSTATE) float64  controller state, columns S_*
  acc     (nbatch, ndof, NACC) float64     metric sums, columns A_*
  traces  (nbatch, nstep, ndof, NSIG)      per-tick signals in simulate.TRACE_SIGNALS order
"""

from __future__ import annotations

import math
import os

import llvmlite.binding
import mujoco
import numba
import numpy as np
from numba import types

_LIBMUJOCO = [f for f in os.listdir(os.path.dirname(mujoco.__file__)) if f.startswith("libmujoco.so")]
llvmlite.binding.load_library_permanently(os.path.join(os.path.dirname(mujoco.__file__), sorted(_LIBMUJOCO)[0]))
# pointers are passed as integer addresses (mjModel*, mjData*, mjtNum*)
mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))
mj_setState = types.ExternalFunction("mj_setState", types.void(types.intp, types.intp, types.intp, types.uint32))
mj_getState = types.ExternalFunction("mj_getState", types.void(types.intp, types.intp, types.intp, types.uint32))
STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART)
CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED)

# params columns
(P_KP, P_KD, P_A00, P_A01, P_A10, P_A11, P_AG0, P_AG1, P_KA, P_L1, P_L2, P_L3, P_DFIX, P_KFIX,
 P_RLS_P, P_RLS_Q, P_DMAX, P_KMAX, P_DRATE, P_KRATE, P_TLO, P_THI, P_GEAR, P_STEP, P_HALF_AMP,
 P_OMEGA, P_ROM_LO, P_ROM_HI, P_SPEED_MAX, P_INTERACTION_MAX, P_ENC_NOISE, P_VEL_NOISE, P_ENC_RES,
 P_MASS_SCALE, P_DROPOUT) = range(35)
NPARAM = 35
# flags columns
(F_ADAPTIVE, F_SWITCHED, F_PERIOD, F_IMP_STEPS, F_MODEL, F_NSTEP, F_COUPLED, F_SAFETY, F_SENSOR_DELAY,
 F_ACT_DELAY, F_NAN_CONTROL, F_NAN_STATE) = range(12)
NFLAG = 12
# controller state columns
# (S_SIG_D, S_SIG_K: the projected RLS estimate, i.e. the D_hat, K_hat in use)
(S_Z1, S_Z2, S_Z3, S_XD, S_VD, S_SIG_D, S_SIG_K, S_B11, S_B12, S_B22, S_ACC_IN,
 S_PREV_D, S_PREV_K, S_LAST_TH, S_LAST_THD) = range(15)
NCSTATE = 15
# metric accumulators
A_POS, A_TORQUE, A_CONTROL, A_SAT, A_STABLE, A_COUNT, A_RANGE, A_SPEED, A_INTERACTION = range(9)
NACC = 9
# safety modes and breaches: exosim.safety.SafetyMode, exosim.safety.Breach
MODE_STOP = 2
B_RANGE, B_SPEED, B_INTERACTION = 1, 2, 3
# divergence reasons (texts: simulate.DIVERGENCE_REASONS)
R_NONE, R_TORQUE, R_STATE, R_SPEED = range(4)
# trace columns, in simulate.TRACE_SIGNALS order
(T_Q, T_QD, T_QREF, T_QREF_DOT, T_QDES, T_QDES_DOT, T_TAU_HUMAN, T_TAU_HAT, T_TAU, T_TAU_PD,
 T_TAU_IMP, T_TAU_G, T_DAMPING, T_STIFFNESS, T_SWITCH) = range(15)
NSIG = 15


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _model_terms(m, q, parent, pos, rot, dof, jpos, jaxis, qpos0, mass, com, inertia, moved,
                 armature, gravity, body_rot, body_pos, anchor, axis, com_w, lever, gravity_out, mass_out):
    """arm.tree_gravity_and_mass_matrix for one episode (model m, angles q); writes gravity_out
    (ndof,) and mass_out (ndof, ndof). `lever` (ndof, nb, 3) is workspace."""
    nb = parent.shape[1]
    ndof = q.shape[0]
    for b in range(nb):
        p = parent[m, b]
        for r in range(3):
            for c in range(3):
                if p < 0:
                    body_rot[b, r, c] = rot[m, b, r, c]
                else:
                    s = 0.0
                    for x in range(3):
                        s += body_rot[p, r, x] * rot[m, b, x, c]
                    body_rot[b, r, c] = s
            if p < 0:
                body_pos[b, r] = pos[m, b, r]
            else:
                s = body_pos[p, r]
                for x in range(3):
                    s += body_rot[p, r, x] * pos[m, b, x]
                body_pos[b, r] = s
        j = dof[m, b]
        if j >= 0:
            a0 = a1 = a2 = 0.0
            n0 = n1 = n2 = 0.0
            for x in range(3):
                a0 += body_rot[b, 0, x] * jaxis[m, b, x]
                a1 += body_rot[b, 1, x] * jaxis[m, b, x]
                a2 += body_rot[b, 2, x] * jaxis[m, b, x]
                n0 += body_rot[b, 0, x] * jpos[m, b, x]
                n1 += body_rot[b, 1, x] * jpos[m, b, x]
                n2 += body_rot[b, 2, x] * jpos[m, b, x]
            n0 += body_pos[b, 0]
            n1 += body_pos[b, 1]
            n2 += body_pos[b, 2]
            angle = q[j] - qpos0[m, b]
            cs, sn = math.cos(angle), math.sin(angle)
            omc = 1.0 - cs
            t00 = cs + a0 * a0 * omc
            t01 = a0 * a1 * omc - a2 * sn
            t02 = a0 * a2 * omc + a1 * sn
            t10 = a1 * a0 * omc + a2 * sn
            t11 = cs + a1 * a1 * omc
            t12 = a1 * a2 * omc - a0 * sn
            t20 = a2 * a0 * omc - a1 * sn
            t21 = a2 * a1 * omc + a0 * sn
            t22 = cs + a2 * a2 * omc
            for c in range(3):
                r0, r1, r2 = body_rot[b, 0, c], body_rot[b, 1, c], body_rot[b, 2, c]
                body_rot[b, 0, c] = t00 * r0 + t01 * r1 + t02 * r2
                body_rot[b, 1, c] = t10 * r0 + t11 * r1 + t12 * r2
                body_rot[b, 2, c] = t20 * r0 + t21 * r1 + t22 * r2
            d0, d1, d2 = body_pos[b, 0] - n0, body_pos[b, 1] - n1, body_pos[b, 2] - n2
            body_pos[b, 0] = n0 + (t00 * d0 + t01 * d1 + t02 * d2)
            body_pos[b, 1] = n1 + (t10 * d0 + t11 * d1 + t12 * d2)
            body_pos[b, 2] = n2 + (t20 * d0 + t21 * d1 + t22 * d2)
            anchor[j, 0], anchor[j, 1], anchor[j, 2] = n0, n1, n2
            axis[j, 0], axis[j, 1], axis[j, 2] = a0, a1, a2
        for r in range(3):
            s = body_pos[b, r]
            for x in range(3):
                s += body_rot[b, r, x] * com[m, b, x]
            com_w[b, r] = s
    for j in range(ndof):
        g = 0.0
        a0, a1, a2 = axis[j, 0], axis[j, 1], axis[j, 2]
        for b in range(nb):
            if not moved[m, j, b]:
                continue
            r0 = com_w[b, 0] - anchor[j, 0]
            r1 = com_w[b, 1] - anchor[j, 1]
            r2 = com_w[b, 2] - anchor[j, 2]
            lever[j, b, 0] = a1 * r2 - a2 * r1
            lever[j, b, 1] = a2 * r0 - a0 * r2
            lever[j, b, 2] = a0 * r1 - a1 * r0
            g -= mass[m, b] * (lever[j, b, 0] * gravity[m, 0] + lever[j, b, 1] * gravity[m, 1]
                               + lever[j, b, 2] * gravity[m, 2])
        gravity_out[j] = g
    for j in range(ndof):
        for i in range(j + 1):
            mij = armature[m, j] if i == j else 0.0
            for b in range(nb):
                if not (moved[m, i, b] and moved[m, j, b]):
                    continue
                mij += mass[m, b] * (lever[i, b, 0] * lever[j, b, 0] + lever[i, b, 1] * lever[j, b, 1]
                                     + lever[i, b, 2] * lever[j, b, 2])
                # a_i^T (R I R^T) a_j = (R^T a_i)^T I (R^T a_j)
                u0 = body_rot[b, 0, 0] * axis[i, 0] + body_rot[b, 1, 0] * axis[i, 1] + body_rot[b, 2, 0] * axis[i, 2]
                u1 = body_rot[b, 0, 1] * axis[i, 0] + body_rot[b, 1, 1] * axis[i, 1] + body_rot[b, 2, 1] * axis[i, 2]
                u2 = body_rot[b, 0, 2] * axis[i, 0] + body_rot[b, 1, 2] * axis[i, 1] + body_rot[b, 2, 2] * axis[i, 2]
                w0 = body_rot[b, 0, 0] * axis[j, 0] + body_rot[b, 1, 0] * axis[j, 1] + body_rot[b, 2, 0] * axis[j, 2]
                w1 = body_rot[b, 0, 1] * axis[j, 0] + body_rot[b, 1, 1] * axis[j, 1] + body_rot[b, 2, 1] * axis[j, 2]
                w2 = body_rot[b, 0, 2] * axis[j, 0] + body_rot[b, 1, 2] * axis[j, 1] + body_rot[b, 2, 2] * axis[j, 2]
                mij += (u0 * (inertia[m, b, 0, 0] * w0 + inertia[m, b, 0, 1] * w1 + inertia[m, b, 0, 2] * w2)
                        + u1 * (inertia[m, b, 1, 0] * w0 + inertia[m, b, 1, 1] * w1 + inertia[m, b, 1, 2] * w2)
                        + u2 * (inertia[m, b, 2, 0] * w0 + inertia[m, b, 2, 1] * w1 + inertia[m, b, 2, 2] * w2))
            mass_out[i, j] = mij
            mass_out[j, i] = mij


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _solve_spd(a, rhs, out, work):
    """out = a^-1 rhs for a small symmetric positive definite a (Cholesky); work (n, n)."""
    n = a.shape[0]
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= work[j, k] * work[j, k]
        work[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= work[i, k] * work[j, k]
            work[i, j] = t / work[j, j]
    for i in range(n):
        t = rhs[i]
        for k in range(i):
            t -= work[i, k] * out[k]
        out[i] = t / work[i, i]
    for i in range(n - 1, -1, -1):
        t = out[i]
        for k in range(i + 1, n):
            t -= work[k, i] * out[k]
        out[i] = t / work[i, i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _episode_block(i, k0, k1, m_ptr, d_ptr, state, scratch, qpos_at, qvel_at, speed_limit, params,
                   flags, cstate, acc, win_start, win_end, win_torque, act_of_joint, nu, control,
                   traces, record, diverged, diverged_step, reason, stop_step, stop_code, stop_joint, noise,
                   uniform, sensor_hist, act_hist, tree_parent, tree_pos, tree_rot, tree_dof, tree_jpos, tree_jaxis, tree_qpos0, tree_mass, tree_com, tree_inertia,
                   tree_moved, tree_armature, tree_gravity, dt):
    """Episode i through ticks [k0, k1): model terms, exercise, controller stack, MuJoCo step.

    One call per episode and block: numba's per-call cost (reference counts of every array
    argument) is paid once per block, not once per tick.
    """
    ndof = params.shape[1]
    nb = tree_parent.shape[1]
    nstate = state.shape[1]
    body_rot = np.empty((nb, 3, 3))
    body_pos = np.empty((nb, 3))
    anchor = np.zeros((ndof, 3))
    axis = np.zeros((ndof, 3))
    com_w = np.empty((nb, 3))
    grav = np.empty(ndof)
    mdiag = np.empty(ndof)
    mmat = np.empty((ndof, ndof))
    lever = np.zeros((ndof, nb, 3))
    work = np.zeros((ndof, ndof))
    z3 = np.empty(ndof)
    tau_hat_v = np.empty(ndof)
    u_v = np.empty(ndof)
    accel_v = np.empty(ndof)
    breach = np.zeros(ndof, dtype=np.int64)
    q = np.empty(ndof)
    qd_m = np.empty(ndof)
    sig = np.empty((ndof, NSIG))
    sat = np.empty(ndof, dtype=np.bool_)
    stab = np.empty(ndof, dtype=np.bool_)
    state_addr, scratch_addr, control_addr = state.ctypes.data, scratch.ctypes.data, control.ctypes.data
    row_bytes = nstate * 8
    control_row_bytes = control.shape[1] * 8
    for k in range(k0, k1):
        if diverged[i] or k >= flags[i, F_NSTEP]:
            break
        m = flags[i, F_MODEL]
        # exosim.faults.Sensing.measure: noise, quantization, delay line, dropout
        delay = flags[i, F_SENSOR_DELAY]
        write, read = k % (delay + 1), (k + 1) % (delay + 1) if delay > 0 else 0
        dropped = uniform[i, k - k0] < params[i, 0, P_DROPOUT]
        for j in range(ndof):
            th = state[i, qpos_at + j] + params[i, j, P_ENC_NOISE] * noise[i, k - k0, j, 0]
            thd = state[i, qvel_at + j] + params[i, j, P_VEL_NOISE] * noise[i, k - k0, j, 1]
            res = params[i, j, P_ENC_RES]
            if res > 0.0:
                th = math.floor(th / res + 0.5) * res
            sensor_hist[i, write, j, 0], sensor_hist[i, write, j, 1] = th, thd
            if dropped:
                q[j], qd_m[j] = cstate[i, j, S_LAST_TH], cstate[i, j, S_LAST_THD]
            else:
                q[j], qd_m[j] = sensor_hist[i, read, j, 0], sensor_hist[i, read, j, 1]
            cstate[i, j, S_LAST_TH], cstate[i, j, S_LAST_THD] = q[j], qd_m[j]
        _model_terms(m, q, tree_parent, tree_pos, tree_rot, tree_dof, tree_jpos, tree_jaxis,
                     tree_qpos0, tree_mass, tree_com, tree_inertia, tree_moved, tree_armature,
                     tree_gravity, body_rot, body_pos, anchor, axis, com_w, lever, grav, mmat)
        scale = params[i, 0, P_MASS_SCALE]  # exosim.faults: the controller's model mismatch
        if scale != 1.0:
            for j in range(ndof):
                grav[j] *= scale
                for x in range(ndof):
                    mmat[j, x] *= scale
        coupled = flags[i, F_COUPLED] != 0
        # control.eso.eso_step (Eqs. 23-29, current form) for every joint first: the coupled
        # observer's torque estimate needs all of z3
        for j in range(ndof):
            mdiag[j] = mmat[j, j]
            theta = q[j]
            acc_in = cstate[i, j, S_Z3] + cstate[i, j, S_ACC_IN]
            p1 = cstate[i, j, S_Z1] + dt * cstate[i, j, S_Z2] + (0.5 * dt * dt) * acc_in
            p2 = cstate[i, j, S_Z2] + dt * acc_in
            innovation = theta - p1
            cstate[i, j, S_Z1] = p1 + params[i, j, P_L1] * innovation
            cstate[i, j, S_Z2] = p2 + params[i, j, P_L2] * innovation
            cstate[i, j, S_Z3] = cstate[i, j, S_Z3] + params[i, j, P_L3] * innovation
            z3[j] = cstate[i, j, S_Z3]
        for j in range(ndof):  # control.eso: tau_hat = M_ii z3 (joint) or M z3 (coupled)
            if coupled:
                t = 0.0
                for x in range(ndof):
                    t += mmat[j, x] * z3[x]
                tau_hat_v[j] = t
            else:
                tau_hat_v[j] = mdiag[j] * z3[j]
        # exosim.safety.breaches, then the latch of the protective stop
        for j in range(ndof):
            breach[j] = 0
            if flags[i, F_SAFETY] == 0:
                continue
            th, thd = q[j], qd_m[j]
            if th < params[i, j, P_ROM_LO] or th > params[i, j, P_ROM_HI]:
                breach[j] = B_RANGE
            elif abs(thd) > params[i, j, P_SPEED_MAX]:
                breach[j] = B_SPEED
            elif abs(tau_hat_v[j]) > params[i, j, P_INTERACTION_MAX]:
                breach[j] = B_INTERACTION
            if breach[j] != 0 and flags[i, F_SAFETY] == MODE_STOP and stop_step[i] < 0:
                stop_step[i], stop_code[i], stop_joint[i] = k, breach[j], j
        stopped = stop_step[i] >= 0
        impedance_phase = (flags[i, F_SWITCHED] != 0) and (k % flags[i, F_PERIOD] < flags[i, F_IMP_STEPS])
        bad_torque = False
        for j in range(ndof):
            theta, theta_dot = q[j], qd_m[j]  # what the controller measures
            # scenarios.ScenarioBatch.reference / human_torque
            phase = params[i, j, P_OMEGA] * (k * dt)
            theta_r = params[i, j, P_STEP] + params[i, j, P_HALF_AMP] * (1.0 - math.cos(phase))
            theta_r_dot = params[i, j, P_HALF_AMP] * params[i, j, P_OMEGA] * math.sin(phase)
            tau_human = 0.0
            for w in range(win_start.shape[1]):
                if win_start[i, w] <= k and k < win_end[i, w]:
                    tau_human += win_torque[i, w, j]
            tau_hat = tau_hat_v[j]
            # control.hybrid: HIPC_SW resets the admittance state in its impedance phase
            if impedance_phase:
                theta_d, theta_d_dot = theta, theta_dot
            else:
                theta_d, theta_d_dot = cstate[i, j, S_XD], cstate[i, j, S_VD]
            e = theta_d - theta
            e_dot = theta_d_dot - theta_dot
            if flags[i, F_ADAPTIVE] != 0:
                # control.rls.rls_step (Eq. 39 and the corrected Eq. 37), phi = [e', e]
                rp, rq = params[i, j, P_RLS_P], params[i, j, P_RLS_Q]
                reg = rq * (1.0 - rp)
                b11 = rp * cstate[i, j, S_B11] + e_dot * e_dot + reg
                b12 = rp * cstate[i, j, S_B12] + e_dot * e
                b22 = rp * cstate[i, j, S_B22] + e * e + reg
                s1, s2 = cstate[i, j, S_SIG_D], cstate[i, j, S_SIG_K]
                residual = tau_hat - (e_dot * s1 + e * s2)
                g1 = e_dot * residual + reg * (0.0 - s1)
                g2 = e * residual + reg * (0.0 - s2)
                det = b11 * b22 - b12 * b12
                raw_d = s1 + (b22 * g1 - b12 * g2) / det
                raw_k = s2 + (b11 * g2 - b12 * g1) / det
                # control.impedance.adaptive_impedance_step: rate limit, then bounds
                step_d = params[i, j, P_DRATE] * dt
                step_k = params[i, j, P_KRATE] * dt
                damping = min(max(s1 + min(max(raw_d - s1, -step_d), step_d), 0.0), params[i, j, P_DMAX])
                stiffness = min(max(s2 + min(max(raw_k - s2, -step_k), step_k), 0.0), params[i, j, P_KMAX])
                cstate[i, j, S_B11], cstate[i, j, S_B12], cstate[i, j, S_B22] = b11, b12, b22
                cstate[i, j, S_SIG_D], cstate[i, j, S_SIG_K] = damping, stiffness
            else:
                damping, stiffness = params[i, j, P_DFIX], params[i, j, P_KFIX]
            # control.pd.pd_torque (Eq. 11) and control.impedance.impedance_torque (Eq. 32)
            tau_pd = params[i, j, P_KP] * e + params[i, j, P_KD] * e_dot
            if flags[i, F_SWITCHED] != 0:
                if impedance_phase:
                    tau_imp = params[i, j, P_DFIX] * (theta_r_dot - theta_dot) + params[i, j, P_KFIX] * (theta_r - theta)
                    tau_pd = 0.0
                else:
                    tau_imp = 0.0
            else:
                tau_imp = damping * e_dot + stiffness * e
            command = tau_pd + tau_imp - tau_hat + grav[j]  # Eq. 10 plus tau_G
            if stopped:  # exosim.safety.protective_torque
                tau_pd, tau_imp = 0.0, 0.0
                command = grav[j] - params[i, j, P_KD] * theta_dot
            tau = min(max(command, params[i, j, P_TLO]), params[i, j, P_THI])
            saturated = tau != command
            # control.impedance.stability_condition (Section 4.4)
            k_rate = (stiffness - cstate[i, j, S_PREV_K]) / dt
            d_rate = (damping - cstate[i, j, S_PREV_D]) / dt
            at_upper = k_rate + (damping / mdiag[j]) * (d_rate - 2.0 * stiffness)
            stable = damping > 0.0 and (k_rate < 0.0 or at_upper < 0.0)
            cstate[i, j, S_PREV_D], cstate[i, j, S_PREV_K] = damping, stiffness
            u_v[j] = tau - grav[j]  # the controller knows its commands, not the motors' delay
            # exosim.faults: actuator delay line, then the injected software fault
            adelay = flags[i, F_ACT_DELAY]
            act_hist[i, k % (adelay + 1), j] = tau
            tau = act_hist[i, (k + 1) % (adelay + 1), j] if (adelay > 0 and k >= adelay) else (tau if adelay == 0 else 0.0)
            if k == flags[i, F_NAN_CONTROL]:
                tau = np.nan
            # control.admittance.admittance_step (Eq. 14, zero-order hold)
            wa = params[i, j, P_KA] * theta_r + tau_hat
            cstate[i, j, S_XD] = params[i, j, P_A00] * theta_d + params[i, j, P_A01] * theta_d_dot + params[i, j, P_AG0] * wa
            cstate[i, j, S_VD] = params[i, j, P_A10] * theta_d + params[i, j, P_A11] * theta_d_dot + params[i, j, P_AG1] * wa
            if not math.isfinite(tau):
                bad_torque = True
            sig[j, T_Q], sig[j, T_QD] = state[i, qpos_at + j], state[i, qvel_at + j]  # the true state
            sig[j, T_QREF], sig[j, T_QREF_DOT] = theta_r, theta_r_dot
            sig[j, T_QDES], sig[j, T_QDES_DOT], sig[j, T_TAU_HUMAN], sig[j, T_TAU_HAT] = theta_d, theta_d_dot, tau_human, tau_hat
            sig[j, T_TAU], sig[j, T_TAU_PD], sig[j, T_TAU_IMP], sig[j, T_TAU_G] = tau, tau_pd, tau_imp, grav[j]
            sig[j, T_DAMPING], sig[j, T_STIFFNESS] = damping, stiffness
            sig[j, T_SWITCH] = 1.0 if impedance_phase else 0.0
            sat[j], stab[j] = saturated, stable
        # the ESO's input for the next tick: b0 u, u the commanded torque without gravity
        if coupled:
            _solve_spd(mmat, u_v, accel_v, work)
        else:
            for j in range(ndof):
                accel_v[j] = u_v[j] / mdiag[j]
        for j in range(ndof):
            cstate[i, j, S_ACC_IN] = accel_v[j]
        if bad_torque:  # nothing of this tick is applied or counted
            diverged[i] = True
            diverged_step[i] = k
            reason[i] = R_TORQUE
            break
        for x in range(control.shape[1]):
            control[i, x] = 0.0
        for j in range(ndof):
            # every tick here is inside the episode (the loop stops at its end)
            acc[i, j, A_POS] += abs(sig[j, T_Q] - sig[j, T_QDES])
            acc[i, j, A_TORQUE] += abs(sig[j, T_TAU_HAT] - sig[j, T_TAU_HUMAN])
            acc[i, j, A_CONTROL] += abs(sig[j, T_TAU] - sig[j, T_TAU_G])
            acc[i, j, A_SAT] += 1.0 if sat[j] else 0.0
            acc[i, j, A_STABLE] += 1.0 if stab[j] else 0.0
            acc[i, j, A_COUNT] += 1.0
            if breach[j] == B_RANGE:
                acc[i, j, A_RANGE] += 1.0
            elif breach[j] == B_SPEED:
                acc[i, j, A_SPEED] += 1.0
            elif breach[j] == B_INTERACTION:
                acc[i, j, A_INTERACTION] += 1.0
            if record:
                for c in range(NSIG):
                    traces[i, k, j, c] = sig[j, c]
            control[i, act_of_joint[i, j]] = sig[j, T_TAU] / params[i, j, P_GEAR]
            control[i, nu + j] = sig[j, T_TAU_HUMAN]
        # MuJoCo's own step, on this chunk's mjData
        # (raw row addresses: an array view per call would cost atomic reference counts)
        mj_setState(m_ptr, d_ptr, state_addr + i * row_bytes, STATE_SPEC)
        mj_setState(m_ptr, d_ptr, control_addr + i * control_row_bytes, CONTROL_SPEC)
        mj_step(m_ptr, d_ptr)
        mj_getState(m_ptr, d_ptr, scratch_addr + i * row_bytes, STATE_SPEC)
        if k + 1 == flags[i, F_NAN_STATE]:  # exosim.faults: the injected numerical fault
            scratch[i, qpos_at] = np.nan
        bad = False
        fast = False
        for x in range(nstate):
            if not math.isfinite(scratch[i, x]):
                bad = True
        for j in range(ndof):
            if abs(scratch[i, qvel_at + j]) > speed_limit:
                fast = True
        if bad or fast:
            diverged[i] = True
            diverged_step[i] = k + 1
            reason[i] = R_STATE if bad else R_SPEED
            break
        for x in range(nstate):
            state[i, x] = scratch[i, x]


@numba.njit(cache=True, nogil=True, parallel=True)
def run_block(k0, k1, model_ptr, data_ptr, chunk_start, state, scratch, qpos_at, qvel_at,
              speed_limit, params, flags, cstate, acc, win_start, win_end, win_torque, act_of_joint,
              nu, control, traces, record, diverged, diverged_step, reason, stop_step, stop_code,
              stop_joint, noise, uniform, sensor_hist, act_hist, tree_parent, tree_pos,
              tree_rot, tree_dof, tree_jpos, tree_jaxis, tree_qpos0, tree_mass, tree_com,
              tree_inertia, tree_moved, tree_armature, tree_gravity, dt):
    """Advance every episode through ticks [k0, k1).

    Args:
      model_ptr: (nbatch,) addresses of each episode's mjModel.
      data_ptr: (nchunk,) addresses of one mjData per chunk; chunk c runs episodes
        chunk_start[c] .. chunk_start[c+1]-1, one after the other.
      state: (nbatch, nstate) MuJoCo states (STATE_SPEC), updated in place; a diverged episode
        keeps its last good state. scratch: same shape, workspace.
      control: (nbatch, nu + ndof) motor ctrl then qfrc_applied (CONTROL_SPEC), workspace.
      diverged, diverged_step, reason: (nbatch,) outputs, updated in place.
    """
    for c in numba.prange(data_ptr.shape[0]):
        for i in range(chunk_start[c], chunk_start[c + 1]):
            _episode_block(i, k0, k1, model_ptr[i], data_ptr[c], state, scratch, qpos_at, qvel_at,
                           speed_limit, params, flags, cstate, acc, win_start, win_end, win_torque,
                           act_of_joint, nu, control, traces, record, diverged, diverged_step, reason,
                           stop_step, stop_code, stop_joint, noise, uniform, sensor_hist, act_hist, tree_parent, tree_pos, tree_rot, tree_dof, tree_jpos, tree_jaxis,
                           tree_qpos0, tree_mass, tree_com, tree_inertia, tree_moved, tree_armature,
                           tree_gravity, dt)


class PackedBatch:
    """The numpy reference objects of a batch, packed into the kernel's flat arrays."""

    def __init__(self, arms, controller, scenarios, safety_arrays, faults):
        """Args: arms (nbatch Arms), controller (control.hybrid.HybridController), scenarios
        (scenarios.ScenarioBatch), safety_arrays (simulate._safety_arrays), faults (nbatch
        FaultConfig), all for one batch."""
        nbatch, ndof = controller.kp.shape
        c, a = controller, controller.admittance
        p = np.zeros((nbatch, ndof, NPARAM))
        columns = {
            P_KP: c.kp, P_KD: c.kd, P_A00: a.phi00, P_A01: a.phi01, P_A10: a.phi10, P_A11: a.phi11,
            P_AG0: a.gamma0, P_AG1: a.gamma1, P_KA: a.ka, P_L1: c.eso_gains.l1, P_L2: c.eso_gains.l2,
            P_L3: c.eso_gains.l3, P_DFIX: c.fixed_damping, P_KFIX: c.fixed_stiffness,
            P_RLS_P: c.rls_params.forgetting, P_RLS_Q: c.rls_params.regularization, P_DMAX: c.damping_max,
            P_KMAX: c.stiffness_max, P_DRATE: c.damping_rate_max, P_KRATE: c.stiffness_rate_max,
            P_TLO: c.lower, P_THI: c.upper, P_GEAR: np.stack([arm.gear for arm in arms]),
            P_STEP: scenarios.step, P_HALF_AMP: 0.5 * scenarios.amplitude,
            P_OMEGA: np.broadcast_to(scenarios.omega, (nbatch, ndof)),
            P_ROM_LO: safety_arrays[0][..., 0], P_ROM_HI: safety_arrays[0][..., 1],
            P_SPEED_MAX: safety_arrays[1], P_INTERACTION_MAX: safety_arrays[2],
            P_ENC_NOISE: np.array([[f.encoder_noise_rad] for f in faults]),
            P_VEL_NOISE: np.array([[f.velocity_noise_rad_s] for f in faults]),
            P_ENC_RES: np.array([[f.encoder_resolution_rad] for f in faults]),
            P_MASS_SCALE: np.array([[1.0 + f.mass_error_fraction] for f in faults]),
            P_DROPOUT: np.array([[f.dropout_probability] for f in faults]),
        }
        for col, value in columns.items():
            p[:, :, col] = value
        self.params = p
        models: dict[int, int] = {}
        unique = []
        for arm in arms:
            if id(arm) not in models:
                models[id(arm)] = len(unique)
                unique.append(arm)
        f = np.zeros((nbatch, NFLAG), dtype=np.int64)
        f[:, F_ADAPTIVE] = c.adaptive[:, 0]
        f[:, F_SWITCHED] = c.switched[:, 0]
        f[:, F_PERIOD] = c.switch_period_steps[:, 0]
        f[:, F_IMP_STEPS] = c.switch_impedance_steps[:, 0]
        f[:, F_MODEL] = [models[id(arm)] for arm in arms]
        f[:, F_NSTEP] = scenarios.nstep
        f[:, F_COUPLED] = c.coupled_observer[:, 0]
        f[:, F_SAFETY] = safety_arrays[3]
        f[:, F_SENSOR_DELAY] = [x.sensor_delay_ticks for x in faults]
        f[:, F_ACT_DELAY] = [x.actuator_delay_ticks for x in faults]
        f[:, F_NAN_CONTROL] = [-1 if x.nan_control_at_s is None else round(x.nan_control_at_s / controller.dt) for x in faults]
        f[:, F_NAN_STATE] = [-1 if x.nan_state_at_s is None else round(x.nan_state_at_s / controller.dt) for x in faults]
        self.flags = f
        self.win_start, self.win_end, self.win_torque = scenarios.win_start, scenarios.win_end, scenarios.win_torque
        if self.win_start.shape[1] == 0:  # numba needs a non-empty axis to type; an empty window
            self.win_start = np.zeros((nbatch, 1), dtype=np.int64)
            self.win_end = np.zeros((nbatch, 1), dtype=np.int64)
            self.win_torque = np.zeros((nbatch, 1, ndof))
        self.act_of_joint = np.stack([arm.actuator_of_joint for arm in arms]).astype(np.int64)
        self.tree = _pack_trees([arm.tree for arm in unique], ndof)

    def initial_controller_state(self, theta, theta_dot, beta0):
        """Kernel controller state matching HybridController.reset: (nbatch, ndof, NCSTATE)."""
        s = np.zeros(theta.shape + (NCSTATE,))
        s[..., S_Z1], s[..., S_Z2] = theta, theta_dot
        s[..., S_XD], s[..., S_VD] = theta, theta_dot
        s[..., S_B11], s[..., S_B22] = beta0, beta0
        s[..., S_PREV_D] = np.where(self.flags[:, F_ADAPTIVE, None] != 0, 0.0, self.params[..., P_DFIX])
        s[..., S_PREV_K] = np.where(self.flags[:, F_ADAPTIVE, None] != 0, 0.0, self.params[..., P_KFIX])
        s[..., S_LAST_TH], s[..., S_LAST_THD] = theta, theta_dot
        return s


def _pack_trees(trees, ndof):
    """Stack TreeConstants of several models, padded to the largest body count."""
    nm = len(trees)
    nb = max(len(t.parent) for t in trees)
    out = {
        "parent": np.full((nm, nb), -1, dtype=np.int64), "pos": np.zeros((nm, nb, 3)),
        "rot": np.tile(np.eye(3), (nm, nb, 1, 1)), "dof": np.full((nm, nb), -1, dtype=np.int64),
        "jpos": np.zeros((nm, nb, 3)), "jaxis": np.zeros((nm, nb, 3)), "qpos0": np.zeros((nm, nb)),
        "mass": np.zeros((nm, nb)), "com": np.zeros((nm, nb, 3)), "inertia": np.zeros((nm, nb, 3, 3)),
        "moved": np.zeros((nm, ndof, nb), dtype=np.bool_), "armature": np.zeros((nm, ndof)),
        "gravity": np.zeros((nm, 3)),
    }
    for m, t in enumerate(trees):
        n = len(t.parent)
        out["parent"][m, :n] = t.parent
        out["pos"][m, :n], out["rot"][m, :n] = t.pos, t.rot
        out["dof"][m, :n] = t.dof
        out["jpos"][m, :n], out["jaxis"][m, :n], out["qpos0"][m, :n] = t.joint_pos, t.joint_axis, t.qpos0
        out["mass"][m, :n], out["com"][m, :n], out["inertia"][m, :n] = t.mass, t.com, t.inertia
        for j, bodies in enumerate(t.ancestors):
            out["moved"][m, j, list(bodies)] = True
        out["armature"][m], out["gravity"][m] = t.armature, t.gravity
    return out
