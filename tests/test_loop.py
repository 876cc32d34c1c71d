"""The one compiled loop: split step == mj_step, thread-count invariance, mixed plug-in batches,
models with more joints than motors, RK4, the controller's own model."""

import copy
import dataclasses
import pathlib
import re

import mujoco
import numpy as np
import pytest

from mjexo.arm import PAPER_MODEL, arm_from_model, load_arm
from mjexo.controllers import Controller, resolve
from mjexo.errors import ConfigError
from mjexo.faults import FaultConfig
from mjexo.humans import HumanConfig
from mjexo.safety import SafetyConfig
from mjexo.scenarios import TorqueWindow, paper_scenario
from mjexo.simulate import Episode, simulate

MONITOR = SafetyConfig(mode="monitor")
PASSIVE_MODEL = PAPER_MODEL.parent / "shoulder_elbow_passive_arm.xml"
USER = str(pathlib.Path(__file__).resolve().parents[1] / "experiments" / "compliant_pd.py") + ":CompliantPD"


def _scen(name="isotonic", duration=1.5, **kw):
    return dataclasses.replace(paper_scenario(name), duration_s=duration,
                               human_torque=(TorqueWindow(0.6, 1.1, 3.0),), **kw)


def test_split_step_equals_mj_step_bit_for_bit(arm):
    """Replaying the loop's recorded motor and human torques through plain mj_step from the same
    initial state gives the loop's trajectory exactly: the split step, the saved and restored
    state (with warm start) and the torque routing change nothing."""
    r = simulate([Episode(arm, _scen(), Controller.of("hipcsw"), "x", MONITOR)])
    m, d = arm.model, mujoco.MjData(arm.model)
    mujoco.mj_forward(m, d)
    tau, human, q = r.traces["tau"][0], r.traces["tau_human"][0], r.traces["q"][0]
    for k in range(r.nstep):
        np.testing.assert_array_equal(d.qpos[arm.joints.qpos], q[k])
        d.ctrl[arm.actuator_of_joint] = tau[k] / arm.gear
        d.qfrc_applied[arm.joints.dof] = human[k]
        mujoco.mj_step(m, d)


def _mixed_batch(arm):
    heavy_model = copy.deepcopy(arm.model)
    heavy_model.body_mass[2] *= 1.3
    heavy_model.body_inertia[2] *= 1.3
    heavy = arm_from_model(heavy_model, arm.path)
    user = resolve(USER)
    return [
        Episode(arm, _scen(), Controller.of("haipc"), "a", MONITOR),
        Episode(heavy, _scen("active-assistive"), Controller.of("hipc", kp=(500.0, 450.0)), "b", MONITOR),
        Episode(arm, _scen("active-assistive"), Controller.of("hipcsw", switch_period_s=0.02),
                "c", MONITOR, human=HumanConfig(model="spring", intent_rad=(0.2, 0.1))),
        Episode(heavy, _scen(), Controller.of(user), "d", MONITOR),
        Episode(arm, _scen(duration=1.2), Controller.of("haipc", observer_model="coupled"), "short", MONITOR,
                human=HumanConfig(model="volitional", tremor_amplitude_nm=0.5, spasticity_reflex_stiffness_nm_per_rad=2.0)),
    ]


def test_thread_count_does_not_change_results(arm):
    eps = _mixed_batch(arm)
    one, two = simulate(eps, nthread=1), simulate(eps, nthread=2)
    for key in one.traces:
        np.testing.assert_array_equal(one.traces[key], two.traces[key], err_msg=key)
    for key in one.metrics:
        np.testing.assert_array_equal(one.metrics[key], two.metrics[key], err_msg=key)


def test_a_mixed_batch_equals_each_episode_alone(arm):
    eps = _mixed_batch(arm)
    batch = simulate(eps)
    assert not batch.diverged.any()
    for i, ep in enumerate(eps):
        alone = simulate([ep])
        for key in alone.traces:  # the signals the episode has (a controller's own ones are NaN elsewhere)
            np.testing.assert_array_equal(batch.traces[key][i][:alone.nstep], alone.traces[key][0], err_msg=key)


def test_each_controller_has_its_own_signals_and_nan_where_it_has_none(arm):
    r = simulate(_mixed_batch(arm))
    assert np.isnan(r.traces["tau_spring"][0]).all() and np.isfinite(r.traces["tau_spring"][3]).all()
    assert np.isnan(r.traces["damping"][3]).all() and np.isfinite(r.traces["damping"][0]).all()


