import numpy as np
import pytest

from genexplore.robot.planner import GridPlanner
from genexplore.world.grid import CellState, OccupancyGrid

RES = 0.5


def _grid(shape=(40, 40)):
    return np.full(shape, CellState.FREE, dtype=np.uint8)


def _wall_map():
    """A vertical wall at column 20 from row 0 to row 29; the gap is above it."""
    cells = _grid()
    cells[0:30, 20] = CellState.OCCUPIED
    return cells


def _planner(cells, **kw):
    p = GridPlanner(RES, **kw)
    p.update(cells)
    return p


def _path_cells(planner, path):
    """Every cell the path's straight segments pass through (dense sampling)."""
    pts = []
    for a, b in zip(path[:-1], path[1:]):
        t = np.linspace(0, 1, 200)[:, None]
        pts.append(a + t * (b - a))
    pts = np.concatenate(pts)
    return np.floor(pts[:, 1] / RES).astype(int), np.floor(pts[:, 0] / RES).astype(int)


def _crosses_blocked(planner, path):
    """True when the path crosses a blocked cell after leaving the blocked cells it starts in
    (a robot standing inside a freshly grown footprint may drive out of it)."""
    rows, cols = _path_cells(planner, path)
    hit = planner.blocked[rows, cols]
    free = np.flatnonzero(~hit)
    return True if len(free) == 0 else bool(hit[free[0]:].any())


def test_straight_path_in_open_space():
    p = _planner(_grid())
    path = p.plan((2.25, 2.25), (15.25, 2.25))
    assert path is not None
    assert np.allclose(path[0], (2.25, 2.25)) and np.allclose(path[-1], (15.25, 2.25))
    # straight run along a row: only the two end points survive simplification
    assert len(path) == 2


def test_path_goes_around_a_wall():
    cells = _wall_map()
    p = _planner(cells, robot_radius_m=0.5)
    start, goal = (5.0, 5.0), (15.0, 5.0)  # on either side of the wall
    path = p.plan(start, goal)
    assert path is not None
    rows, cols = _path_cells(p, path)
    assert not np.any(cells[rows, cols] == CellState.OCCUPIED)
    assert not np.any(p.blocked[rows, cols][5:-5])
    # it must climb above the wall's end (row 29) plus the inflation
    assert rows.max() >= 31
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    # at least twice the distance from a side to the wall end (5 m across, 10.75 m up)
    assert length > 2 * np.hypot(5.0, 10.75) - 1.0
    assert not _crosses_blocked(p, path)


def test_unknown_cells_are_free_for_planning():
    cells = np.zeros((40, 40), dtype=np.uint8)  # all unknown
    p = _planner(cells)
    assert p.plan((1.0, 1.0), (18.0, 18.0)) is not None


def test_enclosed_goal_is_unreachable():
    cells = _grid()
    cells[10:30, 10] = cells[10:30, 30] = CellState.OCCUPIED
    cells[10, 10:31] = cells[29, 10:31] = CellState.OCCUPIED
    p = _planner(cells, robot_radius_m=0.3)
    inside, outside = (10.0, 10.0), (2.0, 2.0)
    assert p.plan(outside, inside) is None
    assert np.isinf(p.travel_time_s(outside, np.array([inside]), 1.0)[0])
    assert p.plan(inside, (12.0, 12.0)) is not None


def test_fully_blocked_map_has_no_paths():
    p = _planner(np.full((6, 6), CellState.OCCUPIED, dtype=np.uint8))
    assert p.plan((1.0, 1.0), (2.0, 2.0)) is None
    assert np.isinf(p.travel_time_s((1.0, 1.0), np.array([[2.0, 2.0]]), 1.0)).all()


def test_diagonal_wall_cannot_be_slipped_through():
    cells = _grid((30, 30))
    idx = np.arange(30)
    cells[idx, idx] = CellState.OCCUPIED  # an 8-connected diagonal wall
    p = _planner(cells, robot_radius_m=0.0)
    assert p.plan((10.0, 2.0), (2.0, 10.0)) is None


