"""The three compared controllers, composed from the stack (Eq. 10, Figures 2 and 4).

All three share the admittance (Eq. 14), the GA-PD position controller with gravity compensation
(Eq. 11) and the ESO (Section 4.2); they differ only in the impedance part (Section 4.3):

  HAIPC    series, tau = tau_pd + tau_i - tau_hat, with D_hat, K_hat adapted by RLS   (Eq. 10)
  HIPC     series, the same with fixed Ki = 200, Di = 2 * 0.7 * sqrt(Ki)             (ref. [35])
  HIPC_SW  parallel, switched in time (ref. [15], Ott et al. ICRA 2010): with period delta and
           duty n, the first n*delta of each period applies the impedance law about the reference,
           tau = tau_G + Ki (theta_r - theta) + Di (theta_r' - theta') - tau_hat, and resets the
           admittance's virtual state to the measured state; the rest applies the admittance law,
           tau = tau_pd - tau_hat (PD tracking theta_d with gravity compensation).

One `HybridController` runs a whole batch, each episode with its own `ControllerConfig`: the kind
is a per-episode mask, so one batch may mix the three.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import NamedTuple, Sequence

import numpy as np

from exosim.control.admittance import AdmittanceDiscretization, AdmittanceState, admittance_step
from exosim.control.eso import ESOGains, ESOState, coupled_accel_input, coupled_torque_estimate, eso_step
from exosim.control.impedance import (AdaptiveImpedanceState, adaptive_impedance_step,
                                      impedance_torque, stability_condition)
from exosim.control.pd import pd_torque
from exosim.control.rls import RLSParams, rls_init
from exosim.errors import ConfigError


class ControllerKind(enum.Enum):
    HAIPC = "haipc"
    HIPC = "hipc"
    HIPC_SW = "hipcsw"

    @classmethod
    def parse(cls, name: str) -> "ControllerKind":
        for kind in cls:
            if kind.value == str(name).lower():
                return kind
        raise ConfigError(f"unknown controller '{name}' (choose from {', '.join(k.value for k in cls)})")


OBSERVER_MODELS = ("joint", "coupled")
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
    return base[idx] * inertia_ratio(rest_mass_matrix)


def inertia_ratio(rest_mass_matrix: np.ndarray) -> np.ndarray:
    """m_j / m_j_paper per joint (joint 0 against the paper's shoulder, the others against its
    elbow), m = `effective_inertia` at the rest pose; exactly 1 for the paper's own arm."""
    from exosim.analytic import TwoLinkParams, mass_matrix

    paper = effective_inertia(mass_matrix(TwoLinkParams(), np.zeros((1, 2)))[0])
    m = effective_inertia(np.asarray(rest_mass_matrix, dtype=float))
    ratio = m / paper[np.minimum(np.arange(len(m)), 1)]
    return np.where(np.abs(ratio - 1.0) < 1e-12, 1.0, ratio)


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """One episode's controller. Per-joint fields take one value per joint (or None for the default).

    Defaults are the paper's (Section 5.2) where it gives them, and exosim's documented choices
    (docs/fidelity.md) where it does not.
    """

    kind: ControllerKind = ControllerKind.HAIPC
    kp: tuple[float, ...] | None = None            # Nm/rad; None: `default_gains` (paper: 600, 570)
    kd: tuple[float, ...] | None = None            # Nm s/rad; None: `default_gains` (paper: 100, 70)
    admittance_mass: float = 1.0                   # Ma, kg m^2
    admittance_stiffness: float = 10.0             # Ka, Nm/rad
    admittance_damping: float | None = None        # Da, Nm s/rad; None: 2 sqrt(Ma Ka)
    impedance_stiffness: float = 200.0             # Ki (HIPC, HIPC_SW), Nm/rad
    impedance_damping_ratio: float = 0.7           # Di = 2 * ratio * sqrt(Ki), as the paper writes it
    observer_bandwidth_factor: float = 6.0         # w_obs = factor * w_c, w_c = sqrt(Kp / M_ii(q0))
    observer_model: str = "joint"                  # "joint": b0 = 1/M_ii, tau_hat = M_ii z3 (the paper's
                                                   # per-joint Eqs. 20-22); "coupled": b0 = M(theta)^-1,
                                                   # tau_hat = M(theta) z3 (module eso)
    rls_forgetting: float = 0.999                  # p per 1 ms step (memory ~ 1 s)
    rls_regularization: float = 1e-4               # q
    rls_beta0: float | None = None                 # beta(0) = beta0 I; None: q (see docs/fidelity.md)
    stiffness_max: float | None = None             # K_hat bound, Nm/rad; None: Ki
    damping_max: float | None = None               # D_hat bound, Nm s/rad; None: Di
    stiffness_rate_max: float = 2000.0             # |dK_hat/dt|, Nm/rad/s
    damping_rate_max: float = 200.0                # |dD_hat/dt|, Nm s/rad/s
    impedance_scaling: str = "inertia"             # "inertia": Ki, Di, the D_hat/K_hat bounds and rate
                                                   # limits scale per joint like `default_gains` (the
                                                   # paper's values on its own arm); "none": the same
                                                   # values at every joint of any arm
    switch_period_s: float = 0.010                 # HIPC_SW delta
    switch_duty: float = 0.5                       # HIPC_SW n: impedance share of each period

    @property
    def impedance_damping(self) -> float:
        return 2.0 * self.impedance_damping_ratio * math.sqrt(self.impedance_stiffness)

    def per_joint(self, field: str, rest_mass_matrix: np.ndarray) -> np.ndarray:
        """A per-joint gain (kp or kd) as a (ndof,) array, validated; None gives `default_gains`."""
        ndof = len(rest_mass_matrix)
        value = getattr(self, field)
        if value is None:
            return default_gains(field, rest_mass_matrix)
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if arr.shape != (ndof,):
            raise ConfigError(f"{field} must have {ndof} values (one per joint), got {arr.size}")
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ConfigError(f"{field} must be positive finite numbers, got {arr.tolist()}")
        return arr

    def validate(self) -> None:
        """Raise ConfigError naming the first bad scalar field."""
        positive = ["admittance_mass", "admittance_stiffness", "impedance_stiffness",
                    "impedance_damping_ratio", "observer_bandwidth_factor", "rls_regularization",
                    "stiffness_rate_max", "damping_rate_max", "switch_period_s"]
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive number, got {v!r}")
        for name in ["admittance_damping", "rls_beta0", "stiffness_max", "damping_max"]:
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive number, got {v!r}")
        if not 0 < self.rls_forgetting < 1:
            raise ConfigError(f"rls_forgetting must be in (0, 1), got {self.rls_forgetting!r}")
        if self.impedance_scaling not in ("inertia", "none"):
            raise ConfigError(f"impedance_scaling must be inertia or none, got {self.impedance_scaling!r}")
        if self.observer_model not in OBSERVER_MODELS:
            raise ConfigError(f"observer_model must be one of {', '.join(OBSERVER_MODELS)}, got {self.observer_model!r}")
        if not 0 <= self.switch_duty <= 1:
            raise ConfigError(f"switch_duty must be in [0, 1], got {self.switch_duty!r}")


