"""A muscle-driven person: MyoSuite's musculoskeletal arm (myo-sim) strapped to the exoskeleton.

`write_muscle_model(path, "myoelbow", cuffs, donning)` writes a coupled model: the exoskeleton's
links (fitted to the model's segments), MyoSuite's elbow model attached with `MjSpec.attach` at a
frame that puts its shoulder centre on the exoskeleton's shoulder axis (plus the misalignment) and
its flexion axes along the device's, the cuffs of exosim.anthropometry closed force-free at the
donning pose (keyframe `donning`), and FILE.controller.xml, the controller's nominal model (the
exoskeleton and the model's two segments lumped on the device's links: its masses, centres of mass
and flexion inertias, nothing of its muscles). What was changed in MyoSuite's model, and why:
docs/muscles.md.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import mujoco
import numpy as np

from exosim.anthropometry import (DEFAULT_EXO_LINK_MASS_KG, EXO_ARMATURE_KG_M2, JOINTS, MAX_OMEGA_H, CuffConfig,
                                  Link, _combine, _donning_qpos, build_spec, close_cuffs, cuff_layout, fit_device,
                                  highest_frequency_rad_s)
from exosim.errors import ConfigError
from exosim.files import write_atomic

MUSCLE_MODELS = {
    "myoelbow": "models/legacy/elbow/myoelbow_2dof6muscles.xml",
}
"""The musculoskeletal arms `exosim model --human NAME` builds on (paths inside myo-sim 0.2.3)."""
MYO_JOINTS = {"myoelbow": ("r_shoulder_elev", "r_elbow_flex")}
MYO_SEGMENTS = {"myoelbow": (("r_humerus", "r_ulna_radius_hand"), ("r_ulna_radius_hand", "wrist"))}
"""Per exoskeleton joint: the model's segment body and what ends it (the next body, or a site)."""
SHOULDER_FLEXION_MAX_RAD = math.pi
"""The human shoulder's upper limit. MyoSuite's elbow model (from OpenSim's arm26) stops shoulder
elevation at 1.57 rad (the arm horizontal), below the exercises' poses (the upper arm up to 31 deg
above the horizontal, 121 deg of elevation); healthy flexion reaches about 180 deg (assumption:
the common clinical norm, not a measurement read here). The muscle paths there are MuJoCo's
wrapping of arm26's, outside the range arm26 was built for (docs/muscles.md)."""
ELBOW_EXTENSION_MIN_RAD = math.radians(-10.0)
"""The human elbow's lower limit: MyoSuite's stops at 0 (straight), but its forearm's carrying angle
puts it at -1.3 deg when it lies along the device's straight forearm at the exercises' start;
a few degrees of hyperextension are common (assumption: no measurement read here)."""
EXO_FRAME_QUAT = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
"""MyoSuite's world (y backward, x to the left: the shoulder's flexion axis is about -x) turned
+90 deg about z onto the exoskeleton's (x forward, the hinges about -y)."""


def myo_sim_path(name: str) -> pathlib.Path:
    """The model file of `name` in the installed myo-sim; ConfigError naming the extra to install."""
    if name not in MUSCLE_MODELS:
        raise ConfigError(f"--human must be 'torque' (exosim's rigid arm) or one of {', '.join(MUSCLE_MODELS)}, "
                          f"got '{name}'")
    try:
        import myo_sim
    except ImportError:
        raise ConfigError(f"--human {name} needs MyoSuite's models: install exosim's 'muscle' extra "
                          "(pip install -e '.[muscle]', which brings myo-sim==0.2.3)") from None
    return pathlib.Path(myo_sim.__file__).resolve().parent / MUSCLE_MODELS[name]


