"""Extended state observer per joint, Eqs. 20-29 with the sign corrected.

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
coupling terms M_ij (realistic limbs more than the paper's Table 2 arm). exosim also offers the
"coupled" observer (ControllerConfig.observer_model): the same three-state ESO per joint, fed with
the joint accelerations the torques produce, b0 u = M(theta)^-1 u, and scaled back with the whole
matrix, tau_hat = M(theta) z3. Its z3 then estimates M^-1 (tau_ext - C theta'), so tau_hat
estimates the human torque up to the Coriolis torque.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np


class ESOState(NamedTuple):
    """z1 (rad), z2 (rad/s), z3 (rad/s^2), each (nbatch, ndof)."""

    z1: np.ndarray
    z2: np.ndarray
    z3: np.ndarray


@dataclasses.dataclass(frozen=True)
class ESOGains:
    """Current-form gains for observer bandwidth w (rad/s) at step h (s), each (nbatch, ndof).

    With beta = exp(-w h): l1 = 1 - beta^3, l2 = 3 (1 - beta)^2 (1 + beta) / (2 h),
    l3 = (1 - beta)^3 / h^2 (Miklosovic et al. 2006); as h -> 0 they tend to the continuous
    3w h, 3w^2 h, w^3 h times the step.
    """

    l1: np.ndarray
    l2: np.ndarray
    l3: np.ndarray
    dt: float

    @classmethod
    def from_bandwidth(cls, bandwidth, dt: float) -> "ESOGains":
        w = np.asarray(bandwidth, dtype=float)
        beta = np.exp(-w * dt)
        return cls(l1=1.0 - beta**3, l2=1.5 * (1.0 - beta) ** 2 * (1.0 + beta) / dt,
                   l3=(1.0 - beta) ** 3 / dt**2, dt=dt)


def eso_step(state: ESOState, theta: np.ndarray, accel_input: np.ndarray, gains: ESOGains) -> ESOState:
    """One current-form ESO update.

    Args:
      state: the estimates at the previous tick.
      theta: (nbatch, ndof) the angle measured now, rad.
      accel_input: (nbatch, ndof) b0 u applied over the last step, rad/s^2 (u without gravity
        compensation, divided by M_ii).
      gains: the observer gains.

    Returns:
      The estimates at this tick.
    """
    h = gains.dt
    z1, z2, z3 = state
    acc = z3 + accel_input
    p1 = z1 + h * z2 + (0.5 * h * h) * acc
    p2 = z2 + h * acc
    innovation = theta - p1
    return ESOState(p1 + gains.l1 * innovation, p2 + gains.l2 * innovation, z3 + gains.l3 * innovation)


def coupled_accel_input(u: np.ndarray, mass_matrix: np.ndarray) -> np.ndarray:
    """b0 u = M^-1 u for the coupled observer: u (nbatch, ndof), M (nbatch, ndof, ndof)."""
    return np.linalg.solve(mass_matrix, u[..., None])[..., 0]


def coupled_torque_estimate(z3: np.ndarray, mass_matrix: np.ndarray) -> np.ndarray:
    """tau_hat = M z3 for the coupled observer, (nbatch, ndof) Nm."""
    return (mass_matrix @ z3[..., None])[..., 0]


class ExtendedStateObserver:
    """Stateful shell around `eso_step`; `torque_estimate` gives tau_hat = M_ii z3 in Nm."""

    def __init__(self, bandwidth, dt: float):
        self.gains = ESOGains.from_bandwidth(bandwidth, dt)
        zero = np.zeros_like(self.gains.l1)
        self.state = ESOState(zero, zero.copy(), zero.copy())

    def reset(self, theta: np.ndarray, theta_dot: np.ndarray) -> None:
        """Start at the measured state with no disturbance estimate."""
        self.state = ESOState(np.array(theta, dtype=float), np.array(theta_dot, dtype=float),
                              np.zeros_like(self.gains.l1))

    def step(self, theta: np.ndarray, accel_input: np.ndarray) -> ESOState:
        self.state = eso_step(self.state, theta, accel_input, self.gains)
        return self.state

    @staticmethod
    def torque_estimate(state: ESOState, mass_diagonal: np.ndarray) -> np.ndarray:
        """tau_hat = M_ii z3, (nbatch, ndof) Nm."""
        return mass_diagonal * state.z3
