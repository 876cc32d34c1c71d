"""RLS (Eqs. 37-39 in the anchored sound form)."""

import numpy as np

from exosim.control.rls import RLSParams, RecursiveLeastSquares, rls_init, rls_step


def _batch_minimizer(phis, ys, p, q, beta0, sigma_init, prior):
    """argmin sum_s p^(t-s) [(y_s - phi_s.sigma)^2 + q(1-p)|sigma - prior|^2] + p^t beta0 |sigma - init|^2."""
    t = len(ys)
    w = p ** (t - 1 - np.arange(t))
    a = (w[:, None, None] * phis[:, :, None] * phis[:, None, :]).sum(0)
    a += (q * (1 - p) * w.sum() + p**t * beta0) * np.eye(2)
    b = (w[:, None] * phis * ys[:, None]).sum(0) + q * (1 - p) * w.sum() * prior + p**t * beta0 * sigma_init
    return np.linalg.solve(a, b)


def test_equals_batch_regularized_least_squares(rng):
    p, q, beta0 = 0.99, 0.05, 2.0
    prior = np.array([0.3, -0.2])
    sigma_init = np.array([1.0, 1.0])
    params = RLSParams(np.array([[p]]), np.array([[q]]), prior.reshape(1, 1, 2))
    state = rls_init(sigma_init.reshape(1, 1, 2), np.array([[beta0]]))
    phis = rng.normal(size=(300, 2))
    ys = phis @ np.array([2.0, 5.0]) + 0.1 * rng.normal(size=300)
    for t in range(300):
        state = rls_step(state, phis[t:t + 1, 0].reshape(1, 1), phis[t:t + 1, 1].reshape(1, 1),
                         ys[t:t + 1].reshape(1, 1), params)
        if t in (0, 10, 299):
            want = _batch_minimizer(phis[:t + 1], ys[:t + 1], p, q, beta0, sigma_init, prior)
            np.testing.assert_allclose(state.sigma[0, 0], want, rtol=1e-9, atol=1e-12)


def test_recovers_known_damping_and_stiffness(rng):
    """tau = D e' + K e from exciting synthetic errors: RLS finds D and K per joint of a batch."""
    d_true = np.array([[5.0, 2.0], [10.0, 1.0]])
    k_true = np.array([[150.0, 80.0], [40.0, 300.0]])
    params = RLSParams(np.full((2, 2), 0.999), np.full((2, 2), 1e-8), np.zeros((2, 2, 2)))
    rls = RecursiveLeastSquares(params, np.zeros((2, 2, 2)), np.full((2, 2), 1e-8))
    for k in range(3000):
        t = k * 1e-3
        e = 0.01 * np.sin(2 * np.pi * 1.3 * t + np.array([[0.0, 1.0], [2.0, 3.0]]))
        e_dot = 0.01 * 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * t + np.array([[0.0, 1.0], [2.0, 3.0]]))
        rls.step(e_dot, e, d_true * e_dot + k_true * e)
    np.testing.assert_allclose(rls.state.sigma[..., 0], d_true, rtol=1e-4)
    np.testing.assert_allclose(rls.state.sigma[..., 1], k_true, rtol=1e-4)


def test_no_excitation_falls_back_to_prior_without_windup():
    params = RLSParams(np.array([[0.99]]), np.array([[1e-3]]), np.zeros((1, 1, 2)))
    state = rls_init(np.array([[[3.0, 100.0]]]), np.array([[1e-3]]))
    zero = np.zeros((1, 1))
    for _ in range(5000):
        state = rls_step(state, zero, zero, zero, params)
    assert np.all(np.abs(state.sigma) < 1e-6 * 100)
    np.testing.assert_allclose([state.b11[0, 0], state.b22[0, 0]], [1e-3, 1e-3], rtol=1e-9)


def test_function_and_class_agree(rng):
    params = RLSParams(np.full((3, 2), 0.995), np.full((3, 2), 1e-4), np.zeros((3, 2, 2)))
    rls = RecursiveLeastSquares(params, np.zeros((3, 2, 2)), np.full((3, 2), 1e-4))
    state = rls_init(np.zeros((3, 2, 2)), np.full((3, 2), 1e-4))
    for _ in range(20):
        a, b, y = rng.normal(size=(3, 3, 2))
        rls.step(a, b, y)
        state = rls_step(state, a, b, y, params)
    for got, want in zip(rls.state, state):
        np.testing.assert_array_equal(got, want)
