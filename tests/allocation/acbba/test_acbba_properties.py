"""Property-based checks on random instances: once quiet, the allocation is conflict-free,
agreed, within bundle sizes, and every path score equals the sum of its bundle's bids."""

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers.acbba import check_allocation, property_team


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(1, 5),
    n_tasks=st.integers(0, 14),
    bundle_size=st.integers(1, 4),
    discount=st.floats(0.5, 1.0),
    # zero jitter: every copy of a broadcast arrives at the same instant (the default network)
    jitter=st.one_of(st.just(0.0), st.floats(0.001, 0.03)),
    topology=st.sampled_from(["all", "line"]),
)
def test_quiet_network_gives_a_consistent_allocation(
    seed, n_agents, n_tasks, bundle_size, discount, jitter, topology
):
    team, tasks = property_team(seed, n_agents, n_tasks, bundle_size, discount, jitter, topology)
    cfg = team.config
    alloc = team.run(max_time_s=30.0)
    assert alloc.converged
    check_allocation(team, alloc)
    # every task worth something is taken while some agent has room
    room = sum(cfg.bundle_size - len(p) for p in alloc.paths.values())
    if room > 0:
        assert all(t.task_id in alloc.winners for t in tasks if t.reward > 0)
