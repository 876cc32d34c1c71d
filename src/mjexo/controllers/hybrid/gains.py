"""The paper's gains carried to any arm, and the damping margins of the 1 kHz loop (Section 5.2).

`default_gains` scales the paper's GA_PD gains by each joint's effective inertia; `coupling_scale`
holds a strongly coupled arm to the paper's own damping margin; `delay_tolerant` scales a whole
design for a loop with delay (docs/claims.md, "A realisable device").
"""

from __future__ import annotations

import math

import numpy as np

from mjexo.controllers.spec import Controller
from mjexo.errors import ConfigError

PAPER_KP = (600.0, 570.0)   # Nm/rad, shoulder, elbow (Section 5.2, GA_PD)
PAPER_KD = (100.0, 70.0)    # Nm s/rad


def effective_inertia(mass_matrix: np.ndarray) -> np.ndarray:
    """1 / (M^-1)_jj: the inertia joint j moves against when the other joints are free, (..., ndof)."""
    return 1.0 / np.diagonal(np.linalg.inv(mass_matrix), axis1=-2, axis2=-1)


def default_gains(field: str, rest_mass_matrix: np.ndarray) -> np.ndarray:
    """The default Kp or Kd of an arm: the paper's, scaled by the joint's effective inertia.

    Joint 0 takes the paper's shoulder gains, every other joint the elbow's, each multiplied by
    m_j / m_j_paper, with m_j = 1 / (M^-1)_jj at the rest pose (`effective_inertia`). Kp
    proportional to m keeps w = sqrt(Kp/m), and Kd proportional to m keeps Kd / (2 sqrt(Kp m)) and
    the discrete stability margin Kd h / m of the 1 kHz loop: every joint gets the closed-loop
    bandwidth and damping of its counterpart in the paper. (Scaling by M_jj instead fails on
    realistic limbs: their strong inertial coupling makes m_j several times smaller than M_jj, and
    Kd h / m passes 2.) The paper's own arm, a ratio of 1 up to rounding, gets its gains exactly.
    """
    base = np.array(PAPER_KP if field == "kp" else PAPER_KD)
    idx = np.minimum(np.arange(len(rest_mass_matrix)), 1)
    return base[idx] * inertia_ratio(rest_mass_matrix) * coupling_scale(rest_mass_matrix)


PAPER_DAMPING = 2.0 * 0.7 * math.sqrt(200.0)  # HIPC's Di on the paper's arm, Nm s/rad


def damping_margin(rest_mass_matrix: np.ndarray, damping: np.ndarray, dt: float = 1e-3) -> float:
    """h * max eig(M^-1 D): the 1 kHz loop's margin for the joint damping D (Kd + Di); the
    semi-implicit Euler loop is unstable above 2, the paper's arm runs at 1.36."""
    m = np.asarray(rest_mass_matrix, dtype=float)
    return float(dt * np.max(np.linalg.eigvals(np.linalg.solve(m, np.diag(damping))).real))


def coupling_scale(rest_mass_matrix: np.ndarray) -> float:
    """A factor <= 1 on every default gain of an arm whose joints are strongly coupled.

    Scaling each joint's gains by its effective inertia keeps each joint's own margin Kd h / m_j
    at the paper's (1.25 at the elbow), but the coupled modes of light distal joints can have far
    less inertia: on a generated 1.90 m, 95 kg 3-DOF arm h max eig(M^-1 (Kd + Di)) is 2.18 > 2, the
    1 kHz loop is unstable and the wrist passes pi rad/s in 0.24 s. The factor brings that
    margin back to the paper's own (1.36); it is exactly 1 for the paper's arm.
    """
    m = np.asarray(rest_mass_matrix, dtype=float)
    idx = np.minimum(np.arange(len(m)), 1)
    ratio = inertia_ratio(m)
    damping = (np.array(PAPER_KD)[idx] + PAPER_DAMPING) * ratio
    from mjexo.analytic import TwoLinkParams, mass_matrix
    paper_m = mass_matrix(TwoLinkParams(), np.zeros((1, 2)))[0]
    paper = damping_margin(paper_m, np.array(PAPER_KD) + PAPER_DAMPING)
    mine = damping_margin(m, damping)
    return 1.0 if mine <= paper * (1 + 1e-9) else paper / mine


