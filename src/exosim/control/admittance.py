"""Admittance filter, Eq. 14: the desired trajectory theta_d from the reference and the estimate.

    Ma theta_d'' + Da theta_d' + Ka (theta_d - theta_r) = tau_hat_ext

Per joint this is a second-order filter: theta_d follows theta_r with natural frequency
sqrt(Ka/Ma) (3.16 rad/s with the paper's Ma = 1, Ka = 10, critically damped by Da = 2 sqrt(Ma Ka)),
and a constant estimated torque shifts it by tau_hat / Ka. It is discretized exactly for inputs
held over each 1 ms step (zero-order hold), so the 1 kHz filter has the continuous filter's response
at the sample instants.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import scipy.linalg


class AdmittanceState(NamedTuple):
    """theta_d and theta_d', each (nbatch, ndof)."""

    position: np.ndarray
    velocity: np.ndarray


@dataclasses.dataclass(frozen=True)
class AdmittanceDiscretization:
    """Zero-order-hold transition of Eq. 14 over one step: x+ = Phi x + Gamma w, w = Ka theta_r + tau.

    Each field is (nbatch, ndof).
    """

    phi00: np.ndarray
    phi01: np.ndarray
    phi10: np.ndarray
    phi11: np.ndarray
    gamma0: np.ndarray
    gamma1: np.ndarray
    ka: np.ndarray

    @classmethod
    def build(cls, ma: np.ndarray, da: np.ndarray, ka: np.ndarray, dt: float) -> "AdmittanceDiscretization":
        """Exact ZOH of x' = [[0, 1], [-Ka/Ma, -Da/Ma]] x + [0, 1/Ma] w for each (episode, joint)."""
        ma, da, ka = (np.asarray(v, dtype=float) for v in (ma, da, ka))
        shape = ma.shape
        aug = np.zeros(shape + (3, 3))
        aug[..., 0, 1] = 1.0
        aug[..., 1, 0] = -ka / ma
        aug[..., 1, 1] = -da / ma
        aug[..., 1, 2] = 1.0 / ma
        e = scipy.linalg.expm(aug.reshape(-1, 3, 3) * dt).reshape(shape + (3, 3))
        return cls(phi00=e[..., 0, 0].copy(), phi01=e[..., 0, 1].copy(), phi10=e[..., 1, 0].copy(),
                   phi11=e[..., 1, 1].copy(), gamma0=e[..., 0, 2].copy(), gamma1=e[..., 1, 2].copy(),
                   ka=ka.copy())


def admittance_step(state: AdmittanceState, theta_r: np.ndarray, tau_hat: np.ndarray,
                    disc: AdmittanceDiscretization) -> AdmittanceState:
    """Advance Eq. 14 by one step with theta_r and tau_hat held over it. Arrays (nbatch, ndof)."""
    w = disc.ka * theta_r + tau_hat
    x, v = state
    return AdmittanceState(disc.phi00 * x + disc.phi01 * v + disc.gamma0 * w,
                           disc.phi10 * x + disc.phi11 * v + disc.gamma1 * w)


class Admittance:
    """Stateful shell around `admittance_step`: owns theta_d, theta_d' as float64 arrays."""

    def __init__(self, ma, da, ka, dt: float):
        self.disc = AdmittanceDiscretization.build(ma, da, ka, dt)
        self.state = AdmittanceState(np.zeros_like(self.disc.ka), np.zeros_like(self.disc.ka))

    def reset(self, position: np.ndarray, velocity: np.ndarray) -> None:
        """Start theta_d, theta_d' at the given values, (nbatch, ndof)."""
        self.state = AdmittanceState(np.array(position, dtype=float), np.array(velocity, dtype=float))

    def step(self, theta_r: np.ndarray, tau_hat: np.ndarray) -> AdmittanceState:
        self.state = admittance_step(self.state, theta_r, tau_hat, self.disc)
        return self.state
