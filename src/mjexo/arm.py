"""The arm: a loaded, validated MJCF model and the map from the controller's joints to MuJoCo's.

The controller drives the joints that have a torque motor (the exoskeleton's); every other degree
of freedom of the model (a human arm, passive joints, free cuff bodies) is simulated by MuJoCo and
ignored by the controller. Joints are mapped by name to their qpos, dof and actuator addresses:
nothing assumes nq = nv = nu or that the motorized joints come first.

The model terms the controllers need (gravity torque, mass matrix, M^-1) come from MuJoCo itself,
in the compiled loop (mjexo.terms); `Arm.terms` evaluates the same compiled code from Python.
"""

from __future__ import annotations

import copy
import dataclasses
import pathlib
import sys

import mujoco
import numpy as np

from mjexo.errors import ConfigError, ModelError
from mjexo.resources import models_dir

PAPER_MODEL = models_dir() / "shoulder_elbow.xml"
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
class JointMap:
    """Where the controller's joints live in one MjModel, in the controller's joint order.

    Attributes (each (ndof,) int): joint id, body id of the joint's body, qpos address, dof address.
    """

    joint: np.ndarray
    body: np.ndarray
    qpos: np.ndarray
    dof: np.ndarray

    @classmethod
    def by_name(cls, model: mujoco.MjModel, names, path) -> "JointMap":
        ids = []
        for name in names:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ModelError(f"{path}: has no joint '{name}' (the controller's joints: {', '.join(names)})")
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ModelError(f"{path}: joint '{name}' is a {_JOINT_TYPE_NAMES[mujoco.mjtJoint(model.jnt_type[j])]} "
                                 "joint; the controller's joints must be hinges")
            ids.append(j)
        ids = np.array(ids, dtype=np.int64)
        return cls(joint=ids, body=model.jnt_bodyid[ids].astype(np.int64),
                   qpos=model.jnt_qposadr[ids].astype(np.int64), dof=model.jnt_dofadr[ids].astype(np.int64))


@dataclasses.dataclass(frozen=True)
class Cuff:
    """A strap: its name, the sensordata addresses of its force and torque sensors (3 each, in the
    cuff site's frame: x along the segment), its site id."""

    name: str
    force_adr: int
    torque_adr: int
    site: int


