"""Extended state observer per joint, Eqs. 20-29 with the sign corrected: compiled blocks.

Each joint is modelled as theta'' = f + b0 u (Eq. 20), with u the motor torque without the gravity
compensator (Section 4.2), b0 = 1/M_ii(theta) and f the lumped disturbance (the human torque over
M_ii, plus coupling and model error). The observer states z1, z2, z3 estimate theta, theta', f.

Eqs. 26-28 feed back (z1 - theta) with positive gains, which is unstable; the standard linear ESO
feeds back e = theta - z1 with gains 3w, 3w^2, w^3 (Gao, ACC 2003), all observer poles at -w.
At 1 kHz it is implemented in the "current" discrete form of Miklosovic, Radke & Gao (ACC 2006):
a predictor with the zero-order-hold model of the chain of integrators, then a correction with the
newest measurement, the gains placing all three discrete poles at beta = exp(-w h), the image of -w.

The interaction torque estimate is tau_hat = M_ii(theta) z3, in Nm.

The per-joint form treats 1/M_ii as the joint's input gain, but the true direct gain is
(M^-1)_ii = 1/(M_ii - coupling), larger for arms whose distal links are light against the
coupling terms M_ij (realistic limbs more than the paper's Table 2 arm). mjexo also offers the
"coupled" observer (ControllerConfig.observer_model): the same three-state ESO per joint, fed with
the joint accelerations the torques produce, b0 u = M(theta)^-1 u, and scaled back with the whole
matrix, tau_hat = M(theta) z3. Its z3 then estimates M^-1 (tau_ext - C theta'), so tau_hat
estimates the human torque up to the Coriolis torque.

`eso_gains` runs once when an episode is packed; `eso_update` is the compiled block the loop calls
per joint and tick (and tests call from Python).
"""

from __future__ import annotations

import numba
import numpy as np


def eso_gains(bandwidth, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Current-form gains (l1, l2, l3) for observer bandwidth w (rad/s) at step h (s).

    With beta = exp(-w h): l1 = 1 - beta^3, l2 = 3 (1 - beta)^2 (1 + beta) / (2 h),
    l3 = (1 - beta)^3 / h^2 (Miklosovic et al. 2006); as h -> 0 they tend to the continuous
    3w h, 3w^2 h, w^3 h times the step. Shapes follow `bandwidth`.
    """
    w = np.asarray(bandwidth, dtype=float)
    beta = np.exp(-w * dt)
    return 1.0 - beta**3, 1.5 * (1.0 - beta) ** 2 * (1.0 + beta) / dt, (1.0 - beta) ** 3 / dt**2


@numba.njit(cache=True, nogil=True, inline="always")
def eso_update(z1, z2, z3, theta, accel_input, l1, l2, l3, dt):
    """One current-form ESO update of one joint.

    Args:
      z1, z2, z3: the estimates at the previous tick (rad, rad/s, rad/s^2).
      theta: the angle measured now, rad.
      accel_input: b0 u applied over the last step, rad/s^2 (u without gravity compensation,
        divided by M_ii, or the row of M^-1 u for the coupled observer).
      l1, l2, l3: the gains (`eso_gains`); dt: the step, s.

    Returns:
      (z1, z2, z3) at this tick.
    """
    acc = z3 + accel_input
    p1 = z1 + dt * z2 + (0.5 * dt * dt) * acc
    p2 = z2 + dt * acc
    innovation = theta - p1
    return p1 + l1 * innovation, p2 + l2 * innovation, z3 + l3 * innovation
