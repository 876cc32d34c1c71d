"""Human plug-ins: the torque the person applies at their own joints, at each 1 ms tick.

In a lumped arm the person's joints are the controller's; in a coupled model (mjexo.anthropometry,
`mjexo model --human`) they are the human arm's own joints `human_<joint>`, and the torque reaches
the exoskeleton only through the cuffs. The torque enters MuJoCo as `qfrc_applied` there. Models,
`human.model` (docs/human.md gives every default's source):

  scripted    the paper's: constant torques on the exercise's windows (`scenario.human_torque`,
              times `scenario.human_torque_scale`), or a CSV profile (`scenario.human_torque_csv`);
              a prescribed torque, so no force-velocity limit
  spring      in each window, a spring-damper toward `human.intent_rad`, capped at the window's
              torque: K (theta_int - theta) - D theta'
  volitional  the person tracks an intended motion with a torque generator of limited strength:
              in a window the intent is the exercise's reference (in the person's own angles: plus
              the donning offset) shifted by `intent_shift_rad` (in the direction of the window's
              torque), outside it the person is passive (or, `follows_reference`, tracks the
              reference unshifted: a person exercising alone); the drive kp (theta_int - theta) - kd theta'
              seen `reaction_delay_ms` late, normalized by the strength into an excitation in [-1, 1],
              through first-order activation dynamics (`activation_ms` rising, `deactivation_ms`
              falling; Thelen 2003), times the strength and the force-velocity factor

Every model can carry a share of the arm's own weight, `own_weight` (MuJoCo's gravity and velocity
terms at the person's joints, added by the loop after the plug-ins: `carry_own_weight`): 0 by default, where
the device carries the arm (the paper's premise); 1 for a person exercising alone.

Involuntary torques act in every model (each off by default except the volitional person's passive
tissue): weakness scales the voluntary torque; passive stiffness and damping act about the relaxed
neutral pose `neutral_deg`; spasticity is a stretch reflex of one muscle group (`spasticity_muscles`,
flexors by default): it fires when the joint passes the dynamic threshold lambda - mu v of the
stretched group (Feldman's tonic stretch reflex threshold lambda, `spasticity_threshold_angle_deg`,
lowered by the stretch speed v times mu, `spasticity_velocity_s`: the speed threshold falls as the
muscle lengthens), with a torque of `spasticity_reflex_stiffness_nm_per_rad` times the depth past it,
seen `reflex_delay_ms` late (spinal latency), opposing the stretch only, at most the strength and
through the force-velocity factor; rigidity is a resistance throughout the range in both
directions, -R tanh(theta' / 0.2 rad/s); a contracture is a stiff end of range inside the joint's
range; tremor is A sin(2 pi f t + phi), f and phi drawn (seeded) in its type's band
(`tremor_type`), a rest tremor's amplitude suppressed by movement, exp(-|theta'| / 0.2 rad/s).

The force-velocity factor (Hill 1938; curvature 0.25) scales the muscles' torques, voluntary and
reflex: shortening, (1 - v) / (1 + v / 0.25) with v = |theta'| / `max_speed_rad_s` (0 at the maximum
speed: no person's joint is driven past it); lengthening, up to 1.5 (at 10 % of the maximum).

Each plug-in is `fn(k, inputs, params, table (rows, ndof, 1), state, out (ndof,))`, compiled: the
plug-in protocol of mjexo.plugins; inputs.q, inputs.qd are the true state of the person's joints
(the person feels the real arm), inputs.ref the exercise's reference.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from mjexo.bounds import bounded, check_fields, choice
from mjexo.errors import ConfigError
from mjexo.layout import fields
from mjexo.plugins import Plugin, signature
from mjexo.scenarios import MAX_HUMAN_TORQUE_NM, Scenario, read_profile_csv, resample

SIGNATURE = signature(table_ndim=3, out_ndim=1)
MODELS = ("scripted", "spring", "volitional")
MAX_DELAY_MS = 500.0
TREMOR_BANDS_HZ = {"physiological": (8.0, 12.0), "essential": (4.0, 12.0), "parkinsonian": (3.0, 8.0)}
"""Deuschl et al., Mov Disord 1998 (consensus statement) and a 2019 review (PMC6806079):
physiological 8-12 Hz, essential (an action tremor: postural and kinetic) 4-12 Hz, parkinsonian (a
rest tremor, suppressed by movement) 3-8 Hz."""
REST_TREMOR_SPEED_RAD_S = 0.2    # the rest tremor's suppression by movement, exp(-|theta'| / this): assumption
RIGIDITY_SPEED_RAD_S = 0.2       # rigidity's smooth sign, tanh(theta' / this): assumption
DEFAULT_STRENGTH_NM = (60.0, 50.0, 10.0)
DEFAULT_NEUTRAL_DEG = (-90.0, 90.0, 0.0)     # the arm hanging; the elbow at 90 deg (Wiegner & Watts 1986: 70-110)
DEFAULT_MAX_SPEED_RAD_S = (12.0, 17.0, 20.0)  # assumption: the order of the fastest voluntary movements
DEFAULT_SPASTIC_THRESHOLD_DEG = (0.0, 30.0, 0.0)   # assumption (lambda inside the exercise's range)
MUSCLES = ("flexors", "extensors")


@dataclasses.dataclass(frozen=True)
class HumanConfig:
    """The person: `--set human.KEY=VALUE` and `[human]` in sweeps. Per-joint fields take one value
    per joint (None: the default). Sources of the defaults: docs/human.md."""

    model: str = choice("scripted", MODELS)          # scripted, spring or volitional
    intent_rad: tuple[float, ...] | None = bounded(None, unit="rad")  # spring: the pose pulled toward
    spring_stiffness_nm_per_rad: float = bounded(20.0, unit="Nm/rad", low=0, high=1e4)   # spring
    spring_damping_nm_s_per_rad: float = bounded(1.0, unit="Nm s/rad", low=0, high=1e3)  # spring
    intent_shift_rad: float = bounded(0.3, unit="rad", low=-1.5, high=1.5)  # volitional: the move in a window
    strength_nm: tuple[float, ...] | None = bounded(None, unit="Nm", low=0, high=MAX_HUMAN_TORQUE_NM,
                                                    low_open=True)  # max voluntary torque; None: 60, 50, 10
    max_speed_rad_s: tuple[float, ...] | None = bounded(None, unit="rad/s", low=1, high=50)  # force-velocity
                                                     # limit; None: 12, 17, 20 rad/s
    drive_stiffness_nm_per_rad: float = bounded(10.0, unit="Nm/rad", low=0, high=1e4)    # volitional kp
    drive_damping_nm_s_per_rad: float = bounded(1.0, unit="Nm s/rad", low=0, high=1e3)   # volitional kd
    activation_ms: float = bounded(15.0, unit="ms", low=1, high=500)    # Thelen 2003
    deactivation_ms: float = bounded(50.0, unit="ms", low=1, high=500)  # Thelen 2003
    reaction_delay_ms: float = bounded(150.0, unit="ms", low=0, high=MAX_DELAY_MS)  # volitional: the loop's delay
    passive_stiffness_nm_per_rad: float | None = bounded(None, unit="Nm/rad", low=0, high=1e3)  # about
                                                     # neutral_deg; None: 1.0 for the
    passive_damping_nm_s_per_rad: float | None = bounded(None, unit="Nm s/rad", low=0, high=1e2)  # volitional
                                                     # (None: 0.1), 0 for the others
    neutral_deg: tuple[float, ...] | None = bounded(None, unit="deg")  # the relaxed pose; None: -90, 90, 0
    weakness: float = bounded(1.0, low=0, high=1, low_open=True)  # strength scale
    spasticity_reflex_stiffness_nm_per_rad: float = bounded(0.0, unit="Nm/rad", low=0, high=1e3)  # 0: none
    spasticity_threshold_angle_deg: tuple[float, ...] | None = bounded(None, unit="deg")  # lambda; None: 0, 30, 0
    spasticity_velocity_s: float = bounded(0.1, unit="s", low=0, high=2)  # mu: the threshold falls by mu x the
                                                     # stretch speed
    spasticity_muscles: str = choice("flexors", MUSCLES)  # the spastic group: flexors or extensors
    reflex_delay_ms: float = bounded(30.0, unit="ms", low=0, high=MAX_DELAY_MS)  # spinal (short-latency), 20-50
    tremor_amplitude_nm: float = bounded(0.0, unit="Nm", low=0, high=50)  # A; 0: none
    tremor_type: str = choice("essential", tuple(TREMOR_BANDS_HZ))  # physiological, essential, parkinsonian
    tremor_band_hz: tuple[float, ...] | None = bounded(None, unit="Hz", low=0, high=30, low_open=True)  # None:
                                                     # the type's band
    tremor_seed: int = bounded(0, low=0, integer=True)
    rigidity_torque_nm: float = bounded(0.0, unit="Nm", low=0, high=20)  # R: the resistance throughout the range
    contracture_range_deg: tuple[float, ...] | None = bounded(None, unit="deg")  # [low_1, high_1, low_2, ...]
    contracture_stiffness_nm_per_rad: float = bounded(50.0, unit="Nm/rad", low=0, high=1e4)
    follows_reference: bool = False  # volitional: also tracks the reference outside the windows (unshifted)
    own_weight: float = bounded(0.0, low=0, high=1)  # the share of their arm's weight the person carries
                                                     # (0: the device carries it; 1: alone)

    def validate(self, ndof: int, joint_ranges=None) -> None:
        """Raise ConfigError naming the key and its limit (`joint_ranges` (ndof, 2) rad: angles
        inside them)."""
        check_fields(self, "human.")
        band = self.tremor_band_hz
        if band is not None and (len(band) != 2 or not band[0] <= band[1]):
            raise ConfigError(f"human.tremor_band_hz must be [low, high] with 0 < low <= high <= 30 Hz, got {list(band)}")
        for name in ("intent_rad", "strength_nm", "max_speed_rad_s", "neutral_deg", "spasticity_threshold_angle_deg"):
            v = getattr(self, name)
            if v is not None and len(v) != ndof:
                raise ConfigError(f"human.{name} must have {ndof} finite values (one per joint), got {list(v)}")
        if self.model == "spring" and self.intent_rad is None:
            raise ConfigError("human.intent_rad (one angle per joint) is needed for human.model spring")
        c = self.contracture_range_deg
        if c is not None and (len(c) != 2 * ndof or any(c[2 * j] >= c[2 * j + 1] for j in range(ndof))):
            raise ConfigError(f"human.contracture_range_deg must be {ndof} (low, high) pairs with low < high, got {list(c)}")
        if joint_ranges is not None:  # each angle key (per joint; a contracture's pairs) inside its joint's range
            r = np.degrees(np.asarray(joint_ranges, dtype=float))
            angles = {"intent_rad": None if self.intent_rad is None else np.degrees(self.intent_rad),
                      "neutral_deg": self.neutral_deg, "spasticity_threshold_angle_deg": self.spasticity_threshold_angle_deg,
                      "contracture_range_deg": None if c is None else np.reshape(c, (ndof, 2)).T}
            for name, value in angles.items():
                if value is None:
                    continue
                deg = np.reshape(np.asarray(value, dtype=float), (-1, ndof))
                v = getattr(self, name)
                if np.any(deg < r[:, 0] - 1e-9) or np.any(deg > r[:, 1] + 1e-9):
                    raise ConfigError(f"human.{name} {list(v)} is outside the joints' ranges "
                                      f"{np.round(r, 1).tolist()} deg")


HUMAN_PARAM = fields("involuntary", "rows", "strength", "weakness", "spring_k", "spring_d", "intent", "shift", "offset", "kp", "kd",
           "tau_act", "tau_deact", "delay", "max_speed", "passive_k", "passive_d", "neutral", "spas_k", "spas_lambda",
           "spas_mu", "spas_sign", "reflex", "tremor_amp", "tremor_omega", "tremor_phase", "tremor_rest", "rigidity",
           "contract_lo", "contract_hi", "contract_k", "ring_length", "own_weight", "follows")
"""Parameter columns per joint; the windows follow, three columns each (WINDOW)."""
WINDOW = fields("start", "end", "torque")
HUMAN_STATE = fields("activation", "ring")
"""State columns per joint: the activation, then three rings of HUMAN_PARAM.ring_length slots: the drive
error, the speed and the angle (the voluntary loop and the reflex read them late)."""


@numba.njit(cache=True, nogil=True, inline="always")
def _ring_length(params, j):
    return int(params[j, HUMAN_PARAM.ring_length])


@numba.njit(cache=True, nogil=True, inline="always")
def _window_torque(k, params, j):
    """(sum of the torques of the windows containing tick k, whether one does) for joint j."""
    nwin = (params.shape[1] - len(HUMAN_PARAM)) // len(WINDOW)
    tau, inside = 0.0, False
    for w in range(nwin):
        c = len(HUMAN_PARAM) + w * len(WINDOW)
        if params[j, c + WINDOW.start] <= k and k < params[j, c + WINDOW.end]:
            tau += params[j, c + WINDOW.torque]
            inside = True
    return tau, inside


@numba.njit(cache=True, nogil=True, inline="always")
def force_velocity(tau, qd, max_speed):
    """The factor of a muscle torque `tau` at joint speed `qd` (Hill 1938, curvature 0.25): shortening
    (tau and qd of one sign) (1 - v) / (1 + v / 0.25), v = |qd| / max_speed, 0 past it; lengthening,
    rising to 1.5 at 10 % of the maximum speed."""
    v = abs(qd) / max_speed
    if tau * qd >= 0.0:
        return (1.0 - v) / (1.0 + v / 0.25) if v < 1.0 else 0.0
    return 1.0 + 0.5 * min(v / 0.1, 1.0)


@numba.njit(cache=True, nogil=True, inline="always")
def _involuntary(k, dt, q, qd, params, state, j):
    """Passive tissue about the neutral pose, rigidity, contracture, the spastic stretch reflex and
    tremor of joint j, Nm. A spastic person's speed and angle enter their rings first (the reflex
    reads them `reflex` ticks late)."""
    if params[j, HUMAN_PARAM.involuntary] == 0.0:  # none of them: the paper's person
        return 0.0
    tau = -params[j, HUMAN_PARAM.passive_k] * (q[j] - params[j, HUMAN_PARAM.neutral]) - params[j, HUMAN_PARAM.passive_d] * qd[j]
    tau -= params[j, HUMAN_PARAM.rigidity] * math.tanh(qd[j] / RIGIDITY_SPEED_RAD_S)
    if q[j] < params[j, HUMAN_PARAM.contract_lo]:
        tau -= params[j, HUMAN_PARAM.contract_k] * (q[j] - params[j, HUMAN_PARAM.contract_lo])
    elif q[j] > params[j, HUMAN_PARAM.contract_hi]:
        tau -= params[j, HUMAN_PARAM.contract_k] * (q[j] - params[j, HUMAN_PARAM.contract_hi])
    if params[j, HUMAN_PARAM.spas_k] > 0.0:
        n = _ring_length(params, j)
        state[j, HUMAN_STATE.ring + n + k % n] = qd[j]
        state[j, HUMAN_STATE.ring + 2 * n + k % n] = q[j]
    if params[j, HUMAN_PARAM.spas_k] > 0.0 and k >= params[j, HUMAN_PARAM.reflex]:
        n = _ring_length(params, j)
        late = int(params[j, HUMAN_PARAM.reflex])
        v = state[j, HUMAN_STATE.ring + n + (k - late) % n]
        angle = state[j, HUMAN_STATE.ring + 2 * n + (k - late) % n]
        sign = params[j, HUMAN_PARAM.spas_sign]        # +1: flexors (stretched by extension, theta falling)
        stretch_speed = -sign * v
        depth = sign * (params[j, HUMAN_PARAM.spas_lambda] - angle) + params[j, HUMAN_PARAM.spas_mu] * stretch_speed
        if depth > 0.0:   # past the dynamic threshold: the stretched group's torque, never the other's
            reflex = sign * min(params[j, HUMAN_PARAM.spas_k] * depth, params[j, HUMAN_PARAM.strength])
            tau += reflex * force_velocity(reflex, qd[j], params[j, HUMAN_PARAM.max_speed])
    amp = params[j, HUMAN_PARAM.tremor_amp]
    if amp > 0.0:
        if params[j, HUMAN_PARAM.tremor_rest] > 0.0:
            amp *= math.exp(-abs(qd[j]) / REST_TREMOR_SPEED_RAD_S)
        tau += amp * math.sin(params[j, HUMAN_PARAM.tremor_omega] * k * dt + params[j, HUMAN_PARAM.tremor_phase])
    return tau


@numba.njit(cache=True, nogil=True)  # compiled for SIGNATURE when a batch first uses it (plugins.addresses)
def scripted_torque(k, inputs, params, table, state, out):
    """The windows' torques (times the weakness), plus the involuntary torques."""
    dt, q, qd = inputs.dt, inputs.q, inputs.qd
    for j in range(out.shape[0]):
        tau, _ = _window_torque(k, params, j)
        out[j] = params[j, HUMAN_PARAM.weakness] * tau + _involuntary(k, dt, q, qd, params, state, j)