@dataclasses.dataclass(frozen=True, eq=False)
class Arm:
    """A validated arm model.

    Attributes:
      path: the MJCF file.
      model: the compiled MjModel (auto-reset disabled, timestep 1 ms).
      joint_names: names of the motorized hinge joints, the controller's joints, in dof order.
      joints: their addresses in `model` (JointMap).
      passive_joints: names of the model's other joints (simulated, not controlled).
      actuator_of_joint: (ndof,) index of the torque motor driving each joint.
      gear: (ndof,) motor gear of each joint (joint torque = gear * ctrl).
      torque_limits: (ndof, 2) lower/upper joint torque the motors can give, Nm.
      joint_ranges: (ndof, 2) mechanical range of each joint, rad.
      rest_mass_matrix: (ndof, ndof) M at qpos0 over the controller's joints, kg m^2 (sets the
        ESO's w_c and the default gains).
      human_joints: in a coupled model (mjexo.anthropometry.build_coupled_spec), the human arm's
        passive joints `human_<joint>`, one per controller joint (the human's torque acts there);
        None: the human acts at the controller's joints (a lumped arm).
      cuffs: (Cuff, ...) the straps with their force and torque sensors.
      human_offset: (ndof,) the person's joint angles less the exoskeleton's at the model's
        `donning` keyframe (the straps' force-free pose; 0 without one): a coupled episode starts
        with the person at the exoskeleton's initial angles plus this.
      controller_model_path: the nominal model the file names for its controller
        (`<custom><text name="mjexo_controller_model">`), or None.
    """

    path: pathlib.Path
    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    joints: JointMap
    passive_joints: tuple[str, ...]
    actuator_of_joint: np.ndarray
    gear: np.ndarray
    torque_limits: np.ndarray
    joint_ranges: np.ndarray
    rest_mass_matrix: np.ndarray
    human_joints: JointMap | None = None
    cuffs: tuple = ()
    human_offset: np.ndarray | None = None
    controller_model_path: pathlib.Path | None = None
    drive: np.ndarray | None = None  # (ndof, len(mjexo.drive.DRIVE_COLUMNS)): the model's drive train, if any
    rotor_joints: "JointMap | None" = None  # a compliant drive's motor-side joints (mjexo.drive), per joint
    muscles: tuple = ()  # the person's muscle actuators (mjexo.muscles): a muscle-driven person
    reaction_sensors: np.ndarray | None = None  # (ndof,) sensordata address of the force sensor at each
    #                                            human joint's centre (`human_<joint>_reaction`), -1: none
    human_coupling: np.ndarray | None = None  # (ndof, n, 2) per human joint, the dofs that move with it
    #           and how much (dof, dq_dof / dq_joint; -1 padding): itself, and the joints an equality ties
    #           to it (MyoSuite's arm: the scapula and clavicle follow the elevation); None: itself only

    @property
    def ndof(self) -> int:
        return len(self.joint_names)

    @property
    def split_step(self) -> bool:
        """Whether the model's integrator has MuJoCo's split step (not RK4)."""
        from mjexo.mj import SPLIT_INTEGRATORS
        return mujoco.mjtIntegrator(self.model.opt.integrator) in SPLIT_INTEGRATORS

    def terms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gravity torque, mass matrix and M^-1 over the controller's joints, at angles q.

        The compiled code of the loop (mjexo.terms.terms_at), on a scratch mjData; the model's
        other joints are at qpos0.

        Args:
          q: (nbatch, ndof) joint angles, rad.

        Returns:
          gravity (nbatch, ndof) Nm, the torque that holds the arm still against gravity;
          mass (nbatch, ndof, ndof) kg m^2; mass_inv (nbatch, ndof, ndof), the rows and columns
          of M^-1 of the whole model at the controller's joints.
        """
        from mjexo import terms
        return terms.evaluate(self, np.atleast_2d(np.asarray(q, dtype=float)))

    def with_masses_scaled(self, factor: float) -> "Arm":
        """This arm with every body mass and inertia times `factor` (a controller's wrong model)."""
        model = copy.deepcopy(self.model)
        model.body_mass[:] *= factor
        model.body_inertia[:] *= factor
        mujoco.mj_setConst(model, mujoco.MjData(model))
        return arm_from_model(model, self.path, notify=lambda _: None)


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


def _motors(model: mujoco.MjModel, path) -> dict[int, int]:
    """joint id -> actuator id of every torque motor; refuses any other kind of actuator."""
    out: dict[int, int] = {}
    for a in range(model.nu):
        aname = _name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        if a in _muscles(model):  # the person's (mjexo.muscles), driven by the muscle stage
            continue
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise ModelError(f"{path}: actuator '{aname}' does not act on a joint")
        # a current loop of finite bandwidth is a first-order filter on the torque (mjexo.drive)
        is_motor = (int(model.actuator_dyntype[a]) in (int(mujoco.mjtDyn.mjDYN_NONE), int(mujoco.mjtDyn.mjDYN_FILTER),
                                                       int(mujoco.mjtDyn.mjDYN_FILTEREXACT))
                    and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                    and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                    and model.actuator_gainprm[a, 0] == 1.0)
        if not is_motor:
            raise ModelError(f"{path}: actuator '{aname}' is not a torque motor "
                             "(use <motor>: gain 1, no bias, no dynamics or a first-order filter)")
        if model.actuator_gear[a, 0] == 0:
            raise ModelError(f"{path}: actuator '{aname}' has gear 0")
        if not model.actuator_ctrllimited[a]:
            raise ModelError(f"{path}: actuator '{aname}' has no ctrlrange; mjexo needs the torque limits")
        lo, hi = model.actuator_ctrlrange[a]
        if not lo < hi:
            raise ModelError(f"{path}: actuator '{aname}' has an empty ctrlrange [{lo:g}, {hi:g}]")
        j = int(model.actuator_trnid[a, 0])
        jname = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelError(f"{path}: actuator '{aname}' drives joint '{jname}', a "
                             f"{_JOINT_TYPE_NAMES[mujoco.mjtJoint(model.jnt_type[j])]} joint; "
                             "mjexo's motors drive hinge joints only")
        if j in out:
            raise ModelError(f"{path}: joint '{jname}' has more than one actuator")
        out[j] = a
    if not out:
        raise ModelError(f"{path}: the model has no torque motor; mjexo controls the joints its motors drive")
    return out


def satisfy_joint_equalities(model: mujoco.MjModel, qpos: np.ndarray) -> None:
    """Put every joint that an active joint equality ties (to another joint, or to a constant) where
    the equality puts it, in place: q1 - q1_0 = sum_n a_n (q2 - q2_0)^n (MuJoCo's polynomial about
    qpos0; a lock: q1 = q1_0 + a_0), chains of them included (a joint coupled to a locked one)."""
    for _ in range(max(1, model.neq)):  # each pass settles one more level of a chain
        for e in range(model.neq):
            if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e]:
                continue
            j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
            a = model.eq_data[e, :5]
            x = qpos[model.jnt_qposadr[j2]] - model.qpos0[model.jnt_qposadr[j2]] if j2 >= 0 else 0.0
            qpos[model.jnt_qposadr[j1]] = model.qpos0[model.jnt_qposadr[j1]] + sum(a[n] * x ** n for n in range(5))


