"""Recursive least squares with exponential forgetting and regularization, Eqs. 35-39.

The paper's Eqs. 37-39 are garbled (the gain J(t) mixes a matrix and a vector; the momentum term
carries beta where its inverse belongs). Eq. 39,

    beta(t) = p beta(t-1) + phi phi^T + q (1 - p) I,

is an exponential-forgetting recursion of the information matrix, regularized so that with no
excitation beta -> q I (no covariance wind-up). mjexo uses the update anchored to a prior sigma0,

    sigma(t) = sigma(t-1) + beta(t)^-1 [ phi (y - phi^T sigma(t-1)) + q (1 - p) (sigma0 - sigma(t-1)) ],

which is exactly the recursive minimizer of

    J_t(sigma) = sum_s p^(t-s) [ (y_s - phi_s^T sigma)^2 + q (1-p) |sigma - sigma0|^2 ]
                 + p^t (sigma - sigma_init)^T beta(0) (sigma - sigma_init)

(tests/test_rls.py checks it against the batch minimizer). With sigma0 = 0 the estimates fall back
to zero when the interaction stops, the behaviour of the paper's Figures 10 and 16.

Per joint the parameter vector is 2-long; the symmetric 2x2 information matrix is kept as its
three entries b11, b12, b22, and its inverse in closed form.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, nogil=True, inline="always")
def rls_update(s1, s2, b11, b12, b22, phi1, phi2, target, forgetting, regularization, prior1, prior2):
    """One anchored RLS update of one joint (Eq. 39 and the corrected Eq. 37).

    Args:
      s1, s2: sigma(t-1); b11, b12, b22: beta(t-1).
      phi1, phi2: the regressor phi(t); target: the measured output y(t).
      forgetting: p in (0, 1); regularization: q > 0; prior1, prior2: sigma0.

    Returns:
      (s1, s2, b11, b12, b22) at t.
    """
    reg = regularization * (1.0 - forgetting)
    b11 = forgetting * b11 + phi1 * phi1 + reg
    b12 = forgetting * b12 + phi1 * phi2
    b22 = forgetting * b22 + phi2 * phi2 + reg
    residual = target - (phi1 * s1 + phi2 * s2)
    g1 = phi1 * residual + reg * (prior1 - s1)
    g2 = phi2 * residual + reg * (prior2 - s2)
    det = b11 * b22 - b12 * b12
    return s1 + (b22 * g1 - b12 * g2) / det, s2 + (b11 * g2 - b12 * g1) / det, b11, b12, b22
