"""Named profiles: a TOML file of settings that `mjexo run` and `mjexo paper` apply with `--profile`.

A profile fixes the readings the paper leaves open and the device it imagines (observer
bandwidth, sensor noise, HIPC_SW's switching, a loop delay, ...), so a comparison under them is
one command and one file a reader can inspect. Its tables are those of a sweep file (mjexo.sweep),
without the grid:

    name = "paper-fit"                   # a label, printed and copied into the JSON
    description = "why these values"     # free text

    [controller]                         # controller keys (mjexo.config; docs/keys.md)
    observer_bandwidth_rad_s = [6.0, 7.0]
    [controller.hipcsw]                  # keys for one controller only (its name: haipc, hipc,
    kp = [40.0, 38.0]                    # hipcsw, or a user controller's), over [controller]
    [scenario]                           # scenario keys, without the prefix (CSV paths: relative
    duration_s = 20.0                    # to the profile file)
    [faults]                             # device faults (mjexo.faults)
    velocity_noise_rad_s = 0.01
    [human]                              # the person (mjexo.humans)
    [safety]                             # the supervisor (mjexo.safety): the command's default
    mode = "monitor"                     # unless --safety is given

`--set KEY=VALUE` is applied after the profile, so it wins. Unknown tables and keys are errors
naming the file.
"""

from __future__ import annotations

import dataclasses
import pathlib

from mjexo.errors import ConfigError
from mjexo.settings import Settings, read_settings


@dataclasses.dataclass(frozen=True)
class Profile:
    """A loaded profile: its settings (mjexo.settings: mjexo.config keys and [controller.NAME]
    tables; [safety] as `safety.*` keys)."""

    path: pathlib.Path
    name: str
    description: str
    settings: Settings

    def values_for(self, controller: str) -> dict:
        """The settings of one controller: [controller] and the rest, then [controller.NAME]."""
        return self.settings.values_for(controller)

    def summary(self) -> dict:
        """What the JSON of a command run with this profile records about it."""
        values = {k: v for k, v in self.settings.values.items() if not k.startswith("safety.")}
        return {"name": self.name, "file": str(self.path), "settings": values,
                "per_controller": self.settings.per_controller, "safety": self.settings.safety}


def load_profile(path: pathlib.Path | str) -> Profile:
    """Read and check a profile file's structure (its keys are checked when applied)."""
    from mjexo.config import read_toml

    path = pathlib.Path(path)
    raw, _ = read_toml(path, "profile file")
    for key in ("name", "description"):
        if not isinstance(raw.get(key, ""), str):
            raise ConfigError(f"{path}: {key} must be a string")
    settings = read_settings(raw, path, extra=("name", "description"))
    return Profile(path, raw.get("name", path.stem), raw.get("description", ""), settings)
