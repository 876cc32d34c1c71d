"""Fit the paper's unstated parameters to the 36 cells of its Tables 3-4 (issue 13).

    .venv/bin/python experiments/fit_paper.py [--out results/paper_fit] [--population 24]
                                              [--generations 25] [--seed 0] [--profile FILE.toml]

The paper states its gains but not what its sensing looked like nor how HIPC_SW switched. This
fits, with mjexo's tuning machinery (`mjexo.tune.evolve`: SciPy's differential evolution, one
generation = one batch), the readings it leaves open:

  observer_bandwidth_rad_s       per joint, 2-500 rad/s (log)
  faults.velocity_noise_rad_s    1e-4-0.1 rad/s (log), Gaussian on the measured joint speed
  faults.encoder_noise_rad       1e-6-1e-2 rad (log), Gaussian on the measured angle
  faults.sensor_delay_ticks      0, 1 or 2 ms
  switch_period_s                1-100 ms (log), HIPC_SW's delta
  switch_duty                    0.05-0.95, HIPC_SW's n
  switch_reset                   on / off
  switch_impedance_target        reference / desired

to the 36 cells (2 exercises x 3 controllers x 3 metrics x 2 joints), minimizing the mean squared
log ratio mean (ln(sim / paper))^2 (scale-free: a position MAE of 0.1 deg and a MAV of 20 Nm weigh
alike). Every candidate is the whole comparison (6 episodes of 20 s, the supervisor monitoring, the
noise seed fixed: common random numbers). Writes the best fit as a profile (default
experiments/paper_fit.toml, runnable with `mjexo paper --profile experiments/paper_fit.toml`),
and OUT/residuals.csv (per cell: paper, fit, clean mjexo, log ratio), OUT/residuals.png (the
same as bars) and OUT/fit.json. The fit is
a reading of the tables, never mjexo's default.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import pathlib
import sys

import numpy as np

from mjexo.arm import load_arm
from mjexo.config import apply_settings
from mjexo.controllers import ControllerKind
from mjexo.metrics import reduction_percent
from mjexo.paper import METRICS, PAPER_TABLES, comparison_episodes
from mjexo.scenarios import ScenarioName
from mjexo.simulate import Episode, simulate
from mjexo.tune import evolve

HERE = pathlib.Path(__file__).resolve().parent
NOISE_SEED = 1
# name, low, high, kind ("log": searched in ln, "lin", "int": rounded, "bool", "choice")
PARAMETERS = (
    ("bw_shoulder", 2.0, 500.0, "log"), ("bw_elbow", 2.0, 500.0, "log"),
    ("velocity_noise", 1e-4, 0.1, "log"), ("encoder_noise", 1e-6, 1e-2, "log"),
    ("delay", 0, 2, "int"), ("period", 1e-3, 0.1, "log"), ("duty", 0.05, 0.95, "lin"),
    ("reset", 0, 1, "bool"), ("target_desired", 0, 1, "bool"))


def _box():
    lo = np.array([math.log(p[1]) if p[3] == "log" else (p[1] - 0.49 if p[3] == "int" else p[1]) for p in PARAMETERS])
    hi = np.array([math.log(p[2]) if p[3] == "log" else (p[2] + 0.49 if p[3] == "int" else p[2]) for p in PARAMETERS])
    return lo, hi


def decode(x) -> dict:
    """A search vector as mjexo keys (the profile's settings)."""
    v = {}
    for (name, _, _, kind), xi in zip(PARAMETERS, x):
        v[name] = (math.exp(xi) if kind == "log" else int(round(xi)) if kind == "int"
                   else bool(xi >= 0.5) if kind == "bool" else float(xi))
    return {
        "observer_bandwidth_rad_s": [round(v["bw_shoulder"], 3), round(v["bw_elbow"], 3)],
        "switch_period_s": round(v["period"], 4), "switch_duty": round(v["duty"], 3),
        "switch_reset": v["reset"], "switch_impedance_target": "desired" if v["target_desired"] else "reference",
        "faults.velocity_noise_rad_s": float(f"{v['velocity_noise']:.4g}"),
        "faults.encoder_noise_rad": float(f"{v['encoder_noise']:.4g}"),
        "faults.sensor_delay_ticks": v["delay"], "faults.seed": NOISE_SEED,
    }


def episodes(arm, settings: dict) -> list[Episode]:
    """The paper's comparison (both exercises x three controllers, the supervisor monitoring) under
    `settings`."""
    return [apply_settings(e, settings, "fit") for e in comparison_episodes(arm)]


def cells(result, i0: int = 0) -> np.ndarray:
    """The 36 cells of one comparison starting at episode i0, in PAPER_TABLES order."""
    vals = []
    n = 0
    for scenario in ScenarioName:
        for kind in ControllerKind:
            for metric in METRICS:
                vals += list(result.metrics[metric][i0 + n])
            n += 1
    return np.array(vals)


PAPER_CELLS = np.array([v for s in ScenarioName for k in ControllerKind for m in METRICS
                        for v in PAPER_TABLES[s.value][k.value][m]])
CELL_NAMES = [f"{s.value}/{k.value}/{m}/{j}" for s in ScenarioName for k in ControllerKind for m in METRICS
              for j in ("shoulder", "elbow")]


def cost_of(sim: np.ndarray) -> float:
    """Mean squared log ratio against the paper's cells."""
    return float(np.mean(np.log(np.maximum(sim, 1e-9) / PAPER_CELLS) ** 2))


def _profile_text(settings: dict, cost: float, clean_cost: float, args) -> str:
    ctrl = {k: v for k, v in settings.items() if not k.startswith("faults.")}
    faults = {k[len("faults."):]: v for k, v in settings.items() if k.startswith("faults.")}

    def toml(v):
        return json.dumps(v).lower() if isinstance(v, bool) else json.dumps(v)
    lines = ["# The paper's unstated parameters fitted to the 36 cells of Tables 3-4 (experiments/fit_paper.py).",
             "# Written by: .venv/bin/python experiments/fit_paper.py "
             f"--population {args.population} --generations {args.generations} --seed {args.seed}",
             f"# Cost (mean squared log ratio over the 36 cells): {cost:.4f}; mjexo's clean defaults: {clean_cost:.4f}.",
             "# A reading of the tables, never mjexo's default; docs/claims.md says how plausible it is.",
             "# Run: mjexo paper --profile experiments/paper_fit.toml",
             'name = "paper-fit"',
             f'description = "Sensing and HIPC_SW switching fitted to Tables 3-4 (cost {cost:.4f} against {clean_cost:.4f} clean)"',
             "", "[controller]"]
    lines += [f"{k} = {toml(v)}" for k, v in ctrl.items()]
    lines += ["", "[faults]"] + [f"{k} = {toml(v)}" for k, v in faults.items()]
    lines += ["", "[safety]", 'mode = "monitor"   # the paper had no supervisor', ""]
    return "\n".join(lines)


def plot_residuals(fit: np.ndarray, clean: np.ndarray, path: pathlib.Path, cost: float, clean_cost: float) -> None:
    """ln(sim / paper) per cell, the fit beside mjexo's clean defaults (0: the paper's value)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    y = np.arange(len(CELL_NAMES))
    fig, ax = plt.subplots(figsize=(8, 9))
    ax.barh(y + 0.2, np.log(np.maximum(clean, 1e-9) / PAPER_CELLS), height=0.4, color="0.7",
            label=f"mjexo, clean defaults (cost {clean_cost:.2f})")
    ax.barh(y - 0.2, np.log(np.maximum(fit, 1e-9) / PAPER_CELLS), height=0.4, color="tab:blue",
            label=f"fitted profile (cost {cost:.3f})")
    ax.axvline(0, color="k", linewidth=0.8)
    for x in (np.log(2), -np.log(2)):
        ax.axvline(x, color="k", linewidth=0.5, linestyle=":")
    ax.set_yticks(y, [n.replace("active-assistive", "II").replace("isotonic", "I").replace("_mae_deg", " MAE")
                      .replace("_mae_nm", " MAE").replace("_mav_nm", " MAV") for n in CELL_NAMES], fontsize=6)
    ax.invert_yaxis()
    ax.set_xlabel("ln(simulated / paper)   (dotted: a factor of 2)")
    ax.set_title("Tables 3-4, cell by cell: mjexo against the paper", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/paper_fit"))
    parser.add_argument("--profile", type=pathlib.Path, default=HERE / "paper_fit.toml",
                        help="the profile file to write")
    parser.add_argument("--population", type=int, default=24)
    parser.add_argument("--generations", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.population < 5 or args.generations < 1:
        parser.error("--population must be >= 5 and --generations >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    arm = load_arm()
    lo, hi = _box()
    # the start: the operating point issue 13 read off the tables (6 rad/s, 0.01 rad/s, mjexo's HIPC_SW)
    x0 = np.array([math.log(6.0), math.log(6.0), math.log(0.01), math.log(1e-5), 0, math.log(0.01), 0.5, 1.0, 0.0])
    evaluations = [0]

    def batch_cost(rows: np.ndarray) -> np.ndarray:
        eps = [e for x in rows for e in episodes(arm, decode(x))]
        result = simulate(eps, record=False)
        evaluations[0] += len(rows)
        return np.array([cost_of(cells(result, 6 * i)) for i in range(len(rows))])

    def progress(gen, best):
        print(f"generation {gen}/{args.generations}: best cost {best:.4f} ({evaluations[0]} comparisons)",
              file=sys.stderr, flush=True)

    best = evolve(batch_cost, lo, hi, x0, args.population, args.generations, args.seed, progress)
    settings = decode(best)
    final = simulate(episodes(arm, settings) + episodes(arm, {}) + episodes(arm, decode(x0)), record=False)
    fit, clean, start = cells(final, 0), cells(final, 6), cells(final, 12)
    cost, clean_cost, start_cost = cost_of(fit), cost_of(clean), cost_of(start)
    with open(args.out / "residuals.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["cell", "paper", "fit", "mjexo_clean", "log_ratio_fit", "log_ratio_clean"])
        for name, p, a, c in zip(CELL_NAMES, PAPER_CELLS, fit, clean):
            w.writerow([name, p, f"{a:.6g}", f"{c:.6g}", f"{math.log(max(a, 1e-9) / p):+.4f}",
                        f"{math.log(max(c, 1e-9) / p):+.4f}"])
    red = {}
    for si, scenario in enumerate(ScenarioName):
        h = final.metrics["control_mav_nm"][3 * si]
        red[scenario.value] = {other.value: reduction_percent(final.metrics["control_mav_nm"][3 * si + oi], h).tolist()
                               for oi, other in ((1, ControllerKind.HIPC), (2, ControllerKind.HIPC_SW))}
    summary = {"settings": settings, "cost": cost, "clean_cost": clean_cost, "start_cost": start_cost,
               "reductions_percent": red, "evaluations": evaluations[0], "population": args.population,
               "generations": args.generations, "seed": args.seed,
               "parameters": [dict(zip(("name", "low", "high", "kind"), p)) for p in PARAMETERS]}
    (args.out / "fit.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_residuals(fit, clean, args.out / "residuals.png", cost, clean_cost)
    args.profile.write_text(_profile_text(settings, cost, clean_cost, args))
    print(json.dumps(settings))
    print(f"cost {cost:.4f} (clean mjexo {clean_cost:.4f}, start {start_cost:.4f}); "
          f"wrote {args.profile}, {args.out / 'residuals.csv'}, {args.out / 'fit.json'}")
    for s, r in red.items():
        print(f"  {s}: HAIPC MAV reduction vs HIPC {r['hipc'][0]:+.1f}/{r['hipc'][1]:+.1f} %, "
              f"vs HIPC_SW {r['hipcsw'][0]:+.1f}/{r['hipcsw'][1]:+.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
