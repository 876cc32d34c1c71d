"""Model swap: generated arms, the 3-DOF model, gravity compensation on any arm, refused models."""

import dataclasses

import mujoco
import numpy as np
import pytest

from mjexo.anthropometry import DE_LEVA_1996, arm_links, write_model
from mjexo.arm import PAPER_MODEL, load_arm
from mjexo.controllers import Controller
from mjexo.controllers.hybrid import ControllerConfig, ControllerKind, default_gains
from mjexo.errors import ConfigError, ModelError
from mjexo.scenarios import paper_scenario
from mjexo.simulate import Episode, simulate

WRIST_MODEL = PAPER_MODEL.parent / "shoulder_elbow_wrist.xml"


def test_generated_links_follow_de_leva():
    links = arm_links(1.741, 73.0, "male", 3, (0.0, 0.0, 0.0))  # no exoskeleton: the table itself
    seg = DE_LEVA_1996["male"]["segments"]
    for link, name in zip(links, ("upper_arm", "forearm", "hand")):
        s = seg[name]
        assert link.length_m == pytest.approx(s.length_m)  # mean stature: the table's length
        assert link.mass_kg == pytest.approx(s.mass_fraction * 73.0)
        assert link.com_m == pytest.approx(s.com_fraction * s.length_m)
        assert link.inertia_flexion == pytest.approx(link.mass_kg * (s.r_transverse * s.length_m) ** 2)
    taller = arm_links(1.741 * 1.1, 73.0, "male", 3, (0.0, 0.0, 0.0))
    assert taller[0].length_m == pytest.approx(1.1 * links[0].length_m)


def test_exoskeleton_link_is_a_uniform_rod_added_by_parallel_axes():
    bare = arm_links(1.70, 70.0, "female", 3, (0.0, 0.0, 0.0))[0]
    with_exo = arm_links(1.70, 70.0, "female", 3, (0.3, 0.0, 0.0))[0]
    rod_com = bare.length_m / 2
    m = bare.mass_kg + 0.3
    com = (bare.mass_kg * bare.com_m + 0.3 * rod_com) / m
    inertia = (bare.inertia_flexion + bare.mass_kg * (bare.com_m - com) ** 2
               + 0.3 * bare.length_m**2 / 12 + 0.3 * (rod_com - com) ** 2)
    assert with_exo.mass_kg == pytest.approx(m)
    assert with_exo.com_m == pytest.approx(com)
    assert with_exo.inertia_flexion == pytest.approx(inertia)


@pytest.mark.parametrize("dof", [2, 3])
def test_written_model_matches_its_links(tmp_path, dof):
    """MJCF numbers are printed to 6 significant digits: rtol 1e-5."""
    links = write_model(tmp_path / "arm.xml", 1.58, 55.0, "female", dof)
    arm = load_arm(tmp_path / "arm.xml")
    m = arm.model
    assert arm.ndof == dof == len(links)
    for b, link in enumerate(links, start=1):
        assert m.body_mass[b] == pytest.approx(link.mass_kg, rel=1e-5)
        assert m.body_ipos[b][0] == pytest.approx(link.com_m, rel=1e-5)
        assert sorted(m.body_inertia[b]) == pytest.approx(sorted([link.inertia_flexion, link.inertia_sagittal,
                                                                  link.inertia_longitudinal]), rel=1e-5)
        if b > 1:
            assert m.body_pos[b][0] == pytest.approx(links[b - 2].length_m, rel=1e-5)
    assert m.opt.timestep == 0.001


@pytest.mark.parametrize("model", ["paper", "wrist", "generated"])
def test_gravity_compensation_holds_any_model_still_at_any_pose(model, tmp_path, rng):
    path = {"paper": PAPER_MODEL, "wrist": WRIST_MODEL}.get(model)
    if path is None:
        path = tmp_path / "gen.xml"
        write_model(path, 1.85, 95.0, "male", 3)
    arm = load_arm(path)
    m, d = arm.model, mujoco.MjData(arm.model)
    lo, hi = arm.joint_ranges[:, 0] + 0.1, arm.joint_ranges[:, 1] - 0.1
    for _ in range(5):
        q0 = rng.uniform(lo, hi)
        gravity = arm.terms(q0[None])[0]
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        d.ctrl[arm.actuator_of_joint] = gravity[0] / arm.gear
        for _ in range(1000):
            mujoco.mj_step(m, d)
        np.testing.assert_allclose(d.qpos, q0, atol=1e-9)


