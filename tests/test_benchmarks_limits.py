"""The limit table's own kernels (benchmarks/limits.py) count what they claim: the lidar visit
counter walks the rays as ``scan_kernel`` does, and the chamfer sweep used as the travel-time
search's bound computes the search's distances on an open grid.  No timings are asserted."""


import numpy as np
import pytest

from tests.helpers.benchmarks import load_benchmark


@pytest.fixture(scope="module")
def kernels():
    return load_benchmark("limits")._numba_kernels()


def test_visit_counter_matches_scan_kernel_ray_by_ray(kernels):
    from genexplore.robot.lidar import ray_directions, scan_kernel

    _, count_visits, _ = kernels
    rng = np.random.default_rng(4)
    truth = np.ones((60, 60), np.uint8)
    truth[rng.random(truth.shape) < 0.04] = 2
    truth[20:24, 30:45] = 2
    no_mask = np.zeros((1, 1), bool)
    no_blocks = np.zeros((1, 1), np.int64)
    cos_all, sin_all = ray_directions(97)
    for _ in range(20):
        r, c = rng.uniform(5, 55, size=2)
        if truth[int(r), int(c)] == 2:
            continue
        for k in range(0, 97, 7):  # one ray alone never enters a cell twice: visits = new cells
            cos_a, sin_a = cos_all[k:k + 1], sin_all[k:k + 1]
            obs = np.zeros_like(truth)
            newly = scan_kernel(truth, r, c, 15.0, cos_a, sin_a, obs, no_mask, False, no_blocks, -1)
            assert count_visits(truth, np.array([r]), np.array([c]), 15.0, cos_a, sin_a) == newly
    # a ray along +x from a cell centre enters 10 cells within 10 cells' range, plus the start
    cos_a, sin_a = np.array([1.0]), np.array([0.0])
    assert count_visits(np.ones((30, 30), np.uint8), np.array([15.5]), np.array([5.5]), 10.0, cos_a, sin_a) == 11


def test_chamfer_bound_gives_the_search_distances_on_an_open_grid(kernels):
    from genexplore.robot.planner import dijkstra

    _, _, chamfer = kernels
    closed2d = np.zeros((22, 31), bool)
    closed2d[0, :] = closed2d[-1, :] = closed2d[:, 0] = closed2d[:, -1] = True  # the padding border
    closed = closed2d.ravel()
    buckets = np.empty((3, 8 * closed.size + 1), np.int32)
    dist, _ = dijkstra(closed, 31, 1 * 31 + 1, buckets)
    sweep = chamfer(closed2d)
    inner = ~closed2d
    np.testing.assert_allclose(sweep[inner], dist.reshape(closed2d.shape)[inner], rtol=0, atol=1e-12)
    assert np.isinf(sweep[0, 0])
