"""OpenSim Storage files of an episode: what an OpenSim user loads beside their own results.

`write_storage(path, name, labels, time_s, columns, in_degrees)` writes the Storage format version 1
that OpenSim's `TimeSeriesTable` (STOFileAdapter) reads: a header of `key=value` lines ending in
`endheader` (the table's name first, then `version=1`, `nRows`, `nColumns` counting the time
column, `inDegrees`), then one tab-separated line of column labels starting with `time`, then one
line per sample with strictly increasing times. `export_episode` writes, for episode `i` of a
recorded batch:

  FILE_kinematics.mot      the device's joint angles (deg) and, for a coupled model, the person's
                           (`human_` + joint), as OpenSim's coordinates files are (inDegrees=yes)
  FILE_activations.sto     a muscle-driven person's activations, one column per muscle (0-1)
  FILE_cuff_forces.sto     per cuff, the force (N) and torque (N m) the strap passes, in its frame

The muscles' forces are not traced by the loop yet, so no forces file is written.
"""

from __future__ import annotations

import pathlib

import numpy as np

from mjexo.files import write_atomic


def storage_text(name: str, labels: list[str], time_s: np.ndarray, columns: np.ndarray, in_degrees: bool) -> str:
    """The text of a Storage file (the module doc): `columns` (nrow, len(labels))."""
    time_s, columns = np.asarray(time_s, float), np.asarray(columns, float).reshape(len(time_s), len(labels))
    if np.any(np.diff(time_s) <= 0):
        raise ValueError("a Storage file's times must increase strictly")
    if any("\t" in x or not x for x in labels) or "time" in labels:
        raise ValueError(f"column labels must be non-empty, without tabs, and not 'time': {labels}")
    lines = [name, "version=1", f"nRows={len(time_s)}", f"nColumns={len(labels) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time", *labels])]
    body = np.column_stack([time_s, columns])
    lines += ["\t".join(repr(float(v)) if np.isfinite(v) else "NaN" for v in row) for row in body]
    return "\n".join(lines) + "\n"


def write_storage(path, name, labels, time_s, columns, in_degrees: bool) -> pathlib.Path:
    """Write a Storage file (the module doc), whole or not at all."""
    path = pathlib.Path(path)
    write_atomic(path, storage_text(name, labels, time_s, columns, in_degrees))
    return path


def export_episode(result, i: int, arm, folder: pathlib.Path, stem: str) -> list[pathlib.Path]:
    """The episode's Storage files (the module doc) in `folder`; returns their paths."""
    folder = pathlib.Path(folder)
    n = result.nstep
    t = result.time_s[:n]
    written = []
    labels = list(result.joint_names)
    cols = [np.degrees(result.traces["q"][i, :n])]
    if arm.cuffs and "q_human" in result.traces:  # a coupled model: the person's own joints
        labels += [f"human_{j}" for j in result.joint_names]
        cols.append(np.degrees(result.traces["q_human"][i, :n]))
    written.append(write_storage(folder / f"{stem}_kinematics.mot", f"{stem} kinematics", labels, t,
                                 np.concatenate(cols, axis=1), in_degrees=True))
    muscles = getattr(arm, "muscles", None)
    if result.muscle_traces is not None and muscles:
        names = [arm.model.actuator(a).name.removeprefix("human_") for a in muscles]
        written.append(write_storage(folder / f"{stem}_activations.sto", f"{stem} activations", names, t,
                                     result.muscle_traces[i, :n, :len(names)], in_degrees=False))
    cuffs = result.cuffs[i] if result.cuffs else ()
    if result.cuff_traces is not None and cuffs:
        labels = [f"{c}_{q}" for c in cuffs for q in ("fx", "fy", "fz", "tx", "ty", "tz")]
        written.append(write_storage(folder / f"{stem}_cuff_forces.sto", f"{stem} cuff forces", labels, t,
                                     result.cuff_traces[i, :n, :len(cuffs)].reshape(n, -1), in_degrees=False))
    return written
