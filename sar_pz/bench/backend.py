"""Where a benchmark's independent units run: local processes, or Ray tasks.

    results = map_jobs(fn, jobs, backend="local" | "ray", workers=2, address=None, bar=tqdm_bar)

Every unit is ``fn(job, report)``: a module-level function (so it pickles by reference), a
picklable `job`, and `report`, a callable taking a number of finished episodes / steps for the
progress bar, or None. Results come back in the order of `jobs`, whatever the backend or the
number of workers, and a unit's result depends only on its job (every job carries its own seed),
so the same jobs give the same results on every backend.

* ``local``: inline when ``workers == 1`` or there is one job, else a process pool of
  ``min(workers, len(jobs))`` processes (``fork`` on Linux, or the given start method); progress
  crosses processes through a manager queue, a few reports per second.
* ``ray``: one Ray task per job (``num_cpus=1``). Ray is imported lazily; unless Ray is already
  initialised, ``ray.init(address=address)`` joins a cluster, or without an address a local Ray
  is started with ``num_cpus=workers`` (no dashboard, worker logs kept off the terminal). The
  progress bar advances as tasks finish, by ``sizes[i]``. On a cluster every node needs the
  project installed (``pip install 'sar-pz[ray]'``), as the tasks import it.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Sequence

BACKENDS = ("local", "ray")


class BackendError(ValueError):
    """A backend that cannot be used (unknown, or Ray missing): one line for the user."""


def check_backend(backend: str, address: str | None) -> None:
    """The benchmarks' shared check of ``--backend`` / ``--address`` (a ValueError naming them)."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    if address and backend != "ray":
        raise ValueError("--address needs --backend ray")


def parse_arms(text: str) -> list[str]:
    """``--arms a,b,c`` -> ``["a", "b", "c"]`` (blanks dropped; a ValueError when none is left)."""
    arms = [a.strip() for a in text.split(",") if a.strip()]
    if not arms:
        raise ValueError("--arms needs at least one arm")
    return arms


def _ray():
    try:
        import ray
    except ImportError:
        raise BackendError("--backend ray needs Ray, which is not installed: pip install 'sar-pz[ray]' "
                           "(or make setup)") from None
    return ray


def init_ray(workers: int = 2, address: str | None = None) -> Any:
    """The `ray` module, initialised (a running Ray is reused)."""
    ray = _ray()
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, int(workers)), include_dashboard=False, log_to_driver=False)
    return ray


class Throttled:
    """Progress reports batched to a few per second (each one may cross processes)."""

    def __init__(self, send: Callable[[int], None], every: float = 0.25) -> None:
        self.send, self.every, self.pending, self.last = send, every, 0, time.perf_counter()

    def __call__(self, n: int) -> None:
        self.pending += n
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.flush()
            self.last = now

    def flush(self) -> None:
        if self.pending:
            self.send(self.pending)
            self.pending = 0


def _pool_call(args: tuple) -> Any:
    fn, job, queue = args
    report = Throttled(queue.put) if queue is not None else None
    try:
        return fn(job, report)
    finally:
        if report is not None:
            report.flush()


def _ray_call(fn: Callable, job: Any) -> Any:
    return fn(job, None)


def map_jobs(fn: Callable[[Any, Any], Any], jobs: Sequence[Any], backend: str = "local", workers: int = 1,
             address: str | None = None, bar: Any = None, sizes: Sequence[int] | None = None,
             start_method: str | None = None) -> list:
    """Run ``fn(job, report)`` for every job; the results in the order of `jobs`."""
    jobs = list(jobs)
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if not jobs:
        return []
    if backend == "ray":
        return _map_ray(fn, jobs, workers, address, bar, sizes)
    update = bar.update if bar is not None else None
    if workers <= 1 or len(jobs) == 1:
        return [fn(job, update) for job in jobs]
    import multiprocessing as mp

    if start_method is None:
        start_method = "fork" if sys.platform.startswith("linux") else None
    ctx = mp.get_context(start_method)
    with ctx.Manager() as manager:
        queue = manager.Queue() if bar is not None else None
        with ctx.Pool(min(workers, len(jobs))) as pool:
            pending = pool.map_async(_pool_call, [(fn, job, queue) for job in jobs], chunksize=1)
            while not pending.ready():
                if queue is not None:
                    _drain(queue, bar, timeout=0.1)
                else:
                    pending.wait(0.1)
            if queue is not None:
                _drain(queue, bar, timeout=0)
            return pending.get()


def _map_ray(fn, jobs, workers, address, bar, sizes) -> list:
    ray = init_ray(workers, address)
    remote = ray.remote(num_cpus=1, max_retries=0)(_ray_call)
    refs = [remote.remote(fn, job) for job in jobs]
    index = {ref: i for i, ref in enumerate(refs)}
    results: list = [None] * len(refs)
    waiting = list(refs)
    while waiting:
        done, waiting = ray.wait(waiting, num_returns=1, timeout=0.5)
        for ref in done:
            i = index[ref]
            results[i] = ray.get(ref)
            if bar is not None and sizes is not None:
                bar.update(sizes[i])
    return results


def _drain(queue: Any, bar: Any, timeout: float) -> None:
    import queue as queue_mod

    try:
        n = queue.get(timeout=timeout) if timeout else queue.get_nowait()
        while True:
            if bar is not None:
                bar.update(n)
            n = queue.get_nowait()
    except queue_mod.Empty:
        return


def progress_bar(total: int, desc: str, unit: str = "ep") -> Any:
    """A tqdm bar on standard error (shown on a terminal, silent in logs)."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, file=sys.stderr, mininterval=0.5,
                disable=None)
