"""The world a mission explores: occupancy grids and where they come from.

``grid`` (:class:`~genexplore.world.grid.OccupancyGrid`, cell states, observable cells),
``mapio`` (ROS map_server YAML + PGM/PNG, ``.npy``/``.npz``, refused with one line when
malformed), ``town`` (the procedural town generator, ``town-v1``), ``starts`` (where a robot
fits and may start), ``metrics`` (explored fraction, predicted-map accuracy, predictor scores)
and ``viz`` (drawing grids, paths and prediction errors).  It knows nothing of robots,
predictors or allocation.
"""
