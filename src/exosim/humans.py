"""Human plug-ins: the torque the person applies at their own joints, at each 1 ms tick.

In a lumped arm the person's joints are the controller's; in a coupled model (exosim.anthropometry,
`exosim model --human`) they are the human arm's own joints `human_<joint>`, and the torque reaches
the exoskeleton only through the cuffs. The torque enters MuJoCo as `qfrc_applied` there. Models,
`human.model` (docs/human.md gives every default's source):

  scripted    the paper's: constant torques on the exercise's windows (`scenario.human_torque`,
              times `scenario.human_torque_scale`), or a CSV profile (`scenario.human_torque_csv`)
  spring      in each window, a spring-damper toward `human.intent_rad`, capped at the window's
              torque: K (theta_int - theta) - D theta'
  volitional  the person tracks an intended motion with a torque generator of limited strength:
              in a window the intent is the exercise's reference shifted by `intent_shift_rad`
              (in the direction of the window's torque), outside it the person is passive; the
              drive kp (theta_int - theta) - kd theta' seen `reaction_delay_ms` late, normalized by
              the strength into an excitation in [-1, 1], through first-order activation dynamics
              (`activation_ms` rising, `deactivation_ms` falling; Thelen 2003), times the strength

Impairments act in every model: weakness scales the voluntary torque; spasticity adds a
velocity-dependent stretch reflex, -G sign(theta') max(0, |theta'| - threshold) with the speed seen
`reflex_delay_ms` late, at most the person's strength (Lance 1980); tremor adds A sin(2 pi f t + phi) with f and phi drawn, seeded,
in a band (Deuschl et al. 1998); rigidity adds passive stiffness, a contracture a stiff end of range
inside the joint's range. Passive joint stiffness and damping about the rest pose act in every
model (by default only the volitional person's: the scripted one is the paper's pure torque).

Each plug-in is `fn(k, dt, q, qd, ref, params, table, state, out)`, compiled; q, qd are the true
state of the person's joints (the person feels the real arm), ref the exercise's reference.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
from numba import types

from exosim.errors import ConfigError
from exosim.layout import fields
from exosim.plugins import Plugin
from exosim.scenarios import Scenario, read_profile_csv, resample

SIGNATURE = types.void(types.int64, types.float64, types.float64[::1], types.float64[::1], types.float64[:, ::1],
                       types.float64[:, ::1], types.float64[:, ::1], types.float64[:, ::1], types.float64[::1])
MODELS = ("scripted", "spring", "volitional")
MAX_DELAY_MS = 500.0


@dataclasses.dataclass(frozen=True)
class HumanConfig:
    """The person: `--set human.KEY=VALUE` and `[human]` in sweeps. Per-joint fields take one value
    per joint (None: the default). Sources of the defaults: docs/human.md."""

    model: str = "scripted"                          # scripted, spring or volitional
    intent_rad: tuple[float, ...] | None = None      # spring: the pose pulled toward, rad
    spring_stiffness_nm_per_rad: float = 20.0        # spring
    spring_damping_nm_s_per_rad: float = 1.0         # spring
    intent_shift_rad: float = 0.3                    # volitional: the intended move in a window
    strength_nm: tuple[float, ...] | None = None     # max voluntary torque; None: 60, 50, 10 Nm
    drive_stiffness_nm_per_rad: float = 10.0         # volitional kp
    drive_damping_nm_s_per_rad: float = 1.0          # volitional kd
    activation_ms: float = 15.0                      # Thelen 2003
    deactivation_ms: float = 50.0                    # Thelen 2003
    reaction_delay_ms: float = 150.0                 # volitional: the voluntary loop's delay
    passive_stiffness_nm_per_rad: float | None = None    # about the rest pose (0 rad); None: 1.0 for
    passive_damping_nm_s_per_rad: float | None = None    # volitional (None: 0.1), 0 for the others
    weakness: float = 1.0                            # strength scale in (0, 1]
    spasticity_gain_nm_s_per_rad: float = 0.0        # G; 0: none
    spasticity_threshold_rad_s: float = 0.5
    reflex_delay_ms: float = 60.0
    tremor_amplitude_nm: float = 0.0                 # A; 0: none
    tremor_band_hz: tuple[float, ...] = (4.0, 6.0)   # f is drawn in [low, high]
    tremor_seed: int = 0
    rigidity_stiffness_nm_per_rad: float = 0.0       # added passive stiffness
    contracture_range_deg: tuple[float, ...] | None = None   # [low_1, high_1, low_2, high_2, ...]
    contracture_stiffness_nm_per_rad: float = 50.0

    def validate(self, ndof: int) -> None:
        """Raise ConfigError naming the key and its limit."""
        if self.model not in MODELS:
            raise ConfigError(f"human.model must be one of {', '.join(MODELS)}, got {self.model!r}")
        limits = {"spring_stiffness_nm_per_rad": (0, 1e4), "spring_damping_nm_s_per_rad": (0, 1e3),
                  "intent_shift_rad": (-1.5, 1.5), "drive_stiffness_nm_per_rad": (0, 1e4),
                  "drive_damping_nm_s_per_rad": (0, 1e3), "activation_ms": (1, 500), "deactivation_ms": (1, 500),
                  "reaction_delay_ms": (0, MAX_DELAY_MS), "weakness": (0, 1), "spasticity_gain_nm_s_per_rad": (0, 1e3),
                  "spasticity_threshold_rad_s": (0, 50), "reflex_delay_ms": (0, MAX_DELAY_MS),
                  "tremor_amplitude_nm": (0, 50), "rigidity_stiffness_nm_per_rad": (0, 1e3),
                  "contracture_stiffness_nm_per_rad": (0, 1e4)}
        for name, (lo, hi) in limits.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"human.{name} must be in [{lo:g}, {hi:g}], got {v!r}")
        for name, hi in (("passive_stiffness_nm_per_rad", 1e3), ("passive_damping_nm_s_per_rad", 1e2)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= hi):
                raise ConfigError(f"human.{name} must be in [0, {hi:g}], got {v!r}")
        if self.weakness == 0:
            raise ConfigError("human.weakness must be in (0, 1] (a strength scale), got 0")
        if isinstance(self.tremor_seed, bool) or not isinstance(self.tremor_seed, int) or self.tremor_seed < 0:
            raise ConfigError(f"human.tremor_seed must be a non-negative integer, got {self.tremor_seed!r}")
        band = self.tremor_band_hz
        if len(band) != 2 or not (0 < band[0] <= band[1] <= 30):
            raise ConfigError(f"human.tremor_band_hz must be [low, high] with 0 < low <= high <= 30 Hz, got {list(band)}")
        for name in ("intent_rad", "strength_nm"):
            v = getattr(self, name)
            if v is not None and (len(v) != ndof or not all(math.isfinite(x) for x in v)):
                raise ConfigError(f"human.{name} must have {ndof} finite values (one per joint), got {list(v)}")
        if self.strength_nm is not None and not all(0 < x <= 500 for x in self.strength_nm):
            raise ConfigError(f"human.strength_nm must be in (0, 500] Nm, got {list(self.strength_nm)}")
        if self.model == "spring" and self.intent_rad is None:
            raise ConfigError("human.intent_rad (one angle per joint) is needed for human.model spring")
        c = self.contracture_range_deg
        if c is not None and (len(c) != 2 * ndof or any(c[2 * j] >= c[2 * j + 1] for j in range(ndof))):
            raise ConfigError(f"human.contracture_range_deg must be {ndof} (low, high) pairs with low < high, got {list(c)}")


DEFAULT_STRENGTH_NM = (60.0, 50.0, 10.0)
H = fields("involuntary", "rows", "strength", "weakness", "spring_k", "spring_d", "intent", "shift", "kp", "kd", "tau_act",
           "tau_deact", "delay", "passive_k", "passive_d", "spas_gain", "spas_thr", "reflex", "tremor_amp",
           "tremor_omega", "tremor_phase", "contract_lo", "contract_hi", "contract_k")
"""Parameter columns per joint; the windows follow, three columns each (WINDOW)."""
WINDOW = fields("start", "end", "torque")
HS = fields("activation", "ring")
"""State columns per joint: the activation, then a ring of the drive error and one of the speed."""


@numba.njit(cache=True, nogil=True, inline="always")
def _window_torque(k, params, j):
    """(sum of the torques of the windows containing tick k, whether one does) for joint j."""
    nwin = (params.shape[1] - len(H)) // len(WINDOW)
    tau, inside = 0.0, False
    for w in range(nwin):
        c = len(H) + w * len(WINDOW)
        if params[j, c + WINDOW.start] <= k and k < params[j, c + WINDOW.end]:
            tau += params[j, c + WINDOW.torque]
            inside = True
    return tau, inside


@numba.njit(cache=True, nogil=True, inline="always")
def _involuntary(k, dt, q, qd, params, state, j):
    """Passive stiffness and damping, rigidity, contracture, spasticity, tremor of joint j, Nm.
    The speed enters the ring first (the reflex reads it `reflex` ticks late)."""
    if params[j, H.involuntary] == 0.0:  # none of them: the paper's person
        return 0.0
    n = (state.shape[1] - len(HS)) // 2
    state[j, HS.ring + n + k % n] = qd[j]
    tau = -(params[j, H.passive_k]) * q[j] - params[j, H.passive_d] * qd[j]
    if q[j] < params[j, H.contract_lo]:
        tau -= params[j, H.contract_k] * (q[j] - params[j, H.contract_lo])
    elif q[j] > params[j, H.contract_hi]:
        tau -= params[j, H.contract_k] * (q[j] - params[j, H.contract_hi])
    gain = params[j, H.spas_gain]
    if gain > 0.0:  # the reflex is the muscles' own torque: at most the person's strength
        late = int(params[j, H.reflex])
        v = state[j, HS.ring + n + (k - late) % n] if k >= late else 0.0
        excess = abs(v) - params[j, H.spas_thr]
        if excess > 0.0:
            tau -= min(gain * excess, params[j, H.strength]) * (1.0 if v > 0.0 else -1.0)
    if params[j, H.tremor_amp] > 0.0:
        tau += params[j, H.tremor_amp] * math.sin(params[j, H.tremor_omega] * k * dt + params[j, H.tremor_phase])
    return tau


@numba.njit(SIGNATURE, cache=True, nogil=True)
def scripted_torque(k, dt, q, qd, ref, params, table, state, out):
    """The windows' torques (times the weakness), plus the involuntary torques."""
    for j in range(out.shape[0]):
        tau, _ = _window_torque(k, params, j)
        out[j] = params[j, H.weakness] * tau + _involuntary(k, dt, q, qd, params, state, j)


