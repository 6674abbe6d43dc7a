"""The bottom layer: what every other part of genexplore stands on and nothing of the domain.

``errors`` (the exception kinds a user can cause: :class:`~genexplore.core.errors.InputError`,
``DataError``), ``config`` (the one set of validators every dataclass config calls at
construction, and the dict/JSON round trip of configs), ``fileio`` (bounded reads of regular
files only, atomic writes, single-writer locks) and ``parallel`` (the job runner: this process,
local worker processes or Ray).  It imports nothing else of genexplore.
"""