@pytest.mark.parametrize("model", ["wrist", "generated"])
def test_every_controller_runs_on_other_arms(model, tmp_path):
    path = WRIST_MODEL if model == "wrist" else tmp_path / "gen.xml"
    if model == "generated":
        write_model(path, 1.62, 60.0, "female", 2)
    arm = load_arm(path)
    scen = dataclasses.replace(paper_scenario("isotonic", arm.ndof), duration_s=3.0)
    r = simulate([Episode(arm, scen, Controller.of(k.value), k.value) for k in ControllerKind])
    assert not r.diverged.any()
    for i in range(3):
        assert np.all(np.isfinite(r.traces["tau"][i]))
    haipc = r.names.index("haipc")
    # HAIPC settles on the reference of every joint, the distal ones included
    np.testing.assert_allclose(r.traces["q"][haipc][2900], r.traces["q_reference"][haipc][2900], atol=np.radians(0.5))


def test_default_gains_keep_the_papers_bandwidth(tmp_path):
    arm = load_arm(PAPER_MODEL)
    assert default_gains("kp", arm.rest_mass_matrix).tolist() == [600.0, 570.0]
    assert default_gains("kd", arm.rest_mass_matrix).tolist() == [100.0, 70.0]
    wrist = load_arm(WRIST_MODEL)
    kp = default_gains("kp", wrist.rest_mass_matrix)
    m_eff = 1 / np.diag(np.linalg.inv(wrist.rest_mass_matrix))
    paper_m = 1 / np.diag(np.linalg.inv(arm.rest_mass_matrix))
    # every joint the paper's Kp / m_eff, all of them times one factor for the coupled margin
    from mjexo.controllers.hybrid import coupling_scale
    c = coupling_scale(wrist.rest_mass_matrix)
    assert 0.5 < c < 1.0
    np.testing.assert_allclose(kp / m_eff, c * np.array([600 / paper_m[0], 570 / paper_m[1], 570 / paper_m[1]]),
                               rtol=1e-12)


def test_other_timestep_runs_at_1ms_with_a_notice(tmp_path):
    text = PAPER_MODEL.read_text().replace('timestep="0.001"', 'timestep="0.002"')
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "visual.xml").write_text((PAPER_MODEL.parent / "common" / "visual.xml").read_text())
    (tmp_path / "m.xml").write_text(text)
    notices = []
    arm = load_arm(tmp_path / "m.xml", notify=notices.append)
    assert arm.model.opt.timestep == 0.001 and "1 kHz" in notices[0]


MINIMAL = """<mujoco><option timestep="0.001"/><worldbody>
  <body name="link"><joint name="j" {joint}/><inertial pos="0.1 0 0" mass="{mass}" diaginertia="{inertia}"/></body>
  </worldbody><actuator>{actuator}</actuator></mujoco>"""


def _minimal(tmp_path, joint='type="hinge" axis="0 1 0"', mass="1", inertia="0.01 0.01 0.01",
             actuator='<motor joint="j" ctrlrange="-5 5"/>'):
    p = tmp_path / "m.xml"
    p.write_text(MINIMAL.format(joint=joint, mass=mass, inertia=inertia, actuator=actuator))
    return p


