"""Where a first run's compile time goes: numba's compile events, per function (self time).

    python experiments/compile_times.py [MJEXO ARGS ...]     (default: run --scenario isotonic --controller haipc)

Runs the mjexo command in this process with an empty compile cache (a new NUMBA_CACHE_DIR, unless
one is set) and prints the process's CPU seconds and the 25 functions numba spent longest compiling,
excluding what they compiled inside them (docs/performance.md, "Cold start", quotes it).
"""

from __future__ import annotations

import collections
import os
import sys
import tempfile
import time

if not os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="mjexo-cold-")

from numba.core import event  # noqa: E402  (after the cache folder is chosen)

SELF_S: dict = collections.defaultdict(float)


class _Listener(event.Listener):
    def __init__(self):
        self.stack = []

    def on_start(self, ev):
        self.stack.append([time.perf_counter(), 0.0])

    def on_end(self, ev):
        start, inner = self.stack.pop()
        spent = time.perf_counter() - start
        fn = ev.data.get("dispatcher")
        name = f"{fn.py_func.__module__}.{fn.py_func.__qualname__}" if fn is not None else "?"
        SELF_S[name] += spent - inner
        if self.stack:
            self.stack[-1][1] += spent


def main(argv: list[str]) -> int:
    event.register("numba:compile", _Listener())
    from mjexo.cli import main as mjexo
    t0 = time.process_time()
    rc = mjexo(argv or ["run", "--scenario", "isotonic", "--controller", "haipc"])
    print(f"CPU {time.process_time() - t0:.1f} s (exit {rc})", file=sys.stderr)
    for name, s in sorted(SELF_S.items(), key=lambda x: -x[1])[:25]:
        print(f"{s:8.2f} s  {name}", file=sys.stderr)
    return rc


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
