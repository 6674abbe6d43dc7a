"""The paper's experiment: reward settings x trials on the same towns (or maps), and what it
reports.

``config`` (the experiment config and the formats of its folders), ``run`` (running the trials
in parallel and resumably, loading their logs, writing the outputs), ``maps`` (trials on user
map files: finding, reading, digesting and checking them), ``sweep`` (the team-size sweep),
``stats`` (bootstrap intervals, pairing trials across settings, paired comparisons, censored
quantiles), ``style`` (legend names and colours of the settings), ``tables`` (threshold tables
with paired statistics, team-size tables), ``figures`` (results figure, entropy pictures,
animation, team-size figure) and ``uncertainty`` (how well each run's signal found the
predicted map's errors).  Stands on :mod:`genexplore.mission`.
"""