@numba.njit(SIGNATURE, cache=True, nogil=True)
def table_torque(k, dt, q, qd, ref, params, table, state, out):
    """Row k of the 1 kHz table (the last row after its end), times the weakness, plus the
    involuntary torques."""
    row = min(k, int(params[0, H.rows]) - 1)
    for j in range(out.shape[0]):
        out[j] = params[j, H.weakness] * table[row, j] + _involuntary(k, dt, q, qd, params, state, j)


@numba.njit(SIGNATURE, cache=True, nogil=True)
def spring_torque(k, dt, q, qd, ref, params, table, state, out):
    """In a window: K (theta_int - theta) - D theta', capped at +-|window torque| x weakness."""
    for j in range(out.shape[0]):
        tau, inside = _window_torque(k, params, j)
        voluntary = 0.0
        if inside:
            cap = abs(tau) * params[j, H.weakness]
            pull = params[j, H.spring_k] * (params[j, H.intent] - q[j]) - params[j, H.spring_d] * qd[j]
            voluntary = min(max(pull, -cap), cap)
        out[j] = voluntary + _involuntary(k, dt, q, qd, params, state, j)


@numba.njit(SIGNATURE, cache=True, nogil=True)
def volitional_torque(k, dt, q, qd, ref, params, table, state, out):
    """The torque generator of the module doc, plus the involuntary torques."""
    n = (state.shape[1] - len(HS)) // 2
    for j in range(out.shape[0]):
        tau_w, inside = _window_torque(k, params, j)
        # the drive error, into its ring: the person acts on it `delay` ticks late
        error = 0.0
        if inside:
            intent = ref[j, 0] + params[j, H.shift] * (1.0 if tau_w >= 0.0 else -1.0)
            error = params[j, H.kp] * (intent - q[j]) - params[j, H.kd] * qd[j]
        state[j, HS.ring + k % n] = error
        late = int(params[j, H.delay])
        drive = state[j, HS.ring + (k - late) % n] if k >= late else 0.0
        strength = params[j, H.strength] * params[j, H.weakness]
        u = min(max(drive / strength, -1.0), 1.0)
        a = state[j, HS.activation]
        tau_c = params[j, H.tau_act] if abs(u) > abs(a) else params[j, H.tau_deact]
        a += dt * (u - a) / tau_c
        state[j, HS.activation] = a
        out[j] = strength * a + _involuntary(k, dt, q, qd, params, state, j)


