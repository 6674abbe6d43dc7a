"""One robot's body: what it senses and how it moves on a grid.

``lidar`` (numba ray casting with occlusion, fusing scans into team and robot maps) and
``planner`` (paths on the known map, geodesic travel times for the allocator, and the collision
rule that keeps robots out of obstacles).  Stands on :mod:`genexplore.world` only.
"""
