"""A realisable device: the paper's comparison with a 2 ms loop delay and a 16-bit encoder (issue 13).

The encoder is the only sensor: the joint speed is its angle's backward difference, through a 100 Hz
first-order low-pass.

    .venv/bin/python experiments/device_profile.py [--model FILE.xml] [--profile experiments/device.toml]

The paper's gains put the elbow's 1 kHz damping margin h max eig(M^-1 (Kd + Di)) at 1.36, beyond the
1.0 at which one tick of delay makes the damping loop unstable (controllers.hybrid.delay_limit), so
on a device with any loop delay all three controllers limit-cycle against their torque limits. The
rule of `controllers.hybrid.delay_tolerant` scales the whole design (Kp, Kd, Ki, Di, the observer)
by one factor so that the margin is half the delayed loop's limit. This script applies it to an arm
(default: the paper's) for 1 tick of sensor delay, 1 tick of actuator delay and a 16-bit encoder,
writes the result as a profile (`mjexo paper --profile experiments/device.toml` reruns the
comparison there), and prints the comparison with the paper's gains and with the rule's, on that
device.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import sys

import numpy as np

from mjexo.arm import PAPER_MODEL, load_arm
from mjexo.controllers import Controller, ControllerKind
from mjexo.config import apply_settings
from mjexo.controllers.hybrid import damping_margin, delay_limit, delay_tolerant
from mjexo.faults import FaultConfig
from mjexo.paper import comparison_episodes
from mjexo.simulate import simulate

HERE = pathlib.Path(__file__).resolve().parent
DEVICE = FaultConfig(sensor_delay_ticks=1, actuator_delay_ticks=1, encoder_resolution_rad=2 * math.pi / 2**16,
                     velocity_from_encoder=True, velocity_filter_hz=100.0)
"""1 ms to read the encoders and 1 ms to apply the torque (a 2 ms loop delay), a 16-bit encoder, and
the joint speed from the encoder alone: its backward difference through a 100 Hz first-order
low-pass (1.6 ms more lag, within the rule's margin: tests/test_device.py)."""
MARGIN = 0.5


def device_settings(arm, faults: FaultConfig = DEVICE, margin: float = MARGIN) -> dict:
    """Per controller, its [controller] keys: the rule's gains and observer bandwidth for `arm`."""
    delay = faults.sensor_delay_ticks + faults.actuator_delay_ticks
    out = {}
    for kind in ControllerKind:
        cfg = delay_tolerant(Controller.of(kind.value), arm.rest_mass_matrix, delay, margin).config
        out[kind.value] = {"kp": list(cfg.kp), "kd": list(cfg.kd), "impedance_stiffness": cfg.impedance_stiffness,
                           "observer_bandwidth_rad_s": [float(v) for v in cfg.observer_bandwidth(arm.rest_mass_matrix)]}
    return out


def profile_text(arm, settings: dict, faults: FaultConfig = DEVICE, margin: float = MARGIN) -> str:
    """The profile: HAIPC's keys (the same as HIPC's) in [controller], HIPC_SW's in [controller.hipcsw]."""
    delay = faults.sensor_delay_ticks + faults.actuator_delay_ticks
    if settings["haipc"] != settings["hipc"]:
        raise ValueError("the rule gives HAIPC and HIPC the same design")

    def margin_of(kind, parts):
        cfg = Controller.of(kind, impedance_stiffness=settings[kind]["impedance_stiffness"])
        damping = {"kd": np.array(settings[kind]["kd"]), "di": cfg.impedance_damping * cfg.impedance_scale(arm.rest_mass_matrix)}
        return damping_margin(arm.rest_mass_matrix, sum(damping[p] for p in parts))
    lines = [
        "# A realisable device: 1 ms sensor + 1 ms actuator delay, a 16-bit encoder differentiated for the speed",
        "# (100 Hz low-pass), and the gains of the rule",
        "# controllers.hybrid.delay_tolerant (docs/claims.md, \"A realisable device\") for "
        f"{pathlib.Path(arm.path).name}.",
        "# Written by: .venv/bin/python experiments/device_profile.py; tests/test_device.py checks it is current.",
        f"# The {delay}-tick limit of h max eig(M^-1 D) is {delay_limit(delay):.3f}; the rule holds the damping that acts",
        f"# at once to {margin:g} x that: HAIPC, HIPC Kd + Di {margin_of('haipc', ('kd', 'di')):.3f}; "
        f"HIPC_SW Kd {margin_of('hipcsw', ('kd',)):.3f}, Di {margin_of('hipcsw', ('di',)):.3f}.",
        "# Run: mjexo paper --profile experiments/device.toml",
        'name = "device"',
        f'description = "{delay} ms loop delay, 16-bit encoder differentiated for the speed; gains and observer scaled by the delay rule"',
        "", "[controller]                     # HAIPC and HIPC"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in settings["haipc"].items()]
    lines += ["", "[controller.hipcsw]              # HIPC_SW: its PD and its impedance act in turn"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in settings["hipcsw"].items()]
    lines += ["", "[faults]", f"sensor_delay_ticks = {faults.sensor_delay_ticks}",
              f"actuator_delay_ticks = {faults.actuator_delay_ticks}",
              f"encoder_resolution_rad = {json.dumps(faults.encoder_resolution_rad)}   # 2 pi / 2^16",
              f"velocity_from_encoder = {json.dumps(faults.velocity_from_encoder)}   # the speed: the angle's backward difference",
              f"velocity_filter_hz = {json.dumps(faults.velocity_filter_hz)}   # through a first-order low-pass",
              "", "[safety]", 'mode = "monitor"   # as the paper: see what the controllers do', ""]
    return "\n".join(lines)


def comparison(arm, settings: dict | None, faults: FaultConfig = DEVICE):
    """Both exercises x three controllers on the device, with the paper's (None) or the rule's gains."""
    eps = []
    for e in comparison_episodes(arm):  # the supervisor monitoring, as the paper
        e = apply_settings(e, settings[e.controller.name] if settings else {}, "device")
        eps.append(dataclasses.replace(e, faults=faults))
    return simulate(eps, record=False)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=pathlib.Path, default=PAPER_MODEL)
    parser.add_argument("--profile", type=pathlib.Path, default=HERE / "device.toml", help="the profile to write")
    args = parser.parse_args(argv)
    arm = load_arm(args.model)
    settings = device_settings(arm)
    args.profile.write_text(profile_text(arm, settings))
    print(f"wrote {args.profile}: " + json.dumps(settings))
    for label, s in (("paper's gains", None), ("the rule's gains", settings)):
        r = comparison(arm, s)
        print(f"\non the device, {label}:")
        for i, name in enumerate(r.names):
            m = {k: r.metrics[k][i] for k in ("control_mav_nm", "position_mae_deg", "torque_mae_nm", "saturation_fraction")}
            print(f"  {name:28s} MAV {np.array2string(m['control_mav_nm'], precision=2)} Nm  "
                  f"pos MAE {np.array2string(m['position_mae_deg'], precision=3)} deg  "
                  f"torque MAE {np.array2string(m['torque_mae_nm'], precision=3)} Nm  "
                  f"saturated {np.array2string(m['saturation_fraction'], precision=2)}"
                  + ("  DIVERGED" if r.diverged[i] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