def test_travel_time_at_least_straight_line_and_matches_open_space():
    rng = np.random.default_rng(0)
    cells = _wall_map()
    p = _planner(cells)
    start = np.array([5.1, 5.3])
    goals = rng.uniform(0.5, 19.5, size=(50, 2))
    goal_cells = (np.floor(goals[:, 1] / RES).astype(int), np.floor(goals[:, 0] / RES).astype(int))
    goals = goals[~p.blocked[goal_cells]]
    t = p.travel_time_s(start, goals, speed_mps=2.0)
    straight = np.linalg.norm(goals - start, axis=1) / 2.0
    assert np.all(np.isfinite(t))
    assert np.all(t >= straight - 1e-9)
    # in open space a geodesic equals the octile distance between cell centres
    free = _planner(_grid())
    t_open = free.travel_time_s((0.25, 0.25), np.array([[3.25, 1.25]]), speed_mps=1.0)
    octile = (6 - 2) * RES + 2 * np.sqrt(2) * RES
    assert t_open[0] == pytest.approx(max(octile, np.hypot(3.0, 1.0)))
    # behind the wall the time is much longer than straight
    behind = p.travel_time_s(start, np.array([[15.0, 5.0]]), 1.0)[0]
    assert behind > 2 * 10.0


def test_cost_map_cached_until_update():
    p = _planner(_grid())
    a = p.cost_map_m((3.1, 3.1))
    b = p.cost_map_m((3.2, 3.05))  # same cell
    assert a is b
    p.update(_wall_map())
    c = p.cost_map_m((3.1, 3.1))
    assert c is not a
    assert p.map_version == 2


def test_start_on_inflated_cell_is_snapped_and_goal_near_wall_reachable():
    cells = _wall_map()
    p = _planner(cells, robot_radius_m=0.5, goal_tolerance_m=1.0)
    next_to_wall = (20 * RES - 0.2, 5.0)  # just left of the wall, inside the inflation
    r, c = int(5.0 / RES), int(next_to_wall[0] / RES)
    assert p.blocked[r, c]
    path = p.plan(next_to_wall, (2.0, 2.0))
    assert path is not None
    assert not _crosses_blocked(p, path)  # leading blocked cells are where the robot stands
    assert p.plan((2.0, 2.0), next_to_wall) is not None  # goal snapped within tolerance
    tight = _planner(cells, robot_radius_m=0.5, goal_tolerance_m=0.0)
    assert tight.plan((2.0, 2.0), next_to_wall) is None


def test_path_blocked_after_new_obstacle():
    p = _planner(_grid())
    path = p.plan((2.0, 5.0), (18.0, 5.0))
    assert not _crosses_blocked(p, path)
    p.update(_wall_map())
    assert _crosses_blocked(p, path)
    # the mission's test (polyline_hits, the one segment-against-grid test) agrees
    from genexplore.robot.planner import polyline_hits

    assert polyline_hits(p.blocked, path, 0.0, 0.0, RES, True, True)
    replanned = p.plan((2.0, 5.0), (18.0, 5.0))
    assert replanned is not None and not _crosses_blocked(p, replanned)


def test_frame_and_input_checks():
    p = GridPlanner(RES, origin_m=(10.0, -5.0))
    with pytest.raises(ValueError, match="update"):
        p.plan((0, 0), (1, 1))
    with pytest.raises(ValueError, match="differs"):
        p.update(OccupancyGrid(_grid(), resolution_m=RES, origin_m=(0.0, 0.0)))
    p.update(OccupancyGrid(_grid(), resolution_m=RES, origin_m=(10.0, -5.0)))
    path = p.plan((11.0, -4.0), (25.0, 10.0))
    assert path is not None and np.allclose(path[-1], (25.0, 10.0))
    assert p.plan((11.0, -4.0), (0.0, 0.0)) is None  # outside the grid
    with pytest.raises(ValueError, match="speed_mps"):
        p.travel_time_s((11.0, -4.0), np.array([[12.0, -3.0]]), 0.0)
    with pytest.raises(ValueError, match=r"\[N, 2\]"):
        p.travel_time_s((11.0, -4.0), np.array([[1.0, 2.0, 3.0]]), 1.0)
    assert p.travel_time_s((11.0, -4.0), np.zeros((0, 2)), 1.0).shape == (0,)
    with pytest.raises(ValueError, match="robot_radius_m"):
        GridPlanner(RES, robot_radius_m=-1.0)


def _random_town(rng, shape=(60, 70), n_boxes=12):
    """Free cells with random occupied boxes and a sprinkle of unknown cells."""
    cells = _grid(shape)
    for _ in range(n_boxes):
        r, c = rng.integers(0, shape[0] - 4), rng.integers(0, shape[1] - 4)
        h, w = rng.integers(1, 10, size=2)
        cells[r:r + h, c:c + w] = CellState.OCCUPIED
    cells[rng.random(shape) < 0.1] = CellState.UNKNOWN
    return cells


def _reference_blocked(cells, robot_radius_m):
    """The module docstring's rule, computed from scratch with a Euclidean distance transform."""
    from scipy import ndimage

    occ = cells == CellState.OCCUPIED
    dist = ndimage.distance_transform_edt(~occ)
    return (dist < robot_radius_m / RES + 0.5) | ndimage.binary_dilation(occ, np.ones((3, 3), bool))


