"""Named profiles: a TOML file of settings that `exosim run` and `exosim paper` apply with `--profile`.

A profile fixes the readings the paper leaves open and the device it imagines (observer
bandwidth, sensor noise, HIPC_SW's switching, a loop delay, ...), so a comparison under them is
one command and one file a reader can inspect. Its tables are those of a sweep file (exosim.sweep),
without the grid:

    name = "paper-fit"                   # a label, printed and copied into the JSON
    description = "why these values"     # free text

    [controller]                         # controller keys (exosim.config; docs/keys.md)
    observer_bandwidth_rad_s = [6.0, 7.0]
    [controller.hipcsw]                  # keys for one controller only (its name: haipc, hipc,
    kp = [40.0, 38.0]                    # hipcsw, or a user controller's), over [controller]
    [scenario]                           # scenario keys, without the prefix (CSV paths: relative
    duration_s = 20.0                    # to the profile file)
    [faults]                             # device faults (exosim.faults)
    velocity_noise_rad_s = 0.01
    [human]                              # the person (exosim.humans)
    [safety]                             # the supervisor (exosim.safety): the command's default
    mode = "monitor"                     # unless --safety is given

`--set KEY=VALUE` is applied after the profile, so it wins. Unknown tables and keys are errors
naming the file.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any

from exosim.errors import ConfigError

TOP_KEYS = ("name", "description", "controller", "scenario", "faults", "human", "safety")
PATH_KEYS = ("scenario.reference_csv", "scenario.human_torque_csv")


@dataclasses.dataclass(frozen=True)
class Profile:
    """A loaded profile: `values` maps exosim.config keys to TOML values; `safety` is its [safety]
    table (exosim.safety.safety_from_table)."""

    path: pathlib.Path
    name: str
    description: str
    values: dict[str, Any]
    safety: dict[str, Any]
    per_controller: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    def values_for(self, controller: str) -> dict[str, Any]:
        """The settings of one controller: [controller] and the rest, then [controller.NAME]."""
        return {**self.values, **self.per_controller.get(controller, {})}

    def summary(self) -> dict:
        """What the JSON of a command run with this profile records about it."""
        return {"name": self.name, "file": str(self.path), "settings": self.values,
                "per_controller": self.per_controller, "safety": self.safety}


def load_profile(path: pathlib.Path | str) -> Profile:
    """Read and check a profile file's structure (its keys are checked when applied)."""
    from exosim.config import read_toml

    path = pathlib.Path(path)
    raw, _ = read_toml(path, "profile file")
    for key in raw:
        if key not in TOP_KEYS:
            raise ConfigError(f"{path}: unknown key '{key}' (known: {', '.join(TOP_KEYS)})")
    for key in ("name", "description"):
        if not isinstance(raw.get(key, ""), str):
            raise ConfigError(f"{path}: {key} must be a string")
    values: dict[str, Any] = {}
    per_controller: dict[str, dict[str, Any]] = {}
    for table in ("controller", "scenario", "faults", "human"):
        body = raw.get(table, {})
        if not isinstance(body, dict):
            raise ConfigError(f"{path}: [{table}] must be a table")
        for key, value in body.items():
            if table == "controller" and isinstance(value, dict):  # [controller.NAME]
                if any(isinstance(v, dict) for v in value.values()):
                    raise ConfigError(f"{path}: [controller.{key}] must hold keys, not tables")
                per_controller[key] = dict(value)
                continue
            full = key if table == "controller" else f"{table}.{key}"
            if full in PATH_KEYS and isinstance(value, str):
                value = str((path.parent / value).resolve())
            values[full] = value
    safety = raw.get("safety", {})
    if not isinstance(safety, dict):
        raise ConfigError(f"{path}: [safety] must be a table")
    return Profile(path, raw.get("name", path.stem), raw.get("description", ""), values, safety, per_controller)
