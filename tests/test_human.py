"""The human in the loop: the coupled model's cuffs are the stiffness they are set to, misalignment
loads them, rigid cuffs reproduce the lumped arm, and every human key changes what it says."""

import dataclasses
import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from exosim.anthropometry import CuffConfig, write_coupled_model
from exosim.arm import load_arm
from exosim.controllers import ControllerConfig, ControllerKind
from exosim.errors import ConfigError
from exosim.humans import HumanConfig
from exosim.paper import comparison_episodes
from exosim.safety import SafetyConfig
from exosim.scenarios import TorqueWindow, paper_scenario
from exosim.simulate import Episode, simulate

MONITOR = SafetyConfig(mode="monitor")


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    folder = tmp_path_factory.mktemp("coupled")
    write_coupled_model(folder / "c.xml", 1.741, 73.0)
    write_coupled_model(folder / "rigid.xml", 1.741, 73.0, cuffs=CuffConfig(stiffness_n_per_m=100000.0,
                                                                              damping_n_s_per_m=300.0))
    write_coupled_model(folder / "mis.xml", 1.741, 73.0, cuffs=CuffConfig(misalignment_mm=(30.0, 0.0, 0.0)))
    return {name: load_arm(folder / f"{name}.xml") for name in ("c", "rigid", "mis")}


def test_the_model_has_its_human_joints_cuffs_and_controller_model(coupled):
    arm = coupled["c"]
    assert arm.joint_names == ("shoulder", "elbow")
    assert arm.passive_joints == ("human_shoulder", "human_elbow")
    assert [c.name for c in arm.cuffs] == ["upper_arm_cuff", "forearm_cuff"]
    assert arm.controller_model_path.name == "c.controller.xml"
    # link + segment = the lumped generated arm (and Table 2 for the paper's 73 kg man: 2.23 kg)
    m = arm.model
    upper = m.body("upper_arm").mass[0] + m.body("human_upper_arm").mass[0]
    assert upper == pytest.approx(load_arm(arm.controller_model_path).model.body("upper_arm").mass[0], rel=1e-5)
    assert upper == pytest.approx(2.23, abs=0.01)


@pytest.mark.parametrize("cuff, body, joint", [("upper_arm_cuff", "human_upper_arm", "human_shoulder"),
                                              ("forearm_cuff", "human_forearm", "human_elbow")])
def test_the_cuff_stiffness_is_the_set_stiffness(coupled, cuff, body, joint):
    """Turn the human segment by a small angle against the still exoskeleton (no gravity): the cuff's
    sensor reads k c d (c: the cuff's distance from the joint) across the segment and k w^2 d / 4
    about the joint axis, the translational and rotational stiffness the model was built with."""
    arm = coupled["c"]
    m = arm.model
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    k, w = 4500.0, 0.10
    c = 0.5 * (0.2817 if cuff.startswith("upper") else 0.2689)
    delta = 1e-5
    d.qpos[m.joint(joint).qposadr[0]] = delta
    mujoco.mj_forward(m, d)
    cu = next(x for x in arm.cuffs if x.name == cuff)
    force, torque = d.sensordata[cu.force_adr:cu.force_adr + 3], d.sensordata[cu.torque_adr:cu.torque_adr + 3]
    assert np.linalg.norm(force) == pytest.approx(k * c * delta, rel=1e-3)
    assert abs(force[0]) < 1e-3 * np.linalg.norm(force)  # across the segment, not along it
    assert np.linalg.norm(torque) == pytest.approx(k * w**2 / 4 * delta, rel=1e-3)
    m.opt.gravity[:] = (0, 0, -9.81)


def test_misalignment_loads_the_cuffs_along_the_segment(coupled):
    scen = dataclasses.replace(paper_scenario("isotonic"), duration_s=3.0)
    r = simulate([Episode(coupled[n], scen, ControllerConfig(), n, MONITOR) for n in ("c", "mis")])
    par = r.cuff_metrics["cuff_parasitic_rms_n"]
    assert par[1, 0] > 5 * par[0, 0] and par[1, 0] > 20.0  # 30 mm at 4.5 N/mm: ~100 N at the upper arm
    assert r.cuff_metrics["cuff_force_rms_n"][1, 0] > r.cuff_metrics["cuff_force_rms_n"][0, 0]


