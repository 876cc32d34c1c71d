"""PD position control with gravity compensation, Eq. 11 (with Eqs. 12-13, 16-18).

    tau_pd = Kp (theta_d - theta) + Kd (theta_d' - theta') + tau_G(theta)

Eqs. 16-18 write `Kd d/dt(theta_d' - theta')`; the derivative is a typo (docs/fidelity.md).
The gravity term tau_G comes from MuJoCo through the loop (mjexo.terms), so another arm needs
no change here.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, nogil=True, inline="always")
def pd_torque(error, error_rate, kp, kd):
    """Kp e + Kd e' (Eq. 11 without its gravity term), Nm; e in rad, e' in rad/s."""
    return kp * error + kd * error_rate
