"""The extended state observer (Eqs. 23-29, sign corrected; current discrete form): the compiled
block the loop runs, called from Python."""

import numpy as np
import pytest

from mjexo.control.eso import eso_gains, eso_update

H = 1e-3


@pytest.mark.parametrize("omega", [50.0, 172.0, 420.0])
def test_discrete_poles_are_the_image_of_minus_omega(omega):
    l1, l2, l3 = eso_gains(omega, H)
    L = np.array([[l1], [l2], [l3]])
    phi = np.array([[1, H, H * H / 2], [0, 1, H], [0, 0, 1]])
    err = (np.eye(3) - L @ np.array([[1.0, 0, 0]])) @ phi
    np.testing.assert_allclose(np.poly(err), np.poly([np.exp(-omega * H)] * 3), atol=1e-12)


def test_block_is_the_predictor_corrector_of_the_gains():
    """One update by hand: predict with the ZOH chain of integrators, correct with the innovation."""
    l1, l2, l3 = (float(g) for g in eso_gains(172.0, H))
    z1, z2, z3, theta, a = 0.1, -0.3, 2.0, 0.1004, 0.7
    p1 = z1 + H * z2 + 0.5 * H * H * (z3 + a)
    p2 = z2 + H * (z3 + a)
    want = (p1 + l1 * (theta - p1), p2 + l2 * (theta - p1), z3 + l3 * (theta - p1))
    assert eso_update(z1, z2, z3, theta, a, l1, l2, l3, H) == want


@pytest.mark.parametrize("omega, f", [(172.0, 3.0 / 0.7), (420.0, 3.0 / 0.12)])
def test_converges_to_constant_torque_at_designed_rate(omega, f):
    """theta'' = f with constant f: z3 -> f with error (k^2 terms) * beta^k, beta = exp(-w h)."""
    l1, l2, l3 = (float(g) for g in eso_gains(omega, H))
    z = (0.0, 0.0, 0.0)
    n = 400
    err = np.empty(n)
    for k in range(1, n + 1):
        z = eso_update(*z, 0.5 * f * (k * H) ** 2, 0.0, l1, l2, l3, H)
        err[k - 1] = f - z[2]
    t_settle = int(np.ceil(12.0 / omega / H))
    assert np.all(np.abs(err[t_settle:]) < 1e-3 * f), "not converged by 12/w"
    # late-time decay rate of |e3|: slope of log|e| against t tends to -w
    k1, k2 = int(8 / omega / H), int(16 / omega / H)
    rate = np.log(abs(err[k2]) / abs(err[k1])) / ((k2 - k1) * H)
    polynomial = np.log((k2 / k1) ** 2) / ((k2 - k1) * H)  # the k^2 factor of a triple pole
    assert rate - polynomial == pytest.approx(-omega, rel=0.05)
