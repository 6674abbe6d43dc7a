"""The shared job runner: every task once, results paired with their task, errors surface."""

import pytest

from genexplore.parallel import check_backend, run_jobs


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
    with pytest.raises(ValueError, match="a Ray address needs --backend ray"):
        run_jobs(pow, [(1,)], 2, address="auto")


def test_no_tasks_gives_nothing():
    assert list(run_jobs(pow, [], 2, workers=2)) == []
