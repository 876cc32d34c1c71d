"""Arms generated from anthropometric tables: `exosim model --height M --mass KG -o FILE.xml`.

Segment parameters: P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia
parameters", J. Biomech. 29(9):1223-1230, 1996, Table 4 (adults, male and female): segment length
for the table's mean stature, mass as a fraction of body mass, centre of mass as a fraction of the
length from the proximal joint, and radii of gyration as fractions of the length. Lengths are
scaled by stature / mean stature; masses by body mass. Upper arm: shoulder to elbow joint centre;
forearm: elbow to wrist joint centre; hand: wrist joint centre to the third metacarpale.

The arm moves in the sagittal plane (flexion/extension), so the inertia that acts is the one about
the medio-lateral (transverse) axis. Each link adds the exoskeleton's own link, a uniform rod over
the segment of the given mass (default 0.25, 0.20, 0.10 kg: exosim's choice, which with de Leva's
73 kg male gives 2.23 kg for the upper arm against the paper's 2.25 kg); limb and rod are combined
by the parallel-axis theorem into one body. The 2-DOF arm's second link is forearm and hand
together (the hand rigid at the wrist), like the paper's "lower arm".

The model is built with MuJoCo's MjSpec and follows exo_mjcf/shoulder_elbow.xml's conventions:
angles from the horizontal, hinges about -y in the vertical x-z plane, torque motors with the
shipped models' limits, visual-only geoms, auto-reset disabled.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import mujoco
import numpy as np

from exosim.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Segment:
    """One row of de Leva's Table 4."""

    length_m: float           # at the table's mean stature
    mass_fraction: float      # of body mass
    com_fraction: float       # of length, from the proximal joint
    r_sagittal: float         # radius of gyration / length, about the antero-posterior axis
    r_transverse: float       # about the medio-lateral axis (flexion/extension)
    r_longitudinal: float     # about the segment's long axis


DE_LEVA_1996 = {
    "male": {"stature_m": 1.741, "body_mass_kg": 73.0, "segments": {
        "upper_arm": Segment(0.2817, 0.0271, 0.5772, 0.285, 0.269, 0.158),
        "forearm": Segment(0.2689, 0.0162, 0.4574, 0.276, 0.265, 0.121),
        "hand": Segment(0.0862, 0.0061, 0.7900, 0.628, 0.513, 0.401)}},
    "female": {"stature_m": 1.735, "body_mass_kg": 61.9, "segments": {
        "upper_arm": Segment(0.2751, 0.0255, 0.5754, 0.278, 0.260, 0.148),
        "forearm": Segment(0.2643, 0.0138, 0.4559, 0.261, 0.257, 0.094),
        "hand": Segment(0.0780, 0.0056, 0.7474, 0.531, 0.454, 0.335)}},
}
DEFAULT_EXO_LINK_MASS_KG = (0.25, 0.20, 0.10)
JOINTS = ("shoulder", "elbow", "wrist")
RANGES_DEG = ((-90.0, 150.0), (-20.0, 145.0), (-70.0, 80.0))
TORQUE_LIMITS_NM = (60.0, 40.0, 15.0)


@dataclasses.dataclass(frozen=True)
class Link:
    """A rigid link of the generated arm: length to the next joint, mass, CoM, inertias."""

    name: str
    length_m: float
    mass_kg: float
    com_m: float                  # from the proximal joint, along the link
    inertia_flexion: float        # about the CoM, medio-lateral axis, kg m^2
    inertia_sagittal: float       # about the CoM, antero-posterior axis
    inertia_longitudinal: float   # about the long axis


def _limb_part(seg: Segment, height: float, stature: float, body_mass: float, offset: float = 0.0):
    """(mass, com, I_flex, I_sag, I_long) of a scaled segment whose proximal end is at `offset`."""
    length = seg.length_m * height / stature
    m = seg.mass_fraction * body_mass
    return (m, offset + seg.com_fraction * length, m * (seg.r_transverse * length) ** 2,
            m * (seg.r_sagittal * length) ** 2, m * (seg.r_longitudinal * length) ** 2, length)


def _combine(parts):
    """Parallel-axis combination of point-mass-plus-inertia parts along one line."""
    mass = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / mass
    flex = sum(p[2] + p[0] * (p[1] - com) ** 2 for p in parts)
    sag = sum(p[3] + p[0] * (p[1] - com) ** 2 for p in parts)
    long_ = sum(p[4] for p in parts)
    return mass, com, flex, sag, long_


