"""The network's hop counts and draws, found by mutation testing (``make mutate``): the
everyone-hears-everyone shortcut is one hop for all, a line without a range still relays hop by
hop, and the jitter really spreads the delays over ``[latency, latency + jitter)`` however small
it is."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.allocation.acbba import Network, NetworkConfig

IDS = [0, 1, 2, 3]
POS = {a: np.array([100.0 * a, 0.0]) for a in IDS}  # far apart: no range is set anyway


def test_everyone_hears_everyone_in_one_hop():
    net = Network(NetworkConfig(), np.random.default_rng(0))
    assert net.reach(2, IDS, POS) == ([0, 1, 3], [1, 1, 1])
    delays, arrives = net.transmit(3, [1, 1, 1])
    assert np.allclose(delays, NetworkConfig().latency_s) and arrives.all()


@pytest.mark.parametrize("topology", ["line", {0: [1], 1: [2], 2: [3]}])
def test_a_line_without_a_range_relays_hop_by_hop(topology):
    net = Network(NetworkConfig(topology=topology, latency_s=0.02), np.random.default_rng(0))
    assert net.reach(0, IDS, POS) == ([1, 2, 3], [1, 2, 3])
    assert net.reach(2, IDS, POS) == ([0, 1, 3], [2, 1, 1])
    delays, _ = net.transmit(3, [1, 2, 3])
    assert np.allclose(delays, [0.02, 0.04, 0.06])


@pytest.mark.parametrize("jitter_s", [0.002, 0.05, 2.0])
def test_jitter_spreads_the_delays_uniformly(jitter_s):
    net = Network(NetworkConfig(latency_s=0.01, latency_jitter_s=jitter_s), np.random.default_rng(3))
    delays, arrives = net.transmit(20000)
    extra = delays - 0.01
    assert extra.min() >= 0.0 and extra.max() < jitter_s
    assert extra.mean() == pytest.approx(jitter_s / 2, rel=0.03)
    assert extra.std() == pytest.approx(jitter_s / np.sqrt(12), rel=0.03)
    assert arrives.all()  # no loss asked for, none drawn
    # hops add whole latencies under the jitter
    delays, _ = net.transmit(2, [1, 3])
    assert 0.01 <= delays[0] < 0.01 + jitter_s and 0.03 <= delays[1] < 0.03 + jitter_s


def test_no_jitter_and_no_loss_draw_nothing():
    """Without jitter or loss the generator is not touched: a draw there would shift every
    later draw, so every seeded trial's message trace would change."""
    rng = np.random.default_rng(5)
    net = Network(NetworkConfig(latency_s=0.01), rng)
    delays, arrives = net.transmit(4, [1, 2, 1, 1])
    assert np.array_equal(delays, [0.01, 0.02, 0.01, 0.01]) and arrives.all()
    # the generator is untouched: the same first draw as a fresh one of the seed
    assert rng.random() == np.random.default_rng(5).random()
