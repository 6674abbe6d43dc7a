"""The task pool's map kernels: frontier cells, 8-connected clusters and their sites, enclosed
unknown regions, uncertain cells and greedy covering, checked on small maps and against
scipy.ndimage."""

import numpy as np
import pytest
from scipy import ndimage

from genexplore.allocation.clusters import (
    _label8,
    cover_sites,
    enclosed_unknown_mask,
    frontier_clusters,
    frontier_mask,
    label_clusters,
    uncertain_unknown_mask,
    uncertainty_clusters,
)
from genexplore.world.grid import CellState

U, F, O = CellState.UNKNOWN, CellState.FREE, CellState.OCCUPIED


def test_frontier_mask_and_clusters():
    cells = np.zeros((10, 12), dtype=np.uint8)
    cells[:, :6] = F  # known free left half, unknown right half
    front = frontier_mask(cells)
    assert np.array_equal(np.nonzero(front)[1], np.full(10, 5))  # column 5, every row
    clusters = frontier_clusters(cells, min_cells=3)
    assert len(clusters) == 1
    size, r, c = clusters[0]
    assert size == 10 and c == 5 and r in (4, 5)
    assert frontier_clusters(cells, min_cells=11) == []
    # a free cell only diagonally touching unknown is not a frontier
    cells2 = np.full((3, 3), F, dtype=np.uint8)
    cells2[0, 0] = U
    cells2[0, 1] = cells2[1, 0] = O
    assert not frontier_mask(cells2)[1, 1]


def test_enclosed_unknown_mask():
    cells = np.full((12, 12), F, dtype=np.uint8)
    cells[3:9, 3:9] = O
    cells[4:8, 4:8] = U  # a building interior with seen walls
    cells[0, :] = U  # unknown strip at the map edge: never enclosed
    enclosed = enclosed_unknown_mask(cells)
    assert enclosed[4:8, 4:8].all() and enclosed.sum() == 16
    cells[3, 5] = F  # a gap in the wall: the inside is reachable/visible
    assert not enclosed_unknown_mask(cells).any()


def test_cover_sites_on_a_line():
    xs = np.arange(0.25, 40.0, 0.5)
    targets = np.column_stack([xs, np.zeros_like(xs)])
    sites = cover_sites(targets, np.ones(len(xs), bool), np.array([[0.0, 0.0]]), 5.0)
    # walk from the task at 0: sites about 10 m apart, each one the farthest reachable point
    assert np.allclose(targets[sites, 0], [10.25, 20.75, 31.25, 39.75])
    assert cover_sites(targets, np.zeros(len(xs), bool), np.zeros((0, 2)), 5.0).size == 0
    # invalid targets are never sites, and are not required to be covered
    valid = xs > 20.0
    sites = cover_sites(targets, valid, np.zeros((0, 2)), 5.0)
    assert np.all(valid[sites])
    d = np.abs(targets[valid, 0][:, None] - targets[sites, 0][None]).min(axis=1)
    assert d.max() <= 5.0


def test_uncertainty_clusters_and_mask():
    cells = np.zeros((10, 10), dtype=np.uint8)
    cells[:, 5:] = F
    unc = np.zeros((10, 10))
    unc[1:3, 1:3] = 0.8  # 4 cells, 3.2 bits
    unc[6, 1] = 1.0  # 1 cell, 1 bit
    unc[5, 7] = 1.0  # a known cell: never uncertain-unknown
    mask = uncertain_unknown_mask(cells, unc, 0.5)
    assert mask.sum() == 5
    assert uncertainty_clusters(mask, unc, 1) == [(pytest.approx(3.2), 1, 1), (1.0, 6, 1)]
    assert uncertainty_clusters(mask, unc, 2) == [(pytest.approx(3.2), 1, 1)]
    assert not uncertain_unknown_mask(cells, unc, 1.0).any()  # strictly above the threshold


def test_cluster_sites_are_the_first_of_a_stable_sort():
    """The centroid-nearest cell of each cluster is the first cell of its label in
    ``np.lexsort((d2, lab))`` (ties go to the first cell in row-major order)."""
    rng = np.random.default_rng(2)
    for density in (0.05, 0.3, 0.7):
        mask = rng.random((50, 70)) < density
        mask[10:13, 10:13] = True  # a cluster with tied distances (a square's corners)
        cl = label_clusters(mask)
        d2 = (cl.rows - np.bincount(cl.lab, cl.rows)[cl.lab] / cl.sizes[cl.lab]) ** 2 + (
            cl.cols - np.bincount(cl.lab, cl.cols)[cl.lab] / cl.sizes[cl.lab]) ** 2
        order = np.lexsort((d2, cl.lab))
        want = order[np.r_[True, cl.lab[order][1:] != cl.lab[order][:-1]]]
        assert np.array_equal(cl.site, want)


def test_enclosed_unknown_mask_equals_labelling_the_unknown_regions():
    rng = np.random.default_rng(5)
    cross = ndimage.generate_binary_structure(2, 1)
    for shape in ((1, 1), (3, 9), (30, 40)):
        for p in ((0.6, 0.2, 0.2), (0.3, 0.1, 0.6), (0.2, 0.6, 0.2)):
            cells = rng.choice(3, size=shape, p=p).astype(np.uint8)
            unknown = cells == CellState.UNKNOWN
            labels, n = ndimage.label(unknown, cross)
            near_free = ndimage.binary_dilation(cells == CellState.FREE, cross) & unknown
            open_ = set(labels[near_free]) | set(labels[0]) | set(labels[-1]) | set(labels[:, 0]) | set(labels[:, -1])
            want = unknown & ~np.isin(labels, list(open_))
            assert np.array_equal(enclosed_unknown_mask(cells), want)


def test_label8_numbers_clusters_as_ndimage_label():
    rng = np.random.default_rng(6)
    square = ndimage.generate_binary_structure(2, 2)
    for _ in range(30):
        mask = rng.random(tuple(int(v) for v in rng.integers(1, 40, 2))) < rng.random()
        want, n = ndimage.label(mask, square)
        got, k = _label8(mask)
        assert k == n and np.array_equal(got, want)