def test_rigid_cuffs_reproduce_the_lumped_arm(coupled):
    """Tables 3-4 on a coupled model with 100 kN/m cuffs and aligned joints against the lumped arm
    the controller knows (the same masses and drives): HAIPC and HIPC within 2 % in control MAV and
    1 mdeg in position MAE; HIPC_SW, whose every-5-ms switching excites the cuffs' modes, within
    25 % (measured 1-18 %; docs/human_study.md), and its position MAE, degrees against its
    never-reset admittance trajectory, within 2 %."""
    rigid = coupled["rigid"]
    lumped = load_arm(rigid.controller_model_path)
    a = simulate(comparison_episodes(rigid), record=False)
    b = simulate(comparison_episodes(lumped), record=False)
    assert not a.diverged.any()
    for i, name in enumerate(a.names):
        tol = 0.25 if name.endswith("hipcsw") else 0.02
        np.testing.assert_allclose(a.metrics["control_mav_nm"][i], b.metrics["control_mav_nm"][i], rtol=tol, err_msg=name)
        if name.endswith("hipcsw"):  # its error against the never-reset trajectory is degrees: 2 % of it
            np.testing.assert_allclose(a.metrics["position_mae_deg"][i], b.metrics["position_mae_deg"][i], rtol=0.02,
                                       err_msg=name)
        else:
            np.testing.assert_allclose(a.metrics["position_mae_deg"][i], b.metrics["position_mae_deg"][i], atol=1e-3,
                                       err_msg=name)


def _person(arm, human, scen=None, duration=2.0):
    scen = scen or dataclasses.replace(paper_scenario("isotonic"), duration_s=duration,
                                       human_torque=(TorqueWindow(0.5, 1.5, 3.0),))
    return simulate([Episode(arm, scen, ControllerConfig(kind=ControllerKind.HIPC), "x", MONITOR, human=human)])


def test_weakness_scales_the_scripted_torque(arm):
    full, weak = _person(arm, HumanConfig()), _person(arm, HumanConfig(weakness=0.4))
    np.testing.assert_array_equal(weak.traces["tau_human"][0][700], [0.4 * 3.0, 0.4 * 3.0])
    np.testing.assert_array_equal(full.traces["tau_human"][0][700], [3.0, 3.0])


def test_volitional_person_reacts_late_builds_up_and_is_bounded(arm):
    h = HumanConfig(model="volitional", reaction_delay_ms=150.0, activation_ms=15.0, strength_nm=(4.0, 3.0),
                    passive_stiffness_nm_per_rad=0.0, passive_damping_nm_s_per_rad=0.0)
    r = _person(arm, h)
    tau = r.traces["tau_human"][0]
    assert np.all(tau[:650] == 0.0)                 # the window opens at 0.5 s, the person acts 150 ms later
    assert np.all(np.abs(tau[651:]) <= np.array([4.0, 3.0]) + 1e-12)   # never above the strength
    assert abs(tau[700, 0]) > 0.5                   # and does push


def test_tremor_is_in_its_band_and_seeded(arm):
    h = HumanConfig(tremor_amplitude_nm=0.5, tremor_band_hz=(5.0, 6.0), tremor_seed=3)
    scen = dataclasses.replace(paper_scenario("isotonic"), duration_s=4.0, human_torque=())
    a, b = _person(arm, h, scen), _person(arm, h, scen)
    other = _person(arm, dataclasses.replace(h, tremor_seed=4), scen)
    tau = a.traces["tau_human"][0][:, 1]
    spectrum = np.abs(np.fft.rfft(tau))
    peak = np.fft.rfftfreq(len(tau), 1e-3)[np.argmax(spectrum)]
    assert 5.0 <= peak <= 6.0 and np.max(np.abs(tau)) == pytest.approx(0.5, rel=1e-3)
    np.testing.assert_array_equal(a.traces["tau_human"], b.traces["tau_human"])
    assert not np.array_equal(a.traces["tau_human"], other.traces["tau_human"])


def test_spasticity_resists_fast_stretch_late(arm):
    h = HumanConfig(spasticity_gain_nm_s_per_rad=3.0, spasticity_threshold_rad_s=0.3, reflex_delay_ms=60.0,
                    strength_nm=(1.0, 1.0))
    scen = dataclasses.replace(paper_scenario("isotonic"), duration_s=1.0, human_torque=())
    r = _person(arm, h, scen)
    qd, tau = r.traces["qd"][0], r.traces["tau_human"][0]
    k = np.arange(60, 1000)
    v = qd[k - 60]
    want = -np.sign(v) * np.minimum(3.0 * np.maximum(np.abs(v) - 0.3, 0.0), 1.0)  # capped at the strength
    np.testing.assert_allclose(tau[k], want, atol=1e-12)
    assert np.abs(tau).max() > 0.5  # the start-up step moves the arm faster than 0.3 rad/s


