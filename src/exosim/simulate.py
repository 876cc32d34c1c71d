"""The batched 1 kHz closed loop: the controller stack and MuJoCo's step for many episodes at once.

At every tick k (time k * 1 ms), for every episode of the batch:
  1. read theta, theta' from the episode's MuJoCo state; compute tau_G(theta), M_ii(theta) from its
     model;
  2. evaluate the exercise: theta_r, theta_r', and the human torque tau_ext;
  3. run the controller stack (control.hybrid), which returns the saturated motor torque;
  4. step MuJoCo by one timestep with the motor torque as `ctrl` and the human torque as
     `qfrc_applied` (the human never acts through the motors);
  5. check the new state; a diverged episode stops there while the rest go on.

Two engines run this loop. "compiled" (the default, exosim.kernel) runs blocks of ticks in numba,
calling MuJoCo's C step directly, one thread per chunk of the batch. "reference" runs the numpy
modules one array operation at a time over the batch and steps each episode with `mujoco.mj_step`
from Python: slow, plain, and what the tests compare the compiled engine with.

An episode that diverges (a non-finite torque or state, or |theta'| above `DIVERGENCE_SPEED`) is
marked with the time and the reason and is not stepped again: MuJoCo never sees a bad value (which
it would warn about and, with auto-reset on, silently reset). Its traces are NaN from then on and
its metrics cover the ticks before the divergence.

A single episode is a batch of one, through the same code.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Callable, Sequence

import mujoco
import numpy as np

from exosim.arm import CONTROL_TIMESTEP_S, Arm
from exosim import safety
from exosim.control.hybrid import ControllerConfig, HybridController
from exosim.errors import ConfigError
from exosim.metrics import MetricAccumulator, metrics_from_sums
from exosim.faults import FaultConfig, FaultNoise
from exosim.safety import SafetyConfig
from exosim.scenarios import Scenario, ScenarioBatch

DIVERGENCE_SPEED = 1e3
"""rad/s. No arm moves at this speed: a joint above it has numerically diverged."""

DIVERGENCE_REASONS = ("", "non-finite motor torque from the controller", "non-finite joint state",
                      f"joint speed above {DIVERGENCE_SPEED:g} rad/s")
"""Why an episode diverged, by code (exosim.kernel's R_NONE, R_TORQUE, R_STATE, R_SPEED)."""

TRACE_SIGNALS = ("q", "qd", "q_reference", "q_reference_dot", "q_desired", "q_desired_dot",
                 "tau_human", "tau_hat", "tau", "tau_pd", "tau_impedance", "tau_gravity",
                 "damping", "stiffness", "switch_state")
"""Signals kept per tick when traces are recorded, each (nbatch, nstep, ndof)."""


@dataclasses.dataclass(frozen=True)
class Episode:
    """One simulated exercise: an arm, an exercise, a controller."""

    arm: Arm
    scenario: Scenario
    controller: ControllerConfig
    name: str = ""
    safety: SafetyConfig = SafetyConfig()
    faults: FaultConfig = FaultConfig()


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """What a batch produced.

    Attributes:
      names: (nbatch,) episode names.
      joint_names: (ndof,) joint names of the (first) arm.
      dt: s.  nstep: ticks of the longest episode.
      metrics: name -> (nbatch, ndof) array (see exosim.metrics).
      diverged: (nbatch,) bool.  diverged_time_s: (nbatch,) s, NaN if not diverged.
      diverged_reason: (nbatch,) str, "" if not diverged.
      traces: signal name -> (nbatch, nstep, ndof), or None if not recorded.
      time_s: (nstep,) tick times.
      safety_stop, safety_stop_time_s, safety_stop_reason: the supervisor's protective stops.
    """

    names: tuple[str, ...]
    joint_names: tuple[str, ...]
    dt: float
    nstep: int
    metrics: dict
    diverged: np.ndarray
    diverged_time_s: np.ndarray
    diverged_reason: tuple[str, ...]
    traces: dict | None
    time_s: np.ndarray
    safety_stop: np.ndarray = None          # (nbatch,) bool: a protective stop latched
    safety_stop_time_s: np.ndarray = None   # (nbatch,) s, NaN if none
    safety_stop_reason: tuple = ()          # (nbatch,) str: which limit at which joint


def _check_compatible(models: Sequence[mujoco.MjModel]) -> None:
    m0 = models[0]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for m in models[1:]:
        if (mujoco.mj_stateSize(m, spec) != mujoco.mj_stateSize(m0, spec) or m.nu != m0.nu
                or m.nv != m0.nv or m.nq != m0.nq):
            raise ConfigError("all arms of one batch must have the same numbers of joints and actuators")


def _initial_states(models, qpos, spec) -> np.ndarray:
    """MuJoCo states (nbatch, nstate) for `spec`, at rest at the given joint angles, kinematics
    computed. One mjData per distinct model serves every episode of it."""
    scratch: dict[int, mujoco.MjData] = {}
    out = np.empty((len(models), mujoco.mj_stateSize(models[0], spec)))
    for i, (m, q) in enumerate(zip(models, qpos)):
        d = scratch.get(id(m))
        if d is None:
            d = scratch[id(m)] = mujoco.MjData(m)
        mujoco.mj_resetData(m, d)
        d.qpos[:len(q)] = q
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, out[i], spec)
    return out


