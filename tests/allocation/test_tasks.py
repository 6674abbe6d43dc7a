import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from genexplore.allocation.clusters import (
    enclosed_unknown_mask,
    frontier_clusters,
    frontier_mask,
    uncertain_unknown_mask,
)
from genexplore.allocation.tasks import TASK_PRESETS, TaskConfig, TaskPool
from genexplore.core.errors import InputError
from genexplore.world.grid import CellState, OccupancyGrid

RES = 0.5
U, F, O = CellState.UNKNOWN, CellState.FREE, CellState.OCCUPIED


def _frame(shape=(40, 60), origin=(0.0, 0.0)):
    return OccupancyGrid.full(shape, resolution_m=RES, origin_m=origin)


def _pool(shape=(40, 60), seed=0, origin=(0.0, 0.0), **kw):
    return TaskPool(_frame(shape, origin), TaskConfig(**kw), np.random.default_rng(seed))


def test_initial_tasks_quasirandom_and_seeded():
    for sampler in ("halton", "sobol"):
        a = _pool(n_initial=20, sampler=sampler, seed=1, origin=(5.0, -3.0))
        b = _pool(n_initial=20, sampler=sampler, seed=1, origin=(5.0, -3.0))
        c = _pool(n_initial=20, sampler=sampler, seed=2, origin=(5.0, -3.0))
        pos = a.positions_m()
        assert pos.shape == (20, 2)
        assert np.array_equal(pos, b.positions_m()) and not np.array_equal(pos, c.positions_m())
        assert np.all((pos[:, 0] >= 5.0) & (pos[:, 0] < 5.0 + 30.0))
        assert np.all((pos[:, 1] >= -3.0) & (pos[:, 1] < -3.0 + 20.0))
        assert list(a.ids) == list(range(20))
        assert a.tasks[3] == (3, pos[3, 0], pos[3, 1])


def test_quasirandom_points_cover_the_map_evenly():
    pool = _pool(shape=(200, 200), n_initial=64, sampler="sobol")
    pos = pool.positions_m()
    # every 25 m x 25 m quadrant of the 100 m map holds a fair share (random would often not)
    counts, _, _ = np.histogram2d(pos[:, 0], pos[:, 1], bins=4, range=[[0, 100], [0, 100]])
    assert counts.min() >= 2 and counts.max() <= 6
    # no two points nearly on top of each other
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(64) * 1e9
    assert d.min() > 2.0


def test_reached_tasks_are_removed_and_ids_never_reused():
    pool = _pool(n_initial=10, frontier=False)
    first = pool.positions_m()[0].copy()
    cells = np.zeros((40, 60), dtype=np.uint8)
    added, removed = pool.update(cells, np.array([first + [0.5, 0.5]]))
    assert list(removed) == [0] and len(added) == 0
    assert 0 not in pool.ids and len(pool) == 9
    assert pool.removal_counts["reached"] == 1
    # frontier tasks added later get fresh ids
    cells[:, :30] = F
    pool2 = _pool(n_initial=3, min_task_spacing_m=0.0)
    pool2.update(np.zeros((40, 60), np.uint8), np.zeros((0, 2)))
    added, _ = pool2.update(cells, np.zeros((0, 2)))
    assert len(added) >= 1 and added.min() >= 3


def test_tasks_in_known_obstacles_and_enclosed_interiors_dropped():
    pool = _pool(n_initial=0, frontier=False)
    pool.add(np.array([[5.25, 5.25], [15.25, 10.25], [25.25, 15.25]]))  # cells (10,10) (20,30) (30,50)
    cells = np.zeros((40, 60), dtype=np.uint8)
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert len(removed) == 0  # all unknown, nothing known yet
    cells[10, 10] = O  # task 0 becomes known occupied
    cells[16:25, 26:35] = O  # a building around task 1 ...
    cells[17:24, 27:34] = U  # ... whose interior stays unknown
    cells[15, 20:40] = F  # free space next to it (the interior is still not free-adjacent)
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert sorted(removed) == [0, 1]
    assert pool.removal_counts["occupied"] == 1 and pool.removal_counts["enclosed"] == 1
    assert list(pool.ids) == [2]