@numba.njit(cache=True, nogil=True)  # compiled for SIGNATURE when a batch first uses it (plugins.addresses)
def table_torque(k, inputs, params, table, state, out):
    """Row k of the 1 kHz table (the last row after its end), times the weakness, plus the
    involuntary torques."""
    dt, q, qd = inputs.dt, inputs.q, inputs.qd
    row = min(k, int(params[0, HUMAN_PARAM.rows]) - 1)
    for j in range(out.shape[0]):
        out[j] = params[j, HUMAN_PARAM.weakness] * table[row, j, 0] + _involuntary(k, dt, q, qd, params, state, j)


@numba.njit(cache=True, nogil=True)  # compiled for SIGNATURE when a batch first uses it (plugins.addresses)
def spring_torque(k, inputs, params, table, state, out):
    """In a window: K (theta_int - theta) - D theta', capped at +-|window torque| x weakness."""
    dt, q, qd = inputs.dt, inputs.q, inputs.qd
    for j in range(out.shape[0]):
        tau, inside = _window_torque(k, params, j)
        voluntary = 0.0
        if inside:
            cap = abs(tau) * params[j, HUMAN_PARAM.weakness]
            pull = params[j, HUMAN_PARAM.spring_k] * (params[j, HUMAN_PARAM.intent] - q[j]) - params[j, HUMAN_PARAM.spring_d] * qd[j]
            voluntary = min(max(pull, -cap), cap)
        out[j] = voluntary + _involuntary(k, dt, q, qd, params, state, j)