def _window_params(s: Scenario, ndof: int, dt: float) -> np.ndarray:
    p = np.zeros((ndof, len(H) + len(WINDOW) * len(s.human_torque)))
    for w, win in enumerate(s.human_torque):
        c = len(H) + w * len(WINDOW)
        # windows as integer tick ranges [start, end), so membership is exact at 1 kHz
        p[:, c + WINDOW.start] = round(win.start_s / dt)
        p[:, c + WINDOW.end] = round(win.end_s / dt)
        p[:, c + WINDOW.torque] = s.human_torque_scale * np.broadcast_to(np.asarray(win.torque_nm, dtype=float), (ndof,))
    return p


def pack(human: HumanConfig, s: Scenario, joint_names, nstep: int, dt: float):
    """(params (ndof, n), table or None, state (ndof, m)) of one episode's person."""
    ndof = len(joint_names)
    human.validate(ndof)
    p = _window_params(s, ndof, dt)
    strength = human.strength_nm or tuple(DEFAULT_STRENGTH_NM[min(j, 2)] for j in range(ndof))
    p[:, H.strength], p[:, H.weakness] = strength, human.weakness
    p[:, H.spring_k], p[:, H.spring_d] = human.spring_stiffness_nm_per_rad, human.spring_damping_nm_s_per_rad
    p[:, H.intent] = human.intent_rad if human.intent_rad is not None else 0.0
    p[:, H.shift], p[:, H.kp], p[:, H.kd] = (human.intent_shift_rad, human.drive_stiffness_nm_per_rad,
                                             human.drive_damping_nm_s_per_rad)
    p[:, H.tau_act], p[:, H.tau_deact] = human.activation_ms * 1e-3, human.deactivation_ms * 1e-3
    p[:, H.delay], p[:, H.reflex] = round(human.reaction_delay_ms * 1e-3 / dt), round(human.reflex_delay_ms * 1e-3 / dt)
    volitional = human.model == "volitional"
    passive_k = human.passive_stiffness_nm_per_rad if human.passive_stiffness_nm_per_rad is not None else (
        1.0 if volitional else 0.0)
    passive_d = human.passive_damping_nm_s_per_rad if human.passive_damping_nm_s_per_rad is not None else (
        0.1 if volitional else 0.0)
    p[:, H.passive_k] = passive_k + human.rigidity_stiffness_nm_per_rad
    p[:, H.passive_d] = passive_d
    p[:, H.spas_gain], p[:, H.spas_thr] = human.spasticity_gain_nm_s_per_rad, human.spasticity_threshold_rad_s
    if human.tremor_amplitude_nm > 0:  # seeded: the same seed, the same tremor
        rng = np.random.default_rng(human.tremor_seed)
        p[:, H.tremor_amp] = human.tremor_amplitude_nm
        p[:, H.tremor_omega] = 2 * math.pi * rng.uniform(*human.tremor_band_hz, size=ndof)
        p[:, H.tremor_phase] = rng.uniform(0, 2 * math.pi, size=ndof)
    if human.contracture_range_deg is not None:
        c = np.radians(np.asarray(human.contracture_range_deg, dtype=float)).reshape(ndof, 2)
        p[:, H.contract_lo], p[:, H.contract_hi] = c[:, 0], c[:, 1]
    else:
        p[:, H.contract_lo], p[:, H.contract_hi] = -np.inf, np.inf
    p[:, H.contract_k] = human.contracture_stiffness_nm_per_rad
    p[:, H.involuntary] = float(passive_k + human.rigidity_stiffness_nm_per_rad > 0 or passive_d > 0
                                or human.spasticity_gain_nm_s_per_rad > 0 or human.tremor_amplitude_nm > 0
                                or human.contracture_range_deg is not None)
    table = None
    if s.human_torque_csv is not None:
        t, v = read_profile_csv(s.human_torque_csv, joint_names)
        p[:, H.rows] = nstep
        table = s.human_torque_scale * resample(t, v, nstep, dt)
    ring = round(MAX_DELAY_MS * 1e-3 / dt) + 1
    return p, table, np.zeros((ndof, len(HS) - 1 + 2 * ring))


PLUGINS = {"scripted": Plugin("scripted", scripted_torque, pack, "scripted torque windows"),
           "table": Plugin("table", table_torque, pack, "CSV torque profile at 1 kHz"),
           "spring": Plugin("spring", spring_torque, pack, "spring toward an intended pose, in the windows"),
           "volitional": Plugin("volitional", volitional_torque, pack, "tracking an intent with limited strength")}


def plugin_for(human: HumanConfig, s: Scenario) -> Plugin:
    if human.model == "scripted":
        return PLUGINS["table" if s.human_torque_csv is not None else "scripted"]
    if s.human_torque_csv is not None:
        raise ConfigError(f"scenario.human_torque_csv is a scripted torque: it excludes human.model {human.model}")
    return PLUGINS[human.model]
