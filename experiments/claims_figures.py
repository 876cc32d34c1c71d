"""The figures docs/claims.md and docs/fidelity.md quote that `mjexo paper` does not print itself.

    python experiments/claims_figures.py [--out results/claims_figures]

1. The fitted observer's lag: under experiments/paper_fit.toml, the time from each push's start
   until HAIPC's estimate tau_hat reaches half of the pushed torque, per joint (Cases I and II).
2. One tick of sensor delay on the clean paper's arm (faults.sensor_delay_ticks = 1): HAIPC's and
   HIPC's control MAV and the share of ticks each joint's motor is saturated.
3. Every controller's position MAE against the raw reference theta_r (clean), beside the one
   against its own desired trajectory.
4. HIPC_SW's start-up and chatter under its readings (claims 7 and 8): the peak control torque
   |tau - tau_G| in the first 200 ms of Case I and the RMS of the torque's tick-to-tick change
   over the episode, for HAIPC and for HIPC_SW with its impedance about theta_d or theta_r, with
   and without the admittance reset.

Writes figures.json and prints a summary; the docs quote these numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys

import numpy as np

from mjexo.arm import load_arm
from mjexo.config import apply_settings
from mjexo.humans import HumanConfig
from mjexo.paper import comparison_episodes
from mjexo.profile import load_profile
from mjexo.simulate import simulate

ROOT = pathlib.Path(__file__).resolve().parents[1]
LABELS = {"haipc": "HAIPC", "hipc": "HIPC", "hipcsw": "HIPC_SW"}


def _with(values: dict, episodes, where: str):
    return [apply_settings(e, values, where) for e in episodes]


def observer_lag(arm) -> dict:
    profile = load_profile(ROOT / "experiments" / "paper_fit.toml")
    eps = _with(profile.values_for("haipc"),
                [e for e in comparison_episodes(arm) if e.controller.name == "haipc"], str(profile.path))
    r = simulate(eps)
    out = {}
    for i, e in enumerate(eps):
        tau_hat = r.traces["tau_hat"][i]
        lags = []
        for w in e.scenario.human_torque:
            k0 = round(w.start_s / 1e-3)
            push = np.broadcast_to(np.asarray(w.torque_nm, dtype=float), (arm.ndof,)) * e.scenario.human_torque_scale
            lag = []
            for j in range(arm.ndof):
                reached = np.nonzero(np.sign(push[j]) * tau_hat[k0:, j] >= 0.5 * abs(push[j]))[0]
                lag.append(round(float(reached[0]) * 1e-3, 3) if reached.size else None)
            lags.append({"window_s": [w.start_s, w.end_s], "torque_nm": push.tolist(), "half_rise_s": lag})
        out[e.scenario.name] = lags
    return out


def delay(arm) -> dict:
    eps = _with({"faults.sensor_delay_ticks": 1}, [e for e in comparison_episodes(arm)
                                                   if e.controller.name in ("haipc", "hipc")],
                "one tick of delay")
    r = simulate(eps, record=False)
    return {e.name: {"control_mav_nm": r.metrics["control_mav_nm"][i].round(2).tolist(),
                     "saturation_fraction": r.metrics["saturation_fraction"][i].round(3).tolist()}
            for i, e in enumerate(eps)}


def yardsticks(arm) -> dict:
    eps = comparison_episodes(arm)
    r = simulate(eps, record=False)
    return {e.name: {"position_mae_deg": r.metrics["position_mae_deg"][i].round(4).tolist(),
                     "position_mae_reference_deg": r.metrics["position_mae_reference_deg"][i].round(4).tolist()}
            for i, e in enumerate(eps)}


HIPC_SW_READINGS = {"theta_d, no reset (default)": {}, "theta_d, reset": {"switch_reset": True},
                    "theta_r, reset": {"switch_impedance_target": "reference", "switch_reset": True},
                    "theta_r, no reset": {"switch_impedance_target": "reference"}}


def startup_and_chatter(arm) -> dict:
    base = [e for e in comparison_episodes(arm) if e.scenario.name == "isotonic"]
    haipc = next(e for e in base if e.controller.name == "haipc")
    sw = next(e for e in base if e.controller.name == "hipcsw")
    eps = [haipc] + [dataclasses.replace(sw, controller=sw.controller.replace(**v))
                     for v in HIPC_SW_READINGS.values()]
    r = simulate(eps)
    out = {}
    for i, name in enumerate(["HAIPC"] + [f"HIPC_SW, {n}" for n in HIPC_SW_READINGS]):
        tau = r.traces["tau"][i]
        out[name] = {"startup_peak_nm": np.abs(tau[:200] - r.traces["tau_gravity"][i][:200]).max(axis=0).round(2).tolist(),
                     "tick_change_rms_nm": np.sqrt((np.diff(tau, axis=0) ** 2).mean(axis=0)).round(3).tolist(),
                     "control_mav_nm": r.metrics["control_mav_nm"][i].round(3).tolist()}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/claims_figures"))
    args = p.parse_args(argv)
    arm = load_arm()
    figures = {"observer_half_rise_under_paper_fit": observer_lag(arm), "one_tick_delay": delay(arm),
               "position_yardsticks": yardsticks(arm), "hipcsw_startup_and_chatter": startup_and_chatter(arm)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "figures.json").write_text(json.dumps(figures, indent=2) + "\n")
    print("1. Fitted observer (experiments/paper_fit.toml), HAIPC: time until tau_hat reaches half the push")
    for scenario, lags in figures["observer_half_rise_under_paper_fit"].items():
        for w in lags:
            print(f"   {scenario:17s} push at {w['window_s'][0]:g} s of {w['torque_nm'][0]:g} Nm: "
                  + ", ".join(f"{j} {'never' if v is None else f'{v:.3f} s'}" for j, v in zip(arm.joint_names, w["half_rise_s"])))
    print("2. One tick of sensor delay (clean sensing otherwise)")
    for name, v in figures["one_tick_delay"].items():
        print(f"   {name:24s} control MAV {v['control_mav_nm']} Nm, saturated {v['saturation_fraction']}")
    print("3. Position MAE (deg): against the controller's desired trajectory | against theta_r")
    for name, v in figures["position_yardsticks"].items():
        print(f"   {name:24s} {v['position_mae_deg']} | {v['position_mae_reference_deg']}")
    print("4. Case I: start-up peak |tau - tau_G| (first 200 ms), RMS tick-to-tick torque change, control MAV (Nm)")
    for name, v in figures["hipcsw_startup_and_chatter"].items():
        print(f"   {name:32s} {v['startup_peak_nm']} | {v['tick_change_rms_nm']} | {v['control_mav_nm']}")
    print(f"wrote {args.out / 'figures.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