@numba.njit(cache=True, nogil=True)  # compiled for SIGNATURE when a batch first uses it (plugins.addresses)
def volitional_torque(k, inputs, params, table, state, out):
    """The torque generator of the module doc, plus the involuntary torques."""
    dt, q, qd, ref = inputs.dt, inputs.q, inputs.qd, inputs.ref
    for j in range(out.shape[0]):
        n = _ring_length(params, j)
        tau_w, inside = _window_torque(k, params, j)
        # the drive error, into its ring: the person acts on it `delay` ticks late
        error = 0.0
        if inside or params[j, HUMAN_PARAM.follows] != 0.0:
            shift = params[j, HUMAN_PARAM.shift] * (1.0 if tau_w >= 0.0 else -1.0) if inside else 0.0
            intent = ref[j, 0] + params[j, HUMAN_PARAM.offset] + shift
            error = params[j, HUMAN_PARAM.kp] * (intent - q[j]) - params[j, HUMAN_PARAM.kd] * qd[j]
        state[j, HUMAN_STATE.ring + k % n] = error
        late = int(params[j, HUMAN_PARAM.delay])
        drive = state[j, HUMAN_STATE.ring + (k - late) % n] if k >= late else 0.0
        strength = params[j, HUMAN_PARAM.strength] * params[j, HUMAN_PARAM.weakness]
        u = min(max(drive / strength, -1.0), 1.0)
        a = state[j, HUMAN_STATE.activation]
        tau_c = params[j, HUMAN_PARAM.tau_act] if abs(u) > abs(a) else params[j, HUMAN_PARAM.tau_deact]
        a += dt * (u - a) / tau_c
        state[j, HUMAN_STATE.activation] = a
        voluntary = strength * a
        out[j] = voluntary * force_velocity(voluntary, qd[j], params[j, HUMAN_PARAM.max_speed]) + _involuntary(
            k, dt, q, qd, params, state, j)


