"""ACBBA: asynchronous consensus-based bundle algorithm for decentralised task allocation.

References: Choi, Brunet and How, "Consensus-based decentralized auctions for robust task
allocation" (IEEE T-RO 2009) for bundle construction and scoring; Johnson, Ponda, Choi and How,
"Improving the efficiency of a decentralized tasking algorithm for UAV teams with asynchronous
communications" (AIAA GNC 2010) for the asynchronous consensus.  Standalone: it imports nothing
from genexplore but :mod:`genexplore.core.config`.

API
---
::

    from genexplore.allocation.acbba import Task, ACBBAConfig, NetworkConfig, Team
    team = Team({0: (0.0, 0.0), 1: (50.0, 0.0)}, ACBBAConfig(), NetworkConfig(),
                np.random.default_rng(0), travel_time=None)
    team.set_tasks([Task(0, 10.0, 5.0, reward=1.0), ...])
    alloc = team.run(max_time_s=60.0)       # simulate the protocol until quiet
    alloc.paths[0], alloc.winners, alloc.converged, alloc.n_messages, alloc.sim_time_s
    team.remove_tasks([0]); team.set_positions({0: (3.0, 1.0)}); team.update_rewards({4: 2.0})
    team.add_agent(2, (0.0, 40.0)); team.remove_agent(1); alloc = team.run()   # warm start

Scoring (CBBA).  An agent's path score is ``S = sum_j discount ** tau_j * c_j`` with ``tau_j``
the arrival time at task ``j`` along the path and ``c_j`` its reward.  Bundle construction adds,
up to ``bundle_size`` tasks, the task of largest marginal score at its best insertion point,
provided that score outbids the winner the agent currently believes in (ties go to the lower
agent id).  A bid is capped by the bid before it in the bundle, so bids never rise along a
bundle: the diminishing-marginal-gain condition CBBA's convergence proof needs, enforced by
construction whatever the travel times (with metric, symmetric times the cap never binds).
``travel_time(agent_id, from_xy (2,), to_xy (n, 2)) -> (n,)`` seconds is pluggable, cached per
source and always called vectorised.  Task -> task times are read in both directions, so they
should be symmetric for exact scores; a robot's own row is only read forward, so robot -> task
may differ from task -> robot (a geodesic start row with straight task legs is exact).
Asymmetric task -> task times do not harm the consensus, only the scores' accuracy.

Goal hysteresis (``team.set_goals({agent: task_id}, margin)``; not in the papers).  An agent
scores the task its robot drives to now at ``(1 + margin)`` times its reward, in its own bids
only.  A bundle without the goal then wins only when it beats keeping it by ``margin`` times the
goal's discounted reward, and a teammate takes the goal over only by outbidding the bonus; so
small changes of the rewards between prediction periods no longer swap goals back and forth.
The bonus is part of the agent's own score function (its bids stay capped along the bundle),
so the consensus argument below is unchanged; at ``margin`` 0, or while nobody is told a goal,
every bid is the paper's.

Consensus (ACBBA).  Each agent keeps a *bid register* per (agent ``k``, task ``j``): the bid
``k`` last placed on ``j`` (``0``: none or withdrawn) and the stamp ``k``'s own clock gave that
write.  Only ``k`` writes its registers: when it bids, and when it withdraws a bid (it was
outbid, or the bid followed a task it lost, or it replans).  Everyone merges incoming copies
per register, keeping the later stamp; so stamps are only ever compared with stamps from the
same clock (no global clock, no synchronisation), and a withdrawn bid cannot come back however
its stale copies are delayed, reordered or relayed.  The winner ``z[j]``, winning bid ``y[j]``
and its stamp ``t[j]`` an agent believes in are derived: the highest bid among ``j``'s
registers, ties to the lower agent id (every agent applies the same order).  There are no
rounds and no common clock.  An agent handles each copy when it arrives (merges it, repairs
its bundle) but broadcasts once per instant, after every copy due at that instant: the
registers it rewrote, with their values then (the ACBBA papers' "send the changed state once
per time step" rather than one message per change; on the all-to-all network this cut 30
agents x 50 tasks from 164 k message copies to 3 k, with the same allocation).  The network
relays a broadcast through teammates to every agent joined to the sender by a chain of links
(latency per hop), so an agent never needs to forward what it heard.  Messages carry
``(task, bid, bidder, bidder's stamp)`` entries.

Why not the published ACBBA decision table: its cells let a receiver re-stamp information that
is not its own ("update time & rebroadcast", and taking a rival's bid stamped now when outbid).
A re-stamped copy of a bid its owner had already withdrawn then outlives the withdrawal, and
when every copy arrives at the same instant (zero jitter) or travel times make bids depend on
a path that was released, two or three agents pass it around forever (seen: thousands of
messages without settling).  With per-owner registers every register changes only when its
owner writes it, each owner's writes strictly increase in stamp, and the CBBA argument applies:
the highest capped bid is never outbid, so its owner keeps it and everyone learns it; then the
next, and so on.

After a message the agent releases the first bundle task it no longer wins and every task after
it (those bids assumed a path that no longer exists), withdraws those bids (register ``0``,
stamped now), and grows its bundle again.  Identical views produce no traffic, so a reliable
network falls quiet.  With lossy links each agent also rebroadcasts every register it knows
every ``rebroadcast_period_s``; a run is quiet when no update is in flight
(periodic rebroadcasts may be), nothing has changed for ``quiet_time_s`` and the observer sees
every connected group agreeing.  Under a range limit the team may split: bids of agents out of
reach (no chain of links to them) are kept but win nothing, as a heartbeat timeout would decide,
so each group allocates among itself; when groups meet again they exchange their whole state.
Each agent's stamps strictly increase.

Timestamps are the agents' own clock readings; the simulator gives every agent the simulated
time as its clock, but never synchronises agents or runs rounds.

Dynamics.  New tasks, changed rewards, moves and drop-outs make the affected agents release and
rebuild their bundles using what they already know of the others' bids (warm start).  A removed
task is forgotten by everyone; agents that held it replan.  A departed agent's bids are zeroed
by the others and ignored if they still arrive by relay.  A joining agent receives its
neighbours' full views.
"""

from genexplore.allocation.acbba.agent import Agent
from genexplore.allocation.acbba.network import Message, Network, NetworkConfig
from genexplore.allocation.acbba.scoring import (
    ACBBAConfig,
    Task,
    TravelCache,
    insertion_gains,
    path_score,
    straight_line_travel,
)
from genexplore.allocation.acbba.team import Allocation, Team

__all__ = [
    "ACBBAConfig",
    "Agent",
    "Allocation",
    "Message",
    "Network",
    "NetworkConfig",
    "Task",
    "Team",
    "TravelCache",
    "insertion_gains",
    "path_score",
    "straight_line_travel",
]
