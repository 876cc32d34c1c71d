"""The safety supervisor: each breach driven by adversarial human torque, the protective stop."""

import dataclasses

import numpy as np
import pytest

from mjexo.controllers import Controller
from mjexo.errors import ConfigError
from mjexo.safety import SafetyConfig
from mjexo.scenarios import TorqueWindow, paper_scenario
from mjexo.simulate import Episode, simulate


def _push(torque, start=2.0, end=2.6, duration=4.0):
    return dataclasses.replace(paper_scenario("isotonic"), duration_s=duration,
                               human_torque=(TorqueWindow(start, end, torque),))


def _run(arm, scenario, safety):
    ep = Episode(arm, scenario, Controller.of("haipc"), "isotonic/haipc", safety)
    return simulate([ep], record=True)


def _check_protective_hold(r, k_stop, rom=((-90, 90), (-5, 145))):
    """From the stop on: the compliant position hold tau = tau_G + Kp (q_hold - q) - Kd theta'
    (clipped), q_hold the pose at the stop inside the range; the arm comes to rest."""
    tau, grav, q, qd = r.traces["tau"][0], r.traces["tau_gravity"][0], r.traces["q"][0], r.traces["qd"][0]
    lo, hi = np.radians(np.array(rom)).T
    hold = np.clip(q[k_stop], lo, hi)
    want = np.clip(grav[k_stop:] + np.array([600.0, 570.0]) * (hold - q[k_stop:]) - np.array([100.0, 70.0]) * qd[k_stop:],
                   [-60, -40], [60, 40])
    np.testing.assert_allclose(tau[k_stop:], want, rtol=0, atol=1e-12)
    assert np.all(np.abs(qd[-1]) < 0.05)


def test_interaction_torque_breach_stops(arm):
    r = _run(arm, _push((12.0, 0.0)), SafetyConfig())
    assert r.safety_stop[0] and r.safety_stop_reason[0] == "interaction torque at shoulder"
    assert 2.0 < r.safety_stop_time_s[0] < 2.05  # within the ESO's lag of the push
    k = int(round(r.safety_stop_time_s[0] * 1000))
    assert abs(r.traces["tau_hat"][0][k, 0]) > 8.0 >= abs(r.traces["tau_hat"][0][k - 1, 0])
    _check_protective_hold(r, k)


def test_speed_breach_stops(arm):
    r = _run(arm, _push((0.0, 60.0), end=2.5), SafetyConfig(interaction_limit_nm=1e3))
    assert r.safety_stop[0] and r.safety_stop_reason[0] == "joint speed at elbow"
    k = int(round(r.safety_stop_time_s[0] * 1000))
    assert abs(r.traces["qd"][0][k, 1]) > np.pi >= abs(r.traces["qd"][0][k - 1, 1])
    _check_protective_hold(r, k)


def test_range_of_motion_breach_stops(arm):
    r = _run(arm, _push((3.0, 0.0), end=4.0, duration=6.0), SafetyConfig(range_deg=((-90, 40), (-5, 145))))
    assert r.safety_stop[0] and r.safety_stop_reason[0] == "range of motion at shoulder"
    k = int(round(r.safety_stop_time_s[0] * 1000))
    assert r.traces["q"][0][k, 0] > np.radians(40) >= r.traces["q"][0][k - 1, 0]
    _check_protective_hold(r, k, rom=((-90, 40), (-5, 145)))


def test_the_hold_keeps_every_joint_in_range_whatever_the_person_does(arm, tmp_path):
    """A stop at start-up, then the largest human torque of the scenarios (3 Nm, Case I) pushing
    each way for seconds: the hold keeps the arm where it stopped, every joint inside its range."""
    from mjexo.anthropometry import write_model
    from mjexo.arm import load_arm
    write_model(tmp_path / "a.xml", 1.90, 95.0, "male", 3)
    for model in (arm, load_arm(tmp_path / "a.xml")):
        n = model.ndof
        for sign in (1.0, -1.0):
            scen = dataclasses.replace(paper_scenario("isotonic", n), duration_s=6.0,
                                       human_torque=(TorqueWindow(0.5, 5.5, sign * 3.0),))
            r = simulate([Episode(model, scen, Controller.of("haipc"), "isotonic/haipc", SafetyConfig(speed_limit_rad_s=0.05))])
            assert r.safety_stop[0] and r.safety_stop_time_s[0] < 0.5
            q = r.traces["q"][0]
            lo, hi = SafetyConfig().limits(model.joint_ranges).T
            assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
            k = int(round(r.safety_stop_time_s[0] * 1000))
            # held where it stopped: the 3 Nm push deflects each joint by about 3 Nm / its hold stiffness
            from mjexo.controllers.hybrid import default_gains
            kp = default_gains("kp", model.rest_mass_matrix)
            assert np.all(np.abs(q[5000] - q[k]) < 1.5 * 3.0 / kp + 1e-3)


