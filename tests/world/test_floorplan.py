"""Tests for genexplore.world.floorplan: the procedural indoor floor-plan generator."""

from __future__ import annotations

import time

import numpy as np
import pytest
import yaml
from scipy import ndimage

from genexplore.core.errors import InputError
from genexplore.world.floorplan import (
    FLOORPLAN_VERSION,
    FloorPlan,
    FloorPlanConfig,
    _Layout,
    floorplan_from_seed,
    generate_floorplan,
)
from genexplore.world.grid import FREE, OCCUPIED
from genexplore.world.mapio import load_map_bundle, save_map

FOUR = ndimage.generate_binary_structure(2, 1)

#: Small, tall, coarse, fine and hall-only plans beside the defaults.
CONFIGS = [
    FloorPlanConfig(width_m=(8.0, 12.0), height_m=(6.0, 10.0)),
    FloorPlanConfig(width_m=(20.0, 30.0), height_m=(50.0, 70.0)),
    FloorPlanConfig(resolution_m=0.2),
    FloorPlanConfig(resolution_m=0.05, width_m=(20.0, 30.0), height_m=(15.0, 25.0)),
    FloorPlanConfig(hall_prob=1.0, end_block_prob=1.0, branch_prob=1.0, branch_spacing_m=(3.0, 5.0)),
]


@pytest.fixture(scope="module")
def plans() -> list[FloorPlan]:
    out = [floorplan_from_seed(s) for s in range(8)]
    out += [generate_floorplan(cfg, np.random.default_rng(s)) for cfg in CONFIGS for s in range(4)]
    return out


def test_default_plan_size_resolution_and_states(plans):
    cfg = FloorPlanConfig()
    for p in plans[:8]:
        rows, cols = p.grid.shape
        assert p.grid.resolution_m == 0.1 and p.grid.origin_m == (0.0, 0.0)
        assert 400 <= cols <= 900 and 200 <= rows <= 700, "40-90 m x 20-70 m at 0.1 m"
        assert set(np.unique(p.grid.cells)) == {FREE, OCCUPIED}
        assert cfg.free_fraction[0] <= p.free_fraction <= cfg.free_fraction[1]
        assert p.count("room") >= 5 and p.count("corridor") >= 1 and len(p.doors) >= 5


def test_deterministic_from_seed():
    a, b = floorplan_from_seed(7), floorplan_from_seed(7)
    assert a.grid == b.grid
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.metadata() == b.metadata() and a.rooms == b.rooms and a.doors == b.doors
    c = generate_floorplan(FloorPlanConfig(), np.random.default_rng(np.random.SeedSequence(7)))
    assert c.grid == a.grid
    assert floorplan_from_seed(8).grid != a.grid
    assert floorplan_from_seed((3, 1)).grid != floorplan_from_seed((3, 2)).grid


def test_walled_all_round(plans):
    for p in plans:
        occ = p.grid.cells == OCCUPIED
        assert occ[0].all() and occ[-1].all() and occ[:, 0].all() and occ[:, -1].all()


def test_one_connected_free_region(plans):
    for p in plans:
        _, n = ndimage.label(p.grid.cells == FREE, structure=FOUR)
        assert n == 1, p.metadata()


def test_doors_within_the_configured_widths(plans):
    for p in plans:
        cfg, res = p.config, p.grid.resolution_m
        occ = p.grid.cells == OCCUPIED
        reached = 0 if p.count("corridor") else 1  # without a corridor the largest room is reached
        assert len(p.doors) >= p.count("room") + p.count("hall") - reached, "every room has a door"
        for d in p.doors:
            (r0, r1), (c0, c1) = d.rows, d.cols
            assert cfg.door_width_m[0] - 1e-9 <= d.width_m <= cfg.door_width_m[1] + 1e-9
            assert not occ[r0:r1, c0:c1].any(), "the opening is free"
            if d.along == "x":  # a door in a wall running along x: wall at both ends, free across
                assert (c1 - c0) * res == pytest.approx(d.width_m)
                assert occ[r0:r1, c0 - 1].all() and occ[r0:r1, c1].all()
                assert not occ[r0 - 1, c0:c1].any() and not occ[r1, c0:c1].any()
                assert cfg.inner_wall_m[0] - 1e-9 <= (r1 - r0) * res <= cfg.inner_wall_m[1] + 1e-9
            else:
                assert (r1 - r0) * res == pytest.approx(d.width_m)
                assert occ[r0 - 1, c0:c1].all() and occ[r1, c0:c1].all()
                assert not occ[r0:r1, c0 - 1].any() and not occ[r0:r1, c1].any()
    narrow = FloorPlanConfig(door_width_m=(0.8, 0.9), width_m=(30.0, 40.0), height_m=(20.0, 30.0))
    widths = {d.width_m for s in range(3) for d in generate_floorplan(narrow, np.random.default_rng(s)).doors}
    assert widths == {0.8, 0.9}