def test_task_done_when_area_around_is_observed():
    pool = _pool(n_initial=0, frontier=False, done_radius_m=3.0)
    pool.add(np.array([[5.25, 5.25], [25.25, 10.25]]))  # cells (10,10), (20,50)
    cells = np.full((40, 60), F, dtype=np.uint8)
    cells[:, 44:] = U  # unknown region; frontier at column 43
    cells[8:13, 14:16] = O  # a wall near task 0 ...
    cells[8:13, 16:18] = U  # ... with unseen space behind it (not a frontier)
    _, removed = pool.update(cells, np.zeros((0, 2)))
    # task 0: known and no frontier within 3 m -> done; task 1 sits in unknown space -> kept
    assert list(removed) == [0] and pool.removal_counts["observed"] == 1
    # a known task close to the frontier stays
    pool.add(np.array([[21.0, 10.25]]))  # column 42, one cell from the frontier
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert len(removed) == 0


def test_frontier_tasks_added_with_spacing_and_min_size():
    pool = _pool(n_initial=0, min_frontier_cells=5, min_task_spacing_m=5.0)
    cells = np.zeros((40, 60), dtype=np.uint8)
    cells[:, :20] = F  # one long frontier along column 19
    cells[30:32, 40:42] = F  # a tiny cluster (4 frontier cells) -> below min size
    added, _ = pool.update(cells, np.zeros((0, 2)))
    assert len(added) == 1
    x, y = pool.positions_m()[0]
    r, c = int(y / RES), int(x / RES)
    assert c == 19 and cells[r, c] == F and frontier_mask(cells)[r, c]
    # the same frontier again: the existing task is within the spacing, nothing new
    added, _ = pool.update(cells, np.zeros((0, 2)))
    assert len(added) == 0
    assert pool.n_frontier_added == 1
    # extract_frontiers=False never adds
    cells[:, 40:42] = F
    added, _ = pool.update(cells, np.zeros((0, 2)), extract_frontiers=False)
    assert len(added) == 0
    added, _ = pool.update(cells, np.zeros((0, 2)))
    assert len(added) >= 1


def test_frontier_task_not_added_on_a_robot():
    pool = _pool(n_initial=0, min_frontier_cells=3)
    cells = np.zeros((40, 60), dtype=np.uint8)
    cells[:, :20] = F
    (size, r, c), = frontier_clusters(cells, 3)
    robot = np.array([[(c + 0.5) * RES, (r + 0.5) * RES]])
    added, _ = pool.update(cells, robot)
    assert len(added) == 0


