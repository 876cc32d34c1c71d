"""The controller's model terms, computed by MuJoCo: gravity torque, mass matrix and M^-1.

The controllers need, at every tick and over their own joints: the gravity torque tau_G(theta)
(Eq. 4, Eqs. 12-13 for the paper's arm), the mass matrix M(theta) (Eq. 2; the ESO's input gain and
torque scale, Section 4.2) and M^-1 (the coupled observer). MuJoCo computes all three:

  gravity   the static holding torque: for hinge j on body b, -a_j . ((c_b - p_j) x m_b g) (a_j, p_j the
            joint's world axis and anchor (`xaxis`, `xanchor`), c_b and m_b the centre of mass and
            mass of the subtree of b (`subtree_com`, `body_subtreemass`): the torque that holds
            the subtree still against gravity (equal to `mj_rne` at zero velocity), plus a joint
            spring's k_j (q_j - q_spring,j) if the model has one (the controller knows its own springs)
  mass      the rows and columns of the controller's joints of MuJoCo's mass matrix, read where
            mj_step1 (or `mj_crb`) left it: `d.M`, its lower triangle in compressed rows (`M_rownnz`,
            `M_rowadr`, `M_colind`; the entries' positions found once per episode block,
            `mass_positions`); the values `mj_fullM` would copy out, without its dense nv x nv copy
  mass_inv  `mj_solveM` on the unit vectors of the controller's joints: the rows and columns of
            M^-1 of the whole model there (with passive joints free; for a model whose joints are
            all motorized, the inverse of `mass`)

M and M^-1 are computed only for a controller that reads them (`Packed.needs`, the bits NEED_MASS
and NEED_MASS_INV of `needs`): a controller that reads no M^-1 does not pay for `mj_solveM`.

They are read from the plant's own mjData right after `mj_step1` (which computed the kinematics
and factorized M) when the controller's model is the plant's and it measures the true state;
otherwise from a second mjData of the controller's model, posed at the measured angles by
`mj_kinematics`, `mj_comPos`, `mj_crb`, `mj_factorM` (`terms_at` with `pose=True`).
"""

from __future__ import annotations

import collections

import mujoco
import numba
import numpy as np

from mjexo.mj import address, f64, i32_view, mj_comPos, mj_crb, mj_factorM, mj_kinematics, mj_solveM

TermAddresses = collections.namedtuple("TermAddresses", "subtree_com xanchor xaxis subtreemass qpos stiffness springref "
                                                        "mass mass_rownnz mass_rowadr mass_colind")
ADDR = TermAddresses(*range(len(TermAddresses._fields)))
"""Columns of the address vector `terms_at` reads: fields of one mjData and its mjModel."""
NEED_MASS, NEED_MASS_INV = 1, 2
ALL_TERMS = NEED_MASS | NEED_MASS_INV


def needs_mask(needs) -> int:
    """The `needs` bits of a controller's Packed.needs (names of mjexo.controllers.spec.OPTIONAL_TERMS)."""
    return (NEED_MASS if "mass" in needs else 0) | (NEED_MASS_INV if "mass_inv" in needs else 0)


