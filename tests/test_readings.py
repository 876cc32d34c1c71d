"""The paper's open readings as keys (issue 13's first part): each changes what it says it changes."""

import dataclasses

import numpy as np
import pytest

from mjexo.control.eso import eso_gains
from mjexo.controllers import Controller, ControllerConfig, ControllerKind, PackContext
from mjexo.controllers.hybrid import PARAM, pack
from mjexo.errors import ConfigError
from mjexo.safety import SafetyConfig
from mjexo.scenarios import TorqueWindow, paper_scenario
from mjexo.simulate import Episode, simulate

MONITOR = SafetyConfig(mode="monitor")


def _run(arm, **kw):
    kind = kw.pop("kind", ControllerKind.HIPC)
    scen = dataclasses.replace(paper_scenario("isotonic"), duration_s=2.0, human_torque=(TorqueWindow(1.0, 1.6, 3.0),))
    return simulate([Episode(arm, scen, Controller.of(kind.value, **kw), "x", MONITOR)])


def test_observer_bandwidth_in_rad_s_sets_the_gains(arm):
    ctx = PackContext(arm.joint_names, arm.rest_mass_matrix, arm.torque_limits, np.zeros(2), np.zeros(2), 1e-3)
    p = pack(ControllerConfig(observer_bandwidth_rad_s=(7.0, 8.0)), ctx, adaptive=True).params
    np.testing.assert_array_equal(p[:, PARAM.l1], eso_gains(np.array([7.0, 8.0]), 1e-3)[0])
    with pytest.raises(ConfigError, match="observer_bandwidth_rad_s must have 2 values"):
        pack(ControllerConfig(observer_bandwidth_rad_s=(7.0,)), ctx, adaptive=True)


def test_feedforward_off_drops_the_estimate_from_the_command(arm):
    on, off = _run(arm), _run(arm, feedforward_estimate=False)
    for r, sign in ((on, 1.0), (off, 0.0)):
        tr = r.traces
        k = slice(1200, 1500)  # the push, motors unsaturated
        rest = tr["tau"][0][k] - tr["tau_gravity"][0][k] - tr["tau_pd"][0][k] - tr["tau_impedance"][0][k]
        np.testing.assert_allclose(rest, -sign * tr["tau_hat"][0][k], atol=1e-9)


def test_impedance_about_the_reference(arm):
    r = _run(arm, impedance_target="reference")
    tr = r.traces
    want = tr["damping"][0] * (tr["q_reference_dot"][0] - tr["qd"][0]) + tr["stiffness"][0] * (tr["q_reference"][0] - tr["q"][0])
    np.testing.assert_allclose(tr["tau_impedance"][0], want, atol=1e-9)


def test_hipcsw_reset_target_and_cancellation(arm):
    base = _run(arm, kind=ControllerKind.HIPC_SW, switch_reset=True, switch_impedance_target="reference")
    no_reset = _run(arm, kind=ControllerKind.HIPC_SW, switch_cancels_human=False)  # the defaults: theta_d, no reset
    phase = base.traces["switch_state"][0][:, 0] == 1.0
    # with the reset, the theta_d the PD tracks is the measured state in the impedance phase, while the
    # metrics' q_desired is the shadow admittance trajectory, never reset; without, the two are one
    np.testing.assert_array_equal(base.traces["q_desired_applied"][0][phase], base.traces["q"][0][phase])
    assert np.abs(base.traces["q_desired"][0][phase] - base.traces["q"][0][phase]).max() > 1e-2
    tr = no_reset.traces
    np.testing.assert_array_equal(tr["q_desired"][0], tr["q_desired_applied"][0])
    assert np.abs(tr["q_desired"][0][phase] - tr["q"][0][phase]).max() > 1e-4
    # the impedance about the admittance's theta_d, and no -tau_hat in the impedance phase
    want = (tr["damping"][0] * (tr["q_desired_dot"][0] - tr["qd"][0])
            + tr["stiffness"][0] * (tr["q_desired"][0] - tr["q"][0]))
    np.testing.assert_allclose(tr["tau_impedance"][0][phase], want[phase], atol=1e-9)
    k = phase & (np.arange(len(phase)) > 1200)
    unsat = np.all(np.abs(tr["tau"][0]) < 39.0, axis=1) & k
    np.testing.assert_allclose(tr["tau"][0][unsat], (tr["tau_impedance"][0] + tr["tau_gravity"][0])[unsat], atol=1e-9)


