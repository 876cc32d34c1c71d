"""Named overrides of an episode's controller and exercise: one vocabulary for `--set` and sweeps.

Keys are the fields of `control.hybrid.ControllerConfig` (e.g. `kp`, `rls_forgetting`), prefixed
with `scenario.` the fields of `scenarios.Scenario` (e.g. `scenario.human_torque_scale`), and
prefixed with `faults.` the fields of `faults.FaultConfig` (e.g. `faults.encoder_noise_rad`).
Per-joint keys take a list with one number per joint; `scenario.human_torque` takes a list of
[start_s, end_s, torque_nm] windows; every other key takes one number. Unknown keys and values of
the wrong kind are errors that name the key and where it came from.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from exosim.control.hybrid import ControllerConfig
from exosim.errors import ConfigError
from exosim.faults import FaultConfig
from exosim.scenarios import Scenario, TorqueWindow

PER_JOINT_CONTROLLER_KEYS = ("kp", "kd")
STRING_CONTROLLER_KEYS = ("observer_model", "impedance_scaling")
OPTIONAL_CONTROLLER_KEYS = ("admittance_damping", "rls_beta0", "stiffness_max", "damping_max")
CONTROLLER_KEYS = tuple(f.name for f in dataclasses.fields(ControllerConfig) if f.name != "kind")
PER_JOINT_SCENARIO_KEYS = ("step_rad", "sine_amplitude_rad", "initial_angle_rad")
SCENARIO_KEYS = tuple("scenario." + f.name for f in dataclasses.fields(Scenario) if f.name != "name")
FAULT_KEYS = tuple("faults." + f.name for f in dataclasses.fields(FaultConfig))
INTEGER_FAULT_KEYS = ("faults.seed", "faults.sensor_delay_ticks", "faults.actuator_delay_ticks")
ALL_KEYS = CONTROLLER_KEYS + SCENARIO_KEYS + FAULT_KEYS


def _number(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {key} must be finite, got {value!r}")
    return float(value)


def _numbers(value: Any, key: str, where: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"{where}: {key} must be a list of numbers, one per joint, got {value!r}")
    return tuple(_number(v, key, where) for v in value)


def check_key(key: str, where: str) -> None:
    if key not in ALL_KEYS:
        kind = key.split(".")[0] if key.startswith(("scenario.", "faults.")) else "controller"
        known = {"scenario": SCENARIO_KEYS, "faults": FAULT_KEYS, "controller": CONTROLLER_KEYS}[kind]
        kind = {"faults": "fault"}.get(kind, kind)
        raise ConfigError(f"{where}: unknown {kind} key '{key}' (known: {', '.join(known)})")


def apply_overrides(controller: ControllerConfig, scenario: Scenario, values: Mapping[str, Any],
                    where: str, faults: FaultConfig = FaultConfig()) -> tuple[ControllerConfig, Scenario, FaultConfig]:
    """Return the controller, the scenario and the faults with `values` applied, validated by key.

    Args:
      values: key -> value, keys as described in the module doc; values are numbers, lists of
        numbers, or None for the optional controller keys.
      where: named in errors (a file, "--set").
    """
    c_over: dict[str, Any] = {}
    s_over: dict[str, Any] = {}
    f_over: dict[str, Any] = {}
    for key, value in values.items():
        check_key(key, where)
        if key.startswith("faults."):
            name = key[len("faults."):]
            if value is None and name in ("nan_control_at_s", "nan_state_at_s"):
                f_over[name] = None
            elif key in INTEGER_FAULT_KEYS:
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ConfigError(f"{where}: {key} must be an integer, got {value!r}")
                f_over[name] = value
            else:
                f_over[name] = _number(value, key, where)
        elif key.startswith("scenario."):
            name = key[len("scenario."):]
            if name == "human_torque":
                if not isinstance(value, (list, tuple)):
                    raise ConfigError(f"{where}: {key} must be a list of [start_s, end_s, torque_nm]")
                windows = []
                for w in value:
                    if not isinstance(w, (list, tuple)) or len(w) != 3:
                        raise ConfigError(f"{where}: {key} windows are [start_s, end_s, torque_nm], got {w!r}")
                    start, end = _number(w[0], key, where), _number(w[1], key, where)
                    torque = _numbers(w[2], key, where) if isinstance(w[2], (list, tuple)) else _number(w[2], key, where)
                    windows.append(TorqueWindow(start, end, torque))
                s_over[name] = tuple(windows)
            elif name in PER_JOINT_SCENARIO_KEYS:
                s_over[name] = _numbers(value, key, where)
            else:
                s_over[name] = _number(value, key, where)
        elif key in PER_JOINT_CONTROLLER_KEYS:
            c_over[key] = None if value is None else _numbers(value, key, where)
        elif value is None and key in OPTIONAL_CONTROLLER_KEYS:
            c_over[key] = None
        elif key in STRING_CONTROLLER_KEYS:
            if not isinstance(value, str):
                raise ConfigError(f"{where}: {key} must be a string, got {value!r}")
            c_over[key] = value
        else:
            c_over[key] = _number(value, key, where)
    controller = dataclasses.replace(controller, **c_over)
    scenario = dataclasses.replace(scenario, **s_over)
    faults = dataclasses.replace(faults, **f_over)
    try:
        controller.validate()
        faults.validate()
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return controller, scenario, faults


def parse_cli_value(key: str, text: str) -> Any:
    """A `--set KEY=VALUE` value: numbers separated by commas; windows as START:END:NM,...; none."""
    text = text.strip()
    if key in STRING_CONTROLLER_KEYS:
        return text
    if text.lower() == "none":
        return None
    try:
        if key == "scenario.human_torque":
            return [[float(x) for x in part.split(":")] for part in text.split(",") if part]
        nums = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"--set: {key} must be numbers separated by commas, got '{text}'") from None
    per_joint = key in PER_JOINT_CONTROLLER_KEYS or key[len("scenario."):] in PER_JOINT_SCENARIO_KEYS
    if per_joint:
        return nums
    if len(nums) != 1:
        raise ConfigError(f"--set: {key} takes one number, got '{text}'")
    return nums[0]
