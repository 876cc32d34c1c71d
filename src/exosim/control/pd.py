"""PD position control with gravity compensation, Eq. 11 (with Eqs. 12-13, 16-18).

    tau_pd = Kp (theta_d - theta) + Kd (theta_d' - theta') + tau_G(theta)

Eqs. 16-18 write `Kd d/dt(theta_d' - theta')`; the derivative is a typo (docs/fidelity.md).
The gravity term tau_G is handed in by the loop from the loaded model (Eqs. 12-13 for the paper's
arm), so another arm needs no change here.
"""

from __future__ import annotations

import numpy as np


def pd_torque(error: np.ndarray, error_rate: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """Kp e + Kd e' (Eq. 11 without its gravity term).

    Args:
      error: (nbatch, ndof) theta_d - theta, rad.
      error_rate: (nbatch, ndof) theta_d' - theta', rad/s.
      kp: (nbatch, ndof) Nm/rad.  kd: (nbatch, ndof) Nm s/rad.

    Returns:
      (nbatch, ndof) Nm.
    """
    return kp * error + kd * error_rate


def pd_gravity_torque(error, error_rate, kp, kd, gravity) -> np.ndarray:
    """Eq. 11: PD torque plus the gravity compensator tau_G(theta), (nbatch, ndof) Nm."""
    return pd_torque(error, error_rate, kp, kd) + gravity
