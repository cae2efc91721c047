"""Where an evaluation's episodes and a recording's attempts run: in this process, in local worker
processes, or as Ray tasks on a cluster (`--ray-address`). Each way yields the results in the jobs'
order, and each worker builds its simulator once (`init`) for all the jobs it runs.

On Ray a job whose worker dies (killed, out of memory, its machine lost) is run again, up to
RAY_RETRIES times, by Ray's own task retries; the jobs are deterministic (a seed each), so a re-run
gives the result the lost one would have. The results travel back to this process, which alone
writes files: the workers may be on other machines.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

Job = TypeVar("Job")

RAY_RETRIES = 3
RAY_CONNECT_TIMEOUT_S = 10.0  # a cluster address that answers no TCP connection in this time is refused
IN_FLIGHT_PER_CPU = 2  # jobs queued per cluster CPU: enough to keep each busy, few to cancel when stopped early


class WorkerError(RuntimeError):
    """The workers cannot be had (e.g. no Ray cluster at the address): one line, nothing started."""


@contextmanager
def worker_results(fn: Callable[[Job], Any], jobs: Iterable[Job], init: Callable[..., None], initargs: tuple,
                   close: Callable[[], None], workers: int = 1, ray_address: str | None = None) -> Iterator[Iterator]:
    """fn(job) for each job, in order. init(*initargs) prepares each worker process (this one when
    workers is 1, where close() then releases it); the context's end stops what is still running."""
    if ray_address is not None:
        results = _ray_results(connect_ray(ray_address), fn, jobs, init, initargs)
        try:
            yield results
        finally:
            results.close()  # cancels the jobs still queued
    elif workers > 1:
        pool = mp.get_context("forkserver").Pool(workers, init, initargs)
        try:
            yield pool.imap(fn, jobs)
        finally:
            pool.terminate()
            pool.join()
    else:
        init(*initargs)
        try:
            yield map(fn, jobs)
        finally:
            close()


def connect_ray(address: str):
    """Connect this process to the Ray cluster at `address` ('auto': the one started on this
    machine; 'host:port' or 'ray://host:port') unless it is connected, or raise WorkerError within
    about RAY_CONNECT_TIMEOUT_S. The connection lasts until the process ends."""
    try:
        import ray
    except ImportError:
        raise WorkerError("--ray-address needs the ray package (requirements/base.txt)") from None
    if ray.is_initialized():
        return ray
    if address != "auto":
        # Ray itself retries an address that does not answer for minutes.
        host, _, port = address.removeprefix("ray://").rpartition(":")
        try:
            socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
        except (OSError, ValueError) as e:
            raise WorkerError(f"no Ray cluster answers at {address} ({e or type(e).__name__}); start one with "
                              "`ray start --head` and pass the address it prints") from None
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no network but the package registries
    try:
        ray.init(address=address, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise WorkerError(f"cannot connect to the Ray cluster at {address}: {e}") from None
    return ray


_prepared: tuple | None = None  # (init, initargs) this Ray worker process last ran


def _run_prepared(fn: Callable[[Job], Any], init: Callable[..., None], initargs: tuple, job: Job) -> Any:
    """One job in a Ray worker process, which builds its simulator on its first job of a kind."""
    global _prepared
    if _prepared != (init, initargs):
        init(*initargs)
        _prepared = (init, initargs)
    return fn(job)


def _ray_results(ray, fn: Callable[[Job], Any], jobs: Iterable[Job], init: Callable[..., None],
                 initargs: tuple) -> Iterator:
    task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_run_prepared)
    window = max(1, int(ray.cluster_resources().get("CPU", 1))) * IN_FLIGHT_PER_CPU
    pending: deque = deque()
    jobs = iter(jobs)
    try:
        while True:
            while len(pending) < window and (job := next(jobs, None)) is not None:
                pending.append(task.remote(fn, init, initargs, job))
            if not pending:
                return
            try:
                yield ray.get(pending.popleft())
            except ray.exceptions.RayTaskError as e:
                raise e.as_instanceof_cause() from None  # the job's own error, as a local run raises it
            except ray.exceptions.RayError as e:
                raise WorkerError(f"a Ray job was lost {RAY_RETRIES + 1} times: {e}") from None
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