def arm_links(height_m: float, mass_kg: float, sex: str = "male", dof: int = 2,
              exo_link_mass_kg=DEFAULT_EXO_LINK_MASS_KG) -> list[Link]:
    """The links of a generated arm. Raises ConfigError for values outside the supported range."""
    if sex not in DE_LEVA_1996:
        raise ConfigError(f"--sex must be one of {', '.join(DE_LEVA_1996)}, got '{sex}'")
    if not (isinstance(height_m, (int, float)) and math.isfinite(height_m) and 1.0 <= height_m <= 2.3):
        raise ConfigError(f"--height must be a stature in metres between 1.0 and 2.3, got {height_m!r}")
    if not (isinstance(mass_kg, (int, float)) and math.isfinite(mass_kg) and 25.0 <= mass_kg <= 250.0):
        raise ConfigError(f"--mass must be a body mass in kg between 25 and 250, got {mass_kg!r}")
    if dof not in (2, 3):
        raise ConfigError(f"--dof must be 2 or 3, got {dof!r}")
    exo = tuple(float(m) for m in exo_link_mass_kg)
    if len(exo) != 3 or not all(math.isfinite(m) and m >= 0 for m in exo):
        raise ConfigError(f"--exo-mass must be 3 non-negative numbers (upper arm, forearm, hand), got {exo_link_mass_kg!r}")
    table = DE_LEVA_1996[sex]
    stature = table["stature_m"]  # lengths scale with stature; masses with the subject's body mass
    segs = table["segments"]
    links = []
    for i, name in enumerate(("upper_arm", "forearm")):
        part = _limb_part(segs[name], height_m, stature, mass_kg)
        length = part[5]
        rod = (exo[i], length / 2, exo[i] * length**2 / 12, exo[i] * length**2 / 12, 0.0)
        parts = [part[:5], rod]
        if name == "forearm" and dof == 2:  # the hand rides on the forearm
            hand = _limb_part(segs["hand"], height_m, stature, mass_kg, offset=length)
            hrod = (exo[2], length + hand[5] / 2, exo[2] * hand[5] ** 2 / 12, exo[2] * hand[5] ** 2 / 12, 0.0)
            parts += [hand[:5], hrod]
        links.append(Link(name, length, *_combine(parts)))
    if dof == 3:
        hand = _limb_part(segs["hand"], height_m, stature, mass_kg)
        length = hand[5]
        rod = (exo[2], length / 2, exo[2] * length**2 / 12, exo[2] * length**2 / 12, 0.0)
        links.append(Link("hand", length, *_combine([hand[:5], rod])))
    return links