def test_monitor_counts_without_stopping_and_off_ignores(arm):
    scen = _push((12.0, 0.0))
    monitor = _run(arm, scen, SafetyConfig(mode="monitor"))
    off = _run(arm, scen, SafetyConfig(mode="off"))
    assert not monitor.safety_stop[0] and not off.safety_stop[0]
    assert monitor.metrics["interaction_breach_fraction"][0, 0] > 0.1  # the 0.6 s push of 4 s
    assert off.metrics["interaction_breach_fraction"][0, 0] == 0.0
    np.testing.assert_array_equal(monitor.traces["tau"], off.traces["tau"])  # monitoring changes nothing


def test_a_stop_does_not_depend_on_the_batch(arm):
    scen = _push((12.0, 0.0), duration=2.5)
    alone = _run(arm, scen, SafetyConfig())
    ep = Episode(arm, scen, Controller.of("haipc"), "isotonic/haipc", SafetyConfig())
    batch = simulate([Episode(arm, _push((0.0, 0.0), duration=2.5), Controller.of("haipc"), "other"), ep], record=True)
    assert batch.safety_stop.tolist() == [False, True]
    assert batch.safety_stop_time_s[1] == alone.safety_stop_time_s[0]
    np.testing.assert_array_equal(batch.traces["tau"][1], alone.traces["tau"][0])


@pytest.mark.parametrize("cfg, needle", [
    (SafetyConfig(mode="maybe"), "unknown safety mode"),
    (SafetyConfig(speed_limit_rad_s=0.0), "speed_limit_rad_s must be a number in (0, inf) rad/s"),
    (SafetyConfig(interaction_limit_nm=float("nan")), "interaction_limit_nm"),
])
def test_bad_safety_settings(arm, cfg, needle):
    with pytest.raises(ConfigError, match=None) as info:
        _run(arm, _push(1.0, duration=0.1), cfg)
    assert needle in str(info.value)


def test_bad_range(arm):
    with pytest.raises(ConfigError, match="pairs, one per joint"):
        SafetyConfig(range_deg=((0, 1),)).limits(arm.joint_ranges)
    with pytest.raises(ConfigError, match="low < high"):
        SafetyConfig(range_deg=((10, 0), (0, 1))).limits(arm.joint_ranges)


def test_a_stopped_episodes_metrics_cover_only_the_ticks_before_the_stop(arm):
    """HIPC_SW about theta_r stops at 8 ms in Case I under the default supervisor: its metrics must
    not look better for the 20 s of protective hold that follow (mjexo run once reported 0.0009 deg)."""
    from mjexo.paper import result_json
    ep = Episode(arm, paper_scenario("isotonic"),
                 Controller.of("hipcsw", switch_impedance_target="reference", switch_reset=True),
                 "isotonic/hipcsw", SafetyConfig())
    r = simulate([ep], record=True)
    assert r.safety_stop[0] and r.metrics_until_s[0] == pytest.approx(r.safety_stop_time_s[0])
    k = int(round(r.safety_stop_time_s[0] * 1000))
    want = np.degrees(np.abs(r.traces["q"][0][:k] - r.traces["q_desired"][0][:k]).mean(axis=0))
    np.testing.assert_allclose(r.metrics["position_mae_deg"][0], want, rtol=1e-12)
    entry = result_json(r)["scenarios"]["isotonic"]["hipcsw"]
    assert entry["metrics_until_s"] == entry["safety_stop_time_s"] == 0.008  # ticks x 1 ms, no float noise
    full = simulate([dataclasses.replace(ep, safety=SafetyConfig(mode="monitor"))], record=False)
    assert full.metrics_until_s[0] == 20.0


def test_tune_cost_penalizes_a_stop_like_a_divergence():
    from mjexo.tune import TuneSettings, episode_cost
    metrics = {k: np.zeros((2, 2)) for k in ("position_mae_deg", "control_mav_nm", "saturation_fraction")}
    cost = episode_cost(metrics, np.array([False, False]), TuneSettings(), np.array([False, True]))
    assert cost.tolist() == [0.0, 1000.0]
