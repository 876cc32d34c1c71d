"""`exosim bench`: the closed loop's speed against MuJoCo's own, measured in one process.

The machines this runs on are shared and noisy, so every figure that matters is a ratio against a
baseline measured in the same process, interleaved with it (A B A B ...), and reported as the
median of the per-round ratios with their min and max, so that one disturbed moment does not
decide the figure:

  (a) open_loop_us_per_env_step     MuJoCo's open-loop `mujoco.rollout` (C, thread pool), the same
                                    thread count and batch size, controls held at the gravity torque
  (b) closed_loop_us_per_env_step   the full HAIPC closed loop (exosim.simulate, no traces) on the
                                    same batch size
  (c) single_episode_s              one 20 s HAIPC episode alone (a batch of one), whole call
  (d) bare_step_loop_s              a bare Python loop of 20 000 `mujoco.mj_step` calls
  (e) env_steps_per_s_n1             exosim.env's agent steps per second, one environment, 100 Hz
  (f) env_steps_per_s_n{N}           the same for N environments (one batch), counting every copy
  (g) coupled_*                      (a) and (b) again on a coupled model (`exosim model --human`:
                                    exoskeleton + human arm + cuffs, 4 joints, 2 motors), its
                                    controller on its nominal model
  closed_over_open = b / a,  single_over_bare = c / d,
  env_over_closed = the environment's time per env-tick at N over the plain closed loop's on the
                    same episodes (zero actions on HAIPC: the cost of stepping at 100 Hz)

Compilation is excluded: a warm-up run precedes the timed ones.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time

import mujoco
import mujoco.rollout
import numpy as np

from exosim.arm import Arm
from exosim.controllers import ControllerConfig, ControllerKind
from exosim.scenarios import paper_scenario
from exosim.simulate import Episode, simulate


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _summary(ratios) -> dict:
    return {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)}


def run_bench(arm: Arm, *, batch_size: int = 1024, closed_loop_ticks: int = 2000, repeats: int = 5,
              nthread: int | None = None) -> dict:
    """Measure (a)-(d) in `repeats` interleaved rounds. Returns the JSON-ready dict."""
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
    hold[arm.actuator_of_joint] = arm.terms(m.qpos0[arm.joints.qpos][None])[0][0] / arm.gear
    nstep = closed_loop_ticks
    control = np.tile(hold, (batch_size, nstep, 1))
    initial = np.tile(state0, (batch_size, 1))
    out_state = np.empty((batch_size, nstep, state0.size))
    out_sens = np.empty((batch_size, nstep, m.nsensordata))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    short = dataclasses.replace(scenario, duration_s=closed_loop_ticks * 1e-3)
    batch = [Episode(arm, short, haipc, f"bench/{i}") for i in range(batch_size)]
    single = [Episode(arm, scenario, haipc, "bench/single")]
    nsingle = scenario.nstep(1e-3)

    def bare():
        dd = mujoco.MjData(m)
        dd.ctrl[:] = hold
        for _ in range(nsingle):
            mujoco.mj_step(m, dd)

    from exosim.env.core import EnvConfig, ExoBatch
    env_cfg = EnvConfig(scenario="isotonic", controller="haipc", action="torque",
                        settings={"scenario.duration_s": closed_loop_ticks * 1e-3})
    env_batch = ExoBatch(batch_size, env_cfg, nthread=nthread)
    env_single = ExoBatch(1, env_cfg, nthread=1)
    env_episodes = [env_batch.episode(s) for s in range(batch_size)]
    nsteps = closed_loop_ticks // env_cfg.ticks_per_action

    def env_run(core, n):
        core.reset(list(range(n)))
        zero = np.zeros((n, core.naction))
        for _ in range(nsteps):
            core.step(zero)

    import tempfile

    from exosim.anthropometry import write_coupled_model
    from exosim.arm import load_arm
    tmp = tempfile.TemporaryDirectory()
    write_coupled_model(f"{tmp.name}/coupled.xml", 1.741, 73.0)
    coupled = load_arm(f"{tmp.name}/coupled.xml")
    cm = coupled.model
    cd = mujoco.MjData(cm)
    mujoco.mj_forward(cm, cd)
    cstate0 = np.zeros(mujoco.mj_stateSize(cm, spec))
    mujoco.mj_getState(cm, cd, cstate0, spec)
    chold = np.zeros(cm.nu)
    chold[coupled.actuator_of_joint] = load_arm(coupled.controller_model_path).terms(np.zeros((1, coupled.ndof)))[0][0]
    ccontrol = np.tile(chold, (batch_size, nstep, 1))
    cinitial = np.tile(cstate0, (batch_size, 1))
    cout_state = np.empty((batch_size, nstep, cstate0.size))
    cout_sens = np.empty((batch_size, nstep, cm.nsensordata))
    cdatas = [mujoco.MjData(cm) for _ in range(nthread)]
    cbatch = [Episode(coupled, short, haipc, f"bench/coupled/{i}") for i in range(batch_size)]

    rows = []
    with mujoco.rollout.Rollout(nthread=nthread) as pool:
        def open_loop():
            pool.rollout([m] * batch_size, datas, initial, control, state=out_state, sensordata=out_sens)
        open_loop()
        simulate(batch[:2], record=False, nthread=nthread)  # compile / warm up

        def coupled_open():
            pool.rollout([cm] * batch_size, cdatas, cinitial, ccontrol, state=cout_state, sensordata=cout_sens)
        coupled_open()
        simulate(cbatch[:2], record=False, nthread=nthread)
        for _ in range(repeats):
            a = _time(open_loop)
            b = _time(lambda: simulate(batch, record=False, nthread=nthread))
            c = _time(lambda: simulate(single, record=False, nthread=nthread))
            dd = _time(bare)
            e1 = _time(lambda: env_run(env_single, 1))
            en = _time(lambda: env_run(env_batch, batch_size))
            plain = _time(lambda: simulate(env_episodes, record=False, nthread=nthread))
            ca = _time(coupled_open)
            cb = _time(lambda: simulate(cbatch, record=False, nthread=nthread))
            rows.append((a, b, c, dd, e1, en, plain, ca, cb))
    env_batch.close()
    env_single.close()
    tmp.cleanup()
    a, b, c, dd, e1, en, plain, ca, cb = (np.array(col) for col in zip(*rows))
    per_step = batch_size * closed_loop_ticks
    return {
        "open_loop_us_per_env_step": float(np.median(a)) / per_step * 1e6,
        "closed_loop_us_per_env_step": float(np.median(b)) / per_step * 1e6,
        "batch_size": batch_size,
        "single_episode_s": float(np.median(c)),
        "bare_step_loop_s": float(np.median(dd)),
        "closed_over_open": float(np.median(b / a)),
        "closed_over_open_range": [float((b / a).min()), float((b / a).max())],
        "single_over_bare": float(np.median(c / dd)),
        "single_over_bare_range": [float((c / dd).min()), float((c / dd).max())],
        "env_steps_per_s_n1": float(nsteps / np.median(e1)),
        f"env_steps_per_s_n{batch_size}": float(batch_size * nsteps / np.median(en)),
        "env_over_closed": float(np.median(en / plain)),
        "env_over_closed_range": [float((en / plain).min()), float((en / plain).max())],
        "coupled_open_loop_us_per_env_step": float(np.median(ca)) / per_step * 1e6,
        "coupled_closed_loop_us_per_env_step": float(np.median(cb)) / per_step * 1e6,
        "coupled_closed_over_open": float(np.median(cb / ca)),
        "coupled_closed_over_open_range": [float((cb / ca).min()), float((cb / ca).max())],
        "threads": nthread,
        "closed_loop_ticks": closed_loop_ticks,
        "repeats": repeats,
        "model": str(arm.path),
    }


def format_bench(r: dict) -> str:
    lo, hi = r["closed_over_open_range"]
    slo, shi = r["single_over_bare_range"]
    elo, ehi = r["env_over_closed_range"]
    clo, chi = r["coupled_closed_over_open_range"]
    n = r["batch_size"]
    return "\n".join([
        f"exosim bench on {os.path.basename(r['model'])}, {r['threads']} threads, {r['repeats']} interleaved rounds (medians)",
        f"  (a) open-loop mujoco.rollout      {r['open_loop_us_per_env_step']:8.3f} us/env-step  (N={r['batch_size']})",
        f"  (b) HAIPC closed loop             {r['closed_loop_us_per_env_step']:8.3f} us/env-step  (N={r['batch_size']})",
        f"  (c) one 20 s episode alone        {r['single_episode_s']:8.3f} s",
        f"  (d) bare Python mj_step loop      {r['bare_step_loop_s']:8.3f} s  (20 000 steps)",
        f"  closed_over_open = b/a = {r['closed_over_open']:.3f}  [{lo:.3f}, {hi:.3f}]   (target <= 1.5)",
        f"  single_over_bare = c/d = {r['single_over_bare']:.3f}  [{slo:.3f}, {shi:.3f}]   (target <= 5)",
        f"  (e) exosim.env, 1 environment     {r['env_steps_per_s_n1']:10.0f} steps/s  (100 Hz actions)",
        f"  (f) exosim.env, N={r['batch_size']:<5d}         {r[f'env_steps_per_s_n{n}']:10.0f} steps/s  (all copies)",
        f"  env_over_closed        = {r['env_over_closed']:.3f}  [{elo:.3f}, {ehi:.3f}]   (target <= 1.3)",
        f"  (g) coupled model: open loop {r['coupled_open_loop_us_per_env_step']:.3f}, closed loop "
        f"{r['coupled_closed_loop_us_per_env_step']:.3f} us/env-step",
        f"  coupled_closed_over_open = {r['coupled_closed_over_open']:.3f}  [{clo:.3f}, {chi:.3f}]   (target <= 1.5)",
    ])
