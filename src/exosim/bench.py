"""`exosim bench`: the closed loop's speed against MuJoCo's own, measured in one process.

The machines this runs on are shared and noisy, so every figure that matters is a ratio against a
baseline measured in the same process, seconds apart:

  (a) open_loop_us_per_env_step     MuJoCo's open-loop `mujoco.rollout` (C, thread pool), the same
                                    thread count and batch size, controls held at the gravity torque
  (b) closed_loop_us_per_env_step   the full HAIPC closed loop (exosim.simulate, compiled engine,
                                    no traces) on the same batch size
  (c) single_episode_s              one 20 s HAIPC episode alone (a batch of one)
  (d) bare_step_loop_s              a bare Python loop of 20 000 `mujoco.mj_step` calls
  closed_over_open = b / a,  single_over_bare = c / d

Each measurement is the best of `repeats` runs (the least disturbed by other load). Compilation
is excluded: a warm-up run precedes the timed ones.
"""

from __future__ import annotations

import dataclasses
import os
import time

import mujoco
import mujoco.rollout
import numpy as np

from exosim.arm import Arm
from exosim.control.hybrid import ControllerConfig, ControllerKind
from exosim.scenarios import paper_scenario
from exosim.simulate import Episode, simulate


def _best(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run_bench(arm: Arm, *, batch_size: int = 1024, closed_loop_ticks: int = 2000, repeats: int = 3,
              nthread: int | None = None) -> dict:
    """Measure (a)-(d) and the ratios. Returns the JSON-ready dict."""
    nthread = nthread or os.cpu_count() or 1
    m = arm.model
    scenario = paper_scenario("isotonic", arm.ndof)
    haipc = ControllerConfig(kind=ControllerKind.HAIPC)

    # (a) open loop: rollout of batch_size envs holding the rest pose with the gravity torque
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    hold = np.zeros(m.nu)
    hold[arm.actuator_of_joint] = d.qfrc_bias[:arm.ndof] / arm.gear
    nstep = closed_loop_ticks
    control = np.tile(hold, (batch_size, nstep, 1))
    initial = np.tile(state0, (batch_size, 1))
    out_state = np.empty((batch_size, nstep, state0.size))
    out_sens = np.empty((batch_size, nstep, m.nsensordata))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with mujoco.rollout.Rollout(nthread=nthread) as pool:
        def open_loop():
            pool.rollout([m] * batch_size, datas, initial, control, state=out_state, sensordata=out_sens)
        open_loop()
        open_s = _best(open_loop, repeats)
    open_us = open_s / (batch_size * nstep) * 1e6
    del out_state

    # (b) closed loop at the same batch size
    short = dataclasses.replace(scenario, duration_s=closed_loop_ticks * 1e-3)
    batch = [Episode(arm, short, haipc, f"bench/{i}") for i in range(batch_size)]
    simulate(batch[:2], record=False, nthread=nthread)  # compile / warm up
    closed_s = _best(lambda: simulate(batch, record=False, nthread=nthread), repeats)
    closed_us = closed_s / (batch_size * closed_loop_ticks) * 1e6

    # (c) one 20 s episode alone; (d) a bare mj_step loop of as many steps
    single = [Episode(arm, scenario, haipc, "bench/single")]
    single_s = _best(lambda: simulate(single, record=False, nthread=nthread), repeats)
    nsingle = round(scenario.duration_s * 1000)

    def bare():
        dd = mujoco.MjData(m)
        dd.ctrl[:] = hold
        for _ in range(nsingle):
            mujoco.mj_step(m, dd)
    bare_s = _best(bare, repeats)

    return {
        "open_loop_us_per_env_step": open_us,
        "closed_loop_us_per_env_step": closed_us,
        "batch_size": batch_size,
        "single_episode_s": single_s,
        "bare_step_loop_s": bare_s,
        "closed_over_open": closed_us / open_us,
        "single_over_bare": single_s / bare_s,
        "threads": nthread,
        "closed_loop_ticks": closed_loop_ticks,
        "repeats": repeats,
        "model": str(arm.path),
    }


def format_bench(r: dict) -> str:
    return "\n".join([
        f"exosim bench on {os.path.basename(r['model'])}, {r['threads']} threads, best of {r['repeats']}",
        f"  (a) open-loop mujoco.rollout      {r['open_loop_us_per_env_step']:8.3f} us/env-step  (N={r['batch_size']})",
        f"  (b) HAIPC closed loop             {r['closed_loop_us_per_env_step']:8.3f} us/env-step  (N={r['batch_size']})",
        f"  (c) one 20 s episode alone        {r['single_episode_s']:8.3f} s",
        f"  (d) bare Python mj_step loop      {r['bare_step_loop_s']:8.3f} s  (20 000 steps)",
        f"  closed_over_open = b/a = {r['closed_over_open']:.3f}   (target <= 1.5)",
        f"  single_over_bare = c/d = {r['single_over_bare']:.3f}   (target <= 5)",
    ])
