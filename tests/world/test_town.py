"""Tests for genexplore.world.town: the procedural town generator."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
import yaml
from scipy import ndimage

from genexplore.world.grid import FREE, OCCUPIED
from genexplore.world.town import (
    TOWN_VERSION,
    Town,
    TownConfig,
    generate_town,
    town_from_seed,
)

SEEDS = range(12)


@pytest.fixture(scope="module")
def towns() -> list[Town]:
    return [town_from_seed(s) for s in SEEDS]


def test_default_town_shape_and_states(towns):
    for t in towns:
        assert t.grid.shape == (200, 200)
        assert t.grid.resolution_m == 0.5 and t.grid.origin_m == (0.0, 0.0)
        assert set(np.unique(t.grid.cells)) <= {FREE, OCCUPIED}
        frac = t.grid.occupied_mask.mean()
        assert 0.005 < frac < 0.35, "towns are mostly open space with some buildings"
    assert np.mean([t.n_buildings for t in towns]) >= 5


def test_deterministic_from_seed():
    a, b = town_from_seed(7), town_from_seed(7)
    assert a.grid == b.grid
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.metadata() == b.metadata()
    assert all(p.equals(q) for p, q in zip(a.buildings, b.buildings))
    c = generate_town(TownConfig(), np.random.default_rng(np.random.SeedSequence(7)))
    assert c.grid == a.grid
    assert town_from_seed(8).grid != a.grid
    assert town_from_seed((3, 1)).grid != town_from_seed((3, 2)).grid


def test_buildings_clear_of_street_and_each_other(towns):
    cfg = TownConfig()
    for t in towns:
        assert len(t.buildings) == len(t.building_types) == t.n_buildings
        for poly in t.buildings:
            assert poly.is_valid
            assert poly.distance(t.street) >= cfg.setback_m[0] - 1e-6
        for p, q in itertools.combinations(t.buildings, 2):
            assert p.distance(q) >= cfg.min_gap_m - 1e-6
        # Raster check: no occupied cell centre lies on the street.
        rows, cols = np.nonzero(t.grid.occupied_mask)
        x, y = t.grid.cell_to_world(rows, cols)
        assert not shapely.contains_xy(t.street, x, y).any()
        # The street is free and crosses the map: it touches the map edge twice.
        assert t.street.area > 0.5 * 100 * t.street_width_m


def test_labels_match_occupied_cells(towns):
    for t in towns:
        assert t.labels.dtype == np.int32 and t.labels.shape == t.grid.shape
        np.testing.assert_array_equal(t.labels > 0, t.grid.cells == OCCUPIED)
        assert set(np.unique(t.labels[t.labels > 0])) == set(range(1, t.n_buildings + 1))
        for i, poly in enumerate(t.buildings, start=1):
            rows, cols = np.nonzero(t.labels == i)
            x, y = t.grid.cell_to_world(rows, cols)
            inside = shapely.contains_xy(poly.buffer(t.grid.resolution_m), x, y)
            assert inside.all(), "a building's cells lie on its polygon"
            cells_area = len(rows) * t.grid.resolution_m**2
            assert abs(cells_area - poly.area) < 0.15 * poly.area + 2.0


def test_buildings_are_solid_and_four_connected():
    # Thinnest allowed wings (two cells) at 45 degrees: still one 4-connected solid region.
    cfg = TownConfig(arm_thickness_m=(1.0, 1.0), angle_jitter_deg=45.0)
    four = ndimage.generate_binary_structure(2, 1)
    for seed in range(8):
        t = generate_town(cfg, np.random.default_rng(seed))
        for i, box in enumerate(ndimage.find_objects(t.labels), start=1):
            region = np.pad(t.labels[box] == i, 1)
            _, n = ndimage.label(region, structure=four)
            assert n == 1, (seed, i)
            np.testing.assert_array_equal(ndimage.binary_fill_holes(region), region)
            # No diagonal-only contact inside a building (lidar could slip through).
            a, b, c, d = region[:-1, :-1], region[1:, 1:], region[:-1, 1:], region[1:, :-1]
            assert not (a & b & ~c & ~d).any() and not (c & d & ~a & ~b).any()


def test_all_building_types_occur_with_their_shapes(towns):
    kinds = [k for t in towns for k in t.building_types]
    assert set(kinds) == {"rect", "L", "C"}
    n_vertices = {"rect": 4, "L": 6, "C": 8}
    for t in towns:
        for kind, poly in zip(t.building_types, t.buildings):
            assert len(poly.exterior.coords) - 1 == n_vertices[kind]
    only = generate_town(TownConfig(building_types=("C",)), np.random.default_rng(0))
    assert set(only.building_types) == {"C"}


def test_metadata_has_version_and_seed_and_is_yaml_safe():
    t = town_from_seed(5)
    md = t.metadata()
    assert md["version"] == TOWN_VERSION == t.version == "town-v1"
    assert md["seed"] == 5 and md["n_buildings"] == t.n_buildings
    assert md["config"]["size_m"] == [100.0, 100.0]
    assert yaml.safe_load(yaml.safe_dump(md)) == md
    assert town_from_seed((1, 2)).metadata()["seed"] == [1, 2]


def test_metadata_regenerates_the_town():
    from genexplore.core.config import from_dict

    cfg = TownConfig(size_m=(60.0, 40.0), n_buildings=(3, 5), building_types=("L", "C"))
    town = town_from_seed((9, 4), cfg)
    md = yaml.safe_load(yaml.safe_dump(town.metadata()))
    again = town_from_seed(tuple(md["seed"]), from_dict(TownConfig, md["config"]))
    assert again.grid == town.grid


@pytest.mark.parametrize(
    "size_m,res,shape",
    [((30.0, 20.0), 0.5, (40, 60)), ((150.0, 80.0), 0.25, (320, 600)), ((8.0, 8.0), 0.5, (16, 16)),
     ((100.0, 100.0), 1.0, (100, 100))],
)
def test_any_size_works(size_m, res, shape):
    t = generate_town(TownConfig(size_m=size_m, resolution_m=res), np.random.default_rng(1))
    assert t.grid.shape == shape and t.labels.shape == shape
    assert t.grid.resolution_m == res
    np.testing.assert_array_equal(t.labels > 0, t.grid.occupied_mask)


def edge_cells(cells: np.ndarray) -> np.ndarray:
    return np.concatenate([cells[0], cells[-1], cells[:, 0], cells[:, -1]])


def test_map_edge_is_free(towns):
    for t in towns:  # default margin keeps buildings off the edge entirely
        assert np.all(edge_cells(t.grid.cells) == FREE)
    cfg = TownConfig(edge_margin_m=0.0)
    for seed in range(6):
        t = generate_town(cfg, np.random.default_rng(seed))
        assert (edge_cells(t.grid.cells) == FREE).mean() > 0.5


def test_open_field_leaves_part_of_street_empty():
    never = [generate_town(TownConfig(open_field_prob=0.0), np.random.default_rng(s)) for s in range(5)]
    assert not any(t.open_field for t in never)
    cfg = TownConfig(open_field_prob=1.0, open_field_fraction=(0.5, 0.5))
    for s in range(5):
        t = generate_town(cfg, np.random.default_rng(s))
        assert t.open_field
        line = t.street_centreline
        if t.n_buildings < 2:
            continue
        along = [line.project(p.centroid) for p in t.buildings]
        # Buildings (up to 14 m wide) sit along at most half of the street.
        assert max(along) - min(along) <= 0.5 * line.length + 14.0


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"size_m": (100.0, 100.2)}, "whole number"),
        ({"resolution_m": 0.0}, "resolution_m"),
        ({"street_width_m": (8.0, 4.0)}, "street_width_m"),
        ({"n_buildings": (5, 2)}, "n_buildings"),
        ({"n_buildings": (1.5, 2)}, "n_buildings"),
        ({"building_types": ("rect", "T")}, "unknown building type 'T'"),
        ({"building_types": ()}, "building_types"),
        ({"arm_thickness_m": (0.5, 2.0)}, "two cells"),
        ({"open_field_prob": 1.5}, "open_field_prob"),
        ({"angle_jitter_deg": 90.0}, "angle_jitter_deg"),
        ({"setback_m": (-1.0, 2.0)}, "setback_m"),
        # a town of 1e6 m must not start a 2M x 2M store (gigabytes before any error); the cell
        # size is bounded
        ({"size_m": (1e6, 1e6)}, r"size_m 1e\+06 x 1e\+06 m at resolution_m 0.5: a grid of "
                                 r"2000000 x 2000000 = 4e\+12 cells is more than the limit of "
                                 r"25000000 cells"),
        ({"size_m": (2500.5, 2500.0)}, "more than the limit of 25000000 cells"),
        ({"resolution_m": 1e-300}, r"resolution_m must be in \[0.001, 1000\]"),
        ({"resolution_m": 1e300}, r"resolution_m must be in \[0.001, 1000\]"),
        ({"resolution_m": True}, "resolution_m must be a number"),
        ({"size_m": "100"}, "size_m must be"),
        ({"size_m": (float("nan"), 100.0)}, "size_m width must be a finite number"),
        ({"street_width_m": (4.0, float("inf"))}, "street_width_m max must be a finite number"),
        ({"street_width_m": ("4", 8.0)}, "street_width_m min must be a number"),
        ({"n_buildings": (0, True)}, "n_buildings max must be an integer"),
        ({"n_buildings": [1, 2, 3]}, "n_buildings must be"),
        ({"building_types": (["rect"],)}, "unknown building type"),
        ({"building_types": "rect"}, "building_types must be a list"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TownConfig(**kwargs)


def test_bad_arguments():
    with pytest.raises(ValueError, match="Generator"):
        generate_town(TownConfig(), 3)
    with pytest.raises(ValueError, match="seed"):
        town_from_seed(-1)
    with pytest.raises(ValueError, match="seed"):
        town_from_seed("x")
    with pytest.raises(ValueError, match="seed must be an integer"):
        town_from_seed((1, True))
    assert town_from_seed((np.int64(1), 2)).seed == (1, 2)


def test_largest_town_within_the_cell_limit_is_accepted():
    from genexplore.world.grid import MAX_CELLS

    cfg = TownConfig(size_m=(2500.0, 2500.0))
    assert cfg.shape[0] * cfg.shape[1] == MAX_CELLS


def test_config_file_town_beyond_the_cell_limit_refused():
    # the path of `dataset generate --config` and of `experiment --size-m`: refused while the
    # config is built, before a store or a grid is allocated
    from genexplore.core.config import from_dict
    from genexplore.core.errors import InputError
    from genexplore.datagen.generate import DatasetConfig

    with pytest.raises(InputError, match="2000000 x 2000000 = 4e\\+12 cells is more than the limit"):
        from_dict(DatasetConfig, {"town": {"size_m": [1e6, 1e6]}})


def test_small_towns_never_lose_their_street():
    # on a map smaller than the street's bend the centreline can miss the map; the generator
    # used to fail there (seed 8 at 5 m, 84 at 20 m, 18 of 120 experiment towns at 5 m)
    from genexplore.world.town import TownConfig, town_from_seed

    for size, seeds in ((5.0, [8, *range(40)]), (8.0, range(60)), (20.0, [84])):
        for seed in seeds:
            town = town_from_seed(seed, TownConfig(size_m=(size, size)))
            assert town.grid.shape == (int(size / 0.5), int(size / 0.5))
    for i in range(30):
        town_from_seed((0, i), TownConfig(size_m=(5.0, 5.0)))