def test_rls_bounds_none_lets_the_estimates_pass_hipcs_values(arm):
    bounded = _run(arm, kind=ControllerKind.HAIPC)
    free = _run(arm, kind=ControllerKind.HAIPC, rls_bounds="none")
    di = 2 * 0.7 * np.sqrt(200.0)
    assert bounded.traces["damping"][0].max() <= di + 1e-9 and bounded.traces["stiffness"][0].max() <= 200.0 + 1e-9
    assert free.traces["damping"][0].max() > 1.5 * di and free.traces["stiffness"][0].max() > 200.0


@pytest.mark.parametrize("kw, needle", [({"impedance_target": "x"}, "impedance_target must be one of"),
                                        ({"rls_bounds": "tight"}, "rls_bounds must be one of"),
                                        ({"switch_reset": 1}, "switch_reset must be true or false")])
def test_bad_readings_are_refused(kw, needle):
    with pytest.raises(ConfigError, match=needle):
        ControllerConfig(**kw).validate()


def test_every_controller_reports_its_error_against_the_reference(arm):
    """position_mae_reference_deg = mean |theta - theta_r| for every controller; position_mae_deg
    = mean |theta - theta_d| against each one's admittance trajectory, for HIPC_SW the shadow one
    that is never reset (against the reset theta_d it would be ~0 by construction)."""
    r = simulate([Episode(arm, dataclasses.replace(paper_scenario("isotonic"), duration_s=2.0),
                          Controller.of(k.value), "x", MONITOR) for k in ControllerKind])
    for i in range(3):
        tr = {k: v[i] for k, v in r.traces.items()}
        want = np.degrees(np.abs(tr["q"] - tr["q_reference"]).mean(axis=0))
        np.testing.assert_allclose(r.metrics["position_mae_reference_deg"][i], want, rtol=1e-12)
        want = np.degrees(np.abs(tr["q"] - tr["q_desired"]).mean(axis=0))
        np.testing.assert_allclose(r.metrics["position_mae_deg"][i], want, rtol=1e-12)
    sw = 2  # HIPC_SW without the reset (its default): the theta_d its PD tracks is the admittance's
    np.testing.assert_array_equal(r.traces["q_desired_applied"][sw], r.traces["q_desired"][sw])
    reset = simulate([Episode(arm, dataclasses.replace(paper_scenario("isotonic"), duration_s=2.0),
                              Controller.of("hipcsw", switch_reset=True), "x", MONITOR)])
    applied = np.degrees(np.abs(reset.traces["q"][0] - reset.traces["q_desired_applied"][0]).mean(axis=0))
    assert reset.metrics["position_mae_deg"][0].min() > 10 * applied.max()  # the reset hides its error


def test_stability_condition_uses_the_impedance_inertia(arm):
    """Section 4.4 with Mi: the paper's Mi = 0 admits any alpha; a larger Mi bounds alpha by D / Mi,
    so more of HAIPC's stiffness rises violate it. D = 0 is "no impedance", not a violation."""
    zero = _run(arm, kind=ControllerKind.HAIPC)
    heavy = _run(arm, kind=ControllerKind.HAIPC, impedance_inertia=5.0)
    d = zero.traces["damping"][0]
    np.testing.assert_allclose(zero.metrics["no_impedance_fraction"][0], (d == 0).mean(axis=0), rtol=1e-12)
    assert np.all(zero.metrics["no_impedance_fraction"][0] > 0.05)
    assert np.all(heavy.metrics["stability_fraction"][0] < zero.metrics["stability_fraction"][0])
    hipc = _run(arm)
    np.testing.assert_array_equal(hipc.metrics["stability_fraction"][0], [1.0, 1.0])
    np.testing.assert_array_equal(hipc.metrics["no_impedance_fraction"][0], [0.0, 0.0])
    with pytest.raises(ConfigError, match=r"impedance_inertia must be a number in \[0, inf\) kg m\^2"):
        ControllerConfig(impedance_inertia=-1.0).validate()


def test_config_annotations_are_enforced():
    """#22: a tuple[int, ...] field refuses 1.5, a tuple[float, float] field refuses three values."""
    from mjexo.config import coerce
    from mjexo.errors import ConfigError

    assert coerce([1, 2.0], tuple[int, ...], "ticks", "--set") == (1, 2)
    with pytest.raises(ConfigError, match="ticks must be an integer, got 1.5"):
        coerce([1, 1.5], tuple[int, ...], "ticks", "--set")
    assert coerce([0.5, 2], tuple[float, float], "bounds", "--set") == (0.5, 2.0)
    with pytest.raises(ConfigError, match="bounds must have 2 values, got 3"):
        coerce([1.0, 2.0, 3.0], tuple[float, float], "bounds", "--set")
    assert coerce([1.0, 2.0, 3.0], tuple[float, ...] | None, "kp", "--set") == (1.0, 2.0, 3.0)
