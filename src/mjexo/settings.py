"""The settings tables of sweep files and profiles, read by one reader with one set of rules.

Both files hold the same tables:

    [controller]          controller keys (mjexo.config; docs/keys.md)
    [controller.NAME]     keys for one controller only (haipc, hipc, hipcsw, or a user
                          controller's name), over [controller]
    [scenario]            scenario keys, without the prefix; a `*_csv` path is relative to the file
    [faults]              device faults (mjexo.faults)
    [human]               the person (mjexo.humans)
    [safety]              the supervisor (mjexo.safety)

`read_settings` turns them into `Settings`: the keys of mjexo.config (`kp`, `scenario.duration_s`,
`faults.seed`, `human.weakness`, `safety.mode`, ...) and the per-controller tables. Unknown tables,
keys with a prefix inside [controller], and tables nested deeper are errors naming the file;
`Settings.check(specs)` refuses keys no controller of the file has and [controller.NAME] tables
for controllers it does not run. The one precedence every command uses: the defaults < a profile
< `--gains` < the flags (`--kp`, `--kd`) and `--set` (mjexo.cli), and within a file, [controller]
< [controller.NAME].
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, Iterable, Mapping

from mjexo.errors import ConfigError

TABLES = ("controller", "scenario", "faults", "human", "safety")
"""The settings tables, in file order."""
PREFIXED = ("scenario", "faults", "human", "safety")
"""Tables whose keys carry the table's name as a prefix in mjexo.config's vocabulary."""


@dataclasses.dataclass(frozen=True)
class Settings:
    """A file's settings: `values` maps mjexo.config keys to TOML values (paths resolved);
    `per_controller` maps a controller's name to its own [controller.NAME] keys."""

    values: dict[str, Any] = dataclasses.field(default_factory=dict)
    per_controller: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    where: str = ""

    def values_for(self, controller: str) -> dict[str, Any]:
        """The settings of one controller: [controller] and the rest, then [controller.NAME]."""
        return {**self.values, **self.per_controller.get(controller, {})}

    @property
    def safety(self) -> dict[str, Any]:
        """The [safety] table, without the prefix (mjexo.safety.safety_from_table)."""
        return {k[len("safety."):]: v for k, v in self.values.items() if k.startswith("safety.")}

    def check(self, specs: Mapping[str, Any]) -> None:
        """Refuse keys none of `specs` (name -> ControllerSpec) has, and [controller.NAME] tables of
        controllers not among them (ConfigError naming the file, the table and the key)."""
        from mjexo.config import check_key
        types = [s.config_type for s in specs.values()]
        for key in self.values:
            if not key.startswith("safety."):
                check_key(key, f"{self.where} [{_table_of(key)}]", types)
        for name, table in self.per_controller.items():
            if name not in specs:
                raise ConfigError(f"{self.where}: [controller.{name}] names no controller (known: "
                                  f"{', '.join(sorted(specs))}); a dotted key such as scenario.duration_s belongs "
                                  "in its own table ([scenario])")
            for key in table:
                check_key(key, f"{self.where} [controller.{name}]", specs[name].config_type)


def _table_of(key: str) -> str:
    head = key.split(".", 1)[0]
    return head if head in PREFIXED and "." in key else "controller"


def read_settings(raw: Mapping[str, Any], path: pathlib.Path, extra: Iterable[str] = ()) -> Settings:
    """The settings tables of a parsed TOML file (`raw`) at `path`; `extra`: the file's other
    top-level keys (a sweep's grid, a profile's name), anything else is refused."""
    where = str(path)
    known = tuple(extra) + TABLES
    for key in raw:
        if key not in known:
            raise ConfigError(f"{where}: unknown key '{key}' (known: {', '.join(sorted(known))})")
    values: dict[str, Any] = {}
    per_controller: dict[str, dict[str, Any]] = {}
    for table in TABLES:
        body = raw.get(table, {})
        if not isinstance(body, dict):
            raise ConfigError(f"{where}: [{table}] must be a table")
        for key, value in body.items():
            if table == "controller":
                if isinstance(value, dict):  # [controller.NAME]
                    if key in PREFIXED:
                        raise ConfigError(f"{where}: [controller.{key}] names no controller: a dotted key such as "
                                          f"{key}.{next(iter(value), 'KEY')} belongs in its own table ([{key}])")
                    if any(isinstance(v, dict) for v in value.values()):
                        raise ConfigError(f"{where}: [controller.{key}] must hold keys, not tables")
                    per_controller[key] = dict(value)
                    continue
                if key.startswith(tuple(p + "." for p in PREFIXED)):
                    group = key.split(".")[0]
                    raise ConfigError(f"{where} [controller]: '{key}' is not a controller key (put it in "
                                      f"[{group}] without the prefix)")
                values[key] = value
                continue
            if isinstance(value, dict):
                raise ConfigError(f"{where} [{table}]: '{key}' must be a value, not a table")
            if table == "scenario" and key.endswith("_csv") and isinstance(value, str):
                value = str((pathlib.Path(path).parent / value).resolve())  # relative to the file
            values[f"{table}.{key}"] = value
    return Settings(values, per_controller, where)