def test_views_are_read_only():
    pool = _pool(n_initial=5)
    with pytest.raises(ValueError):
        pool.positions_m()[0, 0] = 1.0
    with pytest.raises(ValueError):
        pool.ids[0] = 7


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_initial": -1}, "n_initial"),
        ({"n_initial": 2.5}, "n_initial"),
        ({"sampler": "random"}, "allowed: halton, sobol"),
        ({"min_frontier_cells": 0}, "min_frontier_cells"),
        ({"reach_radius_m": 0.0}, "reach_radius_m"),
        ({"min_task_spacing_m": -1.0}, "min_task_spacing_m"),
        ({"frontier": "yes"}, "frontier"),
        ({"n_initial": True}, "n_initial"),
        ({"min_uncertainty_cells": 0}, "min_uncertainty_cells"),
        ({"uncertainty_threshold_bits": -0.1}, "uncertainty_threshold_bits"),
        ({"uncertainty_threshold_bits": float("nan")}, "uncertainty_threshold_bits"),
        ({"frontier_split": 1}, "frontier_split"),
        ({"uncertainty_tasks": "on"}, "uncertainty_tasks"),
        ({"cover_radius_m": 0.0}, "cover_radius_m"),
        ({"frontier_split": True, "cover_radius_m": 4.0}, "cover_radius_m must be >= min_task_spacing_m"),
        ({"uncertainty_split": True, "min_task_spacing_m": 6.0}, "cover_radius_m must be >= min_task_spacing_m"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TaskConfig(**kwargs)


def test_update_input_checks():
    pool = _pool(n_initial=2)
    with pytest.raises(ValueError, match="differs"):
        pool.update(np.zeros((5, 5), np.uint8), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="Generator"):
        TaskPool(_frame(), TaskConfig(), 0)


def test_config_json_round_trip():
    from genexplore.core.config import from_dict, to_dict

    cfg = TaskConfig(n_initial=7, sampler="sobol", done_radius_m=2.0)
    assert from_dict(TaskConfig, to_dict(cfg)) == cfg
    cfg = TaskConfig.preset("covering", uncertainty_split=True, min_uncertainty_cells=3)
    assert from_dict(TaskConfig, to_dict(cfg)) == cfg


# -- covering tasks: frontier split and uncertainty tasks -----------------------------------------


def _legacy_frontier_clusters(cells, min_cells, front):
    """The frontier clustering as it was before the covering tasks (kept verbatim)."""
    labels, n = ndimage.label(front, ndimage.generate_binary_structure(2, 2))
    if n == 0:
        return []
    rows, cols = np.nonzero(front)
    lab = labels[rows, cols]
    sizes = np.bincount(lab, minlength=n + 1)
    mean_r = np.bincount(lab, weights=rows, minlength=n + 1) / np.maximum(sizes, 1)
    mean_c = np.bincount(lab, weights=cols, minlength=n + 1) / np.maximum(sizes, 1)
    d2 = (rows - mean_r[lab]) ** 2 + (cols - mean_c[lab]) ** 2
    order = np.lexsort((d2, lab))
    first = order[np.r_[True, lab[order][1:] != lab[order][:-1]]]
    out = [(int(sizes[lab[i]]), int(rows[i]), int(cols[i])) for i in first if sizes[lab[i]] >= min_cells]
    out.sort(key=lambda t: (-t[0], t[1], t[2]))
    return out


def _legacy_update(pool, cells, robots, cfg, origin, res):
    """TaskPool.update as it was before the covering tasks (removal + centroid frontier tasks),
    on a pool's internal arrays: the reference the paper task set must keep matching."""
    shape = cells.shape
    front = frontier_mask(cells)
    if len(pool["ids"]):
        col = np.clip(np.floor((pool["pos"][:, 0] - origin[0]) / res).astype(np.int64), 0, shape[1] - 1)
        row = np.clip(np.floor((pool["pos"][:, 1] - origin[1]) / res).astype(np.int64), 0, shape[0] - 1)
        state = cells[row, col]
        reason = np.full(len(pool["ids"]), -1)
        if len(robots):
            d = np.linalg.norm(pool["pos"][:, None, :] - robots[None, :, :], axis=2).min(axis=1)
            reason[d <= cfg.reach_radius_m] = 0
        reason[(reason < 0) & (state == O)] = 1
        in_unknown = (reason < 0) & (state == U)
        if in_unknown.any():
            reason[in_unknown & enclosed_unknown_mask(cells)[row, col]] = 2
        known = (reason < 0) & (state != U)
        if known.any():
            if front.any():
                dist_m = cKDTree(np.argwhere(front)).query(np.column_stack([row, col]))[0] * res
                reason[known & (dist_m > cfg.done_radius_m)] = 3
            else:
                reason[known] = 3
        gone = reason >= 0
        pool["ids"], pool["pos"] = pool["ids"][~gone], pool["pos"][~gone]
    accepted = []
    for _, r, c in _legacy_frontier_clusters(cells, cfg.min_frontier_cells, front):
        p = np.array([origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res])
        near = np.concatenate([pool["pos"], np.array(accepted).reshape(-1, 2)])
        if len(near) and np.min(np.linalg.norm(near - p, axis=1)) < cfg.min_task_spacing_m:
            continue
        if len(robots) and np.min(np.linalg.norm(robots - p, axis=1)) <= cfg.reach_radius_m:
            continue
        accepted.append((float(p[0]), float(p[1])))
    if accepted:
        ids = np.arange(pool["next"], pool["next"] + len(accepted))
        pool["next"] += len(accepted)
        pool["ids"] = np.concatenate([pool["ids"], ids])
        pool["pos"] = np.concatenate([pool["pos"], np.array(accepted)])


@pytest.fixture(scope="module")
def town_walk():
    """Town (0, 0) explored by one lidar walking between random free cells: the team map,
    the robot positions and a stand-in uncertainty field at each of 8 stages."""
    from genexplore.robot.lidar import Lidar, LidarConfig
    from genexplore.world.town import town_from_seed

    truth = town_from_seed((0, 0)).grid
    lidar = Lidar(LidarConfig(), truth.resolution_m, truth.origin_m)
    rng = np.random.default_rng(3)
    free = np.argwhere(truth.cells == F)
    seen = np.zeros(truth.shape, np.uint8)
    stages = []
    for _ in range(8):
        picks = free[rng.integers(len(free), size=2)]
        x, y = truth.cell_to_world(picks[:, 0], picks[:, 1])
        robots = np.column_stack([x, y])
        for xr, yr in robots:
            lidar.scan(truth.cells, float(xr), float(yr), seen)
        # smooth random "uncertainty" (bits), zero on known cells like an entropy map
        unc = ndimage.gaussian_filter(rng.random(truth.shape), 3.0)
        unc = np.clip((unc - unc.mean()) * 12 + 0.3, 0, 1) * (seen == U)
        stages.append((seen.copy(), robots, unc))
    return truth, stages


@pytest.mark.parametrize("config", [TaskConfig(), TaskConfig.preset("paper"),
                                    TaskConfig(uncertainty_threshold_bits=0.1, min_uncertainty_cells=4)])
def test_paper_task_set_unchanged_on_a_town(town_walk, config):
    """With the covering options off the pool gives exactly the task ids and positions the
    task set always gave (a verbatim copy of the old update is the reference)."""
    from scipy.stats import qmc

    truth, stages = town_walk
    pool = TaskPool(truth, config, np.random.default_rng(7))
    unit = qmc.Halton(d=2, scramble=True, rng=np.random.default_rng(7)).random(config.n_initial)
    h, w = truth.shape
    initial = np.column_stack([unit[:, 0] * w * truth.resolution_m, unit[:, 1] * h * truth.resolution_m])
    ref = {"ids": np.arange(config.n_initial), "pos": initial, "next": config.n_initial}
    assert np.array_equal(pool.ids, ref["ids"]) and np.array_equal(pool.positions_m(), ref["pos"])
    n_added = 0
    for cells, robots, unc in stages:
        added, _ = pool.update(cells, robots, unc)  # the uncertainty is ignored
        _legacy_update(ref, cells, robots, config, truth.origin_m, truth.resolution_m)
        n_added += len(added)
        assert np.array_equal(pool.ids, ref["ids"])
        assert np.array_equal(pool.positions_m(), ref["pos"])  # bit for bit
    assert n_added > 0 and pool.n_uncertainty_added == 0  # the walk did add frontier tasks


def _uncovered(pool, rows, cols, robots, radius):
    """Target cells farther than ``radius`` from every task and than reach from every robot."""
    xy = np.column_stack([(cols + 0.5) * RES, (rows + 0.5) * RES]) + np.asarray(pool.origin_m)
    far_task = cKDTree(pool.positions_m()).query(xy)[0] > radius if len(pool) else np.ones(len(xy), bool)
    far_robot = cKDTree(robots).query(xy)[0] > pool.config.reach_radius_m if len(robots) else True
    return far_task & far_robot


def test_covering_guarantee_on_a_town(town_walk):
    truth, stages = town_walk
    cfg = TaskConfig.preset("covering", uncertainty_split=True, min_uncertainty_cells=3)
    pool = TaskPool(truth, cfg, np.random.default_rng(7))
    paper = TaskPool(truth, TaskConfig(), np.random.default_rng(7))
    for cells, robots, unc in stages:
        pool.update(cells, robots, unc)
        paper.update(cells, robots)
        front = frontier_mask(cells)
        labels, _ = ndimage.label(front, np.ones((3, 3), bool))
        sizes = np.bincount(labels.ravel())
        r, c = np.nonzero(front & (sizes[labels] >= cfg.min_frontier_cells))
        assert not _uncovered(pool, r, c, robots, cfg.cover_radius_m).any()
        mask = uncertain_unknown_mask(cells, unc, cfg.uncertainty_threshold_bits)
        labels, _ = ndimage.label(mask, np.ones((3, 3), bool))
        sizes = np.bincount(labels.ravel())
        r, c = np.nonzero(mask & (sizes[labels] >= cfg.min_uncertainty_cells))
        assert len(r) > 0 and not _uncovered(pool, r, c, robots, cfg.cover_radius_m).any()
        # new tasks never land on known-occupied cells
        tr, tc = truth.world_to_cell(*pool.positions_m().T)
        assert not np.any(cells[tr, tc] == O)
    # the paper task set leaves frontier cells uncovered on the same walk
    r, c = np.nonzero(front)
    assert _uncovered(paper, r, c, robots, cfg.cover_radius_m).any()
    assert pool.n_uncertainty_added > 0 and len(pool) > len(paper)


def test_pocket_behind_a_corner_gets_a_task():
    # a corridor turning a corner; behind the corner a small unknown recess (4 frontier cells,
    # below min_frontier_cells), more than 5 m from every other task
    cells = np.full((40, 60), O, dtype=np.uint8)
    cells[2:8, 2:58] = F  # corridor along the bottom ...
    cells[8:38, 52:58] = F  # ... turning north at the east end
    cells[30:34, 48:52] = U  # the pocket: a recess in the corridor's west wall
    unc = np.zeros(cells.shape)
    unc[30:34, 48:52] = 0.9  # the predictor is unsure what is in it
    unc[10:20, 10:20] = 0.9  # uncertain but known occupied: never a target
    robots = np.array([[5.0, 2.5]])
    for cfg in (TaskConfig(n_initial=0), TaskConfig.preset("covering", n_initial=0)):
        pool = TaskPool(_frame(), cfg, np.random.default_rng(0))
        pool.update(cells, robots, unc)
        tr, tc = (pool.positions_m()[:, 1] / RES).astype(int), (pool.positions_m()[:, 0] / RES).astype(int)
        in_pocket = (tr >= 30) & (tr < 34) & (tc >= 48) & (tc < 52)
        if cfg.uncertainty_tasks:
            assert in_pocket.sum() == 1 and len(pool) == 1 and pool.n_uncertainty_added == 1
            assert cells[tr[in_pocket][0], tc[in_pocket][0]] == U
        else:
            assert len(pool) == 0  # the paper's task set never sees the pocket
    # a pocket inside a building whose walls are all seen is enclosed: no task
    cells2 = cells.copy()
    cells2[30:34, 51] = O
    pool = TaskPool(_frame(), TaskConfig.preset("covering", n_initial=0), np.random.default_rng(0))
    pool.update(cells2, robots, unc)
    assert len(pool) == 0
    # without an uncertainty map (e.g. the visible reward) the covering pool adds none there
    pool = TaskPool(_frame(), TaskConfig.preset("covering", n_initial=0), np.random.default_rng(0))
    pool.update(cells, robots)
    assert len(pool) == 0


def test_long_wall_frontier_gets_tasks_at_the_spacing():
    cells = np.zeros((120, 40), dtype=np.uint8)
    cells[:, :20] = F  # a 60 m frontier along column 19
    frame = OccupancyGrid.full(cells.shape, resolution_m=RES)
    paper = TaskPool(frame, TaskConfig(n_initial=0), np.random.default_rng(0))
    paper.update(cells, np.zeros((0, 2)))
    assert len(paper) == 1
    cfg = TaskConfig(n_initial=0, frontier_split=True)
    pool = TaskPool(frame, cfg, np.random.default_rng(0))
    added, _ = pool.update(cells, np.zeros((0, 2)))
    pos = pool.positions_m()
    assert len(added) == len(pool) >= 6 and pool.n_frontier_added == len(pool)
    assert np.allclose(pos[:, 0], 19.5 * RES)  # all on the frontier column
    gaps = np.diff(np.sort(pos[:, 1]))
    assert np.all(gaps >= cfg.min_task_spacing_m) and np.all(gaps <= 2 * cfg.cover_radius_m + RES)
    rows = np.arange(120)
    assert not _uncovered(pool, rows, np.full(120, 19), np.zeros((0, 2)), cfg.cover_radius_m).any()
    # the first task is the centroid one, as in the paper's task set
    assert np.array_equal(pos[0], paper.positions_m()[0])
    # the same frontier again: covered, nothing new
    added, _ = pool.update(cells, np.zeros((0, 2)))
    assert len(added) == 0


def test_covering_keeps_off_robots_and_known_obstacles():
    rng = np.random.default_rng(5)
    cells = np.where(rng.random((40, 60)) < 0.5, F, U).astype(np.uint8)
    cells[ndimage.binary_dilation(rng.random((40, 60)) < 0.03, iterations=2)] = O
    unc = rng.random((40, 60))
    robots = np.array([[10.0, 10.0], [20.0, 5.0]])
    cfg = TaskConfig.preset("covering", n_initial=0, uncertainty_split=True, min_frontier_cells=1)
    pools = [TaskPool(_frame(), cfg, np.random.default_rng(1)) for _ in range(2)]
    for pool in pools:
        pool.update(cells, robots, unc)
    assert np.array_equal(pools[0].positions_m(), pools[1].positions_m())  # deterministic
    pos = pools[0].positions_m()
    assert len(pos) > 5
    tr, tc = (pos[:, 1] / RES).astype(int), (pos[:, 0] / RES).astype(int)
    assert not np.any(cells[tr, tc] == O)
    assert np.linalg.norm(pos[:, None] - robots[None], axis=2).min() > cfg.reach_radius_m
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos)) * 1e9
    assert d.min() >= cfg.min_task_spacing_m


