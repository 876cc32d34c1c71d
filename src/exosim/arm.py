"""The arm: a loaded, validated MJCF model and the model terms the controllers need.

exosim simulates serial or tree-shaped arms whose moving joints are hinges, each driven by one
torque motor. Everything downstream (number of joints, gravity compensation, the observer's inertia,
torque limits, joint ranges) is read from the loaded model, so another arm works unchanged.

The controller stack needs two model terms at every 1 ms tick for every episode of a batch:
the gravity torque G(theta) (Eq. 4, Eqs. 12-13) and the mass matrix M(theta) (Eq. 2; the ESO's
input gain and torque scale, Section 4.2). The batched loop steps MuJoCo in C and keeps only
states, so these terms are computed here, batched, from the model's own kinematic tree (body
frames, joint anchors and axes, masses, centres of mass, inertias). tests/test_model.py checks
them against MuJoCo's `qfrc_bias` and `mj_fullM` at random states.
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import mujoco
import numpy as np

from exosim.errors import ModelError

PAPER_MODEL = pathlib.Path(__file__).resolve().parents[2] / "exo_mjcf" / "shoulder_elbow.xml"
"""The paper's 2-DOF shoulder-elbow exoskeleton (Table 2)."""

CONTROL_TIMESTEP_S = 0.001
"""The control loop and the physics both run at 1 kHz, the paper's fixed step."""

_JOINT_TYPE_NAMES = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}


def _name(model: mujoco.MjModel, objtype: mujoco.mjtObj, index: int) -> str:
    return mujoco.mj_id2name(model, objtype, index) or f"#{index}"


@dataclasses.dataclass(frozen=True)
class TreeConstants:
    """Constant kinematic and inertial data of the moving bodies, in topological order.

    Arrays are indexed by body (1..nbody-1, the world body excluded) unless said otherwise.
    """

    parent: tuple[int, ...]          # parent body position in this list, -1 for the world
    pos: np.ndarray                  # (nb, 3) body position in its parent frame, m
    rot: np.ndarray                  # (nb, 3, 3) body orientation in its parent frame
    dof: tuple[int, ...]             # dof index of the body's hinge, -1 if welded
    joint_pos: np.ndarray            # (nb, 3) hinge anchor in the body frame, m
    joint_axis: np.ndarray           # (nb, 3) unit hinge axis in the body frame
    qpos0: np.ndarray                # (nb,) reference angle of the hinge, rad
    mass: np.ndarray                 # (nb,) kg
    com: np.ndarray                  # (nb, 3) centre of mass in the body frame, m
    inertia: np.ndarray              # (nb, 3, 3) inertia about the CoM in the body frame, kg m^2
    ancestors: tuple[tuple[int, ...], ...]  # per dof: the bodies moved by it (its subtree)
    armature: np.ndarray             # (ndof,) kg m^2
    gravity: np.ndarray              # (3,) m/s^2


