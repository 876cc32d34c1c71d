"""Field metadata for the settings dataclasses: each key's unit, range or choices, in one place.

A field declared with `bounded(default, unit=..., low=..., high=...)` or `choice(default,
options)` carries what it accepts; `check_fields(config, prefix)` checks every such field (a
per-joint tuple element by element, None where the field allows it) and every bool field, with one
error format naming the key, its range and unit; mjexo.config.keys_markdown prints the same
metadata in docs/keys.md. What depends on more than one field or on the arm (a per-joint length,
an angle inside the joints' range) stays in the config's own `validate`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

from mjexo.errors import ConfigError


def bounded(default: Any, *, unit: str = "", low: float | None = None, high: float | None = None,
            low_open: bool = False, high_open: bool = False, integer: bool = False):
    """A numeric field (or a tuple of numbers) in [low, high] (open ends where said), in `unit`."""
    return dataclasses.field(default=default, metadata={
        "unit": unit, "low": -math.inf if low is None else low, "high": math.inf if high is None else high,
        "low_open": low_open, "high_open": high_open, "integer": integer})


def choice(default: str, options: tuple[str, ...]):
    """A string field taking one of `options`."""
    return dataclasses.field(default=default, metadata={"choices": tuple(options)})


def interval(meta: dict) -> str:
    """The field's range as text: "[0, 500]", "(0, 1]", "[0, inf)"."""
    lo, hi = meta["low"], meta["high"]
    left = "(" if meta["low_open"] or lo == -math.inf else "["
    right = ")" if meta["high_open"] or hi == math.inf else "]"
    return f"{left}{lo:g}, {hi:g}{right}"


def accepts(meta: dict) -> str:
    """What a field accepts, for docs/keys.md."""
    if "choices" in meta:
        return ", ".join(meta["choices"])
    if "low" in meta:
        kind = "integer" if meta["integer"] else "number"
        return f"{kind} in {interval(meta)}" + (f" {meta['unit']}" if meta["unit"] else "")
    return ""


def _in_range(x, meta) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return False
    if meta["integer"] and not isinstance(x, int):
        return False
    lo, hi = meta["low"], meta["high"]
    return (x > lo if meta["low_open"] else x >= lo) and (x < hi if meta["high_open"] else x <= hi)


def check_fields(config, prefix: str = "") -> None:
    """Check every field of `config` declared with `bounded` or `choice`, and every bool field;
    ConfigError "PREFIXname must be a number in [low, high] UNIT, got VALUE" otherwise."""
    hints = typing.get_type_hints(type(config))
    for f in dataclasses.fields(config):
        value, meta, key = getattr(config, f.name), f.metadata, prefix + f.name
        if hints.get(f.name) is bool and not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        if value is None or not meta:
            continue
        if "choices" in meta:
            if value not in meta["choices"]:
                raise ConfigError(f"{key} must be one of {', '.join(meta['choices'])}, got {value!r}")
            continue
        if "low" not in meta:
            continue
        values = value if isinstance(value, (tuple, list)) else (value,)
        if not all(_in_range(x, meta) for x in values):
            kind = ("integers" if meta["integer"] else "numbers") if isinstance(value, (tuple, list)) else (
                "an integer" if meta["integer"] else "a number")
            unit = f" {meta['unit']}" if meta["unit"] else ""
            shown = list(value) if isinstance(value, tuple) else value
            raise ConfigError(f"{key} must be {kind} in {interval(meta)}{unit}, got {shown!r}")
