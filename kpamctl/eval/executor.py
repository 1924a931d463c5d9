"""Where campaign jobs run: the local process pool (default) or a Ray cluster, behind one call.

``run_jobs(fn, jobs, …, on_result=…)`` calls ``fn(*job)`` for every job and hands each result to
``on_result(index, result)`` as it finishes (in completion order, so progress streams):

- ``process``: in this process for one worker, else a spawned process pool of ``workers``, each
  worker pinned to one BLAS/onnxruntime thread (:func:`init_worker`).
- ``ray``: Ray tasks on the cluster at ``address`` (``ray.init(address=…)``), or on a local Ray
  instance of ``workers`` CPUs started here (loopback only, no dashboard) and stopped afterwards.
  Each worker process pins its threads once and keeps what it loaded (the networks, the robot,
  the compiled specs: module caches live as long as the Ray worker). A task whose worker dies
  (killed, out of memory) is retried up to ``retries`` times by Ray; after that ``on_failure``
  gets the error, and the job is an infrastructure failure, never a planning failure.

Ray is kept rather than a scheduler of our own: retries, placement and multi-node scheduling are
its job (docs/scale-out.md). Results are the same on either backend and any worker count: each job
is a pure function of its arguments (seeded), and each writes its own trial file atomically.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Callable, Sequence

EXECUTORS = ("process", "ray")
DEFAULT_RETRIES = 2
"""Times Ray reruns a job whose worker died before it is recorded as an infrastructure failure."""


def init_worker() -> None:
    """One thread per worker process: the workers are the parallelism. Perception runs on
    onnxruntime, one intra-op thread by default (:mod:`kpamctl.perception.runtime`), so torch is
    not imported here (≈ 2 s and 150 MB a worker); OMP_NUM_THREADS pins BLAS, and torch too should
    a job import it, and torch already loaded is pinned directly."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


_PINNED = False


def _in_ray_worker(fn: Callable[..., Any], *args: Any) -> Any:
    global _PINNED
    if not _PINNED:
        init_worker()
        _PINNED = True
    return fn(*args)


def run_jobs(fn: Callable[..., Any], jobs: Sequence[tuple], *, workers: int = 1, executor: str = "process",
             address: str | None = None, on_result: Callable[[int, Any], None],
             on_failure: Callable[[int, BaseException], None] | None = None, retries: int = DEFAULT_RETRIES) -> None:
    """Run ``fn(*job)`` for each of ``jobs`` on ``executor`` (module docstring)."""
    if executor not in EXECUTORS:
        from kpamctl.errors import InputError

        raise InputError(f"--executor: unknown executor {executor!r}; choose from {', '.join(EXECUTORS)}")
    if executor == "ray":
        _run_ray(fn, jobs, workers, address, on_result, on_failure, retries)
    elif workers <= 1:
        for i, job in enumerate(jobs):
            on_result(i, fn(*job))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=init_worker) as pool:
            futures = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                on_result(futures[fut], fut.result())


def _run_ray(fn, jobs, workers, address, on_result, on_failure, retries) -> None:
    try:
        import ray
    except ImportError as exc:
        from kpamctl.errors import InputError

        raise InputError(f"--executor ray needs the ray extra (pip install 'kpamctl[ray]'): {exc}") from None
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
        if address is None:
            kwargs.update(num_cpus=max(1, workers), _node_ip_address="127.0.0.1")
        ray.init(**kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(_in_ray_worker)
        refs = {remote.remote(fn, *job): i for i, job in enumerate(jobs)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    result = ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                        ray.exceptions.OutOfMemoryError, ray.exceptions.TaskCancelledError) as exc:
                    if on_failure is None:
                        raise
                    on_failure(refs[ref], exc)
                    continue
                except ray.exceptions.RayTaskError as exc:  # the job raised: re-raise its own error here
                    raise exc.as_instanceof_cause() from None
                on_result(refs[ref], result)
    finally:
        if started:
            ray.shutdown()