@numba.njit(cache=True, nogil=True, inline="always")
def carry_own_weight(e, w):
    """Add the share of the arm's own weight the person carries (`own_weight`) to w.tau_human: that
    share of MuJoCo's gravity and velocity terms at their joints, e.bias (qfrc_bias after mj_step1),
    along each joint's motion. e: the loop's EpisodeRows; w: its Tick."""
    for j in range(w.tau_human.shape[0]):
        carried = e.hp[j, HUMAN_PARAM.own_weight]
        if carried != 0.0:  # along the joint's motion (e.coupling: itself, and the dofs tied to it)
            load = 0.0
            for c in range(e.coupling.shape[1]):
                if e.coupling[j, c, 0] >= 0:
                    load += e.coupling[j, c, 1] * e.bias[int(e.coupling[j, c, 0])]
            w.tau_human[j] += carried * load


def _window_params(s: Scenario, ndof: int, dt: float) -> np.ndarray:
    p = np.zeros((ndof, len(HUMAN_PARAM) + len(WINDOW) * len(s.human_torque)))
    for w, win in enumerate(s.human_torque):
        c = len(HUMAN_PARAM) + w * len(WINDOW)
        # windows as integer tick ranges [start, end), so membership is exact at 1 kHz
        p[:, c + WINDOW.start] = round(win.start_s / dt)
        p[:, c + WINDOW.end] = round(win.end_s / dt)
        p[:, c + WINDOW.torque] = s.human_torque_scale * np.broadcast_to(np.asarray(win.torque_nm, dtype=float), (ndof,))
    return p