def addresses(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The address vector (len(ADDR),) int64 of `terms_at` for this model and data."""
    out = np.zeros(len(ADDR), dtype=np.int64)
    out[ADDR.subtree_com] = address(data.subtree_com)
    out[ADDR.xanchor] = address(data.xanchor)
    out[ADDR.xaxis] = address(data.xaxis)
    out[ADDR.subtreemass] = address(model.body_subtreemass)
    out[ADDR.qpos] = address(data.qpos)
    out[ADDR.stiffness] = address(model.jnt_stiffness)
    out[ADDR.springref] = address(model.qpos_spring)
    out[ADDR.mass] = address(data.M)
    out[ADDR.mass_rownnz], out[ADDR.mass_rowadr] = address(model.M_rownnz), address(model.M_rowadr)
    out[ADDR.mass_colind] = address(model.M_colind)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def gravity_at(addr, joint, body, qpos, gravity_vec, gravity):
    """The holding torque (ndof,) Nm over the controller's joints, from an mjData whose position
    stages have run (see the module doc; arguments as for `terms_at`)."""
    ndof = joint.shape[0]
    for j in range(ndof):
        com = f64(addr[ADDR.subtree_com] + 24 * body[j], 3)
        anchor = f64(addr[ADDR.xanchor] + 24 * joint[j], 3)
        axis = f64(addr[ADDR.xaxis] + 24 * joint[j], 3)
        m = f64(addr[ADDR.subtreemass] + 8 * body[j], 1)[0]
        r0, r1, r2 = com[0] - anchor[0], com[1] - anchor[1], com[2] - anchor[2]
        f0, f1, f2 = m * gravity_vec[0], m * gravity_vec[1], m * gravity_vec[2]
        gravity[j] = -(axis[0] * (r1 * f2 - r2 * f1) + axis[1] * (r2 * f0 - r0 * f2) + axis[2] * (r0 * f1 - r1 * f0))
        # a joint spring of the model is a static load too: the holding torque includes k (q - q_spring)
        k = f64(addr[ADDR.stiffness] + 8 * joint[j], 1)[0]
        if k != 0.0:
            qj = f64(addr[ADDR.qpos] + 8 * qpos[j], 1)[0]
            gravity[j] += k * (qj - f64(addr[ADDR.springref] + 8 * qpos[j], 1)[0])


@numba.njit(cache=True, nogil=True, inline="always")
def mass_positions(addr, dof, out):
    """Where each M[dof[a], dof[c]] sits in the data's `d.M` (its lower triangle in compressed
    rows) into out (ndof, ndof) int64; -1 where the sparsity pattern has no entry (dofs on
    different branches of the tree: M is 0 there). The pattern is the model's, so the loop finds
    the positions once per episode block and `terms_at` reads M through them at every tick."""
    for a in range(dof.shape[0]):
        for c in range(dof.shape[0]):
            row, col = max(dof[a], dof[c]), min(dof[a], dof[c])
            start = i32_view(addr[ADDR.mass_rowadr] + 4 * row, (1,))[0]
            n = i32_view(addr[ADDR.mass_rownnz] + 4 * row, (1,))[0]
            columns = i32_view(addr[ADDR.mass_colind] + 4 * start, (n,))
            out[a, c] = -1
            for x in range(n):
                if columns[x] == col:
                    out[a, c] = start + x
                    break


@numba.njit(cache=True, nogil=True, inline="always")
def terms_at(m_ptr, d_ptr, nv, addr, joint, body, qpos, dof, gravity_vec, q, pose, needs, mass_at, unit, solved,
             gravity, mass, mass_inv):
    """The model terms over the controller's joints (see the module doc).

    Args:
      m_ptr, d_ptr: the mjModel and mjData addresses; nv: the model's dof count.
      addr: (len(ADDR),) int64 field addresses (`addresses`).
      joint, body, qpos, dof: (ndof,) int64 the controller's joints in this model (arm.JointMap).
      gravity_vec: (3,) the model's gravity, m/s^2.
      q: (ndof,) angles to pose the model at, rad; used only if `pose`.
      pose: write q into the data's qpos and run the position stages first (a second mjData);
        False: the data already holds them (the plant's, after mj_step1).
      needs: which of mass (NEED_MASS) and mass_inv (NEED_MASS_INV) to compute; the other is not written.
      mass_at: (ndof, ndof) int64 the entries' positions in d.M (`mass_positions`; read only for NEED_MASS).
      unit, solved: (ndof * nv,) float64 workspace.
      gravity: (ndof,) Nm; mass, mass_inv: (ndof, ndof): outputs.
    """
    ndof = joint.shape[0]
    if pose:
        qp = f64(addr[ADDR.qpos], qpos.max() + 1)
        for j in range(ndof):
            qp[qpos[j]] = q[j]
        mj_kinematics(m_ptr, d_ptr)
        mj_comPos(m_ptr, d_ptr)
        mj_crb(m_ptr, d_ptr)
        mj_factorM(m_ptr, d_ptr)
    gravity_at(addr, joint, body, qpos, gravity_vec, gravity)
    if needs & NEED_MASS:
        for a in range(ndof):
            for c in range(ndof):
                at = mass_at[a, c]
                mass[a, c] = f64(addr[ADDR.mass] + 8 * at, 1)[0] if at >= 0 else 0.0
    if not needs & NEED_MASS_INV:
        return
    for x in range(ndof * nv):
        unit[x] = 0.0
    for a in range(ndof):
        unit[a * nv + dof[a]] = 1.0
    mj_solveM(m_ptr, d_ptr, solved.ctypes.data, unit.ctypes.data, ndof)
    for a in range(ndof):
        for c in range(ndof):
            mass_inv[a, c] = solved[a * nv + dof[c]]


@numba.njit(cache=True)
def _positions(addr, dof, out):
    mass_positions(addr, dof, out)


def positions(addr: np.ndarray, dof: np.ndarray) -> np.ndarray:
    """`mass_positions` from Python: (ndof, ndof) int64 for an address vector and the joints' dofs."""
    out = np.empty((len(dof), len(dof)), dtype=np.int64)
    _positions(addr, np.ascontiguousarray(dof, dtype=np.int64), out)
    return out


def evaluate(arm, q: np.ndarray):
    """`terms_at` from Python for a batch of poses: see `Arm.terms`."""
    m = arm.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    n, ndof = q.shape
    gravity, mass, mass_inv = np.empty((n, ndof)), np.empty((n, ndof, ndof)), np.empty((n, ndof, ndof))
    j = arm.joints
    work = (np.empty(ndof * m.nv), np.empty(ndof * m.nv))
    addr = addresses(m, d)
    mass_at = positions(addr, j.dof)
    for i in range(n):
        terms_at(m._address, d._address, m.nv, addr, j.joint, j.body, j.qpos, j.dof,
                 m.opt.gravity.copy(), q[i].copy(), True, ALL_TERMS, mass_at, *work, gravity[i], mass[i], mass_inv[i])
    return gravity, mass, mass_inv


@numba.njit(cache=True, nogil=True, inline="always")
def controller_terms(e, w, own_terms, split_step, nv, controller_nv, needs):
    """Stage `terms` of the loop (mjexo.loop): tau_G, M and M^-1 of the controller's model at the
    measured angles into w.gravity, w.mass, w.mass_inv (from the plant's data after mj_step1 when
    `own_terms`, else from the controller's data, posed), and the interaction torque as the controller's
    model defines it into w.tau_int: the straps' torque, less the part that carries what the model
    adds to the exoskeleton (a nominal arm's weight); M and M^-1 only as the controller `needs` them.
    e: mjexo.loop.records.EpisodeRows; w: Tick."""
    if own_terms:
        terms_at(e.m_ptr, e.d_ptr, nv, e.paddr, w.pj, w.pb, w.pq, w.pdof, w.g_plant, w.q_measured, False, needs,
                 w.mass_at, w.unit, w.solved, w.gravity, w.mass, w.mass_inv)
    else:
        terms_at(e.cm_ptr, e.cd_ptr, controller_nv, e.caddr, w.cj, w.cb, w.cq, w.cdof, w.g_ctrl, w.q_measured, True,
                 needs, w.mass_at, w.unit, w.solved, w.gravity, w.mass, w.mass_inv)
    if own_terms or not split_step:
        for j in range(w.q.shape[0]):
            w.tau_int[j] = w.tau_strap[j]
    else:
        gravity_at(e.paddr, w.pj, w.pb, w.pq, w.g_plant, w.g_exo)  # the plant's, as step1 left it
        for j in range(w.q.shape[0]):
            w.tau_int[j] = w.tau_strap[j] + w.gravity[j] - w.g_exo[j]