def _myo_spec(name: str) -> mujoco.MjSpec:
    """MyoSuite's model, ready to attach: its decorative skeleton removed, mesh paths absolute (an
    attached spec's `to_xml` loses the child's mesh directory), the joints renamed to the
    exoskeleton's (attached as human_<joint>), the shoulder's range widened, and the muscles' force
    computed from the activation after this tick's update (`actearly`: the activation the muscle
    stage chooses acts in the same tick)."""
    path = myo_sim_path(name)
    child = mujoco.MjSpec.from_file(str(path))
    child.delete(child.body("body_decor"))
    meshdir = (path.parent / child.meshdir).resolve()
    used = {g.meshname for g in child.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(child.meshes):
        if mesh.name in used:
            mesh.file = str(meshdir / mesh.file)
        else:
            child.delete(mesh)
    child.meshdir = ""
    for own, theirs in zip(JOINTS, MYO_JOINTS[name]):
        child.joint(theirs).name = own
    child.joint("shoulder").range = [child.joint("shoulder").range[0], SHOULDER_FLEXION_MAX_RAD]
    child.joint("elbow").range = [ELBOW_EXTENSION_MIN_RAD, child.joint("elbow").range[1]]
    for actuator in child.actuators:
        actuator.actearly = 1
    child.option.timestep = 0.001  # the parent's 1 ms and sizes hold: no attach conflict to warn of
    child.njmax, child.nconmax, child.nuser_jnt = -1, -1, -1
    return child


@dataclasses.dataclass(frozen=True)
class Segment:
    """A segment of the musculoskeletal model in its own body frame: its body, where it ends, the
    flexion axis (the joint's), its mass properties."""

    body: str
    end: np.ndarray      # the next joint's centre (or the wrist), body frame, m
    axis: np.ndarray     # the joint's axis, body frame
    link: Link           # length, mass, CoM along the segment, inertias about the flexion axis


def _segments(name: str, model: mujoco.MjModel) -> list[Segment]:
    """The model's segments, read from the compiled (unattached) model."""
    out = []
    for j, (body, end) in enumerate(MYO_SEGMENTS[name]):
        b = model.body(body)
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, end) >= 0:
            tip = model.body(end).pos.copy()
        else:
            tip = model.site(end).pos.copy()
        axis = model.jnt_axis[model.joint(JOINTS[j]).id].copy()
        length = float(np.linalg.norm(tip))
        u = tip / length
        com = float(model.body_ipos[b.id] @ u)
        # the inertia about the CoM, from the principal one, about the flexion axis, about an axis
        # across the segment, and along it
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[b.id])
        inertia = rot.reshape(3, 3) @ np.diag(model.body_inertia[b.id]) @ rot.reshape(3, 3).T
        across = np.cross(axis, u)
        out.append(Segment(body, tip, axis, Link(("upper_arm", "forearm")[j], length, float(model.body_mass[b.id]), com,
                                                 float(axis @ inertia @ axis), float(across @ inertia @ across),
                                                 float(u @ inertia @ u))))
    return out


def _exo_links(lengths, masses=DEFAULT_EXO_LINK_MASS_KG) -> list[Link]:
    """The device's links: rods on the segments' lengths (the hand's rod rides on the forearm's)."""
    links = []
    for j, (name, length) in enumerate(zip(("upper_arm", "forearm"), lengths)):
        m = masses[j]
        parts = [(m, length / 2, m * length ** 2 / 12, m * length ** 2 / 12, 1e-6 * m)]
        if j == 1:
            parts.append((masses[2], length, 1e-6, 1e-6, 1e-6 * masses[2]))
        links.append(Link(name, length, *_combine(parts)))
    return links


