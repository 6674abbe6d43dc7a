"""The paper's experiment: reward settings x trials on the same towns (or maps), and what it
reports.

``run`` (the experiment config, trials on towns or user maps, parallel and resumable, and the
team-size sweep), ``stats`` (bootstrap intervals, pairing trials across settings), ``style``
(legend names and colours of the settings), ``figures`` (results figure, threshold tables with
paired statistics, entropy pictures, animation) and ``uncertainty`` (how well each run's
signal found the predicted map's errors).  Stands on :mod:`genexplore.mission`.
"""
