"""Run independent jobs in this process, in local worker processes, or as Ray tasks.

The data engine (one job per map) and the exploration experiment (one job per trial) share
this runner.  A job is ``fn(shared, *task)``: ``fn`` is a module-level function (so that it
pickles), ``shared`` is what every job needs (a config), sent once per worker process or put
once into Ray's object store, and ``task`` is the small tuple that tells the jobs apart.
:func:`run_jobs` yields ``(task, result)`` in completion order, with a bounded window of jobs
in flight, so a long sweep neither floods the Ray scheduler nor holds every result in memory.
Closing the iterator early (a ``KeyboardInterrupt``, an error in the consumer) cancels the jobs
not yet started.

Backends:

* ``"local"``: ``workers`` processes of a ``ProcessPoolExecutor`` (forkserver where available:
  a forked numba or torch runtime is not safe); ``workers=1`` runs the jobs in this process,
  which keeps tracebacks and debuggers simple.  A worker is a child of the forkserver, not of
  this process, and it only notices a dead parent when it next talks to it, after its job;
  so each worker runs a watchdog thread (:func:`watch_parent`) that ends it within
  :data:`PARENT_POLL_S` when the process that started the pool is gone, even after a
  ``kill -9``, instead of finishing (maybe minutes of) work nobody will collect.
* ``"ray"``: one Ray task per job, one CPU each.  It uses the Ray this process has already
  initialised, else ``ray.init(address=address)``; without an address a new local Ray is
  started (``address="local"``: never a cluster found by chance) with ``num_cpus=workers``,
  and it is shut down at the end.  On a cluster the output folder must be shared storage.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from genexplore.core.config import check_choice, check_int
from genexplore.core.errors import InputError

BACKENDS = ("local", "ray")
WINDOW_PER_WORKER = 2  # jobs in flight per worker: one running, one queued
PARENT_POLL_S = 0.5
"""How often a local worker checks that the process that started it is still alive."""

_SHARED: Any = None  # ``shared`` of the jobs, set in each worker process by its initializer


def check_workers(workers: Any) -> None:
    """``workers`` must be ``None`` (all CPUs) or a positive integer."""
    if workers is not None:
        check_int("workers", workers, 1)


def check_backend(backend: str, workers: Any, address: str | None = None) -> None:
    """Validate the runner options before any job starts (one clear error each)."""
    check_choice("backend", backend, BACKENDS)
    check_workers(workers)
    if address is not None and backend != "ray":
        raise InputError(f"a Ray address needs the backend 'ray', got backend {backend!r}")


def default_workers(n_jobs: int) -> int:
    """All CPUs this process may use, but no more than there are jobs (at least 1)."""
    return max(1, min(len(os.sched_getaffinity(0)), n_jobs))


def _set_shared(shared: Any) -> None:
    global _SHARED
    _SHARED = shared


def watch_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Start a daemon thread that ends this process (``os._exit``) once ``parent_pid`` is dead.

    "Dead" means gone, a zombie, or a new process under a recycled pid (its start time
    differs from the one seen now).  ``os._exit`` skips cleanup on purpose: the parent that
    would collect the results is gone, and a clean shutdown could block on its pipes.
    """
    import psutil

    def identity() -> float | None:
        try:
            proc = psutil.Process(parent_pid)
            if proc.status() == psutil.STATUS_ZOMBIE:
                return None
            return proc.create_time()
        except psutil.Error:  # NoSuchProcess, AccessDenied...: treat as gone
            return None

    started = identity()

    def loop() -> None:
        while True:
            if started is None or identity() != started:
                os._exit(1)
            time.sleep(poll_s)

    thread = threading.Thread(target=loop, name="genexplore-parent-watchdog", daemon=True)
    thread.start()
    return thread


#: Environment variables that size the thread pools of the numeric libraries a job may load.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def one_thread_per_worker() -> None:
    """Make this worker process use one thread in every BLAS / OpenMP pool.

    A local worker runs one job on one core.  Left at their defaults, the pools start one
    thread per CPU, and OpenBLAS threads busy-wait after each call: with two workers on two
    cores each worker's spare threads spin on the core the other one needs, and a 400 s trial
    of the experiment took 3x the CPU time (45 s against 14.6 s, predict 28.6 s against
    7.7 s) until its pool was cut to one thread.  The variables cover libraries loaded later
    (torch's OpenMP); ``threadpoolctl`` resizes those already loaded (numpy's OpenBLAS)."""
    for name in THREAD_ENV:
        os.environ[name] = "1"
    import numpy  # noqa: F401 - load its BLAS now, so that the limit below reaches it
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


#: ``mallopt`` parameters of glibc (``malloc.h``) and the values :func:`steady_heap` sets
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
HEAP_MMAP_THRESHOLD_BYTES = 64 << 20
HEAP_TRIM_THRESHOLD_BYTES = 256 << 20


