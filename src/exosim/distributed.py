"""Sweeps and tuning past one machine: batches as Ray tasks (the `[ray]` extra).

Each task runs one batch of a sweep (or one slice of a tuning generation) on the batch engine of
the machine it lands on, single-threaded (Ray provides the parallelism), and returns its rows; the
driver writes them exactly as the local backend does, so results, manifests and resuming are the
same, byte for byte (episodes are independent of the batch, the thread count and the machine
architecture only through MuJoCo's own determinism: use one CPU architecture per cluster).

To use an existing cluster: start it (`ray start --head` on one machine, `ray start
--address=HEAD:6379` on the others, all with exosim installed in the same Python environment and
the sweep's model files at the same paths), then `exosim sweep FILE.toml --backend ray --address
HEAD:6379`. Without `--address`, exosim starts a local Ray on this machine and stops it after.
"""

from __future__ import annotations

import contextlib
import os
from typing import Iterator, Sequence

import numpy as np

from exosim.errors import ConfigError


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None):
    """Connect to the cluster at `address`, or start a local Ray (on 127.0.0.1) and stop it after."""
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'exosim[ray]'") from None
    started = False
    if not ray.is_initialized():
        kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=num_cpus or os.cpu_count() or 1, _node_ip_address="127.0.0.1", **kwargs)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def _sweep_task(plan, b: int) -> str:
    from exosim.sweep import batch_csv
    return batch_csv(plan, b, nthread=1)


def run_batches(plan, batches: Sequence[int], *, address: str | None = None,
                num_cpus: int | None = None) -> Iterator[tuple[int, str]]:
    """Yield (batch index, part-file text) as the Ray tasks finish; Ctrl-C cancels the rest."""
    if not batches:
        return
    with ray_session(address, num_cpus) as ray:
        task = ray.remote(num_cpus=1)(_sweep_task)
        plan_ref = ray.put(plan)
        pending = {task.remote(plan_ref, b): b for b in batches}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    yield pending.pop(ref), ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref)


def _tune_task(arm, settings, gains, base):
    from exosim.tune import evaluate
    cost, _ = evaluate(arm, settings, gains, base, nthread=1)
    return cost


def evaluate_on_ray(arm, settings, gains: np.ndarray, base, *, address: str | None = None,
                    num_cpus: int | None = None, slices: int | None = None) -> np.ndarray:
    """The costs of a generation (rows of `gains`), split into slices run as Ray tasks."""
    with ray_session(address, num_cpus) as ray:
        n = slices or max(1, int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=1)(_tune_task)
        arm_ref = ray.put(arm)
        parts = [p for p in np.array_split(gains, min(n, len(gains))) if len(p)]
        return np.concatenate(ray.get([task.remote(arm_ref, settings, p, base) for p in parts]))