def build_spec(links: list[Link], name: str = "generated_arm") -> mujoco.MjSpec:
    """An MjSpec of the arm: one body per link, a hinge and a torque motor per joint."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.option.timestep = 0.001
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    colors = {"frame": (0.35, 0.35, 0.4, 1), "link": (0.85, 0.55, 0.2, 1), "motor": (0.15, 0.15, 0.18, 1),
              "limb": (0.95, 0.8, 0.7, 0.45)}
    for mat, rgba in colors.items():
        spec.add_material(name=mat, rgba=rgba)
    world = spec.worldbody
    world.add_light(pos=[0, -1.5, 1.5], dir=[0, 1, -1])
    world.add_geom(name="frame_post", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[-0.06, 0, -0.25],
                   size=[0.02, 0.04, 0.30], material="frame", contype=0, conaffinity=0, density=0)
    parent, pos = world, [0.0, 0.0, 0.0]
    radius = {"upper_arm": 0.045, "forearm": 0.035, "hand": 0.025}
    for j, link in enumerate(links):
        body = parent.add_body(name=link.name, pos=pos)
        lo, hi = (math.radians(v) for v in RANGES_DEG[j])
        body.add_joint(name=JOINTS[j], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0], range=[lo, hi],
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE)
        body.explicitinertial = True
        body.mass = link.mass_kg
        body.ipos = [link.com_m, 0.0, 0.0]
        # body frame: x along the link, y the hinge axis (flexion), z antero-posterior
        body.inertia = [link.inertia_longitudinal, link.inertia_flexion, link.inertia_sagittal]
        geom = dict(contype=0, conaffinity=0, density=0, group=1)
        body.add_geom(name=f"{link.name}_link", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[0, -0.05, 0, link.length_m, -0.05, 0], size=[0.012, 0, 0], material="link", **geom)
        body.add_geom(name=f"{link.name}_limb", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[0.02, 0, 0, max(0.021, link.length_m - 0.02), 0, 0], size=[radius[link.name], 0, 0],
                      material="limb", **geom)
        body.add_geom(name=f"{JOINTS[j]}_motor", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      fromto=[0, -0.07, 0, 0, -0.02, 0], size=[0.04 - 0.008 * j, 0, 0], material="motor", **geom)
        act = spec.add_actuator(name=f"{JOINTS[j]}_motor", target=JOINTS[j], trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-TORQUE_LIMITS_NM[j], TORQUE_LIMITS_NM[j]]
        parent, pos = body, [link.length_m, 0.0, 0.0]
    return spec


def write_model(path: pathlib.Path, height_m: float, mass_kg: float, sex: str = "male", dof: int = 2,
                exo_link_mass_kg=DEFAULT_EXO_LINK_MASS_KG) -> list[Link]:
    """Generate the arm and write its MJCF (atomically). Returns its links."""
    links = arm_links(height_m, mass_kg, sex, dof, exo_link_mass_kg)
    spec = build_spec(links, name=f"{sex}_{height_m:.2f}m_{mass_kg:.0f}kg_{dof}dof")
    spec.compile()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(spec.to_xml())
    tmp.replace(path)
    return links


def link_table(links: list[Link]) -> str:
    rows = [f"{'link':10s} {'length m':>9s} {'mass kg':>8s} {'CoM m':>7s} {'I_flex kg m2':>13s}"]
    rows += [f"{l.name:10s} {l.length_m:9.4f} {l.mass_kg:8.4f} {l.com_m:7.4f} {l.inertia_flexion:13.6f}" for l in links]
    return "\n".join(rows)


# -- the coupled model: an exoskeleton strapped to a human arm by cuffs ---------------------------

@dataclasses.dataclass(frozen=True)
class CuffConfig:
    """The straps between exoskeleton and arm (docs/human.md says where each default comes from).

    Each cuff is two zero-rest-length springs (MuJoCo spatial tendons) between a site on the
    exoskeleton's link and a site on the human segment, `width_m` apart along the segment: a
    translational stiffness of `stiffness_n_per_m` in every direction and a rotational one of
    stiffness * width^2 / 4 about the axes across the segment.
    """

    stiffness_n_per_m: float = 4500.0        # Schiebl et al. 2025: 4.5 N/mm perpendicular to the arm
    damping_n_s_per_m: float = 40.0          # exosim's choice: damping ratio ~0.3 of a 1.5 kg segment
    width_m: float = 0.10                    # with 4500 N/m: 11.3 Nm/rad (Schiebl: ~0.2 Nm/deg)
    positions: tuple[float, ...] = (0.5, 0.5)   # along the upper arm, the forearm (fraction of length)
    misalignment_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # human shoulder centre - exo axis


EXO_ARMATURE_KG_M2 = (0.10, 0.07, 0.01)
"""The reflected inertia of each exoskeleton drive (rotor inertia x gear ratio^2), exosim's
choice: e.g. a 1e-5 kg m^2 rotor behind a 100:1 gear reflects 0.1 kg m^2. Without it the light
links alone sit behind the compliant cuffs at high frequency and the paper's Kd makes the 1 kHz
loop unstable (Kd h / I_link = 17 at the elbow); docs/human.md."""


def coupled_links(height_m, mass_kg, sex="male", dof=2, exo_link_mass_kg=DEFAULT_EXO_LINK_MASS_KG):
    """(exoskeleton links, human segments) of a coupled model: the lumped arm's links (`arm_links`)
    split into the limb alone and the rest (the rods, and in the 2-DOF arm the hand's rod on the
    forearm), by the inverse of the parallel-axis combination: link + segment = the lumped link."""
    lumped = arm_links(height_m, mass_kg, sex, dof, exo_link_mass_kg)
    human = arm_links(height_m, mass_kg, sex, dof, (0.0, 0.0, 0.0))
    exo = []
    for lu, hu in zip(lumped, human):
        m = lu.mass_kg - hu.mass_kg
        com = (lu.mass_kg * lu.com_m - hu.mass_kg * hu.com_m) / m
        inertia = [getattr(lu, f) + lu.mass_kg * (lu.com_m - com) ** 2 - getattr(hu, f) - hu.mass_kg * (hu.com_m - com) ** 2
                   for f in ("inertia_flexion", "inertia_sagittal")]
        longitudinal = max(lu.inertia_longitudinal - hu.inertia_longitudinal, 1e-6 * m)
        exo.append(Link(lu.name, lu.length_m, m, com, inertia[0], inertia[1], longitudinal))
    return exo, human


def _check_cuffs(cuffs: CuffConfig, human: list[Link]) -> None:
    k, b, w = cuffs.stiffness_n_per_m, cuffs.damping_n_s_per_m, cuffs.width_m
    for name, v in (("--cuff-stiffness", k), ("cuff damping", b), ("cuff width", w)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be a positive number, got {v!r}")
    if len(cuffs.positions) != 2 or not all(0.1 <= p <= 0.9 for p in cuffs.positions):
        raise ConfigError(f"cuff positions must be 2 fractions of the segment in [0.1, 0.9], got {cuffs.positions}")
    mis = np.asarray(cuffs.misalignment_mm, dtype=float)
    if mis.shape != (3,) or not np.all(np.isfinite(mis)):
        raise ConfigError(f"--misalignment-mm must be 3 finite numbers X,Y,Z, got {cuffs.misalignment_mm}")
    limit = 1000 * min(link.length_m for link in human[:2]) * 0.25
    if np.linalg.norm(mis) > limit:
        raise ConfigError(f"--misalignment-mm of {np.linalg.norm(mis):.0f} mm puts the cuffs outside the segments "
                          f"(at most a quarter of the shortest segment, {limit:.0f} mm)")
    for j, (p, link) in enumerate(zip(cuffs.positions, human)):
        if w / 2 > min(p, 1 - p) * link.length_m:
            raise ConfigError(f"cuff width {w:g} m does not fit on the {link.name} at {p:g} of its length")


def build_coupled_spec(exo: list[Link], human: list[Link], cuffs: CuffConfig, armature=EXO_ARMATURE_KG_M2,
                       name: str = "coupled_arm") -> mujoco.MjSpec:
    """An MjSpec of the exoskeleton (motorized hinges) and the human arm (passive hinges
    human_<joint>) as two kinematic trees anchored at the shoulder, joined only by the cuffs'
    springs; force and torque sensors at each cuff (on a massless cuff body fixed to the segment)."""
    _check_cuffs(cuffs, human)
    spec = build_spec(exo, name=name)
    mis = np.asarray(cuffs.misalignment_mm, dtype=float) / 1000.0
    # the exoskeleton's drives: reflected rotor inertia
    for j, jname in enumerate(JOINTS[:len(exo)]):
        spec.joint(jname).armature = float(armature[j])
    parent, pos = spec.worldbody, list(mis)
    radius = {"upper_arm": 0.045, "forearm": 0.035, "hand": 0.025}
    geom = dict(contype=0, conaffinity=0, density=0, group=1)
    for j, link in enumerate(human):
        body = parent.add_body(name=f"human_{link.name}", pos=pos)
        lo, hi = (math.radians(v) for v in RANGES_DEG[j])
        body.add_joint(name=f"human_{JOINTS[j]}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0], range=[lo, hi],
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE)
        body.explicitinertial = True
        body.mass = link.mass_kg
        body.ipos = [link.com_m, 0.0, 0.0]
        body.inertia = [link.inertia_longitudinal, link.inertia_flexion, link.inertia_sagittal]
        body.add_geom(name=f"human_{link.name}_limb", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[0.02, 0.03, 0, max(0.021, link.length_m - 0.02), 0.03, 0],
                      size=[radius[link.name], 0, 0], material="limb", **geom)
        if j < len(cuffs.positions):
            c = cuffs.positions[j] * link.length_m
            cuff_name = f"{link.name}_cuff"
            cuff = body.add_body(name=cuff_name, pos=[c, 0.0, 0.0])
            cuff.add_site(name=cuff_name, pos=[0, 0, 0])
            cuff.add_geom(name=f"{cuff_name}_band", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[cuffs.width_m / 2, 0.05, radius[link.name] + 0.01], rgba=[0.2, 0.4, 0.8, 0.35], **geom)
            exo_body = spec.body(link.name)
            for side, dx in (("a", -cuffs.width_m / 2), ("b", cuffs.width_m / 2)):
                cuff.add_site(name=f"{cuff_name}_{side}", pos=[dx, 0, 0])
                # the exoskeleton's strap point sits where the human's is when aligned
                exo_body.add_site(name=f"{link.name}_strap_{side}", pos=[c + dx, 0, 0])
                t = spec.add_tendon(name=f"{cuff_name}_{side}", stiffness=cuffs.stiffness_n_per_m / 2,
                                    damping=cuffs.damping_n_s_per_m / 2, springlength=[0.0, 0.0])
                t.wrap_site(f"{link.name}_strap_{side}")
                t.wrap_site(f"{cuff_name}_{side}")
            spec.add_sensor(name=f"{cuff_name}_force", type=mujoco.mjtSensor.mjSENS_FORCE,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=cuff_name)
            spec.add_sensor(name=f"{cuff_name}_torque", type=mujoco.mjtSensor.mjSENS_TORQUE,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=cuff_name)
        parent, pos = body, [link.length_m, 0.0, 0.0]
    return spec



def highest_frequency_rad_s(model: mujoco.MjModel) -> float:
    """The highest natural frequency of a model's springs against its inertia at the rest pose,
    sqrt(max eig(M^-1 K)), K the stiffness of the passive forces (finite differences of
    qfrc_spring). Euler integrates springs explicitly: omega h must stay well below 2."""
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    nv = model.nv
    mass = np.zeros((nv, nv))
    mujoco.mj_fullM(model, d, mass)
    stiffness = np.zeros((nv, nv))
    eps = 1e-6
    for i in range(nv):
        for sign in (1.0, -1.0):
            d2 = mujoco.MjData(model)
            d2.qpos[:] = model.qpos0
            dq = np.zeros(nv)
            dq[i] = sign * eps
            mujoco.mj_integratePos(model, d2.qpos, dq, 1.0)
            mujoco.mj_forward(model, d2)
            stiffness[:, i] -= sign * d2.qfrc_spring / (2 * eps)
    eig = np.linalg.eigvals(np.linalg.solve(mass, stiffness))
    return float(np.sqrt(np.max(np.abs(eig.real))))


MAX_OMEGA_H = 0.5
"""The stiffest coupling exosim accepts at 1 ms: omega h <= 0.5 (Euler's explicit springs go
unstable at 2; the margin covers damping and the controller's own dynamics)."""


def write_coupled_model(path: pathlib.Path, height_m: float, mass_kg: float, sex: str = "male", dof: int = 2,
                        exo_link_mass_kg=DEFAULT_EXO_LINK_MASS_KG, cuffs: CuffConfig = CuffConfig(),
                        armature=EXO_ARMATURE_KG_M2) -> tuple[list[Link], list[Link], float]:
    """Write the coupled model FILE.xml and the controller's nominal model FILE.controller.xml
    (the exoskeleton and a nominal arm lumped: what the controller knows), which FILE.xml names.
    Returns (exoskeleton links, human segments, highest frequency in rad/s)."""
    exo, human = coupled_links(height_m, mass_kg, sex, dof, exo_link_mass_kg)
    if len(armature) < dof or not all(math.isfinite(a) and a >= 0 for a in armature[:dof]):
        raise ConfigError(f"--exo-armature must be {dof} non-negative numbers, got {armature!r}")
    tag = f"{sex}_{height_m:.2f}m_{mass_kg:.0f}kg_{dof}dof"
    spec = build_coupled_spec(exo, human, cuffs, armature, name=f"coupled_{tag}")
    path = pathlib.Path(path)
    nominal_path = path.with_name(path.stem + ".controller.xml")
    spec.add_text(name="exosim_controller_model", data=nominal_path.name)
    model = spec.compile()
    omega = highest_frequency_rad_s(model)
    if omega * model.opt.timestep > MAX_OMEGA_H:
        k_max = cuffs.stiffness_n_per_m * (MAX_OMEGA_H / (omega * model.opt.timestep)) ** 2
        raise ConfigError(f"--cuff-stiffness {cuffs.stiffness_n_per_m:g} N/m cannot be simulated stably at 1 ms "
                          f"(highest frequency {omega:.0f} rad/s, omega h = {omega * model.opt.timestep:.2f} > "
                          f"{MAX_OMEGA_H}); at most about {k_max:.0f} N/m on this arm")
    nominal = build_spec(arm_links(height_m, mass_kg, sex, dof, exo_link_mass_kg), name=f"nominal_{tag}")
    for j in range(dof):
        nominal.joint(JOINTS[j]).armature = float(armature[j])
    nominal.compile()
    path.parent.mkdir(parents=True, exist_ok=True)
    for target, text in ((nominal_path, nominal.to_xml()), (path, spec.to_xml())):
        tmp = target.with_name(target.name + ".partial")
        tmp.write_text(text)
        tmp.replace(target)
    return exo, human, omega