ENGINES = ("compiled", "reference")


def simulate(episodes: Sequence[Episode], *, record: bool = True, nthread: int | None = None,
             progress: Callable[[int], None] | None = None, engine: str = "compiled") -> BatchResult:
    """Run a batch of episodes together, tick by tick.

    Args:
      episodes: the batch (all arms with the same number of joints).
      record: keep per-tick traces of `TRACE_SIGNALS` (memory nbatch * nstep * ndof * 15 * 8 B).
      nthread: MuJoCo stepping threads (default: all cores).
      progress: called with the number of ticks done, every 100 ticks.
      engine: "compiled" (exosim.kernel, numba) or "reference" (the numpy modules, one array
        operation at a time; slower, kept to check the kernel against).
    """
    if not episodes:
        raise ConfigError("no episodes to simulate")
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine '{engine}' (choose from {', '.join(ENGINES)})")
    arms = [e.arm for e in episodes]
    ndof = arms[0].ndof
    if any(a.ndof != ndof for a in arms):
        raise ConfigError("all arms of one batch must have the same number of joints")
    dt = CONTROL_TIMESTEP_S
    nbatch = len(episodes)
    scen = ScenarioBatch([e.scenario for e in episodes], ndof, dt)
    nstep = int(scen.nstep.max())
    nominal_m = np.stack([a.rest_mass_matrix for a in arms])
    for e in episodes:
        e.faults.validate()
    # an actuator-saturation fault lowers the limits the controller's commands are clipped to
    limits = np.stack([a.torque_limits * e.faults.torque_limit_scale for a, e in zip(arms, episodes)])
    controller = HybridController([e.controller for e in episodes], nominal_m, limits, dt)
    models = [a.model for a in arms]
    _check_compatible(models)
    run = _run_compiled if engine == "compiled" else _run_reference
    metrics, traces, diverged, diverged_step, reasons, stop_step, stop_reason = run(
        episodes, scen, controller, models, nstep, record, progress, nthread)
    return BatchResult(
        names=tuple(e.name for e in episodes), joint_names=arms[0].joint_names, dt=dt, nstep=nstep,
        metrics=metrics, diverged=diverged,
        diverged_time_s=np.where(diverged, diverged_step * dt, np.nan),
        diverged_reason=tuple(reasons), traces=traces, time_s=np.arange(nstep) * dt,
        safety_stop=stop_step >= 0, safety_stop_time_s=np.where(stop_step >= 0, stop_step * dt, np.nan),
        safety_stop_reason=tuple(stop_reason))