@pytest.mark.parametrize("robot_radius_m", [0.0, 0.3, 0.5, 1.2])
def test_incremental_blocked_map_equals_the_rule(robot_radius_m):
    rng = np.random.default_rng(1)
    full = _random_town(rng)
    p = GridPlanner(RES, robot_radius_m=robot_radius_m)
    # reveal the map in growing rectangles, as a mission does: occupied cells only get added
    for k in (10, 25, 40, 70):
        seen = np.zeros_like(full)
        seen[:k, :k] = full[:k, :k]
        p.update(seen)
        assert np.array_equal(p.blocked, _reference_blocked(seen, robot_radius_m))
    # a map that drops an occupied cell is rebuilt from scratch
    fewer = full.copy()
    fewer[fewer == CellState.OCCUPIED] = CellState.FREE
    fewer[5:8, 5:8] = CellState.OCCUPIED
    p.update(fewer)
    assert np.array_equal(p.blocked, _reference_blocked(fewer, robot_radius_m))


def test_dijkstra_distances_equal_skimage_mcp():
    from skimage.graph import MCP_Geometric

    rng = np.random.default_rng(2)
    p = _planner(_random_town(rng))
    free = np.argwhere(~p.blocked)
    for r, c in free[rng.choice(len(free), size=5, replace=False)]:
        start = ((c + 0.5) * RES, (r + 0.5) * RES)
        ours = p.cost_map_m(start) / RES
        ref, _ = MCP_Geometric(np.where(p.blocked, np.inf, 1.0), fully_connected=True).find_costs([(r, c)])
        assert np.array_equal(np.isfinite(ours), np.isfinite(ref))
        fin = np.isfinite(ref)
        assert np.allclose(ours[fin], ref[fin], rtol=0, atol=1e-9)


def test_planned_path_length_matches_the_cost_map_and_avoids_blocked_cells():
    rng = np.random.default_rng(3)
    p = _planner(_random_town(rng))
    free = np.argwhere(~p.blocked)
    start = np.array([(free[0][1] + 0.5) * RES, (free[0][0] + 0.5) * RES])
    cost = p.cost_map_m(start)
    n_checked = 0
    for r, c in free[rng.choice(len(free), size=20, replace=False)]:
        goal = np.array([(c + 0.5) * RES, (r + 0.5) * RES])
        path = p.plan(start, goal)
        if not np.isfinite(cost[r, c]):
            assert path is None
            continue
        n_checked += 1
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        assert length == pytest.approx(cost[r, c], abs=1e-9)
        assert not _crosses_blocked(p, path)
        rows, cols = _path_cells(p, path)
        assert not p.blocked[rows, cols].any()
    assert n_checked >= 10


def test_search_cache_survives_free_cells_and_is_dropped_by_new_obstacles():
    cells = np.zeros((40, 40), dtype=np.uint8)
    p = _planner(cells)
    a = p.cost_map_m((3.1, 3.1))
    cells = cells.copy()
    cells[:20, :20] = CellState.FREE  # newly seen free cells change no plan
    p.update(cells)
    assert p.cost_map_m((3.1, 3.1)) is a
    cells[10, 5:15] = CellState.OCCUPIED
    p.update(cells)
    b = p.cost_map_m((3.1, 3.1))
    assert b is not a and b[12, 10] > a[12, 10]
    assert p.map_version == 3 and p.blocked_version == 2


def test_snapping_picks_a_nearest_unblocked_cell():
    from scipy import ndimage

    rng = np.random.default_rng(4)
    p = _planner(_random_town(rng), robot_radius_m=1.0)
    dist = ndimage.distance_transform_edt(p.blocked)
    rows, cols = np.nonzero(p.blocked)
    xy = np.column_stack([(cols + 0.5) * RES, (rows + 0.5) * RES])
    near_r, near_c, ok = p._snap(xy, np.inf)
    assert ok.all() and not p.blocked[near_r, near_c].any()
    assert np.allclose(np.hypot(near_r - rows, near_c - cols), dist[rows, cols])
    # within a tolerance only cells close enough count
    _, _, ok_tight = p._snap(xy, 1.0)
    assert np.array_equal(ok_tight, dist[rows, cols] * RES <= 1.0)


