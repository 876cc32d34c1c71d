"""Learn an impedance schedule with a plain evolution strategy on the batched environment, and
compare it with HAIPC's RLS on Case II.

    python experiments/learn_impedance.py [--generations 15] [--population 24] [--seed 0]

The policy sets the impedance D and K per joint (mjexo.env action "impedance": the agent replaces
HAIPC's RLS) at 100 Hz from what the device measures: a = tanh(W f(obs) + b), f the observation
scaled to order one. The strategy is the cross-entropy method (a Gaussian over the 4 x 12 policy
parameters; each generation's population runs as ONE batch of the compiled loop through
`mjexo.env.make_vector`, the elite fifth refits the Gaussian). Same reward for everyone (the
environment's default weights: tracking in degrees, 0.05 per Nm of control effort and of sensed
interaction torque, 10 per breaching joint). Writes results/learn_impedance/: table.csv,
summary.json and learning.png (learning curve; D and K over the exercise, learned against HAIPC).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np

import mjexo.env

OUT = pathlib.Path("results/learn_impedance")
SCALE = np.array([1.0, 1.0, 1.0, 1.0, 3.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0], dtype=np.float32)


def features(obs: np.ndarray) -> np.ndarray:
    """The observation scaled to order one, plus a bias: (N, 12)."""
    return np.concatenate([obs / SCALE, np.ones((len(obs), 1), np.float32)], axis=1)


def rollout(vec, params: np.ndarray, seed: int, record: bool = False):
    """One episode per parameter row, all in one batch: returns total rewards (N,) and, if
    `record`, the actions over time (T, N, 4) and the reward terms summed (dict of (N,))."""
    n = len(params)
    w = params.reshape(n, 4, 12)
    obs, _ = vec.reset(seed=seed)
    total = np.zeros(n)
    sums = {}
    actions = []
    done = np.zeros(n, dtype=bool)
    while not done.all():
        a = np.tanh(np.einsum("nij,nj->ni", w, features(obs)))
        obs, r, term, trunc, info = vec.step(a)
        total += np.where(done, 0.0, r)
        for k, v in info["reward_terms"].items():
            sums[k] = sums.get(k, 0.0) + np.where(done, 0.0, v)
        done |= term | trunc
        if record:
            actions.append(a)
    return total, (np.array(actions) if record else None), sums


def baseline(action: str, controller: str, a: float, seed: int):
    """A fixed controller through the same environment and reward: HAIPC (torque action 0 on the
    HAIPC stack), HIPC (impedance action at the bounds, the paper's Ki, Di), or zero impedance."""
    env = mjexo.env.make_vector(1, scenario="active-assistive", controller=controller, action=action,
                                 observe=("damping", "stiffness"))  # the impedance in use, offered by the controller
    obs, _ = env.reset(seed=seed)
    total, sums, done = 0.0, {}, False
    d_k = []
    while not done:
        obs, r, term, trunc, info = env.step(np.full((1, env.core.naction), a))
        total += r[0]
        for k, v in info["reward_terms"].items():
            sums[k] = sums.get(k, 0.0) + v[0]
        d_k.append(obs[0, 10:14].astype(float))  # after theta, theta', tau_hat, theta_r, theta_r' (2 joints)
        done = bool(term[0] or trunc[0])
    env.close()
    return total, sums, np.array(d_k)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--generations", type=int, default=15)
    p.add_argument("--population", type=int, default=24)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=pathlib.Path, default=OUT)
    args = p.parse_args(argv)
    if args.generations < 1 or args.population < 5:
        print("learn_impedance: --generations must be >= 1 and --population >= 5", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    vec = mjexo.env.make_vector(args.population, scenario="active-assistive", action="impedance")
    mean, std = np.zeros(48), np.full(48, 0.5)
    elite = max(2, args.population // 5)
    curve = []
    t0 = time.perf_counter()
    for g in range(args.generations):
        params = mean + std * rng.standard_normal((args.population, 48))
        params[0] = mean  # the current mean competes too
        reward, _, _ = rollout(vec, params, seed=args.seed)
        best = np.argsort(reward)[::-1][:elite]
        mean, std = params[best].mean(axis=0), params[best].std(axis=0) + 0.02
        curve.append((g, float(reward.max()), float(np.median(reward))))
        print(f"generation {g + 1:2d}/{args.generations}: best {reward.max():9.2f}  median {np.median(reward):9.2f}"
              f"  ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    learned, actions, learned_terms = rollout(vec, mean[None].repeat(args.population, 0), seed=args.seed, record=True)
    vec.close()
    rows = {"learned (CEM)": (float(learned[0]), {k: float(v[0]) for k, v in learned_terms.items()})}
    traces = {}
    for label, action, controller, a in (("HAIPC (RLS)", "torque", "haipc", 0.0),
                                         ("HIPC (Ki, Di)", "impedance", "hipc", 1.0),
                                         ("zero impedance", "impedance", "hipc", -1.0)):
        total, sums, dk = baseline(action, controller, a, args.seed)
        rows[label] = (float(total), {k: float(v) for k, v in sums.items()})
        traces[label] = dk
    args.out.mkdir(parents=True, exist_ok=True)
    nsteps = len(actions)
    lines = ["controller,return,tracking_deg_sum,effort_nm_sum,interaction_nm_sum,safety_breaches_sum"]
    for label, (total, terms) in rows.items():
        lines.append(f"{label},{total:.3f},{terms['tracking_deg']:.3f},{terms['effort_nm']:.3f},"
                     f"{terms['interaction_nm']:.3f},{terms['safety_breaches']:.3f}")
    (args.out / "table.csv").write_text("\n".join(lines) + "\n")
    core = mjexo.env.ExoBatch(1, mjexo.env.EnvConfig(scenario="active-assistive", action="impedance"))
    core.reset([0])
    bounds = core.batch.action_bounds()[0]  # (ndof, 2 components, [low, high]): [0, D_max], [0, K_max]
    d_max, k_max = bounds[:, 0, 1], bounds[:, 1, 1]
    core.close()
    u = 0.5 * (actions[:, 0] + 1.0)
    learned_dk = np.concatenate([u[:, :2] * d_max, u[:, 2:] * k_max], axis=1)
    summary = {"generations": args.generations, "population": args.population, "seed": args.seed,
               "episodes_simulated": args.generations * args.population, "wall_s": time.perf_counter() - t0,
               "returns": {k: v[0] for k, v in rows.items()}, "reward_terms": {k: v[1] for k, v in rows.items()},
               "learned_mean_D": learned_dk[:, :2].mean(axis=0).tolist(),
               "learned_mean_K": learned_dk[:, 2:].mean(axis=0).tolist(), "agent_steps": nsteps}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plot(args.out / "learning.png", curve, learned_dk, traces)
    print(f"{'controller':16s} {'return':>9s} {'tracking':>9s} {'effort':>9s} {'interact':>9s}")
    for label, (total, terms) in rows.items():
        print(f"{label:16s} {total:9.2f} {terms['tracking_deg']:9.2f} {terms['effort_nm']:9.2f} {terms['interaction_nm']:9.2f}")
    print(f"wrote {args.out / 'table.csv'}, {args.out / 'summary.json'}, {args.out / 'learning.png'}")
    return 0


def _plot(path, curve, learned_dk, traces):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    g, best, median = zip(*curve)
    ax[0].plot(np.array(g) + 1, best, label="best")
    ax[0].plot(np.array(g) + 1, median, label="median")
    ax[0].set(xlabel="generation", ylabel="episode return", title="CEM on Case II")
    ax[0].legend()
    t = np.arange(len(learned_dk)) * 0.01
    haipc = traces["HAIPC (RLS)"]
    for j, name in enumerate(("shoulder", "elbow")):
        ax[1].plot(t, learned_dk[:, j], label=f"learned D {name}")
        ax[1].plot(np.arange(len(haipc)) * 0.01, haipc[:, j], "--", label=f"HAIPC D {name}")
        ax[2].plot(t, learned_dk[:, 2 + j], label=f"learned K {name}")
        ax[2].plot(np.arange(len(haipc)) * 0.01, haipc[:, 2 + j], "--", label=f"HAIPC K {name}")
    for a, what in ((ax[1], "D, Nm s/rad"), (ax[2], "K, Nm/rad")):
        for lo, hi in ((6, 8), (14, 16)):
            a.axvspan(lo, hi, color="0.9", label="human torque" if lo == 6 and a is ax[1] else None)
        a.set(xlabel="t, s", ylabel=what)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
