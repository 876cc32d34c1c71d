"""The instructions the closed loop adds to MuJoCo's own a tick, counted by valgrind's callgrind.

    python experiments/loop_instructions.py [--controller haipc] [--episodes 4]

Timing on a shared machine drifts by tens of percent; instruction counts do not. This runs the
HAIPC closed loop (exosim.simulate.Batch, one thread, the paper's arm, isotonic) under callgrind
for 2000 ticks and for 1, and prints per tick the difference: the whole loop (`run_chunk`, called
from Python), MuJoCo's physics inside it (`mj_step1` + `mj_step2`) and what the loop adds (the
stages, the plug-ins, the model terms). The loop is compiled first for a generic x86-64 processor
into a scratch cache (NUMBA_CPU_NAME=generic), and valgrind's runs use that cache: numba keys its
cache on the processor, and valgrind's emulated one would recompile everything. Counts of generic
code differ a little from the native build's; compare counts with counts. Needs valgrind; takes
about 6 minutes.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

TICKS = 2000


def _child(ticks: int, controller: str, episodes: int) -> None:
    """The counted run."""
    import dataclasses

    from exosim.arm import PAPER_MODEL, load_arm
    from exosim.controllers import Controller
    from exosim.scenarios import paper_scenario
    from exosim.simulate import Batch, Episode
    arm = load_arm(PAPER_MODEL)
    scenario = dataclasses.replace(paper_scenario("isotonic", arm.ndof), duration_s=TICKS * 1e-3)
    batch = [Episode(arm, scenario, Controller.of(controller), f"count/{i}") for i in range(episodes)]
    with Batch(batch, record=False, nthread=1) as b:
        b.advance(ticks)


def _inclusive(path: str) -> dict[str, int]:
    """Inclusive instruction counts of the functions this script reads, from a callgrind file."""
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", path],
                          check=True, capture_output=True, text=True).stdout
    out: dict[str, int] = {}
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+) \([^)]*\)\s+(\S+)", line)
        if not m:
            continue
        name = m.group(2)
        for key, pattern in (("loop", "Dispatcher_call("), ("step1", "???:mj_step1"), ("step2", "???:mj_step2")):
            if pattern in name and key not in out:
                out[key] = int(m.group(1).replace(",", ""))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="haipc")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        _child(args.child, args.controller, args.episodes)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/numba", NUMBA_CPU_NAME="generic")
        me = [sys.executable, __file__, "--controller", args.controller, "--episodes", str(args.episodes)]
        print("compiling the loop for a generic x86-64 ...", file=sys.stderr, flush=True)
        subprocess.run(me + ["--child", "1"], check=True, env=env)
        counts = {}
        for ticks in (TICKS, 1):
            print(f"counting {ticks} tick(s) under callgrind ...", file=sys.stderr, flush=True)
            out = f"{tmp}/loop.{ticks}.callgrind"
            subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"] + me + ["--child", str(ticks)],
                           check=True, env=env, capture_output=True)
            counts[ticks] = _inclusive(out)
    n = args.episodes * (TICKS - 1)
    per = {k: (counts[TICKS].get(k, 0) - counts[1].get(k, 0)) / n for k in ("loop", "step1", "step2")}
    physics = per["step1"] + per["step2"]
    print(f"instructions a tick ({args.controller}, paper's arm, isotonic, {args.episodes} episodes x {TICKS} ticks, "
          "generic x86-64 build)")
    print(f"  the loop (run_chunk)          {per['loop']:9.0f}")
    print(f"  MuJoCo's mj_step1 + mj_step2  {physics:9.0f}")
    print(f"  added by the loop             {per['loop'] - physics:9.0f}  ({per['loop'] / physics:.3f}x the physics)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
