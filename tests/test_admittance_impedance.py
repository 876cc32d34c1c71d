"""The admittance filter (Eq. 14), the impedance laws (Eqs. 32-34) and the Section 4.4 monitor:
the compiled blocks, called from Python."""

import numpy as np
import pytest

from mjexo.control.admittance import admittance_update, zoh_transition
from mjexo.control.impedance import (NO_IMPEDANCE, STABLE, UNSTABLE, adaptive_impedance_update, impedance_torque,
                                      stability_state)
from mjexo.control.pd import pd_torque

H = 1e-3


def _disc(ma, da, ka):
    d = zoh_transition(ma, da, ka, H)
    return (float(d["phi00"]), float(d["phi01"]), float(d["phi10"]), float(d["phi11"]),
            float(d["gamma0"]), float(d["gamma1"]), float(ka))


def test_step_response_is_the_critically_damped_solution():
    """Ma=1, Ka=10, Da=2 sqrt(10): theta_d(t) = r (1 - (1 + w t) e^{-w t}), w = sqrt(10); ZOH is exact."""
    w = np.sqrt(10.0)
    disc = _disc(1.0, 2 * w, 10.0)
    for r in (0.55, 0.75):
        x = (0.0, 0.0)
        for k in range(1, 3001):
            x = admittance_update(*x, r, 0.0, *disc)
            t = k * H
            assert x[0] == pytest.approx(r * (1 - (1 + w * t) * np.exp(-w * t)), abs=1e-12)


def test_constant_torque_shifts_by_tau_over_ka():
    disc = _disc(1.0, 2 * np.sqrt(10), 10.0)
    for r, tau in ((0.5, 3.0), (0.7, 2.25)):
        x = (0.0, 0.0)
        for _ in range(20000):
            x = admittance_update(*x, r, tau, *disc)
        assert x[0] == pytest.approx(r + tau / 10.0, abs=1e-9)


def test_impedance_and_pd_torques():
    assert impedance_torque(0.01, 0.1, 20.0, 200.0) == pytest.approx(20 * 0.1 + 200 * 0.01)
    assert pd_torque(0.01, 0.1, 600.0, 100.0) == pytest.approx(600 * 0.01 + 100 * 0.1)


def test_adaptive_estimates_respect_bounds_and_rate():
    d, k, b11, b12, b22 = 0.0, 0.0, 1e-8, 0.0, 1e-8
    ks, ds = [], []
    for _ in range(500):  # tau = 3 Nm with 1 mrad error: unbounded K would be 3000 Nm/rad
        d, k, b11, b12, b22 = adaptive_impedance_update(d, k, b11, b12, b22, 1e-3, 0.0, 3.0, 0.999, 1e-8,
                                                        20.0, 200.0, 200.0, 2000.0, H)
        ks.append(k)
        ds.append(d)
    ks = np.array(ks)
    assert ks.max() == pytest.approx(200.0)
    assert np.all(np.diff(ks) <= 2000.0 * H + 1e-12)
    assert all(0.0 <= v <= 20.0 for v in ds)


def test_stability_condition():
    """Section 4.4 (Kronander-Billard) per joint, with the impedance inertia Mi."""
    assert stability_state(200.0, 0.0, 20.0, 0.0, 0.0) == STABLE         # constant positive impedance
    assert stability_state(100.0, -50.0, 5.0, 0.0, 0.0) == STABLE        # decreasing stiffness
    assert stability_state(0.0, 0.0, 0.0, 0.0, 0.0) == NO_IMPEDANCE      # HAIPC's passive mode
    assert stability_state(50.0, 1000.0, 0.0, 0.0, 0.0) == NO_IMPEDANCE  # no damping to assess it with
    assert stability_state(0.0, 0.0, 8.0, 0.0, 0.0) == STABLE            # a constant pure damper
    # Mi = 0 (the paper's): K rising is allowed while D' < 2K; with Mi > 0 the admissible alpha
    # is bounded by D / Mi, so the same rise can violate it
    assert stability_state(10.0, 500.0, 5.0, 0.0, 0.0) == STABLE
    assert stability_state(10.0, 500.0, 5.0, 0.0, 1.0) == UNSTABLE       # 500 + 5 (0 - 20) > 0
    assert stability_state(1.0, 500.0, 5.0, 100.0, 0.0) == UNSTABLE      # D' - 2K = 98 > 0


def test_compiled_zoh_equals_the_matrix_exponential():
    """zoh_step (compiled, used at packing and by the admittance action port) against scipy's expm
    of the augmented matrix: 1e-13 relative at the loop's 1 ms over the port's ranges and beyond."""
    import scipy.linalg

    from mjexo.control.admittance import zoh_step
    rng = np.random.default_rng(5)
    for _ in range(500):
        ma, da, ka = rng.uniform(0.05, 5.0), rng.uniform(0.0, 60.0), rng.uniform(0.0, 80.0)
        aug = np.zeros((3, 3))
        aug[0, 1], aug[1, 0], aug[1, 1], aug[1, 2] = 1.0, -ka / ma, -da / ma, 1.0 / ma
        e = scipy.linalg.expm(aug * 1e-3)
        want = [e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2]]
        np.testing.assert_allclose(zoh_step(ma, da, ka, 1e-3), want, rtol=1e-13, atol=1e-300)
