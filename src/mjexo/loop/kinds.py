"""Kernels specialised per kind of batch: only the stages a batch can use are compiled.

A batch's kind is a bit set of the optional stages its episodes have (`kind_of`): a drive train,
a muscle-driven person, cuffs. `run_chunk` runs the batch in the kernel of its kind
(mjexo.loop.run.KERNELS, each calling the loop's body with the kind as a constant, which numba
types as a literal), and each optional stage is called through `optional_stage(flag, stage)`: in a kernel
whose kind lacks `flag` the call is compiled as nothing, so a plain batch (the paper's arm) never
compiles the muscle stage's static optimisation or the drive's friction. Each kind is compiled
once, when a batch of it first runs, and cached on disk like the rest.
"""

from __future__ import annotations

import inspect

from numba import types
from numba.extending import overload

DRIVE = 1
"""A drive train (mjexo.drive): its friction before the step, its accounting after."""
MUSCLES = 2
"""A muscle-driven person (mjexo.muscles.stage)."""
CUFFS = 4
"""Cuffs with force sensors: their sums and traces after the step."""
ALL = DRIVE | MUSCLES | CUFFS


def kind_of(drive: bool, muscles: bool, cuffs: bool) -> int:
    """The kind bits of an episode, or of a batch (the union of its episodes')."""
    return (DRIVE if drive else 0) | (MUSCLES if muscles else 0) | (CUFFS if cuffs else 0)


def names(kind: int) -> list[str]:
    """The optional stages of `kind`, by name."""
    return [name for bit, name in ((DRIVE, "a drive"), (MUSCLES, "muscles"), (CUFFS, "cuffs")) if kind & bit]


def optional_stage(flag: int, stage):
    """`call(kind, *args)`: `stage(*args)` in a kernel whose (literal) kind has `flag`, nothing in
    one whose kind lacks it. A kind that is not a compile-time constant keeps
    the stage."""
    params = ", ".join(inspect.signature(stage.py_func).parameters)
    scope = {"stage": stage, "__name__": __name__}
    # numba's inliner takes no *args: every body is written out with the stage's own arguments
    exec(f"def run(kind, {params}):\n    stage({params})\n"
         f"def skip(kind, {params}):\n    return None\n"
         f"def call(kind, {params}):\n    raise NotImplementedError('optional stages run in compiled code only')\n"
         f"def choose(kind, {params}):\n    return chosen(kind)\n", scope)
    call, run, skip = scope["call"], scope["run"], scope["skip"]

    def chosen(kind):
        if isinstance(kind, types.IntegerLiteral) and not kind.literal_value & flag:
            return skip
        return run
    scope["chosen"] = chosen
    overload(call, prefer_literal=True)(scope["choose"])  # not inline="always": numba then mis-compiled the loop (it stood still)
    call.__name__ = call.__qualname__ = f"optional_{stage.__name__}"
    return call


READY: set = set()
"""The kinds whose kernel this process has run (or found announced as cached)."""


def announce_compile(kind: int, stream=None) -> None:
    """Say, once, that the kernel of `kind` is about to be compiled when it is not in the disk cache
    yet (a marker file beside numba's cache, written by `compiled(kind)` after its first run)."""
    import sys
    if kind in READY:
        return
    marker = _marker(kind)
    if marker is not None and marker.exists():
        READY.add(kind)
        return
    stages = names(kind)
    print("mjexo: compiling the simulation kernels once" + (f" (with {', '.join(stages)})" if stages else "")
          + ", about 1-3 min of CPU on a 2-core machine; later runs start in about 2 s",
          file=stream if stream is not None else sys.stderr, flush=True)


def compiled(kind: int) -> None:
    """Mark the kernel of `kind` as compiled and cached (announce_compile stays silent for it)."""
    if kind in READY:
        return
    READY.add(kind)
    marker = _marker(kind)
    if marker is not None:
        try:
            marker.touch()
        except OSError:
            pass


def _marker(kind: int):
    import pathlib

    import numba
    folder = numba.config.CACHE_DIR
    return pathlib.Path(folder) / f"mjexo-kernel-{kind}.compiled" if folder else None