def pack(human: HumanConfig, s: Scenario, joint_names, nstep: int, dt: float, offset=None):
    """(params (ndof, n), table or None, state (ndof, m)) of one episode's person. `offset`: the
    person's angles less the exoskeleton's at donning (a coupled model's; 0: a lumped arm)."""
    ndof = len(joint_names)
    human.validate(ndof)
    p = _window_params(s, ndof, dt)
    per_joint = lambda value, default: value if value is not None else tuple(default[min(j, 2)] for j in range(ndof))
    p[:, HUMAN_PARAM.strength], p[:, HUMAN_PARAM.weakness] = per_joint(human.strength_nm, DEFAULT_STRENGTH_NM), human.weakness
    p[:, HUMAN_PARAM.max_speed] = per_joint(human.max_speed_rad_s, DEFAULT_MAX_SPEED_RAD_S)
    p[:, HUMAN_PARAM.spring_k], p[:, HUMAN_PARAM.spring_d] = human.spring_stiffness_nm_per_rad, human.spring_damping_nm_s_per_rad
    p[:, HUMAN_PARAM.intent] = human.intent_rad if human.intent_rad is not None else 0.0
    p[:, HUMAN_PARAM.offset] = 0.0 if offset is None else offset
    p[:, HUMAN_PARAM.shift], p[:, HUMAN_PARAM.kp], p[:, HUMAN_PARAM.kd] = (human.intent_shift_rad, human.drive_stiffness_nm_per_rad,
                                             human.drive_damping_nm_s_per_rad)
    p[:, HUMAN_PARAM.tau_act], p[:, HUMAN_PARAM.tau_deact] = human.activation_ms * 1e-3, human.deactivation_ms * 1e-3
    p[:, HUMAN_PARAM.delay], p[:, HUMAN_PARAM.reflex] = round(human.reaction_delay_ms * 1e-3 / dt), round(human.reflex_delay_ms * 1e-3 / dt)
    volitional = human.model == "volitional"
    passive_k = human.passive_stiffness_nm_per_rad if human.passive_stiffness_nm_per_rad is not None else (
        1.0 if volitional else 0.0)
    passive_d = human.passive_damping_nm_s_per_rad if human.passive_damping_nm_s_per_rad is not None else (
        0.1 if volitional else 0.0)
    p[:, HUMAN_PARAM.passive_k], p[:, HUMAN_PARAM.passive_d] = passive_k, passive_d
    p[:, HUMAN_PARAM.neutral] = np.radians(per_joint(human.neutral_deg, DEFAULT_NEUTRAL_DEG))
    p[:, HUMAN_PARAM.rigidity] = human.rigidity_torque_nm
    p[:, HUMAN_PARAM.spas_k] = human.spasticity_reflex_stiffness_nm_per_rad
    p[:, HUMAN_PARAM.spas_lambda] = np.radians(per_joint(human.spasticity_threshold_angle_deg, DEFAULT_SPASTIC_THRESHOLD_DEG))
    p[:, HUMAN_PARAM.spas_mu] = human.spasticity_velocity_s
    p[:, HUMAN_PARAM.spas_sign] = 1.0 if human.spasticity_muscles == "flexors" else -1.0
    if human.tremor_amplitude_nm > 0:  # seeded: the same seed, the same tremor
        rng = np.random.default_rng(human.tremor_seed)
        band = human.tremor_band_hz or TREMOR_BANDS_HZ[human.tremor_type]
        p[:, HUMAN_PARAM.tremor_amp] = human.tremor_amplitude_nm
        p[:, HUMAN_PARAM.tremor_omega] = 2 * math.pi * rng.uniform(*band, size=ndof)
        p[:, HUMAN_PARAM.tremor_phase] = rng.uniform(0, 2 * math.pi, size=ndof)
        p[:, HUMAN_PARAM.tremor_rest] = float(human.tremor_type == "parkinsonian")
    if human.contracture_range_deg is not None:
        c = np.radians(np.asarray(human.contracture_range_deg, dtype=float)).reshape(ndof, 2)
        p[:, HUMAN_PARAM.contract_lo], p[:, HUMAN_PARAM.contract_hi] = c[:, 0], c[:, 1]
    else:
        p[:, HUMAN_PARAM.contract_lo], p[:, HUMAN_PARAM.contract_hi] = -np.inf, np.inf
    p[:, HUMAN_PARAM.contract_k] = human.contracture_stiffness_nm_per_rad
    p[:, HUMAN_PARAM.own_weight] = human.own_weight
    p[:, HUMAN_PARAM.follows] = 1.0 if human.follows_reference else 0.0
    p[:, HUMAN_PARAM.involuntary] = float(passive_k > 0 or passive_d > 0 or human.rigidity_torque_nm > 0
                                or human.spasticity_reflex_stiffness_nm_per_rad > 0 or human.tremor_amplitude_nm > 0
                                or human.contracture_range_deg is not None)
    table = None
    if s.human_torque_csv is not None:
        t, v = read_profile_csv(s.human_torque_csv, joint_names)
        p[:, HUMAN_PARAM.rows] = nstep
        table = (s.human_torque_scale * resample(t, v, nstep, dt))[:, :, None]  # (rows, ndof, 1)
    # the delay rings hold what the person reads late: a delay of n ticks reads n ticks back (n + 1
    # slots); only the delays this person has (the voluntary loop's, the reflex's)
    delay = round(human.reaction_delay_ms * 1e-3 / dt) if volitional else 0
    reflex = round(human.reflex_delay_ms * 1e-3 / dt) if human.spasticity_reflex_stiffness_nm_per_rad > 0 else 0
    ring = max(delay, reflex) + 1
    p[:, HUMAN_PARAM.ring_length] = ring
    return p, table, np.zeros((ndof, HUMAN_STATE.ring + 3 * ring))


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
