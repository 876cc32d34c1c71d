"""The compiled engine (exosim.kernel) against the numpy reference modules, on mixed batches.

The two compute the same formulas in the same order; they differ only where libm's cos/sin and
numpy's vectorized ones round differently in the last bit, and those differences stay at
rounding level in this stable closed loop. Tolerances: 1e-9 in angles and torques over 2 s.
"""

import copy
import dataclasses

import numpy as np

from exosim.arm import arm_from_model
from exosim.control.hybrid import ControllerConfig, ControllerKind
from exosim.scenarios import TorqueWindow, paper_scenario
from exosim.simulate import Episode, simulate


def _mixed_batch(arm):
    heavy_model = copy.deepcopy(arm.model)
    heavy_model.body_mass[2] *= 1.3
    heavy_model.body_inertia[2] *= 1.3
    heavy = arm_from_model(heavy_model, arm.path)
    iso = dataclasses.replace(paper_scenario("isotonic"), duration_s=2.0,
                              human_torque=(TorqueWindow(0.8, 1.4, 3.0),))
    aa = dataclasses.replace(paper_scenario("active-assistive"), duration_s=2.0,
                             human_torque=(TorqueWindow(0.5, 1.0, (2.0, -1.0)),))
    return [
        Episode(arm, iso, ControllerConfig(kind=ControllerKind.HAIPC), "a"),
        Episode(heavy, aa, ControllerConfig(kind=ControllerKind.HIPC, kp=(500.0, 450.0)), "b"),
        Episode(arm, aa, ControllerConfig(kind=ControllerKind.HIPC_SW, switch_period_s=0.02, switch_duty=0.3), "c"),
        Episode(heavy, iso, ControllerConfig(kind=ControllerKind.HAIPC, rls_forgetting=0.99), "d"),
        Episode(arm, dataclasses.replace(iso, duration_s=1.2), ControllerConfig(kind=ControllerKind.HIPC), "short"),
    ]


def test_compiled_equals_reference(arm):
    eps = _mixed_batch(arm)
    fast = simulate(eps, engine="compiled")
    ref = simulate(eps, engine="reference")
    for key in fast.traces:
        np.testing.assert_allclose(fast.traces[key], ref.traces[key], rtol=0, atol=1e-9 * (1 + np.nanmax(np.abs(ref.traces[key]))),
                                   err_msg=key)
        np.testing.assert_array_equal(np.isnan(fast.traces[key]), np.isnan(ref.traces[key]), err_msg=key)
    for key in fast.metrics:
        np.testing.assert_allclose(fast.metrics[key], ref.metrics[key], rtol=1e-9, atol=1e-12, err_msg=key)
    np.testing.assert_array_equal(fast.diverged, ref.diverged)


def test_thread_count_does_not_change_results(arm):
    eps = _mixed_batch(arm)
    one = simulate(eps, nthread=1)
    two = simulate(eps, nthread=2)
    for key in one.traces:
        np.testing.assert_array_equal(one.traces[key], two.traces[key], err_msg=key)


def test_divergence_agrees(arm):
    model = copy.deepcopy(arm.model)
    model.actuator_ctrlrange[:] = [-1e12, 1e12]
    strong = arm_from_model(model, arm.path)
    scen = dataclasses.replace(paper_scenario("isotonic"), duration_s=0.5)
    eps = [Episode(strong, scen, ControllerConfig(kind=ControllerKind.HIPC, kd=(1e4, 1e4)), "bad"),
           Episode(arm, scen, ControllerConfig(), "good")]
    fast, ref = simulate(eps, engine="compiled"), simulate(eps, engine="reference")
    assert fast.diverged.tolist() == ref.diverged.tolist() == [True, False]
    assert fast.diverged_time_s[0] == ref.diverged_time_s[0]
    assert fast.diverged_reason == ref.diverged_reason
