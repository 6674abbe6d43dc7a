"""genexplore: multi-robot exploration with generative map prediction and generative entropy.

The data flow reads off the modules: ``town`` -> ``lidar`` -> ``datagen`` (robots, snapshots,
data sets) -> ``predictors`` -> ``entropy`` -> ``tasks`` / ``rewards`` -> ``acbba`` ->
``planner`` -> ``mission`` -> ``experiment``.  Heavy dependencies (torch, diffusers, ray) are
imported lazily inside the modules that need them, so ``import genexplore`` is cheap.
"""

from genexplore.world.grid import CellState, OccupancyGrid

__version__ = "0.1.0"
__all__ = ["CellState", "OccupancyGrid", "__version__"]