def test_passive_joints_are_simulated_not_controlled():
    """A 4-joint model with 2 motors: the controller drives the motorized joints, the human arm's
    joints follow through the straps, and results list only the motorized joints."""
    arm = load_arm(PASSIVE_MODEL)
    assert arm.joint_names == ("shoulder", "elbow") and arm.passive_joints == ("human_shoulder", "human_elbow")
    assert (arm.model.nq, arm.model.nv, arm.model.nu) == (4, 4, 2)
    nominal = load_arm(PAPER_MODEL)
    r = simulate([Episode(arm, _scen(duration=2.0), Controller.of("haipc"), "x", MONITOR, controller_model=nominal)])
    assert r.joint_names == ("shoulder", "elbow") and r.traces["q"].shape[-1] == 2
    assert not r.diverged.any()
    # the controller's gravity compensation is the lumped arm's, at the measured angles
    np.testing.assert_allclose(r.traces["tau_gravity"][0], nominal.terms(r.traces["q"][0])[0], rtol=1e-12, atol=1e-12)
    # the shoulder tracks the admittance output within a degree once past the start
    assert np.abs(r.traces["q"][0][500:, 0] - r.traces["q_desired"][0][500:, 0]).max() < np.radians(1.0)


def test_the_plants_own_model_knows_only_the_exoskeleton_links():
    """Without a controller model, the passive arm's weight is not compensated: gravity torque of
    the light links only (what the controller of that model knows)."""
    arm = load_arm(PASSIVE_MODEL)
    r = simulate([Episode(arm, _scen(duration=0.2), Controller.of("haipc"), "x", MONITOR)])
    np.testing.assert_allclose(r.traces["tau_gravity"][0, 0], arm.terms(np.zeros((1, 2)))[0][0], rtol=1e-12)
    assert abs(r.traces["tau_gravity"][0, 0, 0]) < 0.2 * abs(load_arm(PAPER_MODEL).terms(np.zeros((1, 2)))[0][0, 0])


def test_rk4_runs_on_mj_step_with_the_controllers_own_data(tmp_path):
    text = PAPER_MODEL.read_text().replace('integrator="Euler"', 'integrator="RK4"')
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "visual.xml").write_text((PAPER_MODEL.parent / "common" / "visual.xml").read_text())
    (tmp_path / "rk4.xml").write_text(text)
    rk4 = load_arm(tmp_path / "rk4.xml")
    assert not rk4.split_step
    euler = load_arm(PAPER_MODEL)
    a = simulate([Episode(rk4, _scen(), Controller.of("haipc"), "x", MONITOR)])
    b = simulate([Episode(euler, _scen(), Controller.of("haipc"), "x", MONITOR)])
    assert not a.diverged.any()
    # the same controller on another integrator: close, not equal
    diff = np.abs(a.traces["q"] - b.traces["q"]).max()
    assert 0 < diff < np.radians(0.5)
    np.testing.assert_allclose(a.traces["tau_gravity"][0], rk4.terms(a.traces["q"][0])[0], rtol=1e-12, atol=1e-12)


def test_a_controller_model_missing_a_joint_is_refused(tmp_path):
    from mjexo.errors import ModelError
    text = PAPER_MODEL.read_text().replace('name="elbow"', 'name="knee"').replace('joint="elbow"', 'joint="knee"')
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "visual.xml").write_text((PAPER_MODEL.parent / "common" / "visual.xml").read_text())
    (tmp_path / "other.xml").write_text(text)
    with pytest.raises(ModelError, match="has no joint 'elbow'"):
        simulate([Episode(load_arm(PAPER_MODEL), _scen(duration=0.1), Controller.of("haipc"), "x",
                          controller_model=load_arm(tmp_path / "other.xml"))])


@pytest.mark.parametrize("change, rows, needle", [
    (dict(faults=FaultConfig(sensor_delay_ticks=30)), [0], "sensor delay (ticks) is 30, more than the 0"),
    (dict(faults=FaultConfig(actuator_delay_ticks=5)), [1], "actuator delay (ticks) is 5, more than the 0"),
    ({}, [0, 1], "2 rows for 1 episodes"),
    ({}, [2], "distinct rows of the batch (0 to 1)"),
    ({}, [-1], "distinct rows of the batch (0 to 1)"),
    ({}, [0.5], "rows must be integers"),
])
def test_a_restart_that_does_not_fit_the_batch_is_refused_before_anything_is_written(arm, change, rows, needle):
    """A restarted episode needing more than the batch was sized for (a longer delay line wrote past
    its ring and corrupted the heap) or rows that are not the batch's: one ConfigError naming it,
    and the batch runs on exactly as if nothing had been asked."""
    from mjexo.simulate import Batch
    scenario = dataclasses.replace(paper_scenario("isotonic"), duration_s=0.4)
    episode = Episode(arm, scenario, Controller.of("haipc"), "e")
    with Batch([episode, episode], nthread=1) as untouched:
        untouched.advance(400)
        expected = untouched.metric_sums().copy()
    with Batch([episode, episode], nthread=1) as b:
        b.advance(200)
        with pytest.raises(ConfigError, match=re.escape(needle)):
            b.restart(rows, [dataclasses.replace(episode, **change)])
        b.advance(400)
        np.testing.assert_array_equal(b.metric_sums(), expected)