@dataclasses.dataclass(frozen=True)
class Arm:
    """A validated arm model.

    Attributes:
      path: the MJCF file.
      model: the compiled MjModel (auto-reset disabled, timestep 1 ms).
      joint_names: names of the hinge joints, in dof order.
      actuator_of_joint: (ndof,) index of the torque motor driving each joint.
      gear: (ndof,) motor gear of each joint (joint torque = gear * ctrl).
      torque_limits: (ndof, 2) lower/upper joint torque the motors can give, Nm.
      joint_ranges: (ndof, 2) mechanical range of each joint, rad.
      tree: constant kinematic data for the batched model terms.
      rest_mass_matrix: (ndof, ndof) M at qpos0, kg m^2 (sets the ESO's w_c and default gains).
    """

    path: pathlib.Path
    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    actuator_of_joint: np.ndarray
    gear: np.ndarray
    torque_limits: np.ndarray
    joint_ranges: np.ndarray
    tree: TreeConstants
    rest_mass_matrix: np.ndarray

    @property
    def ndof(self) -> int:
        return len(self.joint_names)

    # -- model terms, batched --------------------------------------------------------------

    def gravity_and_mass_matrix(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gravity torque G(q) and mass matrix M(q) for a batch of poses.

        G is the joint torque that holds the arm still against gravity (MuJoCo's `qfrc_bias` at
        zero velocity; the paper's Eq. 4 and Eqs. 12-13). M includes joint armature (Eq. 2 for
        the paper's arm).

        Args:
          q: (nbatch, ndof) joint angles, rad.

        Returns:
          gravity: (nbatch, ndof) Nm.  mass_matrix: (nbatch, ndof, ndof) kg m^2.
        """
        return tree_gravity_and_mass_matrix(self.tree, q)


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about unit axes by angles. axis (n, 3), angle (n,) -> (n, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    omc = 1.0 - c
    r = np.empty(angle.shape + (3, 3))
    r[:, 0, 0] = c + x * x * omc
    r[:, 0, 1] = x * y * omc - z * s
    r[:, 0, 2] = x * z * omc + y * s
    r[:, 1, 0] = y * x * omc + z * s
    r[:, 1, 1] = c + y * y * omc
    r[:, 1, 2] = y * z * omc - x * s
    r[:, 2, 0] = z * x * omc - y * s
    r[:, 2, 1] = z * y * omc + x * s
    r[:, 2, 2] = c + z * z * omc
    return r


def tree_gravity_and_mass_matrix(tree: TreeConstants, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched forward kinematics, then with the lever J_jb = a_j x (c_b - p_j) of joint j on the
    centre of mass of body b: G_j = -sum_b m_b g . J_jb over the bodies b that joint j moves, and
    M_ij = sum_b [m_b J_ib . J_jb + a_i^T I_b a_j] over the bodies both joints move (+ armature on
    the diagonal). See `Arm.gravity_and_mass_matrix`."""
    q = np.asarray(q, dtype=float)
    n, ndof = q.shape
    nb = len(tree.parent)
    body_rot = [None] * nb
    body_pos = [None] * nb
    anchor = [None] * ndof
    axis = [None] * ndof
    com = [None] * nb
    inertia = [None] * nb
    for b in range(nb):
        p = tree.parent[b]
        if p < 0:
            rot = np.broadcast_to(tree.rot[b], (n, 3, 3))
            pos = np.broadcast_to(tree.pos[b], (n, 3))
        else:
            rot = body_rot[p] @ tree.rot[b]
            pos = body_pos[p] + body_rot[p] @ tree.pos[b]
        j = tree.dof[b]
        if j >= 0:
            a = rot @ tree.joint_axis[b]
            anc = pos + rot @ tree.joint_pos[b]
            turn = _rodrigues(a, q[:, j] - tree.qpos0[b])
            rot = turn @ rot
            pos = anc + (turn @ (pos - anc)[:, :, None])[:, :, 0]
            anchor[j], axis[j] = anc, a
        body_rot[b], body_pos[b] = rot, pos
        com[b] = pos + rot @ tree.com[b]
        inertia[b] = rot @ tree.inertia[b] @ np.swapaxes(rot, 1, 2)
    gravity = np.zeros((n, ndof))
    mass = np.zeros((n, ndof, ndof))
    levers = {(j, b): np.cross(axis[j], com[b] - anchor[j]) for j in range(ndof) for b in tree.ancestors[j]}
    for j in range(ndof):
        mass[:, j, j] += tree.armature[j]
        for b in tree.ancestors[j]:
            gravity[:, j] -= tree.mass[b] * (levers[j, b] @ tree.gravity)
        for i in range(j + 1):
            for b in sorted(set(tree.ancestors[i]) & set(tree.ancestors[j])):
                mij = tree.mass[b] * np.sum(levers[i, b] * levers[j, b], axis=1)
                mij += np.einsum("ni,nij,nj->n", axis[i], inertia[b], axis[j])
                mass[:, i, j] += mij
                if i != j:
                    mass[:, j, i] += mij
    return gravity, mass


# -- loading and validation -------------------------------------------------------------------

def load_arm(path: str | pathlib.Path = PAPER_MODEL, *, notify=None) -> Arm:
    """Load and validate an MJCF arm.

    Args:
      path: the MJCF file.
      notify: called with a one-line notice (default: print to stderr) for adjustments made,
        such as a model timestep other than 1 ms being run at 1 ms.

    Raises:
      ModelError: naming what is wrong and where.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    say = notify or (lambda msg: print(msg, file=sys.stderr))
    previous = mujoco.get_mju_user_warning()
    # MuJoCo's parser warnings (e.g. "XML contains a 'NaN'") go to stderr, never to stdout
    mujoco.set_mju_user_warning(lambda msg: say(f"notice: MuJoCo: {msg.strip()}"))
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "unknown error"
        raise ModelError(f"cannot parse model {path}: {first}") from None
    finally:
        mujoco.set_mju_user_warning(previous)
    return arm_from_model(model, path, notify=notify)


def _check_finite(values, what: str, path) -> None:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{path}: {what} has a NaN or infinite value")


def arm_from_model(model: mujoco.MjModel, path=pathlib.Path("<model>"), *, notify=None) -> Arm:
    """Validate a compiled MjModel and build an `Arm`. See `load_arm`."""
    notify = notify or (lambda msg: print(msg, file=sys.stderr))
    if model.njnt == 0:
        raise ModelError(f"{path}: the model has no joints")
    for j in range(model.njnt):
        jtype = mujoco.mjtJoint(model.jnt_type[j])
        if jtype != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelError(
                f"{path}: joint '{_name(model, mujoco.mjtObj.mjOBJ_JOINT, j)}' is a "
                f"{_JOINT_TYPE_NAMES[jtype]} joint; exosim supports hinge joints only")
    bodies_with_joint = model.jnt_bodyid
    if len(set(bodies_with_joint.tolist())) != model.njnt:
        raise ModelError(f"{path}: a body has more than one hinge; give each hinge its own body")
    ts = float(model.opt.timestep)
    if not np.isfinite(ts) or ts <= 0:
        raise ModelError(f"{path}: option timestep must be a positive number, got {ts}")
    if ts != CONTROL_TIMESTEP_S:
        notify(f"notice: {path} has timestep {ts:g} s; exosim runs physics and control at "
               f"{CONTROL_TIMESTEP_S:g} s (1 kHz)")
        model.opt.timestep = CONTROL_TIMESTEP_S
    # Divergence is detected and reported by the loop, never silently reset (docs/fidelity.md).
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)

    for what, values in [("body masses", model.body_mass), ("body inertias", model.body_inertia),
                         ("body positions", model.body_pos), ("body orientations", model.body_quat),
                         ("centres of mass", model.body_ipos), ("joint axes", model.jnt_axis),
                         ("joint positions", model.jnt_pos), ("joint ranges", model.jnt_range),
                         ("actuator gears", model.actuator_gear), ("actuator ranges", model.actuator_ctrlrange),
                         ("gravity", model.opt.gravity), ("joint armature", model.dof_armature),
                         ("joint damping", model.dof_damping)]:
        _check_finite(values, what, path)
    for b in range(1, model.nbody):
        name = _name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        if model.body_dofnum[b] > 0 and model.body_mass[b] <= 0:
            raise ModelError(f"{path}: body '{name}' has a non-positive mass {model.body_mass[b]:g} kg")
        if model.body_mass[b] < 0 or np.any(model.body_inertia[b] < 0):
            raise ModelError(f"{path}: body '{name}' has a negative mass or inertia")
        if model.body_dofnum[b] > 0 and np.all(model.body_inertia[b] <= 0):
            raise ModelError(f"{path}: body '{name}' has a non-positive inertia")

    ndof = model.nv
    actuator_of_joint = np.full(ndof, -1)
    for a in range(model.nu):
        aname = _name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise ModelError(f"{path}: actuator '{aname}' does not act on a joint")
        is_motor = (model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
                    and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                    and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                    and model.actuator_gainprm[a, 0] == 1.0)
        if not is_motor:
            raise ModelError(f"{path}: actuator '{aname}' is not a torque motor "
                             "(use <motor>: no dynamics, no bias, gain 1)")
        if model.actuator_gear[a, 0] == 0:
            raise ModelError(f"{path}: actuator '{aname}' has gear 0")
        if not model.actuator_ctrllimited[a]:
            raise ModelError(f"{path}: actuator '{aname}' has no ctrlrange; exosim needs the torque limits")
        lo, hi = model.actuator_ctrlrange[a]
        if not lo < hi:
            raise ModelError(f"{path}: actuator '{aname}' has an empty ctrlrange [{lo:g}, {hi:g}]")
        j = model.actuator_trnid[a, 0]
        dof = model.jnt_dofadr[j]
        if actuator_of_joint[dof] >= 0:
            raise ModelError(f"{path}: joint '{_name(model, mujoco.mjtObj.mjOBJ_JOINT, j)}' "
                             "has more than one actuator")
        actuator_of_joint[dof] = a
    joint_of_dof = {int(model.jnt_dofadr[j]): j for j in range(model.njnt)}
    for dof in range(ndof):
        if actuator_of_joint[dof] < 0:
            raise ModelError(f"{path}: joint '{_name(model, mujoco.mjtObj.mjOBJ_JOINT, joint_of_dof[dof])}' "
                             "has no actuator")
    gear = model.actuator_gear[actuator_of_joint, 0].copy()
    ctrl = model.actuator_ctrlrange[actuator_of_joint]
    torque_limits = np.sort(ctrl * gear[:, None], axis=1)
    ranges = np.empty((ndof, 2))
    for dof in range(ndof):
        j = joint_of_dof[dof]
        ranges[dof] = model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf)
    names = tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, joint_of_dof[d]) for d in range(ndof))
    tree = _tree_constants(model)
    rest = tree_gravity_and_mass_matrix(tree, model.qpos0[None, :ndof].astype(float))[1][0]
    cond = np.linalg.cond(rest) if np.all(np.isfinite(rest)) else np.inf
    if not cond < 1e10:
        raise ModelError(f"{path}: the mass matrix at the rest pose is singular or ill-conditioned "
                         f"(condition number {cond:.3g}): masses and inertias out of proportion")
    return Arm(path=pathlib.Path(path), model=model, joint_names=names,
               actuator_of_joint=actuator_of_joint, gear=gear, torque_limits=torque_limits,
               joint_ranges=ranges, tree=tree, rest_mass_matrix=rest)


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _tree_constants(model: mujoco.MjModel) -> TreeConstants:
    nb = model.nbody - 1
    dof = [-1] * nb
    joint_pos = np.zeros((nb, 3))
    joint_axis = np.zeros((nb, 3))
    qpos0 = np.zeros(nb)
    for j in range(model.njnt):
        b = model.jnt_bodyid[j] - 1
        dof[b] = int(model.jnt_dofadr[j])
        joint_pos[b] = model.jnt_pos[j]
        joint_axis[b] = model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])
        qpos0[b] = model.qpos0[model.jnt_qposadr[j]]
    inertia = np.empty((nb, 3, 3))
    for b in range(nb):
        r = _quat_to_mat(model.body_iquat[b + 1])
        inertia[b] = r @ np.diag(model.body_inertia[b + 1]) @ r.T
    parent = tuple(int(model.body_parentid[b + 1]) - 1 for b in range(nb))
    # the bodies each dof moves: the body of its hinge and all descendants
    ancestors = []
    for d in range(model.nv):
        owner = dof.index(d)
        moved = []
        for b in range(nb):
            x = b
            while x >= 0 and x != owner:
                x = parent[x]
            if x == owner:
                moved.append(b)
        ancestors.append(tuple(moved))
    return TreeConstants(
        parent=parent,
        pos=model.body_pos[1:].copy(),
        rot=np.stack([_quat_to_mat(model.body_quat[b]) for b in range(1, model.nbody)]),
        dof=tuple(dof), joint_pos=joint_pos, joint_axis=joint_axis, qpos0=qpos0,
        mass=model.body_mass[1:].copy(), com=model.body_ipos[1:].copy(), inertia=inertia,
        ancestors=tuple(ancestors), armature=model.dof_armature.copy(),
        gravity=model.opt.gravity.copy())