def test_the_default_robot_fits_through_every_door(plans):
    from genexplore.mission import MissionConfig
    from genexplore.robot.planner import inflation_offsets

    dr, dc = inflation_offsets(MissionConfig().robot_radius_m, 0.1)
    k = int(max(abs(dr).max(), abs(dc).max()))
    grown = np.zeros((2 * k + 1, 2 * k + 1), dtype=bool)
    grown[dr + k, dc + k] = True
    for p in plans[:8]:  # the defaults, at 0.1 m
        blocked = ndimage.binary_dilation(p.grid.cells == OCCUPIED, structure=grown)
        _, n = ndimage.label(~blocked, structure=np.ones((3, 3)))
        assert n == 1, "the cells a robot centre may take form one region: every room is reachable"


def test_free_fraction_in_the_configured_range():
    cfg = FloorPlanConfig(width_m=(20.0, 30.0), height_m=(15.0, 20.0), free_fraction=(0.86, 0.88))
    plans = [generate_floorplan(cfg, np.random.default_rng(s)) for s in range(6)]
    assert all(0.86 <= p.free_fraction <= 0.88 for p in plans)
    assert max(p.attempts for p in plans) > 1, "some plans were drawn again"
    with pytest.raises(InputError, match=r"free_fraction in \[0.99, 1\] in max_attempts=3"):
        generate_floorplan(FloorPlanConfig(free_fraction=(0.99, 1.0), max_attempts=3), np.random.default_rng(0))


def test_labels_are_straight_wall_segments(plans):
    for p in plans:
        assert p.labels.dtype == np.int32 and p.labels.shape == p.grid.shape
        np.testing.assert_array_equal(p.labels > 0, p.grid.cells == OCCUPIED)
        n = p.n_wall_segments
        assert set(np.unique(p.labels[p.labels > 0])) == set(range(1, n + 1))
        assert n > p.count("room") + p.count("hall")
        for i, box in enumerate(ndimage.find_objects(p.labels), start=1):
            assert (p.labels[box] == i).all(), "a segment is one solid straight piece"


def test_rooms_are_the_free_areas(plans):
    for p in plans:
        free = p.grid.cells == FREE
        inside = np.zeros_like(free)
        for r in p.rooms:
            box = np.s_[r.rows[0]:r.rows[1], r.cols[0]:r.cols[1]]
            assert not inside[box].any(), "rooms do not overlap"
            inside[box] = True
            assert (free[box] == (r.kind != "shaft")).all()
            if r.kind != "shaft":
                assert min(r.rows[1] - r.rows[0], r.cols[1] - r.cols[0]) * p.grid.resolution_m >= min(
                    p.config.room_side_m[0], p.config.corridor_width_m[0]) - 1e-9
        for d in p.doors:
            inside[d.rows[0]:d.rows[1], d.cols[0]:d.cols[1]] = True
        # what is left free is the open junctions of corridors
        assert (free & ~inside).sum() < 0.02 * free.sum()


def test_a_room_no_door_fits_becomes_a_shaft():
    cfg = FloorPlanConfig()
    lay = _Layout(cfg, np.random.default_rng(0), 40, 60)
    lay.add((1, 39, 1, 30), "corridor")
    lay.add((1, 9, 33, 59), "room")  # shares 8 cells (0.8 m) of wall with the corridor
    lay.bands += [(0, 1, 0, 60), (39, 40, 0, 60), (1, 39, 0, 1), (1, 39, 59, 60), (1, 39, 30, 33),
                  (9, 39, 33, 59)]
    lay.connect()
    assert lay.kinds == ["corridor", "shaft"] and not lay.doors
    assert lay.occ[1:9, 33:59].all()
    labels = lay.labels()
    np.testing.assert_array_equal(labels > 0, lay.occ)