def _cuffs(model: mujoco.MjModel, path) -> list:
    """The straps: every `NAME_cuff_force` force sensor with its `NAME_cuff_torque`."""
    cuffs = []
    for sid in range(model.nsensor):
        sname = _name(model, mujoco.mjtObj.mjOBJ_SENSOR, sid)
        if sname.endswith("_cuff_force") and model.sensor_type[sid] == mujoco.mjtSensor.mjSENS_FORCE:
            cuff = sname[:-len("_force")]
            tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, cuff + "_torque")
            if tid < 0:
                raise ModelError(f"{path}: cuff '{cuff}' has a force sensor but no '{cuff}_torque' sensor")
            cuffs.append(Cuff(cuff, int(model.sensor_adr[sid]), int(model.sensor_adr[tid]), int(model.sensor_objid[sid])))
    return cuffs


def _muscle_person(model: mujoco.MjModel, names, human: JointMap | None, path) -> dict:
    """The Arm fields of a muscle-driven person (mjexo.muscles): its muscles, the joints' reaction
    sensors (`human_<joint>_reaction`), what moves with each human joint."""
    muscles = _muscles(model)
    if muscles and human is None:
        raise ModelError(f"{path}: the model has muscles but no human joints human_<joint> (mjexo's muscle-driven "
                         "person: mjexo model --human myoelbow)")
    reaction = np.full(len(names), -1, dtype=np.int64)
    for n, jname in enumerate(names):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"human_{jname}_reaction")
        if sid >= 0 and model.sensor_type[sid] == mujoco.mjtSensor.mjSENS_FORCE:
            reaction[n] = model.sensor_adr[sid]
    return dict(muscles=muscles, reaction_sensors=reaction,
                human_coupling=_human_coupling(model, human, path) if human is not None else None)


