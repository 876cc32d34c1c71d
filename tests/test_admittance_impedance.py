"""The admittance filter (Eq. 14), the impedance laws (Eqs. 32-34) and the Section 4.4 monitor."""

import numpy as np
import pytest

from exosim.control.admittance import Admittance, AdmittanceDiscretization, AdmittanceState, admittance_step
from exosim.control.impedance import (AdaptiveImpedanceState, adaptive_impedance_step, impedance_torque,
                                      stability_condition)
from exosim.control.rls import RLSParams, rls_init

H = 1e-3


def test_step_response_is_the_critically_damped_solution():
    """Ma=1, Ka=10, Da=2 sqrt(10): theta_d(t) = r (1 - (1 + w t) e^{-w t}), w = sqrt(10); ZOH is exact."""
    w = np.sqrt(10.0)
    adm = Admittance(np.ones((1, 2)), np.full((1, 2), 2 * w), np.full((1, 2), 10.0), H)
    adm.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    r = np.array([[0.55, 0.75]])
    for k in range(1, 3001):
        adm.step(r, np.zeros((1, 2)))
        t = k * H
        np.testing.assert_allclose(adm.state.position, r * (1 - (1 + w * t) * np.exp(-w * t)), atol=1e-12)


def test_constant_torque_shifts_by_tau_over_ka():
    adm = Admittance(np.ones((1, 2)), np.full((1, 2), 2 * np.sqrt(10)), np.full((1, 2), 10.0), H)
    adm.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    for _ in range(20000):
        adm.step(np.array([[0.5, 0.7]]), np.array([[3.0, 2.25]]))
    np.testing.assert_allclose(adm.state.position, [[0.5 + 0.3, 0.7 + 0.225]], atol=1e-9)


def test_admittance_function_and_class_agree(rng):
    ma, da, ka = rng.uniform(0.5, 2, (3, 2)), rng.uniform(1, 10, (3, 2)), rng.uniform(5, 50, (3, 2))
    adm = Admittance(ma, da, ka, H)
    adm.reset(np.zeros((3, 2)), np.zeros((3, 2)))
    disc = AdmittanceDiscretization.build(ma, da, ka, H)
    state = AdmittanceState(np.zeros((3, 2)), np.zeros((3, 2)))
    for _ in range(30):
        r, tau = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
        adm.step(r, tau)
        state = admittance_step(state, r, tau, disc)
    np.testing.assert_array_equal(adm.state.position, state.position)
    np.testing.assert_array_equal(adm.state.velocity, state.velocity)


def test_impedance_torque_is_eq32():
    assert impedance_torque(np.array([[0.01]]), np.array([[0.1]]), np.array([[20.0]]), np.array([[200.0]]))[0, 0] \
        == pytest.approx(20 * 0.1 + 200 * 0.01)


def test_adaptive_estimates_respect_bounds_and_rate():
    params = RLSParams(np.full((1, 1), 0.999), np.full((1, 1), 1e-8), np.zeros((1, 1, 2)))
    state = AdaptiveImpedanceState(rls_init(np.zeros((1, 1, 2)), np.full((1, 1), 1e-8)), np.zeros((1, 1)), np.zeros((1, 1)))
    ks = []
    for _ in range(500):  # tau = 3 Nm with 1 mrad error: unbounded K would be 3000 Nm/rad
        state = adaptive_impedance_step(state, np.full((1, 1), 1e-3), np.zeros((1, 1)), np.full((1, 1), 3.0),
                                        params, np.full((1, 1), 20.0), np.full((1, 1), 200.0),
                                        np.full((1, 1), 200.0), np.full((1, 1), 2000.0), H)
        ks.append(state.stiffness[0, 0])
    ks = np.array(ks)
    assert ks.max() == pytest.approx(200.0)
    assert np.all(np.diff(ks) <= 2000.0 * H + 1e-12)
    assert np.all(state.damping >= 0) and np.all(state.damping <= 20.0)


def test_stability_condition():
    one = np.ones((1, 1))
    # constant positive impedance: stable
    assert stability_condition(200 * one, 0 * one, 20 * one, 0 * one, 0.7 * one).all()
    # stiffness rising from zero with no damping: not stable
    assert not stability_condition(0 * one, 1000 * one, 0 * one, 0 * one, 0.7 * one).any()
    # decreasing stiffness with damping: stable
    assert stability_condition(100 * one, -50 * one, 5 * one, 0 * one, 0.7 * one).all()
