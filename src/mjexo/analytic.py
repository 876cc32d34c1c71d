"""The paper's 2-DOF dynamics (Eqs. 2-4), corrected, as a reference for the MuJoCo model.

Corrections (docs/fidelity.md): Eq. 2's off-diagonal term carries no factor 2; Eq. 3's Coriolis
matrix uses Lc2 (not L2) and no factor 2. Angles are measured from the horizontal.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class TwoLinkParams:
    """Table 2 of the paper. I1, I2 act as centre-of-mass inertias (see docs/fidelity.md)."""

    m1: float = 2.25      # kg
    m2: float = 1.47      # kg
    l1: float = 0.34      # m
    l2: float = 0.25      # m
    lc1: float = 0.17     # m
    lc2: float = 0.125    # m
    i1: float = 0.2505    # kg m^2
    i2: float = 0.0925    # kg m^2
    g: float = 9.81       # m/s^2


def mass_matrix(p: TwoLinkParams, q: np.ndarray) -> np.ndarray:
    """Corrected Eq. 2. q (n, 2) -> (n, 2, 2)."""
    c2 = np.cos(q[:, 1])
    m11 = p.i1 + p.i2 + p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2 + 2 * p.l1 * p.lc2 * c2)
    m12 = p.i2 + p.m2 * (p.lc2**2 + p.l1 * p.lc2 * c2)
    m22 = np.full_like(c2, p.i2 + p.m2 * p.lc2**2)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def coriolis_matrix(p: TwoLinkParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Corrected Eq. 3, h = m2 L1 Lc2 sin(theta2). q, qd (n, 2) -> (n, 2, 2)."""
    h = p.m2 * p.l1 * p.lc2 * np.sin(q[:, 1])
    zero = np.zeros_like(h)
    row1 = np.stack([-h * qd[:, 1], -h * (qd[:, 0] + qd[:, 1])], -1)
    row2 = np.stack([h * qd[:, 0], zero], -1)
    return np.stack([row1, row2], -2)


def gravity(p: TwoLinkParams, q: np.ndarray) -> np.ndarray:
    """Eq. 4 (= Eqs. 12-13). q (n, 2) -> (n, 2), Nm."""
    c1, c12 = np.cos(q[:, 0]), np.cos(q[:, 0] + q[:, 1])
    g1 = p.m1 * p.g * p.lc1 * c1 + p.m2 * p.g * (p.l1 * c1 + p.lc2 * c12)
    g2 = p.m2 * p.g * p.lc2 * c12
    return np.stack([g1, g2], -1)
