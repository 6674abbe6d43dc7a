import numpy as np
import pytest

from genexplore.allocation.acbba import (
    ACBBAConfig,
    Task,
    TravelCache,
    insertion_gains,
    path_score,
    straight_line_travel,
)
from tests.helpers.acbba import euclid


def test_insertion_gains_match_explicit_insertion():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 50, (12, 2))
    rewards = rng.uniform(0.1, 2, 12)
    start = np.array([5.0, 5.0])
    travel = straight_line_travel(2.0)
    start_row = travel(0, start, xy)
    path = [4, 1, 7]
    rows = [travel(0, xy[j], xy) for j in path]
    gains, where = insertion_gains(start_row, rows, path, rewards, np.log(0.9))
    ref = euclid(2.0)
    base = path_score(start, xy[path], rewards[path], 0.9, ref)
    for j in range(12):
        if j in path:
            assert gains[j] == -np.inf
            continue
        options = []
        for pos in range(len(path) + 1):
            p = path[:pos] + [j] + path[pos:]
            options.append(path_score(start, xy[p], rewards[p], 0.9, ref) - base)
        assert gains[j] == pytest.approx(max(options), rel=1e-12, abs=1e-12)
        assert options[where[j]] == pytest.approx(max(options), rel=1e-12, abs=1e-12)


def test_unreachable_tasks_gain_nothing():
    start_row = np.array([1.0, np.inf])
    gains, _ = insertion_gains(start_row, [], [], np.array([1.0, 5.0]), np.log(0.95))
    assert gains[0] > 0 and not gains[1] > 0


def test_travel_cache_tracks_task_changes():
    calls = []

    def travel(agent_id, src, dst):
        calls.append(len(dst))
        return np.hypot(*(dst - src).T)

    xy = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    cache = TravelCache(7, travel)
    row = cache.row("start", np.zeros(2), xy)
    assert row.tolist() == [0.0, 5.0, 10.0]
    assert cache.row("start", np.zeros(2), xy) is row and calls == [3]
    new = np.array([[0.0, 1.0]])
    cache.extend(new)
    assert cache.row("start", np.zeros(2), np.vstack([xy, new])).tolist() == [0.0, 5.0, 10.0, 1.0]
    assert calls == [3, 1]  # only the new task was planned
    cache.delete(np.array([True, False, True, True]), [])
    assert cache.row("start", np.zeros(2), None).tolist() == [0.0, 10.0, 1.0]


def test_bad_travel_time_is_refused():
    cache = TravelCache(0, lambda a, s, d: np.zeros(len(d) + 1))
    with pytest.raises(ValueError, match="shape"):
        cache.row("start", np.zeros(2), np.zeros((3, 2)))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"bundle_size": 0}, "bundle_size"),
        ({"discount": 1.5}, "discount"),
        ({"discount": 0.0}, "discount"),
        ({"speed_mps": -1.0}, "speed_mps"),
        ({"rebroadcast_period_s": -1.0}, "rebroadcast_period_s"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ACBBAConfig(**kwargs)


def test_task_validation():
    with pytest.raises(ValueError, match="reward"):
        Task(1, 0.0, 0.0, -1.0)
    with pytest.raises(ValueError, match="x_m"):
        Task(1, float("nan"), 0.0, 1.0)
    # plain Python numbers take a short check: it must refuse the same values
    with pytest.raises(ValueError, match="y_m"):
        Task(1, 0.0, float("inf"), 1.0)
    with pytest.raises(ValueError, match="reward"):
        Task(1, 0.0, 0.0, float("nan"))
    with pytest.raises(ValueError, match="task_id"):
        Task(True, 0.0, 0.0, 1.0)
    assert Task(np.int64(2), np.float32(1.0), 2, np.float64(0.5)).task_id == 2
    assert Task(1, 1e308, 1e308, 1.0).x_m == 1e308  # a sum that overflows is still valid
