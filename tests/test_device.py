"""A realisable device (issue 13): the delay rule of controllers.hybrid.delay_tolerant keeps every
controller stable and tracking with a 2 ms loop delay and a 16-bit encoder, where the paper's gains
limit-cycle against the torque limits; experiments/device.toml is the rule's output."""

import math
import pathlib
import sys

import numpy as np
import pytest

from mjexo.arm import load_arm
from mjexo.controllers import Controller
from mjexo.controllers.hybrid import damping_margin, delay_limit, delay_tolerant
from mjexo.profile import load_profile

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import device_profile  # noqa: E402


@pytest.mark.parametrize("d, limit", [(0, 2.0), (1, 1.0), (2, 2 * math.sin(math.pi / 10))])
def test_delay_limit_is_where_the_delayed_damping_loop_turns_unstable(d, limit):
    assert delay_limit(d) == pytest.approx(limit, rel=1e-12)
    for a, stable in ((0.99 * limit, True), (1.01 * limit, False)):  # roots of z^(d+1) - z^d + a
        roots = np.roots([1.0, -1.0] + [0.0] * (d - 1) + [a]) if d else np.array([1.0 - a])
        assert (np.abs(roots).max() < 1.0) == stable


def test_the_rule_meets_its_margin_and_leaves_a_tolerant_design_alone(arm):
    m = arm.rest_mass_matrix
    for d in (1, 2, 3):
        cfg = delay_tolerant(Controller.of("haipc"), m, d).config
        assert damping_margin(m, np.array(cfg.kd) + cfg.impedance_damping) == pytest.approx(0.5 * delay_limit(d), rel=1e-9)
        sw = delay_tolerant(Controller.of("hipcsw"), m, d).config  # its PD and impedance in turn
        assert damping_margin(m, np.array(sw.kd)) == pytest.approx(0.5 * delay_limit(d), rel=1e-9)
        assert damping_margin(m, np.full(2, sw.impedance_damping)) <= 0.5 * delay_limit(d) * (1 + 1e-9)
    relaxed = delay_tolerant(Controller.of("haipc"), m, 0, margin=1.0).config  # 1.36 < 2: nothing to scale
    np.testing.assert_allclose(relaxed.kp, [600.0, 570.0], rtol=1e-12)


def test_device_profile_is_the_rules_output(arm):
    profile = load_profile(ROOT / "experiments" / "device.toml")
    want = device_profile.device_settings(arm)
    for kind in ("haipc", "hipc", "hipcsw"):
        for key, value in want[kind].items():
            np.testing.assert_allclose(profile.values_for(kind)[key], value, rtol=1e-12, err_msg=f"{kind} {key}")
    assert profile.settings.values["faults.sensor_delay_ticks"] + profile.settings.values["faults.actuator_delay_ticks"] == 2
    assert profile.settings.values["faults.encoder_resolution_rad"] == pytest.approx(2 * math.pi / 2**16)
    assert profile.settings.values["faults.velocity_from_encoder"] is True and profile.settings.values["faults.velocity_filter_hz"] == 100.0


@pytest.fixture(scope="module")
def generated_3dof(tmp_path_factory):
    from mjexo.anthropometry import write_model
    path = tmp_path_factory.mktemp("device") / "arm3.xml"
    write_model(path, 1.90, 95.0, "male", 3)
    return load_arm(path)


@pytest.mark.parametrize("which", ["paper", "generated_3dof"])
def test_every_controller_is_stable_and_tracks_on_the_device(which, arm, request):
    arm = arm if which == "paper" else request.getfixturevalue("generated_3dof")
    rule = device_profile.comparison(arm, device_profile.device_settings(arm))
    paper = device_profile.comparison(arm, None)
    clean = device_profile.comparison(arm, None, faults=device_profile.FaultConfig())
    assert not rule.diverged.any()
    for i, name in enumerate(rule.names):
        mav = rule.metrics["control_mav_nm"][i]
        # stable: no limit cycle, the control torque and the time at the torque limits stay at the
        # clean simulation's level (HIPC_SW's impedance phase saturates for a few ms at start-up)
        assert np.all(mav < 1.5 * clean.metrics["control_mav_nm"][i] + 0.05), name
        assert np.all(rule.metrics["saturation_fraction"][i] <= clean.metrics["saturation_fraction"][i] + 0.01), name
        # tracks: within a degree of its theta_d (every controller's admittance trajectory)
        assert rule.metrics["position_mae_deg"][i].max() < 1.0, name
    # the same device with the paper's (default) gains: HAIPC's and HIPC's series damping Kd + Di
    # limit-cycles against the motors
    series = [i for i, name in enumerate(paper.names) if not name.endswith("hipcsw")]
    assert np.all(paper.metrics["saturation_fraction"][series].max(axis=1) > 0.2)