def test_metadata_round_trip_through_mapio(tmp_path):
    from genexplore.core.config import from_dict

    cfg = FloorPlanConfig(width_m=(30.0, 40.0), height_m=(20.0, 25.0), hall_prob=0.5)
    plan = floorplan_from_seed((9, 4), cfg)
    md = plan.metadata()
    assert md["generator"] == "genexplore.floorplan" and md["version"] == FLOORPLAN_VERSION == "floorplan-v1"
    assert md["seed"] == [9, 4] and md["n_doors"] == len(plan.doors)
    assert md["config"]["width_m"] == [30.0, 40.0]
    for name in ("plan.yaml", "plan.npz"):
        path = save_map(tmp_path / name, plan.grid, labels=plan.labels, metadata=md)
        bundle = load_map_bundle(path)
        assert bundle.grid == plan.grid and bundle.metadata == md
        np.testing.assert_array_equal(bundle.labels, plan.labels)
    assert yaml.safe_load((tmp_path / "plan.yaml").read_text())["genexplore"]["version"] == "floorplan-v1"
    again = floorplan_from_seed(tuple(bundle.metadata["seed"]), from_dict(FloorPlanConfig, bundle.metadata["config"]))
    assert again.grid == plan.grid


@pytest.mark.parametrize("kwargs,match", [
    ({"resolution_m": 0.0}, "resolution_m"),
    ({"width_m": (50.0, 40.0)}, "width_m must be"),
    ({"height_m": "30"}, "height_m must be a"),
    ({"width_m": (4.0, 10.0)}, "width_m min 4.0 must hold one room"),
    ({"width_m": (90.0, 1e5)}, "limit of"),
    ({"inner_wall_m": (0.02, 0.05)}, "inner_wall_m"),
    ({"inner_wall_m": (0.2, 2.0)}, "inner_wall_m max 2.0 must be below corridor_width_m"),
    ({"door_width_m": (0.1, 0.15)}, "door_width_m"),
    ({"door_jamb_m": 0.05}, "door_jamb_m"),
    ({"room_width_m": (1.5, 6.0)}, "room_width_m min 1.5 must fit the widest door"),
    ({"closet_depth_m": (2.0, 3.0)}, "closet_depth_m min"),
    ({"hall_prob": 1.5}, "hall_prob"),
    ({"branch_prob": -0.1}, "branch_prob"),
    ({"free_fraction": (0.5, 1.5)}, "free_fraction max"),
    ({"max_attempts": 0}, "max_attempts"),
    ({"branch_spacing_m": (0.0, 5.0)}, "branch_spacing_m min"),
])
def test_config_validation_names_the_field(kwargs, match):
    with pytest.raises(InputError, match=match):
        FloorPlanConfig(**kwargs)


def test_bad_arguments():
    from genexplore.world.town import TownConfig

    with pytest.raises(InputError, match="FloorPlanConfig"):
        generate_floorplan(TownConfig(), np.random.default_rng(0))
    with pytest.raises(InputError, match="numpy.random.Generator"):
        generate_floorplan(FloorPlanConfig(), 0)
    with pytest.raises(InputError, match="seed"):
        floorplan_from_seed(-1)


def test_largest_default_plan_is_fast():
    cfg = FloorPlanConfig(width_m=(90.0, 90.0), height_m=(70.0, 70.0))
    generate_floorplan(cfg, np.random.default_rng(0))  # warm
    t0 = time.process_time()  # CPU time: the shared test machine's load does not count
    for s in range(3):
        generate_floorplan(cfg, np.random.default_rng(s))
    assert (time.process_time() - t0) / 3 < 0.5, "well under a second per 900 x 700 plan"


def test_a_mission_explores_a_generated_plan():
    from genexplore.mission import MissionConfig, run_trial

    # small enough for the prior predictor's input (at most 256 cells a side)
    plan = floorplan_from_seed(1, FloorPlanConfig(width_m=(25.0, 25.0), height_m=(18.0, 18.0)))
    log = run_trial(plan.grid, MissionConfig(predictor="prior", start="region", time_cap_s=30),
                    np.random.default_rng(0))
    assert log.series["explored"].iloc[-1] > 0.6
