"""A run cut short by its message limit leaves broadcasts pending for the next run; the task
set and the team may change in between (the mission removes done tasks before every run)."""

import pytest

from tests.helpers.acbba import check_allocation, make_team


@pytest.mark.parametrize("seed", range(10))
def test_removing_tasks_after_a_cut_short_run_keeps_the_pending_broadcasts(seed):
    # 12 agents x 30 tasks: 200 copies stop the first run mid-consensus with broadcasts pending
    team, _, tasks = make_team(seed, 12, 30)
    first = team.run(max_messages=200)
    assert not first.converged
    # dropping the first and last tasks renumbers every column the pending broadcasts name
    gone = [t.task_id for t in tasks[:3]] + [t.task_id for t in tasks[-5:]]
    team.remove_tasks(gone)
    alloc = team.run()
    assert alloc.converged
    assert not set(gone) & set(alloc.winners)
    check_allocation(team, alloc)


@pytest.mark.parametrize("seed", range(5))
def test_an_agent_that_leaves_after_a_cut_short_run_never_sends_its_pending_broadcast(seed):
    team, pos, tasks = make_team(seed, 12, 30)
    team.run(max_messages=200)
    pending = sorted(team._pending)
    assert pending
    agent = pending[0]
    team.remove_agent(agent)
    team.remove_tasks([t.task_id for t in tasks[:4]])
    team.add_agent(agent, pos[agent])  # the same id back, with fresh registers
    alloc = team.run()
    assert alloc.converged
    check_allocation(team, alloc)