def inertia_ratio(rest_mass_matrix: np.ndarray) -> np.ndarray:
    """m_j / m_j_paper per joint (joint 0 against the paper's shoulder, the others against its
    elbow), m = `effective_inertia` at the rest pose; exactly 1 for the paper's own arm."""
    from mjexo.analytic import TwoLinkParams, mass_matrix

    paper = effective_inertia(mass_matrix(TwoLinkParams(), np.zeros((1, 2)))[0])
    m = effective_inertia(np.asarray(rest_mass_matrix, dtype=float))
    ratio = m / paper[np.minimum(np.arange(len(m)), 1)]
    return np.where(np.abs(ratio - 1.0) < 1e-12, 1.0, ratio)


def delay_limit(delay_ticks: int) -> float:
    """The largest a = h D / m at which the delayed damping loop x[k+1] = x[k] - a x[k-d] is stable:
    2 sin(pi / (2 (2d + 1))), i.e. 2 without delay, 1 with one tick, 0.618 with two (the roots of
    z^(d+1) - z^d + a leave the unit circle there)."""
    if isinstance(delay_ticks, bool) or not isinstance(delay_ticks, int) or delay_ticks < 0:
        raise ConfigError(f"delay_ticks must be a non-negative integer, got {delay_ticks!r}")
    return 2.0 * math.sin(math.pi / (2 * (2 * delay_ticks + 1)))


def delay_tolerant(controller: Controller, rest_mass_matrix: np.ndarray, delay_ticks: int,
                   margin: float = 0.5, dt: float = 1e-3) -> Controller:
    """The config scaled for a loop with `delay_ticks` ticks of delay (sensor plus actuator): the rule
    of docs/claims.md ("A realisable device").

    The damping that acts at once on the arm must keep the 1 kHz loop's margin
    a = h max eig(M^-1 D) (`damping_margin`) below `margin` x `delay_limit(d)`. For HAIPC and HIPC
    that is D = Kd + Di (series: 1.36 on the paper's arm); HIPC_SW applies Kd (admittance phase) and
    Di (impedance phase) in turn, so each is held to the limit alone. Every bandwidth of a part is
    scaled by its one factor s = min(1, margin delay_limit(d) / a): Kd or Di by s, Kp or Ki by s^2
    (the same damping ratios, bandwidths s times lower); the observer keeps 6 w_c, so it is s times
    slower with the PD (an explicit observer_bandwidth_rad_s is scaled by s). s = 1 where the margin
    holds already. `controller`: one of the paper's three (mjexo.controllers.Controller).
    """
    config = controller.config
    m = np.asarray(rest_mass_matrix, dtype=float)
    kp, kd = config.per_joint("kp", m), config.per_joint("kd", m)
    di = config.impedance_damping * config.impedance_scale(m)
    limit = margin * delay_limit(delay_ticks)
    if controller.name == "hipcsw":
        s_pd = min(1.0, limit / damping_margin(m, kd, dt))
        s_imp = min(1.0, limit / damping_margin(m, di, dt))
    else:
        s_pd = s_imp = min(1.0, limit / damping_margin(m, kd + di, dt))
    w = config.observer_bandwidth_rad_s
    return controller.replace(
        kp=tuple(float(v) for v in kp * s_pd * s_pd), kd=tuple(float(v) for v in kd * s_pd),
        impedance_stiffness=config.impedance_stiffness * s_imp * s_imp,
        observer_bandwidth_rad_s=None if w is None else tuple(float(v) * s_pd for v in w))
