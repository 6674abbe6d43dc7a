"""Goal hysteresis: an agent keeps its current goal unless a bundle without it is better by the
relative margin; without a goal (or at margin 0) it takes the better task as before."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.allocation.acbba import ACBBAConfig, Task, Team
from genexplore.core.errors import InputError

GOAL, OTHER = 0, 1


def _first(goal_margin: float | None, other_reward: float, *, bundle_size: int = 1) -> int:
    """The first task of agent 0's path: the goal 10 m east (reward 1), the other 10 m west."""
    team = Team({0: (0.0, 0.0)}, ACBBAConfig(bundle_size=bundle_size), rng=np.random.default_rng(0))
    team.set_tasks([Task(GOAL, 10.0, 0.0, 1.0), Task(OTHER, -10.0, 0.0, other_reward)])
    if goal_margin is not None:
        team.set_goals({0: GOAL}, goal_margin)
    return team.run().paths[0][0]


@pytest.mark.parametrize("bundle_size", [1, 2])
def test_a_slightly_better_task_does_not_take_the_goal_away(bundle_size):
    assert _first(None, 1.1, bundle_size=bundle_size) == OTHER  # no hysteresis: the better one
    assert _first(0.0, 1.1, bundle_size=bundle_size) == OTHER
    assert _first(0.25, 1.1, bundle_size=bundle_size) == GOAL  # 10 % better < the 25 % margin
    assert _first(0.25, 1.5, bundle_size=bundle_size) == OTHER  # 50 % better: it switches


def test_a_teammate_takes_the_goal_over_only_by_beating_the_margin():
    # agent 1 is 12.5 m from the goal, agent 0 13.5 m: a little farther
    team = Team({0: (0.0, 0.0), 1: (10.0, -3.5)}, ACBBAConfig(bundle_size=1), rng=np.random.default_rng(0))
    team.set_tasks([Task(GOAL, 10.0, 9.0, 1.0)])
    assert team.run().winners[GOAL] == 1
    team.set_goals({0: GOAL}, 0.25)
    assert team.run().winners[GOAL] == 0
    team.set_goals({}, 0.25)  # the goal is gone: back to the nearer agent
    assert team.run().winners[GOAL] == 1


def test_a_negative_margin_is_refused():
    team = Team({0: (0.0, 0.0)}, rng=np.random.default_rng(0))
    with pytest.raises(InputError, match="margin"):
        team.set_goals({0: GOAL}, -0.1)
