"""Batch's threads: the calling thread running chunks beside nthread - 1 helpers, against a pool of
nthread threads it only waits on (how mjexo.simulate.Batch ran its chunks before 2026-12-21).

    python experiments/caller_thread.py [--block 10] [--rounds 6] [--batch 1024]

Both advance the same batch (HAIPC, isotonic, the paper's arm, 2 threads) in blocks of `--block`
ticks, taking turns every slice of max(100, block) ticks, ten slices each a round, the order alternating: in
one process, so that the machine's drift falls on both alike. Prints each round's time with the
caller working over the time with it waiting, and their median [min, max] (README's Performance
section has the runs of 2026-12-21: 0.95 to 0.995 with --block 10, 0.95 and 1.03 with --block 200).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import time

import numpy as np

import mjexo.simulate as simulate
from mjexo.arm import PAPER_MODEL, load_arm
from mjexo.controllers import Controller
from mjexo.scenarios import paper_scenario


def _advance_with_a_waiting_caller(batch, pool, k1: int, block: int) -> None:
    """The former Batch.advance: every chunk submitted to a pool of nthread threads."""
    while batch.k < k1:
        k0, k_end = batch.k, min(k1, batch.k + block)
        noise, uniform = batch.noise_source.block(k_end - k0)
        device = batch.packed.device._replace(noise=noise, uniform=uniform)
        for f in [pool.submit(batch._run, c, k0, k_end, device) for c in range(batch.nchunk)]:
            f.result()
        batch.k = k_end


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--block", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--batch", type=int, default=1024)
    args = parser.parse_args()
    arm = load_arm(PAPER_MODEL)
    scenario = dataclasses.replace(paper_scenario("isotonic", arm.ndof), duration_s=60.0)
    episodes = [simulate.Episode(arm, scenario, Controller.of("haipc"), f"e{i}") for i in range(args.batch)]
    simulate.BLOCK_TICKS = args.block
    piece = max(100, args.block)
    ratios = []
    with simulate.Batch(episodes, nthread=2) as batch, concurrent.futures.ThreadPoolExecutor(2) as pool:
        batch.advance(2 * args.block)  # compiled, warm
        for r in range(args.rounds):
            spent = {"caller works": 0.0, "caller waits": 0.0}
            for s in range(10):
                for how in (("caller works", "caller waits") if s % 2 else ("caller waits", "caller works")):
                    t0 = time.perf_counter()
                    if how == "caller works":
                        batch.advance(batch.k + piece)
                    else:
                        _advance_with_a_waiting_caller(batch, pool, batch.k + piece, args.block)
                    spent[how] += time.perf_counter() - t0
            ratios.append(spent["caller works"] / spent["caller waits"])
            print(f"round {r}: caller works {spent['caller works']:.3f} s, waits {spent['caller waits']:.3f} s, "
                  f"ratio {ratios[-1]:.3f}", flush=True)
    print(f"works over waits, {args.block}-tick blocks, N = {args.batch}: {np.median(ratios):.3f} "
          f"[{min(ratios):.3f}, {max(ratios):.3f}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
