"""Admittance filter, Eq. 14: the desired trajectory theta_d from the reference and the estimate.

    Ma theta_d'' + Da theta_d' + Ka (theta_d - theta_r) = tau_hat_ext

Per joint this is a second-order filter: theta_d follows theta_r with natural frequency
sqrt(Ka/Ma) (3.16 rad/s with the paper's Ma = 1, Ka = 10, critically damped by Da = 2 sqrt(Ma Ka)),
and a constant estimated torque shifts it by tau_hat / Ka. It is discretized exactly for inputs
held over each 1 ms step (zero-order hold), so the 1 kHz filter has the continuous filter's response
at the sample instants. `zoh_transition` runs once per episode; `admittance_update` is the
compiled block.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.linalg


def zoh_transition(ma, da, ka, dt: float) -> dict[str, np.ndarray]:
    """Exact ZOH of x' = [[0, 1], [-Ka/Ma, -Da/Ma]] x + [0, 1/Ma] w over one step.

    x+ = Phi x + Gamma w with w = Ka theta_r + tau_hat. Returns phi00, phi01, phi10, phi11,
    gamma0, gamma1, each shaped like the (broadcast) inputs.
    """
    ma, da, ka = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ma, da, ka)))
    shape = ma.shape
    aug = np.zeros(shape + (3, 3))
    aug[..., 0, 1] = 1.0
    aug[..., 1, 0] = -ka / ma
    aug[..., 1, 1] = -da / ma
    aug[..., 1, 2] = 1.0 / ma
    e = scipy.linalg.expm(aug.reshape(-1, 3, 3) * dt).reshape(shape + (3, 3))
    return {"phi00": e[..., 0, 0].copy(), "phi01": e[..., 0, 1].copy(), "phi10": e[..., 1, 0].copy(),
            "phi11": e[..., 1, 1].copy(), "gamma0": e[..., 0, 2].copy(), "gamma1": e[..., 1, 2].copy()}


@numba.njit(cache=True, nogil=True, inline="always")
def admittance_update(position, velocity, theta_r, tau_hat, phi00, phi01, phi10, phi11, gamma0, gamma1, ka):
    """Advance Eq. 14 of one joint by one step with theta_r and tau_hat held over it.

    Returns the new (theta_d, theta_d') in rad, rad/s.
    """
    w = ka * theta_r + tau_hat
    return (phi00 * position + phi01 * velocity + gamma0 * w,
            phi10 * position + phi11 * velocity + gamma1 * w)
