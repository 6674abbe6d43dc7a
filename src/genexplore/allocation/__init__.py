"""Which robot goes where: tasks, their rewards and the allocator.

``tasks`` (quasirandom, frontier and high-uncertainty tasks, and when a task is done),
``rewards`` (the reward registry: ``constant``, ``visible``, ``generative``) and ``acbba``
(asynchronous consensus-based bundle allocation over a simulated network, standalone).  Stands
on :mod:`genexplore.robot` (lidar visibility for visible entropy) and :mod:`genexplore.world`.
"""