class ControlOutput(NamedTuple):
    """What the controller computed at one tick; each (nbatch, ndof)."""

    tau: np.ndarray               # motor torque applied (after saturation), Nm
    tau_pd: np.ndarray            # Kp e + Kd e' (the PD part, without gravity), Nm
    tau_impedance: np.ndarray     # the impedance part, Nm
    tau_gravity: np.ndarray       # the gravity compensator tau_G, Nm
    tau_hat: np.ndarray           # ESO estimate of the human torque, Nm
    theta_d: np.ndarray           # desired angle used by the PD (admittance output), rad
    theta_d_dot: np.ndarray       # rad/s
    damping: np.ndarray           # impedance D in use, Nm s/rad
    stiffness: np.ndarray         # impedance K in use, Nm/rad
    switch_state: np.ndarray      # 1 in an HIPC_SW impedance phase, else 0
    saturated: np.ndarray         # bool: the command hit a torque limit
    stable: np.ndarray            # bool: Section 4.4 (Kronander-Billard) condition holds


class HybridController:
    """The batched controller stack for a list of per-episode configs.

    Args:
      configs: one ControllerConfig per episode (nbatch).
      rest_mass_matrix: (nbatch, ndof, ndof) M at each model's qpos0 (w_c, default gains).
      torque_limits: (nbatch, ndof, 2) lower/upper motor torque, Nm.
      dt: control period, s.
    """

    def __init__(self, configs: Sequence[ControllerConfig], rest_mass_matrix: np.ndarray,
                 torque_limits: np.ndarray, dt: float):
        nbatch, ndof = rest_mass_matrix.shape[:2]
        nominal_mass_diagonal = np.diagonal(rest_mass_matrix, axis1=1, axis2=2)
        if len(configs) != nbatch:
            raise ConfigError(f"{len(configs)} controller configs for a batch of {nbatch}")
        for c in configs:
            c.validate()
        self.dt = dt
        self.configs = tuple(configs)
        col = lambda f: np.array([[f(c)] * ndof for c in configs], dtype=float)  # noqa: E731
        gains = {}  # default gains per distinct model
        for name in ("kp", "kd"):
            rows = []
            for c, m in zip(configs, rest_mass_matrix):
                key = (name, getattr(c, name), m.tobytes())
                if key not in gains:
                    gains[key] = c.per_joint(name, m)
                rows.append(gains[key])
            setattr(self, name, np.stack(rows))
        ma = col(lambda c: c.admittance_mass)
        ka = col(lambda c: c.admittance_stiffness)
        da = col(lambda c: c.admittance_damping if c.admittance_damping is not None
                 else 2.0 * math.sqrt(c.admittance_mass * c.admittance_stiffness))
        self.admittance = AdmittanceDiscretization.build(ma, da, ka, dt)
        self.omega_c = np.sqrt(self.kp / nominal_mass_diagonal)
        self.eso_gains = ESOGains.from_bandwidth(col(lambda c: c.observer_bandwidth_factor) * self.omega_c, dt)
        # the impedance's per-joint scale (ControllerConfig.impedance_scaling)
        ratios = {}
        scale = np.ones((nbatch, ndof))
        for i, (c, m) in enumerate(zip(configs, rest_mass_matrix)):
            if c.impedance_scaling == "inertia":
                key = m.tobytes()
                if key not in ratios:
                    ratios[key] = inertia_ratio(m)
                scale[i] = ratios[key]
        self.fixed_stiffness = col(lambda c: c.impedance_stiffness) * scale
        self.fixed_damping = col(lambda c: c.impedance_damping) * scale
        self.rls_params = RLSParams(forgetting=col(lambda c: c.rls_forgetting),
                                    regularization=col(lambda c: c.rls_regularization),
                                    prior=np.zeros((nbatch, ndof, 2)))
        self.rls_beta0 = col(lambda c: c.rls_beta0 if c.rls_beta0 is not None else c.rls_regularization)
        self.stiffness_max = col(lambda c: c.stiffness_max if c.stiffness_max is not None else c.impedance_stiffness) * scale
        self.damping_max = col(lambda c: c.damping_max if c.damping_max is not None else c.impedance_damping) * scale
        self.stiffness_rate_max = col(lambda c: c.stiffness_rate_max) * scale
        self.damping_rate_max = col(lambda c: c.damping_rate_max) * scale
        kinds = [c.kind for c in configs]
        self.adaptive = np.array([[k is ControllerKind.HAIPC] for k in kinds])
        self.coupled_observer = np.array([[c.observer_model == "coupled"] for c in configs])
        self.switched = np.array([[k is ControllerKind.HIPC_SW] for k in kinds])
        period = np.array([max(1, round(c.switch_period_s / dt)) for c in configs])
        self.switch_period_steps = period[:, None]
        self.switch_impedance_steps = np.array([round(c.switch_duty * p) for c, p in zip(configs, period)])[:, None]
        self.lower = torque_limits[..., 0]
        self.upper = torque_limits[..., 1]

    def reset(self, theta: np.ndarray, theta_dot: np.ndarray) -> None:
        """Start every state at the measured joint state (nbatch, ndof): no estimate, no impedance."""
        zero = np.zeros_like(theta, dtype=float)
        self.eso = ESOState(np.array(theta, dtype=float), np.array(theta_dot, dtype=float), zero.copy())
        self.adm = AdmittanceState(np.array(theta, dtype=float), np.array(theta_dot, dtype=float))
        self.imp = AdaptiveImpedanceState(rls_init(np.zeros(theta.shape + (2,)), self.rls_beta0),
                                          zero.copy(), zero.copy())
        self.accel_input = zero.copy()
        self.prev_damping = np.where(self.adaptive, 0.0, self.fixed_damping)
        self.prev_stiffness = np.where(self.adaptive, 0.0, self.fixed_stiffness)

    def observe(self, theta, mass_matrix) -> np.ndarray:
        """The ESO's update with the angle measured at this tick (Section 4.2); returns tau_hat
        (nbatch, ndof) Nm, also used by the next `step`. Args: theta (nbatch, ndof) rad,
        mass_matrix (nbatch, ndof, ndof) M(theta) from the model."""
        mass_diagonal = np.diagonal(mass_matrix, axis1=1, axis2=2)
        self.eso = eso_step(self.eso, theta, self.accel_input, self.eso_gains)
        self.tau_hat = np.where(self.coupled_observer, coupled_torque_estimate(self.eso.z3, mass_matrix),
                                mass_diagonal * self.eso.z3)
        return self.tau_hat

    def step(self, k: int, theta, theta_dot, theta_r, theta_r_dot, gravity, mass_matrix,
             stopped=None) -> ControlOutput:
        """One 1 kHz tick, after `observe`.

        Args:
          k: tick index (time k * dt); it sets the HIPC_SW phase.
          theta, theta_dot: (nbatch, ndof) measured joint state, rad, rad/s.
          theta_r, theta_r_dot: (nbatch, ndof) the exercise's reference, rad, rad/s.
          gravity: (nbatch, ndof) tau_G(theta) from the model, Nm.
          mass_matrix: (nbatch, ndof, ndof) M(theta) from the model, kg m^2.
          stopped: (nbatch, 1) bool, episodes in a protective stop (exosim.safety): their motors
            hold with gravity compensation and damping instead of the control law.
        """
        dt = self.dt
        mass_diagonal = np.diagonal(mass_matrix, axis1=1, axis2=2)
        tau_hat = self.tau_hat
        impedance_phase = self.switched & ((k % self.switch_period_steps) < self.switch_impedance_steps)
        theta_d = np.where(impedance_phase, theta, self.adm.position)
        theta_d_dot = np.where(impedance_phase, theta_dot, self.adm.velocity)
        e = theta_d - theta
        e_dot = theta_d_dot - theta_dot

        self.imp = adaptive_impedance_step(self.imp, e, e_dot, tau_hat, self.rls_params, self.damping_max,
                                           self.stiffness_max, self.damping_rate_max,
                                           self.stiffness_rate_max, dt)
        damping = np.where(self.adaptive, self.imp.damping, self.fixed_damping)
        stiffness = np.where(self.adaptive, self.imp.stiffness, self.fixed_stiffness)

        tau_pd = pd_torque(e, e_dot, self.kp, self.kd)
        series_impedance = impedance_torque(e, e_dot, damping, stiffness)
        reference_impedance = impedance_torque(theta_r - theta, theta_r_dot - theta_dot,
                                               self.fixed_damping, self.fixed_stiffness)
        tau_impedance = np.where(self.switched, np.where(impedance_phase, reference_impedance, 0.0),
                                 series_impedance)
        tau_pd = np.where(impedance_phase, 0.0, tau_pd)
        command = tau_pd + tau_impedance - tau_hat + gravity
        if stopped is not None:  # exosim.safety.protective_torque, before saturation
            tau_pd = np.where(stopped, 0.0, tau_pd)
            tau_impedance = np.where(stopped, 0.0, tau_impedance)
            command = np.where(stopped, gravity - self.kd * theta_dot, command)
        tau = np.clip(command, self.lower, self.upper)
        saturated = tau != command

        stable = stability_condition(stiffness, (stiffness - self.prev_stiffness) / dt, damping,
                                     (damping - self.prev_damping) / dt, mass_diagonal)
        self.prev_damping, self.prev_stiffness = damping, stiffness

        # the ESO's input for the next tick: the torque actually applied, without gravity compensation
        u = tau - gravity
        self.accel_input = np.where(self.coupled_observer, coupled_accel_input(u, mass_matrix), u / mass_diagonal)
        self.adm = admittance_step(AdmittanceState(theta_d, theta_d_dot), theta_r, tau_hat, self.admittance)
        return ControlOutput(tau=tau, tau_pd=tau_pd, tau_impedance=tau_impedance, tau_gravity=gravity,
                             tau_hat=tau_hat, theta_d=theta_d, theta_d_dot=theta_d_dot, damping=damping,
                             stiffness=stiffness, switch_state=impedance_phase.astype(float),
                             saturated=saturated, stable=stable)
