"""What each controller costs the patient: the paper's three controllers and no exoskeleton at all,
against a muscle-driven person (MyoSuite's elbow model, mjexo.muscles), in one batch (#20).

    python experiments/muscle_study.py [--human myoelbow|myoarm] [--out DIR] [--figures DIR] [--seeds 3]

The person is MyoSuite's elbow model (`--human myoelbow`, the default: 6 muscles, no deltoid: the
shoulder's torque is applied) or its arm (`--human myoarm`: 63 muscles, the shoulder driven by its
own muscles; about 4 s of computing per 20 s episode).
Conditions: HAIPC, HIPC, HIPC_SW with the person strapped in (`mjexo model --human NAME`),
and the person alone (`--unstrapped`: the same arm, no cuffs; the device moves on its own and is
ignored). Exercises: the paper's two. Persons: healthy, weak (`weakness` 0.5: half the peak
isometric force of every muscle) and spastic (a flexor stretch reflex of 5 Nm/rad past 30 deg at
the elbow, 0 deg at the shoulder, 30 ms latency). Every person is volitional (mjexo.humans): in the
device they push toward the exercise's reference shifted by `intent_shift_rad` in its torque
windows and are passive outside them (the device moves them, and carries their arm); alone they
track the reference throughout (`follows_reference`) and carry their own arm (`own_weight` 1).
Per seed the person's intent shift, reaction delay and drive stiffness are drawn (the same draws
for every condition: paired comparisons).

Writes OUT/episodes.csv (every episode's metrics), OUT/summary.json (mean and sd over the seeds
per exercise, condition and person) and, with --figures, effort.png, metabolic.png and
activations.png (the eight most active muscles) there. docs/muscle_study.md is written from this output.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from mjexo.arm import load_arm
from mjexo.controllers import Controller
from mjexo.files import write_atomic
from mjexo.humans import HumanConfig
from mjexo.muscles.model import write_muscle_model
from mjexo.safety import SafetyConfig
from mjexo.scenarios import paper_scenario
from mjexo.simulate import Batch, Episode

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONDITIONS = ("haipc", "hipc", "hipcsw", "alone")
LABELS = {"haipc": "HAIPC", "hipc": "HIPC", "hipcsw": "HIPC_SW", "alone": "no exoskeleton"}
PERSONS = {"healthy": {}, "weak": {"weakness": 0.5},
           "spastic": {"spasticity_reflex_stiffness_nm_per_rad": 5.0, "spasticity_threshold_angle_deg": (0.0, 30.0)}}
EXERCISES = ("isotonic", "active-assistive")
METRICS = ("muscle_effort", "metabolic_proxy_w", "co_contraction_index", "joint_reaction_force_n", "muscle_residual_nm",
           "human_effort_rms_nm")
TRACK_WINDOW = 2000


def person(kind: str, seed: int, alone: bool) -> HumanConfig:
    """The volitional person of the module doc; the seed draws their shift, delay and stiffness."""
    rng = np.random.default_rng(seed)
    shift, delay, stiffness = rng.uniform(0.2, 0.4), rng.uniform(120.0, 180.0), rng.uniform(8.0, 12.0)
    return HumanConfig(model="volitional", intent_shift_rad=float(shift), reaction_delay_ms=float(delay),
                       drive_stiffness_nm_per_rad=float(stiffness), own_weight=1.0 if alone else 0.0,
                       follows_reference=alone, **PERSONS[kind])


def episodes(strapped, alone, seeds):
    unpowered = Controller.of(str(ROOT / "experiments" / "unpowered.py") + ":Unpowered")
    out, keys = [], []
    for exercise in EXERCISES:
        scenario = paper_scenario(exercise, 2)
        for condition in CONDITIONS:
            arm = alone if condition == "alone" else strapped
            controller = unpowered if condition == "alone" else Controller.of(condition)
            for kind in PERSONS:
                for seed in range(seeds):
                    name = f"{exercise}/{condition}/{kind}/{seed}"
                    out.append(Episode(arm, scenario, controller, name, SafetyConfig(mode="monitor"),
                                       human=person(kind, seed, condition == "alone")))
                    keys.append((exercise, condition, kind, seed))
    return out, keys


def run(eps, progress=True):
    """The batch, streamed: the metrics and each person's own tracking error, mean |theta_h -
    offset - theta_r| in degrees (their angles against the exercise's reference)."""
    track = np.zeros((len(eps), 2))
    offsets = np.array([e.arm.human_offset for e in eps])
    with Batch(eps, record=True, trace_window=TRACK_WINDOW) as batch:
        names = list(batch.signal_names)
        qh, qr = names.index("q_human"), names.index("q_reference")

        def consume(window, k0, k1):
            err = np.abs(window.traces[:, :, :, qh] - offsets[:, None, :] - window.traces[:, :, :, qr])
            track[:] += np.nansum(err, axis=1)
            if progress:
                print(f"\r  {k1 / 1000:5.1f} s of {batch.nstep / 1000:.0f} s simulated", end="", file=sys.stderr, flush=True)
        batch.stream(consume)
        result = batch.result()
    if progress:
        print(file=sys.stderr)
    return result, np.degrees(track / batch.nstep)


def summarize(keys, result, track):
    rows, groups = [], {}
    for i, (exercise, condition, kind, seed) in enumerate(keys):
        row = {"exercise": exercise, "condition": condition, "person": kind, "seed": seed,
               "diverged": bool(result.diverged[i])}
        for m in METRICS:
            v = np.atleast_1d(result.metrics[m][i])
            if v.size == 1:
                row[m] = float(v[0])
            else:
                row[f"{m}_shoulder"], row[f"{m}_elbow"] = float(v[0]), float(v[1])
        row["person_tracking_deg_shoulder"], row["person_tracking_deg_elbow"] = map(float, track[i])
        rows.append(row)
        groups.setdefault((exercise, condition, kind), []).append(row)
    columns = [c for c in rows[0] if c not in ("exercise", "condition", "person", "seed", "diverged")]
    summary = {}
    for (exercise, condition, kind), members in groups.items():
        summary.setdefault(exercise, {}).setdefault(condition, {})[kind] = {
            c: {"mean": float(np.mean([r[c] for r in members])), "sd": float(np.std([r[c] for r in members]))}
            for c in columns} | {"diverged": sum(r["diverged"] for r in members)}
    return rows, summary


def figures(summary, out: pathlib.Path, activation_run):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    for metric, unit, fname in (("muscle_effort", "mean sum of a^2", "effort.png"),
                                ("metabolic_proxy_w", "W (Umberger 2003, basal excluded)", "metabolic.png")):
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
        for ax, exercise in zip(axes, EXERCISES):
            x = np.arange(len(CONDITIONS))
            for p, kind in enumerate(PERSONS):
                means = [summary[exercise][c][kind][metric]["mean"] for c in CONDITIONS]
                sds = [summary[exercise][c][kind][metric]["sd"] for c in CONDITIONS]
                ax.bar(x + (p - 1) * 0.27, means, 0.27, yerr=sds, label=kind, capsize=2)
            ax.set_xticks(x, [LABELS[c] for c in CONDITIONS])
            ax.set_title(exercise)
            ax.grid(axis="y", alpha=0.3)
        axes[0].set_ylabel(f"{metric}\n{unit}")
        axes[1].legend(title="person")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
    result, names, labels = activation_run
    mean = np.nanmean(result.muscle_traces[:, :, :len(names)], axis=(0, 1))
    shown = sorted(np.argsort(-mean)[:8])  # the arm model's 63: its eight most active
    fig, axes = plt.subplots(len(labels), 1, figsize=(9, 2.0 * len(labels)), sharex=True, sharey=True)
    for ax, i in zip(np.atleast_1d(axes), range(len(labels))):
        for m in shown:
            ax.plot(result.time_s, result.muscle_traces[i][:, m], lw=0.8, label=names[m])
        ax.set_title(labels[i], fontsize=9)
        ax.set_ylabel("activation")
    np.atleast_1d(axes)[0].legend(ncol=8 if len(shown) > 6 else 6, fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time, s")
    fig.tight_layout()
    fig.savefig(out / "activations.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--human", default="myoelbow", choices=("myoelbow", "myoarm"), help="the musculoskeletal arm")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="default: results/muscle_study/HUMAN")
    ap.add_argument("--figures", type=pathlib.Path, default=None, help="write the figures into this folder")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per person (default 3)")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        print("muscle_study: error: --seeds must be at least 1", file=sys.stderr)
        return 2
    args.out = args.out or pathlib.Path("results") / "muscle_study" / args.human  # under the folder it runs from
    args.out.mkdir(parents=True, exist_ok=True)
    write_muscle_model(args.out / "strapped.xml", args.human)
    write_muscle_model(args.out / "alone.xml", args.human, strapped=False)
    strapped, alone = load_arm(args.out / "strapped.xml"), load_arm(args.out / "alone.xml")
    eps, keys = episodes(strapped, alone, args.seeds)
    print(f"muscle study ({args.human}): {len(eps)} episodes of 20 s (4 conditions x 2 exercises x 3 persons x "
          f"{args.seeds} seeds), one batch", file=sys.stderr)
    result, track = run(eps)
    rows, summary = summarize(keys, result, track)
    text = [",".join(rows[0])] + [",".join(str(v) for v in r.values()) for r in rows]
    write_atomic(args.out / "episodes.csv", "\n".join(text) + "\n")
    write_atomic(args.out / "summary.json", json.dumps(summary, indent=1) + "\n")
    for exercise in EXERCISES:
        print(f"\n{exercise}: mean over {args.seeds} seeds")
        print(f"  {'condition':15s} {'person':8s} {'effort':>7s} {'metab W':>8s} {'CCI el':>7s} {'F_el N':>7s} "
              f"{'resid el':>8s} {'resid sh':>8s} {'track el':>8s} {'tau_h el':>8s}")
        for condition in CONDITIONS:
            for kind in PERSONS:
                s = summary[exercise][condition][kind]
                print(f"  {LABELS[condition]:15s} {kind:8s} {s['muscle_effort']['mean']:7.4f} "
                      f"{s['metabolic_proxy_w']['mean']:8.2f} {s['co_contraction_index_elbow']['mean']:7.4f} "
                      f"{s['joint_reaction_force_n_elbow']['mean']:7.0f} {s['muscle_residual_nm_elbow']['mean']:8.3f} "
                      f"{s['muscle_residual_nm_shoulder']['mean']:8.2f} {s['person_tracking_deg_elbow']['mean']:8.2f} "
                      f"{s['human_effort_rms_nm_elbow']['mean']:8.3f}"
                      + (f"  ({s['diverged']} diverged)" if s["diverged"] else ""))
    if args.figures:
        from mjexo.simulate import simulate
        picks = [i for i, k in enumerate(keys) if k[0] == "isotonic" and k[2] == "healthy" and k[3] == 0]
        shown = simulate([eps[i] for i in picks], record=True)
        names = [strapped.model.actuator(a).name.removeprefix("human_") for a in strapped.muscles]
        figures(summary, args.figures, (shown, names, [f"{LABELS[keys[i][1]]}, healthy, isotonic" for i in picks]))
        print(f"\nwrote the figures into {args.figures}", file=sys.stderr)
    print(f"wrote {args.out / 'episodes.csv'} and {args.out / 'summary.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
