"""The shared job runner: every task once, results paired with their task, errors surface."""

import pytest

from genexplore.core.parallel import check_backend, run_jobs


@pytest.mark.parametrize("workers", [1, 2])
def test_every_task_once_paired_with_its_result(workers):
    # builtin pow pickles by reference, so it runs in the worker processes as it is
    tasks = [(k,) for k in range(9)]
    got = dict(run_jobs(pow, tasks, 2, workers=workers))
    assert got == {(k,): 2 ** k for k in range(9)}


def test_serial_runs_lazily_in_this_process():
    calls = []

    def job(shared, k):
        calls.append(k)
        return shared + k

    stream = run_jobs(job, [(1,), (2,)], 10, workers=1)
    assert calls == []  # nothing runs before the caller asks
    assert next(stream) == ((1,), 11) and calls == [1]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_raises_in_the_caller(workers):
    with pytest.raises(ZeroDivisionError):
        list(run_jobs(pow, [(1,), (-1,)], 0, workers=workers))


def test_bad_options_are_refused_before_any_job():
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        check_backend("dask", None)
    with pytest.raises(ValueError, match=r"workers must be an integer in \[1, inf\]"):
        run_jobs(pow, [(1,)], 2, workers=0)
    with pytest.raises(ValueError, match="a Ray address needs the backend 'ray'"):
        run_jobs(pow, [(1,)], 2, address="auto")


def test_no_tasks_gives_nothing():
    assert list(run_jobs(pow, [], 2, workers=2)) == []


def test_a_worker_watchdog_ends_its_process_when_the_parent_is_gone(tmp_path):
    import os
    import subprocess
    import sys

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # a pid that no longer runs (the one the watchdog watches)
    code = (f"import time\nfrom genexplore.core.parallel import watch_parent\n"
            f"watch_parent({gone.pid}, poll_s=0.05)\ntime.sleep(60)\nprint('still alive')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=50)
    assert done.returncode == 1 and "still alive" not in done.stdout


@pytest.mark.slow
def test_workers_exit_when_the_parent_of_generate_is_killed(tmp_path):
    """Killing only the parent of ``dataset generate --workers 2`` left its forkserver workers
    running their maps for over a minute."""
    import os
    import signal

    import psutil

    proc, parent = _generate_with_pool(tmp_path)
    try:
        descendants = parent.children(recursive=True)
        os.kill(proc.pid, signal.SIGKILL)  # only the parent; it stays a zombie until wait()
        _, alive = psutil.wait_procs(descendants, timeout=10)
        assert not alive, [p.cmdline() for p in alive]
    finally:
        for p in parent.children(recursive=True) if parent.is_running() else []:
            p.kill()
        proc.wait()


@pytest.mark.slow
def test_ctrl_c_ends_generate_and_its_workers_at_once(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) ends ``dataset
    generate --workers 2`` and its pool within seconds, with a non-zero exit."""
    import os
    import signal
    import time

    import psutil

    proc, parent = _generate_with_pool(tmp_path, start_new_session=True)  # as in a terminal
    try:
        time.sleep(2.0)  # maps in flight and results arriving
        descendants = parent.children(recursive=True)
        os.killpg(proc.pid, signal.SIGINT)
        # usually 2-4 s; a clean clone under CI load has taken over 20 s (2 of 5 full runs)
        assert proc.wait(timeout=45) != 0
        _, alive = psutil.wait_procs(descendants, timeout=10)
        assert not alive, [p.cmdline() for p in alive]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _generate_with_pool(tmp_path, **popen_kwargs):
    """``dataset generate --workers 2`` on minutes of work, once its two pool workers run:
    ``(process, psutil handle)``."""
    import os
    import subprocess
    import sys
    import time

    import psutil

    from genexplore.core.config import save_config
    from genexplore.datagen.generate import DatasetConfig, SplitConfig

    cfg = DatasetConfig(seed=0, splits=(SplitConfig("train", 200, 10),))  # minutes of work
    config_file = save_config(tmp_path / "cfg.json", cfg)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-m", "genexplore", "dataset", "generate",
                             "--config", str(config_file), "--out", str(tmp_path / "ds.zarr"),
                             "--workers", "2", "--no-progress"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **popen_kwargs)
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 120
    workers = []
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.2)
        # the two pool workers: grandchildren, forked by the forkserver
        workers = [p for p in parent.children(recursive=True) if p.ppid() != proc.pid]
    if len(workers) < 2:
        proc.kill()
        proc.wait()
    assert len(workers) >= 2, "the pool never started"
    return proc, parent


def test_local_workers_run_one_thread_pools():
    """Two workers on two cores with their BLAS pools at one thread each: pools of one thread
    per CPU busy-wait on the core the other worker needs (a trial took 3x its CPU time)."""
    import os

    # os.getenv(shared, *task) in each worker: the variables every worker sets first
    got = dict(run_jobs(os.getenv, [("unset",)] * 2, "OPENBLAS_NUM_THREADS", workers=2))
    assert got == {("unset",): "1"}
    from threadpoolctl import threadpool_info

    from genexplore.core import parallel

    before = {k: os.environ.get(k) for k in parallel.THREAD_ENV}
    try:
        parallel.one_thread_per_worker()
        assert all(pool["num_threads"] == 1 for pool in threadpool_info()
                   if pool["user_api"] == "blas")
    finally:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=None)  # this test process: back to the defaults
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_steady_heap_sets_the_thresholds_where_glibc_is():
    import os

    from genexplore.core.parallel import steady_heap

    try:
        glibc = os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (ValueError, OSError):
        glibc = False
    assert steady_heap() is glibc  # applied with glibc, a no-op (False) elsewhere
    big = bytearray(8 << 20)  # allocations still work (below the new mmap threshold)
    assert len(big) == 8 << 20
