"""The existing settings run exactly as before the error-head signal, its setting and the joint
box reward were added: the saved arrays were made by the code before those changes (same tiny
town, seed 3, ``prior``, 10 s, a snapshot at 20 %, every signal scored)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from genexplore.mission import MissionConfig, run_trial
from genexplore.mission.config import apply_setting
from genexplore.world.town import town_from_seed
from tests.helpers.missions import TINY_TOWN, TINY_TOWN_SEED

SAVED = Path(__file__).parent / "data" / "settings_tiny_10s.npz"


@pytest.mark.parametrize("setting", ["constant", "visible", "generative-paper", "generative"])
def test_setting_trial_is_bit_identical_to_the_saved_run(setting):
    saved = np.load(SAVED)
    cfg = apply_setting(MissionConfig(predictor="prior", time_cap_s=10.0, dt_s=0.5,
                                      snapshot_coverages=(0.2,), frame_period_s=0.0), setting)
    log = run_trial(town_from_seed(TINY_TOWN_SEED, TINY_TOWN), cfg, np.random.default_rng(3))
    cols = [k.split("/", 2)[2] for k in saved.files if k.startswith(f"{setting}/series/")]
    assert sorted(cols) == sorted(log.series.columns)
    for col in cols:
        np.testing.assert_array_equal(log.series[col].to_numpy().astype(np.float64),
                                      saved[f"{setting}/series/{col}"], err_msg=col)
    for name in ("trajectory_m", "team_map", "entropy"):
        np.testing.assert_array_equal(np.asarray(getattr(log, name)), saved[f"{setting}/{name}"], err_msg=name)