def test_polyline_hits_samples_every_cell_crossed():
    from genexplore.robot.planner import polyline_hits

    mask = np.zeros((10, 10), dtype=bool)
    mask[5, 5] = True
    way = np.array([[0.25, 2.75], [4.75, 2.75]])  # along row 5 (y = 2.75 m), through column 5
    assert polyline_hits(mask, way, 0.0, 0.0, RES, False, False)
    assert not polyline_hits(mask, way + [0.0, 0.5], 0.0, 0.0, RES, False, False)
    # the first point's cell is skipped on request (a robot's own cell never blocks it)
    start_on_it = np.array([[2.75, 2.75], [4.75, 2.75]])
    assert polyline_hits(mask, start_on_it, 0.0, 0.0, RES, False, False)
    assert not polyline_hits(mask, start_on_it, 0.0, 0.0, RES, True, False)
    off_map = np.array([[0.25, 0.25], [-1.0, 0.25]])
    assert polyline_hits(mask, off_map, 0.0, 0.0, RES, False, True)
    assert not polyline_hits(mask, off_map, 0.0, 0.0, RES, False, False)


def test_plan_without_a_cached_search_gives_the_full_search_path():
    """A plan from a start with no cached search stops its search at the goal; its path is
    the path of the full (cached) search."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        h, w = (int(v) for v in rng.integers(5, 60, 2))
        cells = np.where(rng.random((h, w)) < 0.08, CellState.OCCUPIED, CellState.FREE).astype(np.uint8)
        full, early = GridPlanner(0.5, robot_radius_m=0.3), GridPlanner(0.5, robot_radius_m=0.3)
        full.update(cells)
        early.update(cells)
        for _ in range(5):
            s, g = rng.uniform(0, [w * 0.5, h * 0.5]), rng.uniform(0, [w * 0.5, h * 0.5])
            full.cost_map_m(s)  # the full search, cached
            a, b = full.plan(s, g), early.plan(s, g)
            assert (a is None) == (b is None)
            if a is not None:
                assert np.array_equal(a, b)


def test_coarse_travel_times_on_a_fine_map():
    """At 0.1 m with 0.5 m travel cells: a door the robot fits through stays open, a closed
    wall stays closed, and the times stay within a few travel cells of the exact ones."""
    cells = np.full((100, 200), CellState.FREE, dtype=np.uint8)  # 20 m x 10 m at 0.1 m
    cells[:, 100:102] = CellState.OCCUPIED  # a 0.2 m wall at x = 10 m ...
    cells[40:55, 100:102] = CellState.FREE  # ... with a 1.5 m door
    cells[:, 150:152] = CellState.OCCUPIED  # a closed wall at x = 15 m
    exact = GridPlanner(0.1, robot_radius_m=0.5, goal_tolerance_m=1.0)
    coarse = GridPlanner(0.1, robot_radius_m=0.5, goal_tolerance_m=1.0, travel_cell_m=0.5)
    assert (exact.travel_factor, coarse.travel_factor) == (1, 5)
    for p in (exact, coarse):
        p.update(cells)
    goals = np.array([[12.0, 1.0], [12.0, 9.0], [5.0, 9.5], [17.0, 5.0]])
    t_exact = exact.travel_time_s((2.0, 1.0), goals, 1.0)
    t_coarse = coarse.travel_time_s((2.0, 1.0), goals, 1.0)
    assert np.isinf(t_exact[3]) and np.isinf(t_coarse[3])
    assert np.all(np.abs(t_coarse[:3] - t_exact[:3]) <= 2.0)  # a few 0.5 m cells at 1 m/s
    assert np.all(t_coarse[:3] >= np.linalg.norm(goals[:3] - [2.0, 1.0], axis=1) - 1e-9)
    # the paths are planned on the map's own cells either way
    assert np.array_equal(coarse.plan((2.0, 1.0), goals[0]), exact.plan((2.0, 1.0), goals[0]))


def test_straight_first_takes_the_clear_straight_line_else_the_grid_path():
    from genexplore.robot.planner import StraightFirstPlanner

    cells = np.full((20, 20), CellState.FREE, dtype=np.uint8)
    cells[2:18, 10] = CellState.OCCUPIED
    grid_planner, straight = GridPlanner(0.5), StraightFirstPlanner(0.5)
    for p in (grid_planner, straight):
        p.update(cells)
    start, clear_goal, behind = np.array([1.3, 1.1]), np.array([4.1, 8.2]), np.array([8.25, 5.25])
    assert np.array_equal(straight.plan(start, clear_goal), [start, clear_goal])  # exact ends, no snapping
    assert len(grid_planner.plan(start, clear_goal)) > 2  # the grid path runs over cell centres
    assert np.array_equal(straight.plan(start, behind), grid_planner.plan(start, behind))  # the wall is in the way
    on_wall = np.array([5.25, 5.25])  # a goal on a blocked cell goes to the grid search, which snaps it
    assert np.array_equal(straight.plan(start, on_wall), grid_planner.plan(start, on_wall))
    assert len(straight.plan(start, on_wall)) > 2