def _human_coupling(model: mujoco.MjModel, human: JointMap, path) -> np.ndarray:
    """Arm.human_coupling: per human joint, itself (1) and every joint a linear joint equality ties to
    it (its coefficient), so that a generalized force along the coupled motion is sum_k c_k f_k."""
    rows = [[(int(model.jnt_dofadr[j]), 1.0)] for j in human.joint]
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e]:
            continue
        j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
        for n, j in enumerate(human.joint):
            if j2 == j:
                if np.any(model.eq_data[e, 2:5] != 0):
                    raise ModelError(f"{path}: equality '{_name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e)}' ties a joint to "
                                     f"the person's '{_name(model, mujoco.mjtObj.mjOBJ_JOINT, j)}' non-linearly; mjexo "
                                     "takes linear couplings only")
                rows[n].append((int(model.jnt_dofadr[j1]), float(model.eq_data[e, 1])))
    out = np.full((len(rows), max(len(r) for r in rows), 2), -1.0)
    for n, r in enumerate(rows):
        out[n, :len(r)] = r
    return out


def _muscles(model: mujoco.MjModel) -> tuple[int, ...]:
    """The ids of the model's muscle actuators (MuJoCo's <muscle>: the person's, mjexo.muscles)."""
    return tuple(a for a in range(model.nu) if model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_MUSCLE
                 and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_MUSCLE)


def _links_of_rotors(model: mujoco.MjModel, motors: dict[int, int]) -> tuple[dict[int, int], dict[int, int]]:
    """A compliant drive's motor drives the rotor joint `NAME_rotor` (mjexo.drive), sprung to the
    link joint NAME: the controller's joint is the link. Returns (link joint -> actuator, link joint
    -> rotor joint)."""
    links, rotors = {}, {}
    for j, a in motors.items():
        name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        link = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name[:-len("_rotor")]) if name.endswith("_rotor") else -1
        if link >= 0:
            links[link], rotors[link] = a, j
        else:
            links[j] = a
    return links, rotors


def can_collide(model: mujoco.MjModel) -> bool:
    """Whether MuJoCo's collision stage could find a contact in this model: an explicit <pair>, a
    flex, or a geom with a contype beside one with a conaffinity (two geoms collide only if one's
    contype shares a bit with the other's conaffinity). The paper's models and the coupled ones have
    visual geoms only (contype = conaffinity = 0); for them `arm_from_model` disables the stage,
    which changes no result and saves 11-14 % of MuJoCo's instructions a step (docs/fidelity.md)."""
    return bool(model.npair or model.nflex
                or (np.any(model.geom_contype != 0) and np.any(model.geom_conaffinity != 0)))