def steady_heap() -> bool:
    """Serve blocks below 64 MiB from the heap and keep up to 256 MiB of freed heap, in this
    process (glibc only; elsewhere nothing is changed).  Returns whether it was applied.

    glibc maps each large block (from 128 KiB, a threshold it raises only up to 32 MiB as such
    blocks are freed) straight from the kernel and unmaps it on free, so every prediction's
    intermediate tensors (a few MiB each for ``lama``) come back as fresh pages the kernel must
    fault in and zero: measured on the default 400 s trial, 0.9-1.0 s of system CPU per two
    trials, against 0.45-0.5 s with these thresholds.  Values computed are the same; the
    process keeps at most the trim threshold of freed memory it would otherwise return.  The
    CLI sets it for its own process and every local worker (:func:`_init_worker`); a program
    calling the library can call it too."""
    import ctypes

    try:
        if not os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc"):
            return False
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError, ValueError):  # no glibc (confstr name unknown, no libc.so.6)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, HEAP_MMAP_THRESHOLD_BYTES)
                and mallopt(_M_TRIM_THRESHOLD, HEAP_TRIM_THRESHOLD_BYTES))


def _init_worker(shared: Any, parent_pid: int) -> None:
    """Initializer of each local worker: one-thread pools, a steady heap, the jobs' shared
    value, and the parent watchdog."""
    one_thread_per_worker()
    steady_heap()
    _set_shared(shared)
    watch_parent(parent_pid)


def _call(fn: Callable[..., Any], task: tuple) -> Any:
    return fn(_SHARED, *task)


def run_jobs(
    fn: Callable[..., Any],
    tasks: Iterable[tuple],
    shared: Any,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
) -> Iterator[tuple[tuple, Any]]:
    """Yield ``(task, fn(shared, *task))`` for every task, in completion order.

    ``workers``: local processes (default: all CPUs, at most one per task; 1 = in this
    process) or, with ``backend="ray"``, jobs in flight per ``WINDOW_PER_WORKER`` (default:
    the cluster's CPUs).  An exception in a job is raised here, in the caller.
    """
    check_backend(backend, workers, address)
    tasks = [tuple(t) for t in tasks]
    if backend == "ray":
        return _run_ray(fn, tasks, shared, workers, address)
    n = workers if workers is not None else default_workers(len(tasks))
    n = min(n, max(1, len(tasks)))
    if n == 1:
        return ((task, fn(shared, *task)) for task in tasks)
    return _run_local(fn, tasks, shared, n)


def _windowed(
    tasks: list[tuple],
    window: int,
    submit: Callable[[tuple], Any],
    wait_any: Callable[[list[Any]], Iterable[Any]],
    cancel: Callable[[Any], Any],
) -> Iterator[tuple[tuple, Any]]:
    """At most ``window`` jobs in flight: ``submit(task)`` starts one and returns its handle,
    ``wait_any(handles)`` blocks until some finish and returns those; yields ``(task,
    handle)`` of each finished job.  Closing the iterator cancels the jobs still in flight."""
    pending = iter(tasks)
    running: dict[Any, tuple] = {}
    try:
        while True:
            while len(running) < window:
                task = next(pending, None)
                if task is None:
                    break
                running[submit(task)] = task
            if not running:
                return
            for handle in wait_any(list(running)):
                yield running.pop(handle), handle
    finally:
        for handle in running:
            cancel(handle)


def _run_local(fn: Callable[..., Any], tasks: list[tuple], shared: Any, workers: int
               ) -> Iterator[tuple[tuple, Any]]:
    import concurrent.futures as cf
    import multiprocessing as mp

    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                                  initializer=_init_worker, initargs=(shared, os.getpid()))
    try:
        # closed before the pool shuts down, so an error cancels the queued jobs
        with contextlib.closing(_windowed(
            tasks, WINDOW_PER_WORKER * workers,
            submit=lambda task: pool.submit(_call, fn, task),
            wait_any=lambda futs: cf.wait(futs, return_when=cf.FIRST_COMPLETED)[0],
            cancel=lambda fut: fut.cancel(),
        )) as finished:
            for task, fut in finished:
                yield task, fut.result()
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)


def _stop_workers(pool: Any) -> None:
    """End the pool's workers now, without waiting for the jobs they are running.

    On Ctrl-C, a job's error or a consumer that stops early, the executor's own shutdown
    waits for every job in flight, which can be a whole trial per worker.  The callers write every
    result as it arrives and redo unfinished jobs on resume, so
    nothing is lost by ending the jobs in flight.  ``_processes`` is the executor's only handle
    on its workers (private, but present in every CPython since 3.2)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.join(timeout=5)


def _run_ray(fn: Callable[..., Any], tasks: list[tuple], shared: Any, workers: int | None,
             address: str | None) -> Iterator[tuple[tuple, Any]]:
    try:
        import ray
    except ImportError:
        raise InputError("the backend 'ray' needs the ray package (pip install 'genexplore[ray]')") \
            from None
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and workers is not None:
            kwargs["num_cpus"] = workers
        ray.init(address=address if address is not None else "local", **kwargs)
        started = True
    try:
        n_cpu = int(ray.cluster_resources().get("CPU", 1))
        remote = ray.remote(num_cpus=1)(fn)
        shared_ref = ray.put(shared)
        with contextlib.closing(_windowed(
            tasks, WINDOW_PER_WORKER * (workers or n_cpu),
            submit=lambda task: remote.remote(shared_ref, *task),
            wait_any=lambda refs: ray.wait(refs, num_returns=1)[0],
            cancel=ray.cancel,
        )) as finished:
            for task, ref in finished:
                yield task, ray.get(ref)
    finally:
        if started:
            ray.shutdown()
