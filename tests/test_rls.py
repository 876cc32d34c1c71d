"""RLS (Eqs. 37-39 in the anchored sound form): the compiled block, called from Python."""

import numpy as np

from mjexo.control.rls import rls_update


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
    s = (1.0, 1.0, beta0, 0.0, beta0)
    phis = rng.normal(size=(300, 2))
    ys = phis @ np.array([2.0, 5.0]) + 0.1 * rng.normal(size=300)
    for t in range(300):
        s = rls_update(*s, phis[t, 0], phis[t, 1], ys[t], p, q, prior[0], prior[1])
        if t in (0, 10, 299):
            want = _batch_minimizer(phis[:t + 1], ys[:t + 1], p, q, beta0, sigma_init, prior)
            np.testing.assert_allclose(s[:2], want, rtol=1e-9, atol=1e-12)


def test_recovers_known_damping_and_stiffness():
    """tau = D e' + K e from exciting synthetic errors: RLS finds D and K."""
    for d_true, k_true, phase in ((5.0, 150.0, 0.0), (1.0, 300.0, 3.0)):
        s = (0.0, 0.0, 1e-8, 0.0, 1e-8)
        for k in range(3000):
            t = k * 1e-3
            e = 0.01 * np.sin(2 * np.pi * 1.3 * t + phase)
            e_dot = 0.01 * 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * t + phase)
            s = rls_update(*s, e_dot, e, d_true * e_dot + k_true * e, 0.999, 1e-8, 0.0, 0.0)
        np.testing.assert_allclose(s[:2], [d_true, k_true], rtol=1e-4)


def test_no_excitation_falls_back_to_prior_without_windup():
    s = (3.0, 100.0, 1e-3, 0.0, 1e-3)
    for _ in range(5000):
        s = rls_update(*s, 0.0, 0.0, 0.0, 0.99, 1e-3, 0.0, 0.0)
    assert np.all(np.abs(s[:2]) < 1e-6 * 100)
    np.testing.assert_allclose([s[2], s[4]], [1e-3, 1e-3], rtol=1e-9)
