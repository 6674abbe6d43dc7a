"""A tiny town and one short real trial on it: what the tests of the mission, its exports and
the commands that read a trial log run on.

A trial here is a real :func:`~genexplore.mission.run_trial` (the ``prior`` predictor, 20
simulated seconds on a 30 m x 30 m town with two to four buildings): it takes well under a
second and its log holds everything a log can (series, snapshots at two coverages, animation
frames).  Hand-built logs, whose series a test chooses, are another matter.  A stand-in for
the experiment runner puts such a log into every trial folder of an experiment.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from genexplore.mission import MissionConfig, TrialLog, run_trial
from genexplore.world.town import TownConfig, town_from_seed

TINY_TOWN = TownConfig(size_m=(30.0, 30.0), n_buildings=(2, 4), building_width_m=(5.0, 8.0),
                       building_depth_m=(4.0, 7.0))
"""A 30 m x 30 m town (60 x 60 cells) with two to four small buildings."""

TINY_TOWN_SEED = (1, 0)
"""The seed of the town the tiny trial explores."""


def tiny_mission(**overrides: Any) -> MissionConfig:
    """The tiny trial's mission: ``prior``, the generative reward, 20 s in steps of 0.5 s,
    snapshots at 20 % and 35 % explored and a frame every 5 s; ``overrides`` replace fields."""
    fields: dict[str, Any] = dict(predictor="prior", reward="generative", time_cap_s=20.0,
                                  dt_s=0.5, snapshot_coverages=(0.2, 0.35), frame_period_s=5.0)
    fields.update(overrides)
    return MissionConfig(**fields)


def tiny_trial(seed: int = 3, **overrides: Any) -> TrialLog:
    """The log of :func:`tiny_mission` (with ``overrides``) on the tiny town, run with
    ``numpy.random.default_rng(seed)``."""
    town = town_from_seed(TINY_TOWN_SEED, TINY_TOWN)
    return run_trial(town, tiny_mission(**overrides), np.random.default_rng(seed))


def stand_in_experiment(monkeypatch, trial_log: Path) -> list:
    """Replace ``genexplore.experiment.run.run_experiment`` with a stand-in that runs nothing:
    it copies the saved trial log folder ``trial_log`` into every job's trial folder that has
    none yet and reports those jobs computed, the others already finished, with no outputs.

    For tests of what a command does with an experiment's finished trials (an MCAP per trial,
    the replay page), whose experiment itself is tested elsewhere: they then cost no mission
    and no figure.  Returns the list to which each call's ``(config, out)`` is appended."""
    import shutil

    from genexplore.experiment import run

    calls: list = []

    def run_experiment(config, out, **kwargs):
        calls.append((config, Path(out)))
        computed, skipped = [], []
        for reward, trial in config.jobs():
            folder = run.trial_dir(out, reward, trial)
            if run.is_finished(out, reward, trial):
                skipped.append((reward, trial))
            else:
                shutil.copytree(trial_log, folder)
                computed.append((reward, trial))
        return run.ExperimentResult(out=Path(out), outputs=[], computed=computed, skipped=skipped)

    monkeypatch.setattr(run, "run_experiment", run_experiment)
    return calls