def test_uncertainty_input_checks():
    pool = _pool(n_initial=0, uncertainty_tasks=True)
    cells = np.zeros((40, 60), np.uint8)
    with pytest.raises(InputError, match="uncertainty shape"):
        pool.update(cells, np.zeros((0, 2)), np.zeros((4, 4)))
    bad = np.zeros((40, 60))
    bad[3, 3] = np.nan
    with pytest.raises(InputError, match="finite"):
        pool.update(cells, np.zeros((0, 2)), bad)


def test_presets():
    assert TaskConfig.preset("paper") == TaskConfig() and not TaskConfig().covering
    cov = TaskConfig.preset("covering")
    assert cov.covering and cov.frontier_split and cov.uncertainty_tasks
    assert cov.uncertainty_threshold_bits == 0.5
    assert TaskConfig.preset("covering", n_initial=3).n_initial == 3
    assert set(TASK_PRESETS) >= {"paper", "covering"}
    with pytest.raises(InputError, match="allowed: paper, covering"):
        TaskConfig.preset("dense")


def test_dilate_cross_is_binary_dilation():
    from genexplore.world.grid import dilate_cross

    rng = np.random.default_rng(0)
    for shape in ((1, 1), (1, 7), (6, 1), (13, 17), (40, 40)):
        mask = rng.random(shape) < 0.2
        want = ndimage.binary_dilation(mask, ndimage.generate_binary_structure(2, 1))
        assert np.array_equal(dilate_cross(mask), want)


def test_given_enclosed_mask_and_kept_frontier_sites_change_nothing(town_walk):
    """An update given the enclosed mask the caller computed gives the same tasks as one that
    computes it, and keeps the frontier clusters it labelled (what ``frontier_clusters`` gives)."""
    from genexplore.allocation.clusters import enclosed_unknown_mask, frontier_clusters

    truth, stages = town_walk
    cfg = TaskConfig.preset("covering")
    a = TaskPool(truth, cfg, np.random.default_rng(7))
    b = TaskPool(truth, cfg, np.random.default_rng(7))
    assert a.frontier_sites is None
    for cells, robots, unc in stages:
        a.update(cells, robots, unc)
        b.update(cells, robots, unc, enclosed=enclosed_unknown_mask(cells))
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.positions_m(), b.positions_m())
        assert a.frontier_sites == b.frontier_sites == frontier_clusters(cells, cfg.min_frontier_cells)
    a.update(stages[-1][0], stages[-1][1], extract_frontiers=False)
    assert a.frontier_sites is None  # nothing labelled: the caller must not reuse stale clusters
    with pytest.raises(InputError, match="enclosed mask shape"):
        a.update(stages[-1][0], stages[-1][1], enclosed=np.zeros((3, 3), bool))
