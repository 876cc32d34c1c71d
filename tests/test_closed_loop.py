"""Short closed-loop episodes: finite, tracking, estimating; a batch equals its episodes run alone."""

import copy
import dataclasses

import numpy as np
import pytest

from mjexo.arm import arm_from_model
from mjexo.controllers import Controller
from mjexo.controllers.hybrid import ControllerKind
from mjexo.safety import SafetyConfig
from mjexo.scenarios import TorqueWindow, paper_scenario

MONITOR = SafetyConfig(mode="monitor")
from mjexo.simulate import Episode, simulate


def _short_isotonic(duration=4.0):
    s = paper_scenario("isotonic")
    return dataclasses.replace(s, duration_s=duration, human_torque=(TorqueWindow(2.5, 3.5, 3.0),))


@pytest.fixture(scope="module")
def three_controllers(arm):
    # the supervisor only monitors: these tests look at the control laws themselves
    eps = [Episode(arm, _short_isotonic(), Controller.of(k.value), k.value, MONITOR) for k in ControllerKind]
    return simulate(eps, record=True)


def test_each_controller_stays_finite_and_tracks(three_controllers):
    r = three_controllers
    assert not r.diverged.any()
    for i, name in enumerate(r.names):
        q, q_ref = r.traces["q"][i], r.traces["q_reference"][i]
        assert np.all(np.isfinite(q)), name
        # settled on the reference before the human acts (2.4 s), within 0.5 degree
        assert np.all(np.abs(q[2400] - q_ref[2400]) < np.radians(0.5)), name
        # positions track the theta_d the PD is given within a degree, once past the start-up transient
        # (HIPC_SW's q_desired is the never-reset admittance trajectory its error is measured against)
        assert np.all(np.abs(r.traces["q_desired_applied"][i][500:] - q[500:]) < np.radians(1.0)), name


def test_eso_estimates_the_human_torque(three_controllers):
    r = three_controllers
    for i, name in enumerate(r.names):
        # 0.5 s into the 3 Nm window: the estimate has converged
        np.testing.assert_allclose(r.traces["tau_hat"][i][3000], [3.0, 3.0], atol=0.1, err_msg=name)


def test_admittance_complies_with_the_human(three_controllers):
    """HAIPC and HIPC shift theta_d by about tau/Ka = 0.3 rad while the human pushes."""
    r = three_controllers
    for i, name in enumerate(r.names):
        if name == "hipcsw":
            continue
        shift = r.traces["q_desired"][i][3450] - r.traces["q_reference"][i][3450]
        assert np.all((shift > 0.2) & (shift < 0.31)), (name, shift)


def test_haipc_gains_adapt_and_fall_back(three_controllers):
    r = three_controllers
    i = r.names.index("haipc")
    k_hat = r.traces["stiffness"][i]
    assert k_hat[2500:3500].max() > 50.0          # rises while the human pushes
    assert np.all(k_hat[-1] < 0.05 * k_hat[2500:3500].max(axis=0))  # falls back towards zero after
    j = r.names.index("hipc")
    assert np.all(r.traces["stiffness"][j] == 200.0)


def test_switch_state_only_for_hipcsw(three_controllers):
    r = three_controllers
    for i, name in enumerate(r.names):
        s = r.traces["switch_state"][i][:, 0]
        if name == "hipcsw":
            assert s[:10].tolist() == [1.0] * 5 + [0.0] * 5
        else:
            assert not s.any()


def test_batch_equals_each_episode_alone(arm):
    """Episode i of a mixed batch gives bit-for-bit the result of running it alone."""
    base = _short_isotonic(1.5)
    eps = [Episode(arm, base, Controller.of("haipc"), "a"),
           Episode(arm, paper_scenario("active-assistive"), Controller.of("hipcsw"), "b"),
           Episode(arm, base, Controller.of("hipc", kp=(500.0, 400.0)), "c")]
    eps[1] = dataclasses.replace(eps[1], scenario=dataclasses.replace(eps[1].scenario, duration_s=1.5))
    batch = simulate(eps, record=True)
    for i, ep in enumerate(eps):
        alone = simulate([ep], record=True)
        for key in batch.traces:
            np.testing.assert_array_equal(batch.traces[key][i], alone.traces[key][0], err_msg=key)
        for key in batch.metrics:
            np.testing.assert_array_equal(batch.metrics[key][i], alone.metrics[key][0], err_msg=key)


def test_same_inputs_same_outputs(arm):
    eps = [Episode(arm, _short_isotonic(1.0), Controller.of("haipc"), "x")]
    a, b = simulate(eps), simulate(eps)
    for key in a.traces:
        np.testing.assert_array_equal(a.traces[key], b.traces[key])


def test_unstable_gains_are_detected_not_reset(arm):
    """Kd h / M_ii >> 2 is unstable at 1 kHz; with unsaturated motors it diverges, and the loop
    reports it with time and reason while the rest of the batch goes on."""
    model = copy.deepcopy(arm.model)
    model.actuator_ctrlrange[:] = [-1e12, 1e12]
    strong = arm_from_model(model, arm.path)
    cfg = Controller.of("hipc", kd=(1e4, 1e4))
    r = simulate([Episode(strong, _short_isotonic(1.0), cfg, "bad"),
                  Episode(arm, _short_isotonic(1.0), Controller.of("haipc"), "good")], record=True)
    assert r.diverged.tolist() == [True, False]
    assert r.diverged_time_s[0] < 0.1 and r.diverged_reason[0]
    k = int(round(r.diverged_time_s[0] / r.dt))
    assert np.all(np.isnan(r.traces["q"][0][k + 1:]))  # stopped, not silently reset
    assert np.all(np.isfinite(r.traces["q"][1]))