BLOCK_TICKS = 1000
"""The compiled engine returns to Python every this many ticks (progress, Ctrl-C)."""


def _run_compiled(episodes, scen, controller, models, nstep, record, progress, nthread):
    import numba

    from exosim import kernel

    nbatch, ndof = controller.kp.shape
    m0 = models[0]
    qpos_at = mujoco.mj_stateSize(m0, mujoco.mjtState.mjSTATE_TIME)
    qvel_at = qpos_at + m0.nq
    state = _initial_states(models, scen.initial, kernel.STATE_SPEC)
    nthread = max(1, min(nthread or os.cpu_count() or 1, nbatch, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(nthread)
    chunk_start = np.linspace(0, nbatch, nthread + 1).round().astype(np.int64)
    chunk_data = [mujoco.MjData(models[chunk_start[c]]) for c in range(nthread)]
    arms = [e.arm for e in episodes]
    safety_arrays = _safety_arrays(episodes, arms)
    faults = [e.faults for e in episodes]
    packed = kernel.PackedBatch(arms, controller, scen, safety_arrays, faults)
    noise_source = FaultNoise(faults, ndof)
    max_sensor = max(f.sensor_delay_ticks for f in faults)
    max_act = max(f.actuator_delay_ticks for f in faults)
    sensor_hist = np.empty((nbatch, max_sensor + 1, ndof, 2))
    sensor_hist[..., 0] = state[:, None, qpos_at:qpos_at + ndof]  # before any measurement: the initial state
    sensor_hist[..., 1] = state[:, None, qvel_at:qvel_at + ndof]
    act_hist = np.zeros((nbatch, max_act + 1, ndof))
    cstate = packed.initial_controller_state(state[:, qpos_at:qpos_at + ndof],
                                             state[:, qvel_at:qvel_at + ndof], controller.rls_beta0)
    acc = np.zeros((nbatch, ndof, kernel.NACC))
    traces = np.full((nbatch, nstep, ndof, kernel.NSIG), np.nan) if record else np.zeros((1, 1, 1, kernel.NSIG))
    diverged = np.zeros(nbatch, dtype=np.bool_)
    diverged_step = np.full(nbatch, -1, dtype=np.int64)
    reason = np.zeros(nbatch, dtype=np.int64)
    stop_step = np.full(nbatch, -1, dtype=np.int64)
    stop_code = np.zeros(nbatch, dtype=np.int64)
    stop_joint = np.zeros(nbatch, dtype=np.int64)
    nu = m0.nu
    control = np.zeros((nbatch, nu + ndof))
    t = packed.tree
    model_ptr = np.array([m._address for m in models], dtype=np.int64)
    data_ptr = np.array([d._address for d in chunk_data], dtype=np.int64)
    args = (model_ptr, data_ptr, chunk_start, state, np.empty_like(state), qpos_at, qvel_at,
            DIVERGENCE_SPEED, packed.params, packed.flags, cstate, acc, packed.win_start, packed.win_end,
            packed.win_torque, packed.act_of_joint, nu, control, traces, record, diverged,
            diverged_step, reason, stop_step, stop_code, stop_joint)
    tree_args = (t["parent"], t["pos"], t["rot"], t["dof"], t["jpos"], t["jaxis"],
            t["qpos0"], t["mass"], t["com"], t["inertia"], t["moved"], t["armature"], t["gravity"],
            controller.dt)
    for k0 in range(0, nstep, BLOCK_TICKS):
        k1 = min(nstep, k0 + BLOCK_TICKS)
        noise, uniform = noise_source.block(k1 - k0)
        kernel.run_block(k0, k1, *args, noise, uniform, sensor_hist, act_hist, *tree_args)
        if progress is not None:
            progress(k1)
    metrics = metrics_from_sums(
        acc[..., kernel.A_COUNT], position_abs=acc[..., kernel.A_POS], torque_abs=acc[..., kernel.A_TORQUE],
        control_abs=acc[..., kernel.A_CONTROL], saturated=acc[..., kernel.A_SAT], stable=acc[..., kernel.A_STABLE],
        breach={"range": acc[..., kernel.A_RANGE], "speed": acc[..., kernel.A_SPEED],
                "interaction": acc[..., kernel.A_INTERACTION]})
    trace_dict = {name: traces[..., c] for c, name in enumerate(TRACE_SIGNALS)} if record else None
    reasons = [DIVERGENCE_REASONS[r] for r in reason]
    stop_reason = [f"{safety.BREACH_TEXT[safety.Breach(c)]} at {arms[i].joint_names[j]}" if st >= 0 else ""
                   for i, (st, c, j) in enumerate(zip(stop_step, stop_code, stop_joint))]
    return metrics, trace_dict, diverged, diverged_step, reasons, stop_step, stop_reason


def _run_reference(episodes, scen, controller, models, nstep, record, progress, nthread):
    arms = [e.arm for e in episodes]
    nbatch, ndof = controller.kp.shape
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART
    datas = []
    for m, st in zip(models, _initial_states(models, scen.initial, full)):
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, st, full)
        datas.append(d)
    tree_groups = _group_by_tree(arms)
    theta = np.array([d.qpos[:ndof] for d in datas])
    theta_dot = np.array([d.qvel[:ndof] for d in datas])
    controller.reset(theta, theta_dot)
    from exosim.faults import Sensing
    faults = [e.faults for e in episodes]
    sensing = Sensing(faults, theta, theta_dot, controller.dt)
    noise_source = FaultNoise(faults, ndof)
    acc = MetricAccumulator(nbatch, ndof)
    traces = {s: np.full((nbatch, nstep, ndof), np.nan) for s in TRACE_SIGNALS} if record else None
    diverged = np.zeros(nbatch, dtype=bool)
    diverged_step = np.full(nbatch, -1)
    reasons = [""] * nbatch
    episode_len = scen.nstep[:, None]
    rom, speed_limit, interaction_limit, safety_mode = _safety_arrays(episodes, arms)
    stop_step = np.full(nbatch, -1)
    stop_reason = [""] * nbatch

    with np.errstate(all="ignore"):
        for k in range(nstep):
            if k % BLOCK_TICKS == 0:
                noise, uniform = noise_source.block(min(BLOCK_TICKS, nstep - k))
            true_theta = np.array([d.qpos[:ndof] for d in datas])
            true_theta_dot = np.array([d.qvel[:ndof] for d in datas])
            theta, theta_dot = sensing.measure(k, true_theta, true_theta_dot, noise[:, k % BLOCK_TICKS],
                                               uniform[:, k % BLOCK_TICKS])
            gravity, mass_matrix = _model_terms(tree_groups, arms, theta, nbatch, ndof)
            gravity, mass_matrix = gravity * sensing.mass_scale, mass_matrix * sensing.mass_scale[..., None]
            theta_r, theta_r_dot = scen.reference(k)
            tau_human = scen.human_torque(k)
            tau_hat = controller.observe(theta, mass_matrix)
            breach = safety.breaches(theta, theta_dot, tau_hat, rom[..., 0], rom[..., 1], speed_limit, interaction_limit)
            breach = np.where(safety_mode[:, None] == safety.SafetyMode.OFF, 0, breach)
            new_stop = (safety_mode == safety.SafetyMode.STOP) & (stop_step < 0) & np.any(breach > 0, axis=1) & ~diverged
            for i in np.flatnonzero(new_stop):
                j = int(np.flatnonzero(breach[i])[0])
                stop_step[i], stop_reason[i] = k, f"{safety.BREACH_TEXT[safety.Breach(breach[i, j])]} at {arms[i].joint_names[j]}"
            stopped = (stop_step >= 0)[:, None]
            out = controller.step(k, theta, theta_dot, theta_r, theta_r_dot, gravity, mass_matrix, stopped)
            applied = sensing.actuate(k, out.tau)
            out = out._replace(tau=applied)

            bad_torque = ~np.all(np.isfinite(out.tau), axis=1) & ~diverged
            if bad_torque.any():
                _mark(bad_torque, k, DIVERGENCE_REASONS[1], diverged, diverged_step, reasons)
            valid = (~diverged[:, None]) & (k < episode_len)
            acc.add(valid, true_theta, out.theta_d, out.tau_hat, tau_human, out.tau, gravity,
                    out.saturated, out.stable, breach)
            if record:
                live = valid[:, 0]
                for name, value in (("q", true_theta), ("qd", true_theta_dot), ("q_reference", theta_r),
                                    ("q_reference_dot", theta_r_dot), ("q_desired", out.theta_d),
                                    ("q_desired_dot", out.theta_d_dot), ("tau_human", tau_human),
                                    ("tau_hat", out.tau_hat), ("tau", out.tau), ("tau_pd", out.tau_pd),
                                    ("tau_impedance", out.tau_impedance), ("tau_gravity", gravity),
                                    ("damping", out.damping), ("stiffness", out.stiffness),
                                    ("switch_state", out.switch_state)):
                    traces[name][live, k] = value[live]
            for i in np.flatnonzero(valid[:, 0]):
                arm, d = arms[i], datas[i]
                d.ctrl[arm.actuator_of_joint] = out.tau[i] / arm.gear
                d.qfrc_applied[:ndof] = tau_human[i]
                mujoco.mj_step(arm.model, d)
                if k + 1 == sensing.nan_state[i]:  # exosim.faults: the injected numerical fault
                    d.qpos[0] = np.nan
                if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                    _mark(np.arange(nbatch) == i, k + 1, DIVERGENCE_REASONS[2], diverged, diverged_step, reasons)
                elif np.any(np.abs(d.qvel) > DIVERGENCE_SPEED):
                    _mark(np.arange(nbatch) == i, k + 1, DIVERGENCE_REASONS[3], diverged,
                          diverged_step, reasons)
            if progress is not None and (k + 1) % 100 == 0:
                progress(k + 1)
    return acc.result(), traces, diverged, diverged_step, reasons, stop_step, stop_reason


def _safety_arrays(episodes, arms):
    """Per-episode supervisor limits: rom (nbatch, ndof, 2) rad, speed and interaction limits
    (nbatch, ndof), mode (nbatch,)."""
    for e in episodes:
        e.safety.validate()
    rom = np.stack([e.safety.limits(a.joint_ranges) for e, a in zip(episodes, arms)])
    ndof = rom.shape[1]
    speed = np.array([[e.safety.speed_limit_rad_s] * ndof for e in episodes])
    interaction = np.array([[e.safety.interaction_limit_nm] * ndof for e in episodes])
    mode = np.array([int(safety.SafetyMode.parse(e.safety.mode)) for e in episodes])
    return rom, speed, interaction, mode


def _mark(which, k, reason, diverged, diverged_step, reasons) -> None:
    for i in np.flatnonzero(which):
        diverged[i] = True
        diverged_step[i] = k
        reasons[i] = reason


def _group_by_tree(arms: Sequence[Arm]):
    """Episodes that share one arm object share one batched model-term evaluation."""
    groups: dict[int, list[int]] = {}
    for i, a in enumerate(arms):
        groups.setdefault(id(a), []).append(i)
    return [(arms[idx[0]], np.array(idx)) for idx in groups.values()]


def _model_terms(groups, arms, theta, nbatch, ndof):
    if len(groups) == 1:
        return groups[0][0].gravity_and_mass_matrix(theta)
    gravity = np.empty((nbatch, ndof))
    mass = np.empty((nbatch, ndof, ndof))
    for arm, idx in groups:
        gravity[idx], mass[idx] = arm.gravity_and_mass_matrix(theta[idx])
    return gravity, mass