def test_rigidity_and_contracture_add_passive_torque(arm):
    h = HumanConfig(rigidity_stiffness_nm_per_rad=2.0, contracture_range_deg=(-90.0, 20.0, -5.0, 30.0),
                    contracture_stiffness_nm_per_rad=50.0)
    scen = dataclasses.replace(paper_scenario("isotonic"), duration_s=2.0, human_torque=())
    r = _person(arm, h, scen)
    q, tau = r.traces["q"][0], r.traces["tau_human"][0]
    hi = np.radians([20.0, 30.0])
    want = -2.0 * q - 50.0 * np.maximum(q - hi, 0.0)
    np.testing.assert_allclose(tau, want, atol=1e-12)
    assert q[-1, 1] < np.radians(33.0)  # the contracture holds the elbow near 30 deg against 43


@pytest.mark.parametrize("human, needle", [
    (HumanConfig(model="sleepy"), "human.model must be one of"),
    (HumanConfig(weakness=1.5), "human.weakness must be in [0, 1]"),
    (HumanConfig(reaction_delay_ms=900.0), "human.reaction_delay_ms must be in [0, 500]"),
    (HumanConfig(strength_nm=(1.0,)), "human.strength_nm must have 2 finite values"),
    (HumanConfig(tremor_band_hz=(6.0, 5.0)), "human.tremor_band_hz"),
])
def test_bad_human_values_are_refused(arm, human, needle):
    with pytest.raises(ConfigError) as info:
        _person(arm, human, duration=0.1)
    assert needle in str(info.value)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "exosim.cli", *args], capture_output=True, text=True, timeout=300)


def test_coupled_run_json_has_the_cuffs(tmp_path):
    r = _cli("model", "--height", "1.70", "--mass", "70", "--human", "--misalignment-mm", "10,0,0",
             "-o", str(tmp_path / "h.xml"))
    assert r.returncode == 0, r.stderr
    r = _cli("run", "--scenario", "active-assistive", "--controller", "haipc", "--model", str(tmp_path / "h.xml"),
             "--json", "--set", "scenario.duration_s=1.0", "--set", "human.model=volitional")
    assert r.returncode == 0, r.stderr
    entry = json.loads(r.stdout)["scenarios"]["active-assistive"]["haipc"]
    assert entry["cuffs"] == ["upper_arm_cuff", "forearm_cuff"] and entry["joints"] == ["shoulder", "elbow"]
    assert len(entry["cuff_force_rms_n"]) == 2 and all(v > 0 for v in entry["cuff_force_peak_n"])


@pytest.mark.parametrize("args, needle", [
    (["--cuff-stiffness", "1e6"], "cannot be simulated stably at 1 ms"),
    (["--cuff-stiffness", "-5"], "--cuff-stiffness must be a positive number"),
    (["--misalignment-mm", "100,0,0"], "puts the cuffs outside the segments"),
    (["--misalignment-mm", "1,2"], "--misalignment-mm must be X,Y,Z"),
])
def test_bad_coupled_models_are_one_line_and_exit_2(tmp_path, args, needle):
    r = _cli("model", "--height", "1.70", "--mass", "70", "--human", *args, "-o", str(tmp_path / "h.xml"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr
    assert not (tmp_path / "h.xml").exists()


def test_human_keys_on_the_command_line_are_checked():
    r = _cli("run", "--scenario", "isotonic", "--controller", "hipc", "--set", "human.weakness=2")
    assert r.returncode == 2 and "human.weakness must be in [0, 1]" in r.stderr
    r = _cli("run", "--scenario", "isotonic", "--controller", "hipc", "--set", "human.nope=1")
    assert r.returncode == 2 and "unknown human key 'human.nope'" in r.stderr


def test_a_sweep_over_cuffs_and_patients_reports_the_straps(tmp_path):
    from exosim.sweep import load_plan, run_sweep
    write_coupled_model(tmp_path / "arm.xml", 1.62, 60.0, "female", 3)
    (tmp_path / "s.toml").write_text('''
models = ["arm.xml"]
scenarios = ["active-assistive"]
controllers = ["haipc"]
[scenario]
duration_s = 0.5
[human]
model = "volitional"
[grid]
"human.weakness" = [0.2, 1.0]
''')
    run_sweep(load_plan(tmp_path / "s.toml"), tmp_path / "out")
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert "cuff_force_rms_n_upper_arm_cuff" in header and "strap_torque_mae_nm_wrist" in header
    assert "human_effort_rms_nm_elbow" in header and len(lines) == 3
