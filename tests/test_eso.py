"""The extended state observer (Eqs. 23-29, sign corrected; current discrete form)."""

import numpy as np
import pytest

from exosim.control.eso import ESOGains, ESOState, ExtendedStateObserver, eso_step

H = 1e-3


@pytest.mark.parametrize("omega", [50.0, 172.0, 420.0])
def test_discrete_poles_are_the_image_of_minus_omega(omega):
    g = ESOGains.from_bandwidth(omega, H)
    L = np.array([[g.l1], [g.l2], [g.l3]])
    phi = np.array([[1, H, H * H / 2], [0, 1, H], [0, 0, 1]])
    err = (np.eye(3) - L @ np.array([[1.0, 0, 0]])) @ phi
    np.testing.assert_allclose(np.poly(err), np.poly([np.exp(-omega * H)] * 3), atol=1e-12)


def test_converges_to_constant_torque_at_designed_rate():
    """theta'' = f with constant f: z3 -> f with error (k^2 terms) * beta^k, beta = exp(-w h)."""
    omega, f = np.array([[172.0, 420.0]]), 3.0 / np.array([[0.7, 0.12]])  # 3 Nm over M_ii
    obs = ExtendedStateObserver(omega, H)
    obs.reset(np.zeros((1, 2)), np.zeros((1, 2)))
    n = 400
    err = np.empty((n, 2))
    for k in range(1, n + 1):
        t = k * H
        obs.step(0.5 * f * t * t, np.zeros((1, 2)))
        err[k - 1] = (f - obs.state.z3)[0]
    for j in range(2):
        w = omega[0, j]
        t_settle = int(np.ceil(12.0 / w / H))
        assert np.all(np.abs(err[t_settle:, j]) < 1e-3 * f[0, j]), "not converged by 12/w"
        # late-time decay rate of |e3|: slope of log|e| against t tends to -w
        k1, k2 = int(8 / w / H), int(16 / w / H)
        rate = np.log(abs(err[k2, j]) / abs(err[k1, j])) / ((k2 - k1) * H)
        polynomial = np.log((k2 / k1) ** 2) / ((k2 - k1) * H)  # the k^2 factor of a triple pole
        assert rate - polynomial == pytest.approx(-w, rel=0.05)


def test_function_and_class_agree(rng):
    omega = rng.uniform(50, 500, (4, 2))
    obs = ExtendedStateObserver(omega, H)
    theta0 = rng.normal(size=(4, 2))
    obs.reset(theta0, np.zeros((4, 2)))
    state = ESOState(theta0.copy(), np.zeros((4, 2)), np.zeros((4, 2)))
    gains = ESOGains.from_bandwidth(omega, H)
    for _ in range(50):
        y, a = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
        obs.step(y, a)
        state = eso_step(state, y, a, gains)
    for got, want in zip(obs.state, state):
        np.testing.assert_array_equal(got, want)


def test_torque_estimate_scales_by_inertia():
    state = ESOState(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[2.0, 4.0]]))
    np.testing.assert_array_equal(ExtendedStateObserver.torque_estimate(state, np.array([[0.5, 0.25]])), [[1.0, 1.0]])
