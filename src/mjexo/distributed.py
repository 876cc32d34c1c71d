"""Sweeps and tuning past one machine: batches as Ray tasks (the `[ray]` extra).

This module knows nothing of sweeps or tuning: they hand it their task function (mjexo.sweep,
mjexo.tune import it, never the other way).

Each task runs one batch of a sweep (or one slice of a tuning generation) on the batch engine of
the machine it lands on, single-threaded (Ray provides the parallelism), and returns its rows; the
driver writes them exactly as the local backend does, so results, manifests and resuming are the
same, byte for byte (episodes are independent of the batch, the thread count and the machine
architecture only through MuJoCo's own determinism: use one CPU architecture per cluster).

To use an existing cluster: start it (`ray start --head` on one machine, `ray start
--address=HEAD:6379` on the others, all with mjexo installed in the same Python environment and
the sweep's model files at the same paths), then `mjexo sweep FILE.toml --backend ray --address
HEAD:6379`. Without `--address`, mjexo starts a local Ray on this machine and stops it after.
A user's controller file travels with the task (its source: mjexo.controllers.load_shipped), so
the workers need mjexo, not the file; a controller file that imports modules of its own beside it
needs those on the workers. The driver keeps its own SIGTERM and SIGINT handlers (Ray would
install its own): an interrupted sweep keeps what finished and exits 143.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Callable, Iterator, Sequence

from mjexo.errors import ConfigError


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None):
    """Connect to the cluster at `address`, or start a local Ray (on 127.0.0.1), and disconnect (stop)
    after. Yields (ray, owned): owned, whether this session started Ray (and shuts it down)."""
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'mjexo[ray]'") from None
    started = False
    if not ray.is_initialized():
        kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        main = threading.current_thread() is threading.main_thread()
        handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)} if main else {}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=num_cpus or os.cpu_count() or 1, _node_ip_address="127.0.0.1", **kwargs)
        for sig, handler in handlers.items():  # Ray installs its own; the caller's (a sweep's) stay
            signal.signal(sig, handler)
        started = True
    try:
        yield ray, started
    finally:
        if started:
            ray.shutdown()


def map_on_ray(fn: Callable, calls: Sequence[tuple], *, address: str | None = None,
               num_cpus: int | None = None) -> list:
    """fn(*args) for each args of `calls`, as Ray tasks (one CPU each); results in order."""
    with ray_session(address, num_cpus) as (ray, _):
        task = ray.remote(num_cpus=1)(fn)
        return ray.get([task.remote(*args) for args in calls])


def as_completed_on_ray(fn: Callable, keyed_calls: Sequence[tuple], *, address: str | None = None,
                        num_cpus: int | None = None, shared=None) -> Iterator[tuple]:
    """Yield (key, fn(shared, *args)) as the Ray tasks of `keyed_calls` ((key, args) pairs) finish;
    `shared` is put in the object store once. Ctrl-C (or SIGTERM) ends the rest: the session's
    shutdown does in a session of its own; in the caller's, they are cancelled."""
    if not keyed_calls:
        return
    with ray_session(address, num_cpus) as (ray, owned):
        task = ray.remote(num_cpus=1)(fn)
        shared_ref = ray.put(shared)
        pending = {task.remote(shared_ref, *args): key for key, args in keyed_calls}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    yield pending.pop(ref), ray.get(ref)
        finally:
            # cancelling tasks right before a shutdown races with their replies inside Ray's core,
            # which then aborts the driver (RAY_CHECK "Tried to complete task that was not pending",
            # ray-project/ray#54846; seen here on SIGTERM): the shutdown ends them anyway
            if not owned:
                for ref in pending:
                    ray.cancel(ref)
