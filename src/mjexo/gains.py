"""Gains files: the PD gains `mjexo tune --out` writes and `--gains` reads (TOML)."""

from __future__ import annotations

import math
import pathlib

import tomli_w

from mjexo.errors import ConfigError
from mjexo.files import write_atomic


def write_gains(path: pathlib.Path, summary: dict) -> None:
    write_atomic(pathlib.Path(path), tomli_w.dumps(summary))


def read_gains(path: pathlib.Path, ndof: int, joint_names=None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The kp, kd of a gains file (`mjexo tune --out`), checked against the arm's joint count."""
    from mjexo.config import read_toml

    path = pathlib.Path(path)
    data, _ = read_toml(path, "gains file")
    gains = data.get("gains")
    if not isinstance(gains, dict):
        raise ConfigError(f"{path}: missing [gains] table")
    unknown = set(gains) - {"joints", "kp", "kd"}
    if unknown:
        raise ConfigError(f"{path}: unknown key '{sorted(unknown)[0]}' in [gains] (known: joints, kp, kd)")
    joints = gains.get("joints")
    if joint_names is not None and joints is not None and list(joints) != list(joint_names):
        raise ConfigError(f"{path}: its gains are for joints {joints}, not this arm's {list(joint_names)}")
    out = []
    for key in ("kp", "kd"):
        v = gains.get(key)
        if (not isinstance(v, list) or len(v) != ndof
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0 for x in v)):
            raise ConfigError(f"{path}: [gains] {key} must be {ndof} positive numbers (one per joint), got {v!r}")
        out.append(tuple(float(x) for x in v))
    return out[0], out[1]
