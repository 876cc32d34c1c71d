"""Recursive least squares with exponential forgetting and regularization, Eqs. 35-39.

The paper's Eqs. 37-39 are garbled (the gain J(t) mixes a matrix and a vector; the momentum term
carries beta where its inverse belongs). Eq. 39,

    beta(t) = p beta(t-1) + phi phi^T + q (1 - p) I,

is an exponential-forgetting recursion of the information matrix, regularized so that with no
excitation beta -> q I (no covariance wind-up). exosim uses the update anchored to a prior sigma0,

    sigma(t) = sigma(t-1) + beta(t)^-1 [ phi (y - phi^T sigma(t-1)) + q (1 - p) (sigma0 - sigma(t-1)) ],

which is exactly the recursive minimizer of

    J_t(sigma) = sum_s p^(t-s) [ (y_s - phi_s^T sigma)^2 + q (1-p) |sigma - sigma0|^2 ]
                 + p^t (sigma - sigma_init)^T beta(0) (sigma - sigma_init)

(tests/test_rls.py checks it against the batch minimizer). With sigma0 = 0 the estimates fall back
to zero when the interaction stops, the behaviour of the paper's Figures 10 and 16.

Per joint the parameter vector is 2-long; the symmetric 2x2 information matrix is kept as its
three entries, and its inverse in closed form, so everything is whole-array arithmetic.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np


class RLSState(NamedTuple):
    """sigma (nbatch, ndof, 2) and the information matrix entries b11, b12, b22 (nbatch, ndof)."""

    sigma: np.ndarray
    b11: np.ndarray
    b12: np.ndarray
    b22: np.ndarray


@dataclasses.dataclass(frozen=True)
class RLSParams:
    """Forgetting factor p (0 < p < 1) per step, regularization q > 0, prior sigma0 (..., 2).

    All fields broadcast against (nbatch, ndof).
    """

    forgetting: np.ndarray
    regularization: np.ndarray
    prior: np.ndarray


def rls_init(sigma_init: np.ndarray, beta0: np.ndarray) -> RLSState:
    """sigma(0) = sigma_init (nbatch, ndof, 2), beta(0) = beta0 I (nbatch, ndof)."""
    beta0 = np.asarray(beta0, dtype=float)
    return RLSState(np.array(sigma_init, dtype=float), beta0.copy(), np.zeros_like(beta0), beta0.copy())


def rls_step(state: RLSState, phi1: np.ndarray, phi2: np.ndarray, target: np.ndarray,
             params: RLSParams) -> RLSState:
    """One anchored RLS update (Eq. 39 and the corrected Eq. 37).

    Args:
      state: sigma(t-1), beta(t-1).
      phi1, phi2: (nbatch, ndof) the regressor phi(t).
      target: (nbatch, ndof) the measured output y(t).
      params: p, q, sigma0.

    Returns:
      sigma(t), beta(t).
    """
    p, q = params.forgetting, params.regularization
    reg = q * (1.0 - p)
    b11 = p * state.b11 + phi1 * phi1 + reg
    b12 = p * state.b12 + phi1 * phi2
    b22 = p * state.b22 + phi2 * phi2 + reg
    s1, s2 = state.sigma[..., 0], state.sigma[..., 1]
    residual = target - (phi1 * s1 + phi2 * s2)
    g1 = phi1 * residual + reg * (params.prior[..., 0] - s1)
    g2 = phi2 * residual + reg * (params.prior[..., 1] - s2)
    det = b11 * b22 - b12 * b12
    sigma = np.stack([s1 + (b22 * g1 - b12 * g2) / det, s2 + (b11 * g2 - b12 * g1) / det], axis=-1)
    return RLSState(sigma, b11, b12, b22)


class RecursiveLeastSquares:
    """Stateful shell around `rls_step`."""

    def __init__(self, params: RLSParams, sigma_init: np.ndarray, beta0: np.ndarray):
        self.params = params
        self._init = (np.array(sigma_init, dtype=float), np.array(beta0, dtype=float))
        self.reset()

    def reset(self) -> None:
        self.state = rls_init(*self._init)

    def step(self, phi1, phi2, target) -> RLSState:
        self.state = rls_step(self.state, phi1, phi2, target, self.params)
        return self.state
