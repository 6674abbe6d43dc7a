"""Where robots may start: free cells with room for a robot, on the map's edge or in its
largest free region.

The data engine's bounce walk (:mod:`genexplore.datagen.robots`) starts on the edge; the
mission (:func:`genexplore.mission.trial.choose_starts`) starts on the edge or, for a floor plan
walled all round, in the largest free region.  Both use these candidates, so "a robot fits
here" has one definition: the cell centre is at least ``robot_radius_m`` plus half a cell from
the nearest obstacle.
"""

from __future__ import annotations

import numpy as np

from genexplore.core.errors import InputError
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid


def clearance_cells(robot_radius_m: float, resolution_m: float) -> float:
    """The least distance (cells, centre to centre) from a robot's cell to an obstacle."""
    return robot_radius_m / resolution_m + 0.5


def obstacle_distance(truth: OccupancyGrid) -> np.ndarray:
    """Distance (cells, centre to centre) from each cell to the nearest true obstacle."""
    from scipy.ndimage import distance_transform_edt

    free = truth.cells != OCCUPIED
    if free.all():
        return np.full(truth.shape, float(sum(truth.shape)), dtype=np.float64)
    return distance_transform_edt(free)


def edge_start_cells(truth: OccupancyGrid, n_robots: int, robot_radius_m: float,
                     dist: np.ndarray | None = None) -> np.ndarray:
    """Candidate start cells ``[k, 2]`` (row, col) on the map's outer ring that are free with
    clearance (``dist``: :func:`obstacle_distance`, when the caller has it already).

    Raises :class:`InputError` when the map has no free edge cell, or fewer than ``n_robots``
    edge cells where a robot of ``robot_radius_m`` fits.
    """
    cells = truth.cells
    ring = np.zeros(cells.shape, dtype=bool)
    ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
    free_edge = ring & (cells != OCCUPIED)
    if not free_edge.any():
        raise InputError(f"map of shape {cells.shape} has no free cell on its edge to start robots from")
    if dist is None:
        dist = obstacle_distance(truth)
    ok = free_edge & (dist >= clearance_cells(robot_radius_m, truth.resolution_m))
    rows, cols = np.nonzero(ok)
    if rows.size < n_robots:
        raise InputError(
            f"map has {rows.size} edge cell(s) with room for a robot of radius "
            f"{robot_radius_m} m, fewer than n_robots={n_robots}"
        )
    return np.stack([rows, cols], axis=1)


def region_start_cells(truth: OccupancyGrid, n_robots: int, robot_radius_m: float) -> np.ndarray:
    """Candidate start cells ``[k, 2]`` (row, col): the cells of the largest 8-connected region
    of free cells where a robot of ``robot_radius_m`` fits (a floor plan walled all round has no
    free edge cell; the largest region is the building's main floor, not a closet)."""
    from scipy.ndimage import label

    ok = (truth.cells == FREE) & (obstacle_distance(truth) >= clearance_cells(robot_radius_m, truth.resolution_m))
    labels, n = label(ok, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        raise InputError(
            f"map of shape {truth.shape} has no free cell with room for a robot of radius "
            f"{robot_radius_m} m"
        )
    sizes = np.bincount(labels.ravel())[1:]
    rows, cols = np.nonzero(labels == int(np.argmax(sizes)) + 1)
    if rows.size < n_robots:
        raise InputError(
            f"the largest free region of the map has {rows.size} cell(s) with room for a robot, "
            f"fewer than n_robots={n_robots}"
        )
    return np.stack([rows, cols], axis=1)
