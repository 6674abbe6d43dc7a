"""The error-head measurement: 20 towns (the experiment's defaults, seed 0), settings
``generative`` and ``generative-error-head``, every default signal plus ``error-head`` scored at
the snapshots (scoring a signal does not change a trial: the ``generative`` rows match the
reproduction's).  Run: ``python docs/reproduction/error_head/run.py OUT`` (2 workers, ~9 min on
a shared 2-core machine)."""

import sys

from genexplore.experiment.config import ExperimentConfig
from genexplore.experiment.run import run_experiment
from genexplore.mission import MissionConfig
from genexplore.mission.config import SCORED_SIGNALS
from genexplore.world.town import TownConfig


def main():
    mission = MissionConfig(predictor="default", scored_signals=SCORED_SIGNALS + ("error-head",))
    config = ExperimentConfig(rewards=("generative", "generative-error-head"), trials=20, seed=0,
                              mission=mission, town=TownConfig())
    result = run_experiment(config, sys.argv[1], workers=2, progress=False)
    print(len(result.computed), "computed", len(result.skipped), "skipped")
    for p in result.outputs:
        print(p)


if __name__ == "__main__":
    main()