@pytest.mark.parametrize("kwargs, needle", [
    (dict(joint='type="free"'), "a free joint; mjexo's motors drive hinge joints only"),
    (dict(joint='type="ball"'), "a ball joint; mjexo's motors drive hinge joints only"),
    (dict(joint='type="slide" axis="1 0 0"'), "a slide joint; mjexo's motors drive hinge joints only"),
    (dict(actuator=""), "the model has no torque motor"),
    (dict(actuator='<position joint="j" kp="10" ctrlrange="-1 1"/>'), "is not a torque motor"),
    (dict(actuator='<motor joint="j"/>'), "has no ctrlrange"),
    (dict(mass="nan"), "mass and inertia of moving bodies must be larger"),  # MuJoCo's own check
    (dict(mass="0"), "mass and inertia of moving bodies must be larger"),
    (dict(inertia="inf 1 1"), "inertia must satisfy"),
    (dict(joint='type="hinge" axis="0 nan 0"'), "joint axes has a NaN or infinite value"),  # mjexo's
    (dict(actuator='<motor joint="j" ctrlrange="-5 inf"/>'), "actuator ranges has a NaN or infinite value"),
])
def test_each_refused_model_has_its_own_error(tmp_path, kwargs, needle):
    with pytest.raises(ModelError) as info:
        load_arm(_minimal(tmp_path, **kwargs))
    assert needle in str(info.value) and "m.xml" in str(info.value)


def test_unparsable_and_missing_models(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    with pytest.raises(ModelError, match="cannot parse model"):
        load_arm(bad)
    with pytest.raises(ModelError, match="model file not found"):
        load_arm(tmp_path / "none.xml")


def test_model_command_rejects_bad_values():
    with pytest.raises(ConfigError, match="--height"):
        arm_links(0.2, 70.0)
    with pytest.raises(ConfigError, match="--sex"):
        arm_links(1.7, 70.0, "other")
    with pytest.raises(ConfigError, match="--dof"):
        arm_links(1.7, 70.0, "male", 4)


def test_impedance_scales_with_effective_inertia_unless_told_not_to():
    from mjexo.controllers import PackContext
    from mjexo.controllers.hybrid import PARAM, coupling_scale, inertia_ratio, pack
    paper, wrist = load_arm(PAPER_MODEL), load_arm(WRIST_MODEL)

    def packed(arm, cfg):
        ctx = PackContext(arm.joint_names, arm.rest_mass_matrix, arm.torque_limits, np.zeros(arm.ndof),
                          np.zeros(arm.ndof), 1e-3)
        return pack(cfg, ctx, adaptive=True).params
    for arm in (paper, wrist):
        scaled = packed(arm, ControllerConfig())
        plain = packed(arm, ControllerConfig(impedance_scaling="none"))
        c = coupling_scale(arm.rest_mass_matrix)
        np.testing.assert_allclose(scaled[:, PARAM.k_fixed], 200.0 * inertia_ratio(arm.rest_mass_matrix) * c, rtol=1e-15)
        np.testing.assert_allclose(scaled[:, PARAM.k_max], 200.0 * inertia_ratio(arm.rest_mass_matrix) * c, rtol=1e-15)
        assert plain[:, PARAM.k_fixed].tolist() == [200.0] * arm.ndof
    assert packed(paper, ControllerConfig())[:, PARAM.k_fixed].tolist() == [200.0, 200.0]


def test_models_that_would_break_the_controllers_assumptions(tmp_path):
    """A forcerange narrower than the ctrlrange sets the limit (with a notice); a joint equality on a
    motorized joint is refused; a joint spring is part of what the gravity compensation holds."""
    text = PAPER_MODEL.read_text()
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "visual.xml").write_text((PAPER_MODEL.parent / "common" / "visual.xml").read_text())
    (tmp_path / "f.xml").write_text(text.replace('ctrlrange="-60 60"', 'ctrlrange="-60 60" forcerange="-20 20"'))
    notices = []
    arm = load_arm(tmp_path / "f.xml", notify=notices.append)
    assert arm.torque_limits[0].tolist() == [-20.0, 20.0] and "forcerange" in notices[0]
    (tmp_path / "e.xml").write_text(text.replace("</actuator>", '</actuator><equality><joint name="tie" joint1="shoulder" joint2="elbow"/></equality>'))
    with pytest.raises(ModelError, match="equality 'tie' couples a motorized joint"):
        load_arm(tmp_path / "e.xml")
    (tmp_path / "s.xml").write_text(text.replace('<joint name="elbow" range="-20 145"/>',
                                                 '<joint name="elbow" range="-20 145" stiffness="3" springref="10"/>'))
    sprung = load_arm(tmp_path / "s.xml")
    q = np.array([[0.2, 0.4]])
    g0, g1 = load_arm(PAPER_MODEL).terms(q)[0], sprung.terms(q)[0]
    np.testing.assert_allclose(g1 - g0, [[0.0, 3.0 * (0.4 - np.radians(10))]], atol=1e-12)
    # and it holds the arm still: the compensation is the static load
    m, d = sprung.model, mujoco.MjData(sprung.model)
    d.qpos[:] = q[0]
    d.ctrl[:] = g1[0]
    for _ in range(500):
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(d.qpos, q[0], atol=1e-9)


