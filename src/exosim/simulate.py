"""The batched 1 kHz closed loop: the controller stack on whole arrays, MuJoCo stepping in C.

At every tick k (time k * 1 ms), for all episodes of the batch at once:
  1. read theta, theta' from the MuJoCo states; compute tau_G(theta), M_ii(theta) from the models;
  2. evaluate the exercise: theta_r, theta_r', and the human torque tau_ext;
  3. run the controller stack (control.hybrid), which returns the saturated motor torque;
  4. step every episode's MuJoCo model by one timestep in one `mujoco.rollout` call (nstep=1,
     a thread pool), with the motor torque as `ctrl` and the human torque as `qfrc_applied`
     (the human never acts through the motors);
  5. check each new state; a diverged episode stops there (see below) while the rest go on.

An episode that diverges (a non-finite torque or state, or |theta'| above `DIVERGENCE_SPEED`) is
marked with the time and the reason. From then on MuJoCo is handed its last good state with zero
torque, so it never sees a bad value (which it would otherwise warn about and, with auto-reset on,
silently reset); its traces are NaN and its metrics cover the ticks before the divergence.

A single episode is a batch of one, through the same code.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Callable, Sequence

import mujoco
import mujoco.rollout
import numpy as np

from exosim.arm import CONTROL_TIMESTEP_S, Arm
from exosim.control.hybrid import ControllerConfig, HybridController
from exosim.errors import ConfigError
from exosim.metrics import MetricAccumulator
from exosim.scenarios import Scenario, ScenarioBatch

DIVERGENCE_SPEED = 1e3
"""rad/s. No arm moves at this speed: a joint above it has numerically diverged."""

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


class BatchStepper:
    """Steps a batch of MuJoCo models one timestep at a time with `mujoco.rollout`."""

    def __init__(self, models: Sequence[mujoco.MjModel], nthread: int | None = None):
        self.models = list(models)
        m0 = self.models[0]
        spec = mujoco.mjtState
        self.state_size = mujoco.mj_stateSize(m0, spec.mjSTATE_FULLPHYSICS)
        self.control_spec = int(spec.mjSTATE_CTRL | spec.mjSTATE_QFRC_APPLIED)
        for m in self.models[1:]:
            if (mujoco.mj_stateSize(m, spec.mjSTATE_FULLPHYSICS) != self.state_size
                    or m.nu != m0.nu or m.nv != m0.nv or m.nsensordata != m0.nsensordata):
                raise ConfigError("all arms of one batch must have the same numbers of joints, "
                                  "actuators and sensors")
        self.qpos_at = mujoco.mj_stateSize(m0, spec.mjSTATE_TIME)
        self.qvel_at = self.qpos_at + m0.nq
        n = len(self.models)
        self.nthread = max(1, min(nthread or os.cpu_count() or 1, n))
        self.pool = mujoco.rollout.Rollout(nthread=self.nthread)
        self.datas = [mujoco.MjData(m0) for _ in range(self.nthread)]
        self.control = np.zeros((n, 1, m0.nu + m0.nv))
        self.next_state = np.zeros((n, 1, self.state_size))
        self.sensordata = np.zeros((n, 1, m0.nsensordata))

    def initial_state(self, qpos: np.ndarray) -> np.ndarray:
        """Full physics states (nbatch, nstate) at rest at the given joint angles."""
        out = np.empty((len(self.models), self.state_size))
        for i, m in enumerate(self.models):
            d = mujoco.MjData(m)
            d.qpos[:] = qpos[i]
            mujoco.mj_forward(m, d)
            mujoco.mj_getState(m, d, out[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return out

    def step(self, state: np.ndarray) -> np.ndarray:
        """Advance every state by one timestep with `self.control`; returns (nbatch, nstate)."""
        self.pool.rollout(self.models, self.datas, state, self.control, control_spec=self.control_spec,
                          skip_checks=True, nstep=1, state=self.next_state, sensordata=self.sensordata)
        return self.next_state[:, 0, :]

    def close(self) -> None:
        self.pool.close()


def simulate(episodes: Sequence[Episode], *, record: bool = True, nthread: int | None = None,
             progress: Callable[[int], None] | None = None) -> BatchResult:
    """Run a batch of episodes together, tick by tick.

    Args:
      episodes: the batch (all arms with the same number of joints).
      record: keep per-tick traces of `TRACE_SIGNALS` (memory nbatch * nstep * ndof * 15 * 8 B).
      nthread: MuJoCo stepping threads (default: all cores).
      progress: called with the number of ticks done, every 100 ticks.
    """
    if not episodes:
        raise ConfigError("no episodes to simulate")
    arms = [e.arm for e in episodes]
    ndof = arms[0].ndof
    if any(a.ndof != ndof for a in arms):
        raise ConfigError("all arms of one batch must have the same number of joints")
    dt = CONTROL_TIMESTEP_S
    nbatch = len(episodes)
    scen = ScenarioBatch([e.scenario for e in episodes], ndof, dt)
    nstep = int(scen.nstep.max())
    nominal_m = np.stack([a.mass_diagonal_at() for a in arms])
    limits = np.stack([a.torque_limits for a in arms])
    controller = HybridController([e.controller for e in episodes], nominal_m, limits, dt)
    stepper = BatchStepper([a.model for a in arms], nthread)
    tree_groups = _group_by_tree(arms)
    act_of_joint = np.stack([a.actuator_of_joint for a in arms])
    gear = np.stack([a.gear for a in arms])
    rows = np.arange(nbatch)[:, None]

    state = stepper.initial_state(scen.initial)
    qpos = slice(stepper.qpos_at, stepper.qpos_at + ndof)
    qvel = slice(stepper.qvel_at, stepper.qvel_at + ndof)
    controller.reset(state[:, qpos], state[:, qvel])
    acc = MetricAccumulator(nbatch, ndof)
    traces = {s: np.full((nbatch, nstep, ndof), np.nan) for s in TRACE_SIGNALS} if record else None
    diverged = np.zeros(nbatch, dtype=bool)
    diverged_step = np.full(nbatch, -1)
    reasons = [""] * nbatch
    frozen = state.copy()
    episode_len = scen.nstep[:, None]
    nu = stepper.control.shape[2] - ndof

    with np.errstate(all="ignore"):
        for k in range(nstep):
            theta, theta_dot = state[:, qpos], state[:, qvel]
            gravity, mass_diag = _model_terms(tree_groups, arms, theta, nbatch, ndof)
            theta_r, theta_r_dot = scen.reference(k)
            tau_human = scen.human_torque(k)
            out = controller.step(k, theta, theta_dot, theta_r, theta_r_dot, gravity, mass_diag)

            bad_torque = ~np.all(np.isfinite(out.tau), axis=1) & ~diverged
            if bad_torque.any():
                _mark(bad_torque, k, "non-finite motor torque from the controller", diverged, diverged_step, reasons)
            valid = (~diverged[:, None]) & (k < episode_len)
            acc.add(valid, theta, out.theta_d, out.tau_hat, tau_human, out.tau, gravity,
                    out.saturated, out.stable)
            if record:
                live = valid[:, 0]
                for name, value in (("q", theta), ("qd", theta_dot), ("q_reference", theta_r),
                                    ("q_reference_dot", theta_r_dot), ("q_desired", out.theta_d),
                                    ("q_desired_dot", out.theta_d_dot), ("tau_human", tau_human),
                                    ("tau_hat", out.tau_hat), ("tau", out.tau), ("tau_pd", out.tau_pd),
                                    ("tau_impedance", out.tau_impedance), ("tau_gravity", gravity),
                                    ("damping", out.damping), ("stiffness", out.stiffness),
                                    ("switch_state", out.switch_state)):
                    traces[name][live, k] = value[live]

            ctrl = np.zeros((nbatch, nu))
            ctrl[rows, act_of_joint] = out.tau / gear
            stepper.control[:, 0, :nu] = np.where(diverged[:, None], 0.0, ctrl)
            stepper.control[:, 0, nu:] = np.where(diverged[:, None], 0.0, tau_human)
            state_in = np.where(diverged[:, None], frozen, state)
            new_state = stepper.step(state_in)

            speed = np.abs(new_state[:, qvel])
            bad_state = ~np.all(np.isfinite(new_state), axis=1) & ~diverged
            too_fast = np.any(speed > DIVERGENCE_SPEED, axis=1) & ~diverged & ~bad_state
            if bad_state.any():
                _mark(bad_state, k + 1, "non-finite joint state", diverged, diverged_step, reasons)
            if too_fast.any():
                _mark(too_fast, k + 1, f"joint speed above {DIVERGENCE_SPEED:g} rad/s", diverged,
                      diverged_step, reasons)
            ok = ~diverged
            frozen[ok] = state_in[ok]
            state = np.where(diverged[:, None], frozen, new_state)
            if progress is not None and (k + 1) % 100 == 0:
                progress(k + 1)
    stepper.close()
    metrics = acc.result()
    return BatchResult(
        names=tuple(e.name for e in episodes), joint_names=arms[0].joint_names, dt=dt, nstep=nstep,
        metrics=metrics, diverged=diverged,
        diverged_time_s=np.where(diverged, diverged_step * dt, np.nan),
        diverged_reason=tuple(reasons), traces=traces, time_s=np.arange(nstep) * dt)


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
        return groups[0][0].gravity_and_mass_diagonal(theta)
    gravity = np.empty((nbatch, ndof))
    mass = np.empty((nbatch, ndof))
    for arm, idx in groups:
        gravity[idx], mass[idx] = arm.gravity_and_mass_diagonal(theta[idx])
    return gravity, mass
