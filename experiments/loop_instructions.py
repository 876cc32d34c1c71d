"""The instructions the closed loop adds to MuJoCo's own a tick, counted by valgrind's callgrind.

    python experiments/loop_instructions.py [--controller haipc] [--episodes 4]

Timing on a shared machine drifts by tens of percent; instruction counts do not. This runs the
HAIPC closed loop (mjexo.simulate.Batch, one thread, the paper's arm, isotonic) under callgrind
for 2000 ticks and for 1, and prints per tick the difference: the whole loop (`run_chunk`'s
compiled code; not Python's call of it once a block, whose count callgrind attributes unevenly),
MuJoCo's physics inside it (`mj_step1` + `mj_step2`) and what the loop adds (the stages, the
plug-ins, the model terms); then the same tick by call site: each function the loop
calls (MuJoCo's, the plug-ins', inclusive) and the loop's own instructions between one call and
the next, in the order of its machine code (the stages are inlined into `run_chunk`, so the
stretch between two calls is the stages between them: e.g. between `mj_step1` and the reference,
reading the state, sensing and the model terms). The per-block work (setting and reading back
MuJoCo's state, the rows) is spread over the ticks.

The loop is compiled first for a generic x86-64 processor into a scratch cache
(NUMBA_CPU_NAME=generic), and valgrind's runs use that cache: numba keys its cache on the
processor, and valgrind's emulated one would recompile everything. Counts of generic code differ
a little from the native build's; compare counts with counts. Needs valgrind; takes about 6
minutes.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
import tempfile

TICKS = 2000
CODE_BYTES = 1 << 18  # the most of run_chunk's machine code read (bounded by its memory mapping)


def _child(ticks: int, controller: str, episodes: int, code_file: str) -> None:
    """The counted run; writes where run_chunk's code is and the plug-ins' entries to `code_file`."""
    import dataclasses

    from mjexo.arm import PAPER_MODEL, load_arm
    from mjexo.controllers import Controller
    from mjexo.loop.columns import PLUGIN
    from mjexo.loop.run import run_chunk
    from mjexo.scenarios import paper_scenario
    from mjexo.simulate import Batch, Episode
    arm = load_arm(PAPER_MODEL)
    scenario = dataclasses.replace(paper_scenario("isotonic", arm.ndof), duration_s=TICKS * 1e-3)
    batch = [Episode(arm, scenario, Controller.of(controller), f"count/{i}") for i in range(episodes)]
    with Batch(batch, record=False, nthread=1) as b:
        b.advance(ticks)
        plugin = b.packed.layout.plugin[0]
    compiled = run_chunk.overloads[run_chunk.signatures[0]]
    start = compiled.library.get_pointer_to_function(compiled.fndesc.llvm_func_name)
    size = CODE_BYTES
    with open("/proc/self/maps") as maps:
        for line in maps:
            lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
            if lo <= start < hi:
                size = min(size, hi - start)
    wrapper = compiled.library.get_pointer_to_function(compiled.fndesc.llvm_cpython_wrapper_name)
    if start < wrapper:  # the C wrapper that Python calls, which calls run_chunk, is not counted as its own
        size = min(size, wrapper - start)
    names = {int(plugin[getattr(PLUGIN, f"{kind}_jit")]): f"{kind} ({controller})" if kind in ("step", "commit")
             else kind for kind in ("step", "commit", "reference", "human")}
    with open(code_file, "w") as f:
        json.dump({"start": start, "size": size, "names": names}, f)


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
        for key, pattern in (("step1", "???:mj_step1"), ("step2", "???:mj_step2")):
            if pattern in name and key not in out:
                out[key] = int(m.group(1).replace(",", ""))
    return out


def _by_address(path: str, code: dict) -> tuple[collections.Counter, dict]:
    """Inside run_chunk, by code offset: the loop's own instructions, and each call site's callee
    and inclusive count, from a callgrind file written with --dump-instr=yes --compress-pos=no."""
    start, end = code["start"], code["start"] + code["size"]
    names = {int(a): n for a, n in code["names"].items()}
    own: collections.Counter = collections.Counter()
    calls: dict[int, list] = {}
    callee, pending = None, False
    with open(path) as f:
        for line in f:
            if line.startswith("cfn="):
                callee = line[4:].strip()
                continue
            if line.startswith("calls="):
                pending = True
                continue
            m = re.match(r"(0x[0-9a-f]+) \d+ (\d+)", line)
            if m:
                address, cost = int(m.group(1), 16), int(m.group(2))
                if start <= address < end:
                    if pending:
                        name = names.get(int(callee, 16), callee) if callee.startswith("0x") else callee
                        calls.setdefault(address - start, [name, 0])[1] += cost
                    else:
                        own[address - start] += cost
                pending = False
    return own, calls


def _call_site_table(runs: dict[int, tuple], n: int) -> tuple[list[str], float]:
    """Per tick, the difference of the two runs (`_by_address`): each call, and the loop's own
    instructions from one call site to the next (both runs cut at the call sites of either), as
    lines, and their total (run_chunk's native code)."""
    sites = sorted(set(runs[TICKS][1]) | set(runs[1][1]))
    names = {o: c[0] for r in runs.values() for o, c in r[1].items()}
    lines, previous, total = [], -1, 0.0
    for offset in sites + [max([0] + [o for r in runs.values() for o in r[0]])]:
        label = f"the loop's own, before {names[offset]}" if offset in names else "the loop's own, after the last call"
        rows = [(label, lambda r: sum(c for o, c in r[0].items() if previous < o <= offset))]
        if offset in names:
            rows.append((names[offset], lambda r: r[1].get(offset, [None, 0])[1]))
        for what, count in rows:
            per = (count(runs[TICKS]) - count(runs[1])) / n
            total += per
            if abs(per) >= 0.5:
                lines.append(f"  {what:46s} {per:8.0f}")
        previous = offset
    return lines, total


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="haipc")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--code-file", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        _child(args.child, args.controller, args.episodes, args.code_file)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/numba", NUMBA_CPU_NAME="generic")
        me = [sys.executable, __file__, "--controller", args.controller, "--episodes", str(args.episodes)]
        print("compiling the loop for a generic x86-64 ...", file=sys.stderr, flush=True)
        subprocess.run(me + ["--child", "1", "--code-file", f"{tmp}/code.json"], check=True, env=env)
        counts, sites = {}, {}
        for ticks in (TICKS, 1):
            print(f"counting {ticks} tick(s) under callgrind ...", file=sys.stderr, flush=True)
            out, code_file = f"{tmp}/loop.{ticks}.callgrind", f"{tmp}/code.{ticks}.json"
            subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=yes", "--compress-pos=no",
                            "--compress-strings=no", f"--callgrind-out-file={out}"]
                           + me + ["--child", str(ticks), "--code-file", code_file],
                           check=True, env=env, capture_output=True)
            counts[ticks] = _inclusive(out)
            with open(code_file) as f:
                sites[ticks] = _by_address(out, json.load(f))
    n = args.episodes * (TICKS - 1)
    per = {k: (counts[TICKS].get(k, 0) - counts[1].get(k, 0)) / n for k in ("step1", "step2")}
    physics = per["step1"] + per["step2"]
    lines, native = _call_site_table(sites, n)
    print(f"instructions a tick ({args.controller}, paper's arm, isotonic, {args.episodes} episodes x {TICKS} ticks, "
          "generic x86-64 build)")
    print(f"  the loop (run_chunk's code)   {native:9.0f}")
    print(f"  MuJoCo's mj_step1 + mj_step2  {physics:9.0f}")
    print(f"  added by the loop             {native - physics:9.0f}  ({native / physics:.3f}x the physics)")
    print("by call site, in the order of run_chunk's code (calls inclusive; the loop's own between them):")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
