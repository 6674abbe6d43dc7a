"""The joint box signal scored on the 20 towns: the experiment's defaults (seed 0), setting
``generative-samples`` (the sampler's K = 4 samples feed the signal from the start, so every
snapshot's signals read them), every default signal plus ``joint-box`` scored at the snapshots
(scoring a signal does not change a trial).  Run: ``python docs/reproduction/samplers/joint_box/run.py
OUT`` (2 workers, about 15 min on 2 quiet cores)."""

import sys

from genexplore.experiment.config import ExperimentConfig
from genexplore.experiment.run import run_experiment
from genexplore.mission import MissionConfig
from genexplore.mission.config import SCORED_SIGNALS
from genexplore.world.town import TownConfig


def main():
    mission = MissionConfig(predictor="default", scored_signals=SCORED_SIGNALS + ("joint-box",))
    config = ExperimentConfig(rewards=("generative-samples",), trials=20, seed=0, mission=mission,
                              town=TownConfig())
    result = run_experiment(config, sys.argv[1], workers=2, progress=False)
    print(len(result.computed), "computed", len(result.skipped), "skipped")
    for p in result.outputs:
        print(p)


if __name__ == "__main__":
    main()