def arm_from_model(model: mujoco.MjModel, path=pathlib.Path("<model>"), *, notify=None) -> Arm:
    """Validate a compiled MjModel and build an `Arm`. See `load_arm`."""
    notify = notify or (lambda msg: print(msg, file=sys.stderr))
    if model.njnt == 0:
        raise ModelError(f"{path}: the model has no joints")
    ts = float(model.opt.timestep)
    if not np.isfinite(ts) or ts <= 0:
        raise ModelError(f"{path}: option timestep must be a positive number, got {ts}")
    if ts != CONTROL_TIMESTEP_S:
        notify(f"notice: {path} has timestep {ts:g} s; mjexo runs physics and control at "
               f"{CONTROL_TIMESTEP_S:g} s (1 kHz)")
        model.opt.timestep = CONTROL_TIMESTEP_S
    # Divergence is detected and reported by the loop, never silently reset (docs/fidelity.md).
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    if not can_collide(model):  # nothing for the collision stage to find: skip it (docs/fidelity.md)
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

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

    motors, rotors = _links_of_rotors(model, _motors(model, path))
    driven = sorted(motors, key=lambda j: model.jnt_dofadr[j])  # the controller's joints, in dof order
    names = tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in driven)
    if len(set(names)) != len(names):
        raise ModelError(f"{path}: motorized joints need distinct names, got {', '.join(names)}")
    joints = JointMap.by_name(model, names, path)
    passive = tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)
                    if j not in motors and j not in rotors.values())
    actuator_of_joint = np.array([motors[j] for j in driven], dtype=np.int64)
    gear = model.actuator_gear[actuator_of_joint, 0].copy()
    torque_limits = np.sort(model.actuator_ctrlrange[actuator_of_joint] * gear[:, None], axis=1)
    for n, a in enumerate(actuator_of_joint):  # a forcerange narrower than ctrlrange x gear is the limit
        if model.actuator_forcelimited[a]:
            flo, fhi = model.actuator_forcerange[a] * abs(gear[n])
            lo, hi = max(torque_limits[n, 0], flo), min(torque_limits[n, 1], fhi)
            if (lo, hi) != tuple(torque_limits[n]):
                notify(f"notice: {path}: actuator '{_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)}' has a forcerange "
                       f"narrower than its ctrlrange x gear: the torque limits are [{lo:g}, {hi:g}] Nm")
            if not lo < hi:
                raise ModelError(f"{path}: actuator '{_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)}' has no torque "
                                 "left between its ctrlrange and its forcerange")
            torque_limits[n] = lo, hi
    for e in range(model.neq):  # a joint coupling's constraint force would be read as human torque
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and (model.eq_obj1id[e] in driven or model.eq_obj2id[e] in driven):
            raise ModelError(f"{path}: equality '{_name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e)}' couples a motorized "
                             "joint: its constraint force would be estimated as human torque; mjexo refuses it")
    ranges = np.array([model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf) for j in driven], dtype=float)
    arm = Arm(path=pathlib.Path(path), model=model, joint_names=names, joints=joints, passive_joints=passive,
              actuator_of_joint=actuator_of_joint, gear=gear, torque_limits=torque_limits,
              joint_ranges=ranges, rest_mass_matrix=np.zeros((len(names), len(names))))
    human = None
    if all(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"human_{n}") >= 0 for n in names):
        human = JointMap.by_name(model, tuple(f"human_{n}" for n in names), path)
    cuffs = _cuffs(model, path)
    nominal_path = None
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, "mjexo_controller_model")
    if tid >= 0:
        adr = model.text_adr[tid]
        text = bytes(model.text_data[adr:adr + model.text_size[tid] - 1]).decode()
        nominal_path = (pathlib.Path(path).parent / text).resolve()
    offset = np.zeros(len(names))
    kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "donning")
    if human is not None and kid >= 0:
        offset = model.key_qpos[kid][human.qpos] - model.key_qpos[kid][joints.qpos]
    from mjexo.drive import drive_of
    try:
        drive = drive_of(model, len(names))
    except ConfigError as exc:
        raise ModelError(f"{path}: {exc}") from None
    rotor_map = (JointMap.by_name(model, tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, rotors[j]) for j in driven), path)
                 if rotors else None)
    if rotors and len(rotors) != len(driven):
        raise ModelError(f"{path}: either every motorized joint has a compliant drive (a NAME_rotor joint) or none")
    arm = dataclasses.replace(arm, human_joints=human, cuffs=tuple(cuffs), human_offset=offset,
                              controller_model_path=nominal_path, drive=drive, rotor_joints=rotor_map,
                              **_muscle_person(model, names, human, path))
    rest = arm.terms(model.qpos0[joints.qpos][None])[1][0]
    cond = np.linalg.cond(rest) if np.all(np.isfinite(rest)) else np.inf
    if np.isfinite(cond) and np.any(np.linalg.eigvalsh(0.5 * (rest + rest.T)) <= 0):
        raise ModelError(f"{path}: the mass matrix at the rest pose is not positive definite "
                         "(a negative armature or inertia?)")
    if not cond < 1e10:
        raise ModelError(f"{path}: the mass matrix at the rest pose is singular or ill-conditioned "
                         f"(condition number {cond:.3g}): masses and inertias out of proportion")
    return dataclasses.replace(arm, rest_mass_matrix=rest)
