"""genexplore as other tools see it.

``env`` (the PettingZoo ``ParallelEnv`` and the Gymnasium wrapper ``genexplore/Explore-v0``
over the mission's world), ``mcap`` (a trial log as a ROS 2 recording) and ``replay`` (a trial
log as one self-contained HTML page).  Stands on :mod:`genexplore.mission`; the experiment
and the interfaces do not import each other.
"""