def _frame_of(end: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The cuff's frame in the segment's body frame: x along the segment, y the flexion axis
    (orthogonalized), z = x cross y. Returns a quaternion."""
    x = end / np.linalg.norm(end)
    y = axis - (axis @ x) * x
    y /= np.linalg.norm(y)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, np.cross(x, y)]).ravel())
    return quat


def _segment_angle(data, start: np.ndarray, tip: np.ndarray) -> float:
    """A segment's angle from the horizontal in the device's plane (x-z), as the device measures."""
    v = tip - start
    return math.atan2(v[2], v[0])


def _donning_angles(model: mujoco.MjModel, name: str, segments, targets) -> tuple[float, ...]:
    """The person's joint angles at which each segment lies at its target angle in the device's
    plane (Newton's method on each joint in turn, the exoskeleton at qpos0)."""
    data = mujoco.MjData(model)
    angles = []
    for j, seg in enumerate(segments):
        adr = model.joint(f"human_{JOINTS[j]}").qposadr[0]
        body = model.body(f"human_{seg.body}").id
        q = 0.0
        for _ in range(30):
            data.qpos[adr] = q
            mujoco.mj_kinematics(model, data)
            rot = data.xmat[body].reshape(3, 3)
            tip = data.xpos[body] + rot @ seg.end
            err = math.remainder(_segment_angle(data, data.xpos[body], tip) - targets[j], 2 * math.pi)
            if abs(err) < 1e-12:
                break
            q -= err  # the segment turns with its joint about an axis close to the device's
        angles.append(q)
    return tuple(angles)


def build_muscle_spec(name: str, cuffs: CuffConfig, donning_rad, armature=EXO_ARMATURE_KG_M2, strapped: bool = True):
    """(spec, exo links, segments, donning): the coupled model of the musculoskeletal arm `name`;
    `strapped` False: the cuffs left open (the person beside the device, not in it: a baseline of
    the person exercising alone)."""
    child, plain = _myo_spec(name), _myo_spec(name).compile()
    segments = _segments(name, plain)
    human = [s.link for s in segments]
    donning = fit_device(human, cuffs, donning_rad)
    exo = _exo_links(donning.exo_lengths)
    spec = build_spec(exo, name=f"coupled_{name}")
    for j in range(len(exo)):
        spec.joint(JOINTS[j]).armature = float(armature[j])
        spec.delete(spec.geom(f"{exo[j].name}_limb"))
    probe = mujoco.MjData(plain)
    mujoco.mj_kinematics(plain, probe)
    centre = probe.xanchor[plain.joint("shoulder").id].copy()
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(EXO_FRAME_QUAT))
    frame = spec.worldbody.add_frame(pos=list(donning.misalignment_m[0] - rot.reshape(3, 3) @ centre),
                                     quat=list(EXO_FRAME_QUAT))
    spec.attach(child, prefix="human_", frame=frame)
    spec.add_material(name="cuff", rgba=(0.2, 0.4, 0.8, 0.6))
    geom = dict(contype=0, conaffinity=0, density=0, group=1)
    layouts = []
    for j, seg in enumerate(segments):
        body = spec.body(f"human_{seg.body}")
        body.add_site(name=f"human_{JOINTS[j]}_centre", pos=[0, 0, 0])
        spec.add_sensor(name=f"human_{JOINTS[j]}_reaction", type=mujoco.mjtSensor.mjSENS_FORCE,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"human_{JOINTS[j]}_centre")
        springs, (a, _) = cuff_layout(cuffs, seg.link, cuffs.positions[j])
        if not strapped:
            continue
        cuff_name = f"{seg.link.name}_cuff"
        cuff = body.add_body(name=cuff_name, pos=list(cuffs.positions[j] * seg.end), quat=list(_frame_of(seg.end, seg.axis)))
        cuff.add_site(name=cuff_name, pos=[0, 0, 0])
        cuff.add_geom(name=f"{cuff_name}_band", type=mujoco.mjtGeom.mjGEOM_BOX, size=[max(a, 0.02), 0.05, 0.05],
                      material="cuff", **geom)
        for s, (point, _, _, _) in enumerate(springs):
            cuff.add_site(name=f"{cuff_name}_{s}", pos=list(point))
        layouts.append((seg.link, cuff_name, springs))
    model = spec.compile()
    targets = (donning.exo_angles[0], donning.exo_angles[0] + donning.exo_angles[1])
    donning = dataclasses.replace(donning, human_angles=_donning_angles(model, name, segments, targets))
    if strapped:
        close_cuffs(spec, exo, layouts, donning)
    else:
        spec.add_key(name="donning", qpos=list(_donning_qpos(model, donning)))
    return spec, exo, segments, donning


def write_muscle_model(path: pathlib.Path, name: str, cuffs: CuffConfig = CuffConfig(), donning_rad=None,
                       armature=EXO_ARMATURE_KG_M2, strapped: bool = True):
    """Write the coupled model FILE.xml and FILE.controller.xml (the exoskeleton and the model's
    segments lumped on the device's links: what the controller knows), which FILE.xml names.
    Returns (exo links, segments, highest frequency rad/s, donning)."""
    spec, exo, segments, donning = build_muscle_spec(name, cuffs, donning_rad if donning_rad is not None else (0.0, 0.0),
                                                     armature, strapped)
    path = pathlib.Path(path)
    nominal_path = path.with_name(path.stem + ".controller.xml")
    spec.add_text(name="exosim_controller_model", data=nominal_path.name)
    model = spec.compile()
    omega = highest_frequency_rad_s(model)
    if omega * model.opt.timestep > MAX_OMEGA_H:
        raise ConfigError(f"the cuffs cannot be simulated stably at 1 ms on the {name} arm (highest frequency "
                          f"{omega:.0f} rad/s, omega h = {omega * model.opt.timestep:.2f} > {MAX_OMEGA_H})")
    lumped = []
    for link, seg in zip(exo, segments):
        s = seg.link
        lumped.append(Link(link.name, link.length_m, *_combine([
            (link.mass_kg, link.com_m, link.inertia_flexion, link.inertia_sagittal, link.inertia_longitudinal),
            (s.mass_kg, s.com_m, s.inertia_flexion, s.inertia_sagittal, s.inertia_longitudinal)])))
    nominal = build_spec(lumped, name=f"nominal_{name}")
    for j in range(len(exo)):
        nominal.joint(JOINTS[j]).armature = float(armature[j])
    nominal.compile()
    text = spec.to_xml()
    mujoco.MjModel.from_xml_string(text)  # the written file reloads on its own (absolute mesh paths)
    for target, body in ((nominal_path, nominal.to_xml()), (path, text)):
        write_atomic(target, body)
    return exo, segments, omega, donning