def test_light_coupled_distal_joints_get_gains_inside_the_1khz_margin(tmp_path):
    """The reproduction of issue 14: a generated 1.90 m, 95 kg 3-DOF arm on Case I with HAIPC
    stopped at 0.23 s (wrist above pi rad/s): per-joint scaling left the coupled damping margin
    h max eig(M^-1 (Kd + Di)) at 2.18 > 2. The coupling factor brings it to the paper's 1.36."""
    from mjexo.controllers.hybrid import PAPER_DAMPING, coupling_scale, damping_margin, inertia_ratio
    from mjexo.safety import SafetyConfig
    assert coupling_scale(load_arm(PAPER_MODEL).rest_mass_matrix) == 1.0
    write_model(tmp_path / "a.xml", 1.90, 95.0, "male", 3)
    arm = load_arm(tmp_path / "a.xml")
    m = arm.rest_mass_matrix
    damping = default_gains("kd", m) + PAPER_DAMPING * inertia_ratio(m) * coupling_scale(m)
    assert damping_margin(m, damping) == pytest.approx(1.364, abs=2e-3)
    r = simulate([Episode(arm, paper_scenario("isotonic", 3), Controller.of("haipc"), "isotonic/haipc", SafetyConfig())],
                 record=True)
    assert not r.safety_stop[0] and np.abs(r.traces["qd"][0]).max() < np.pi


def test_generated_arms_run_both_exercises_without_a_stop(tmp_path):
    """Issues 14 and 22: generated 2- and 3-DOF arms of 1.50-1.95 m, and the paper's arm, run both
    exercises with all three controllers under the default supervisor without a protective stop.
    HIPC_SW with its default reading (impedance about theta_d, no admittance reset; docs/claims.md,
    claim 7); about theta_r it is stopped at start-up, and with the reset Case II leaves the 3-DOF
    arms' elbow range."""
    from mjexo.safety import SafetyConfig
    paper_arm = load_arm()
    eps = [Episode(paper_arm, paper_scenario(s), Controller.of(k.value), f"{s}/{k.value}", SafetyConfig())
           for s in ("isotonic", "active-assistive") for k in ControllerKind]
    for h, m in ((1.50, 50.0), (1.65, 60.0), (1.80, 75.0), (1.95, 84.0)):
        for dof in (2, 3):
            path = tmp_path / f"{h}-{dof}.xml"
            write_model(path, h, m, "male", dof)
            a = load_arm(path)
            eps += [Episode(a, paper_scenario(s, dof), Controller.of(k.value), f"{s}/{k.value}", SafetyConfig())
                    for s in ("isotonic", "active-assistive") for k in ControllerKind]
    by_dof = {}
    for e in eps:
        by_dof.setdefault(e.arm.ndof, []).append(e)
    for batch in by_dof.values():
        r = simulate(batch, record=False)
        assert not r.safety_stop.any(), [(n, t, why) for n, t, why, s in
                                         zip(r.names, r.safety_stop_time_s, r.safety_stop_reason, r.safety_stop) if s]
        assert not r.diverged.any()
