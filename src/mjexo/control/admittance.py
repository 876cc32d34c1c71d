"""Admittance filter, Eq. 14: the desired trajectory theta_d from the reference and the estimate.

    Ma theta_d'' + Da theta_d' + Ka (theta_d - theta_r) = tau_hat_ext

Per joint this is a second-order filter: theta_d follows theta_r with natural frequency
sqrt(Ka/Ma) (3.16 rad/s with the paper's Ma = 1, Ka = 10, critically damped by Da = 2 sqrt(Ma Ka)),
and a constant estimated torque shifts it by tau_hat / Ka. It is discretized exactly for inputs
held over each 1 ms step (zero-order hold), so the 1 kHz filter has the continuous filter's response
at the sample instants. `zoh_step` (compiled) discretizes at packing and when an agent changes
the filter; `admittance_update` is the compiled block.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def zoh_step(ma, da, ka, dt):
    """Exact ZOH of x' = [[0, 1], [-Ka/Ma, -Da/Ma]] x + [0, 1/Ma] w over one step dt, compiled (an
    action port changes Ma, Da, Ka inside the loop): the exponential of the augmented 3 x 3 matrix
    [[A, B], [0, 0]] dt by its Taylor series after scaling by 2^-s to a norm below 1/2, then s
    squarings (30 terms: the truncation is below 1e-20 of the norm). Returns (phi00, phi01, phi10,
    phi11, gamma0, gamma1): x+ = Phi x + Gamma w with w = Ka theta_r + tau_hat."""
    a = np.zeros((3, 3))
    a[0, 1], a[1, 0], a[1, 1], a[1, 2] = dt, -ka / ma * dt, -da / ma * dt, dt / ma
    norm = max(abs(a[0, 1]), abs(a[1, 0]) + abs(a[1, 1]) + abs(a[1, 2]))
    squarings = 0
    while norm > 0.5:
        norm *= 0.5
        squarings += 1
    a *= 0.5 ** squarings
    e, term = np.eye(3), np.eye(3)
    for n in range(1, 30):
        term = term @ a / n
        e += term
    for _ in range(squarings):
        e = e @ e
    return e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2]


ZOH = ("phi00", "phi01", "phi10", "phi11", "gamma0", "gamma1")
"""The transition's names, in `zoh_step`'s order."""


def zoh_transition(ma, da, ka, dt: float) -> dict[str, np.ndarray]:
    """`zoh_step` over arrays: name (ZOH) -> an array shaped like the (broadcast) inputs."""
    ma, da, ka = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ma, da, ka)))
    out = np.empty(ma.shape + (len(ZOH),))
    for idx in np.ndindex(ma.shape):
        out[idx] = zoh_step(float(ma[idx]), float(da[idx]), float(ka[idx]), float(dt))
    return {name: out[..., c].copy() for c, name in enumerate(ZOH)}


@numba.njit(cache=True, nogil=True, inline="always")
def admittance_update(position, velocity, theta_r, tau_hat, phi00, phi01, phi10, phi11, gamma0, gamma1, ka):
    """Advance Eq. 14 of one joint by one step with theta_r and tau_hat held over it.

    Returns the new (theta_d, theta_d') in rad, rad/s.
    """
    w = ka * theta_r + tau_hat
    return (phi00 * position + phi01 * velocity + gamma0 * w,
            phi10 * position + phi11 * velocity + gamma1 * w)
