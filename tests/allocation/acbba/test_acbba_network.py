import numpy as np
import pytest

from genexplore.allocation.acbba import Network, NetworkConfig


def _pos(n):
    return {a: np.array([10.0 * a, 0.0]) for a in range(n)}


def test_topologies_and_range():
    ids = [0, 1, 2, 3]
    assert Network(NetworkConfig(), np.random.default_rng(0)).neighbours(1, ids, _pos(4)) == [0, 2, 3]
    line = Network(NetworkConfig(topology="line"), np.random.default_rng(0))
    assert line.neighbours(0, ids, _pos(4)) == [1] and line.neighbours(2, ids, _pos(4)) == [1, 3]
    adj = Network(NetworkConfig(topology={0: [3]}), np.random.default_rng(0))
    assert adj.neighbours(3, ids, _pos(4)) == [0] and adj.neighbours(1, ids, _pos(4)) == []
    ranged = Network(NetworkConfig(range_m=15.0), np.random.default_rng(0))
    assert ranged.neighbours(1, ids, _pos(4)) == [0, 2]
    far = {0: np.zeros(2), 1: np.ones(2), 2: np.full(2, 99.0), 3: np.full(2, 98.0)}
    assert ranged.components(ids, far) == [[0, 1], [2, 3]]


def test_loss_and_latency_draws():
    net = Network(NetworkConfig(latency_s=0.1, latency_jitter_s=0.05, loss_prob=0.3), np.random.default_rng(1))
    delays, arrives = net.transmit(20000)
    assert 0.1 <= delays.min() and delays.max() < 0.15
    assert abs(1 - arrives.mean() - 0.3) < 0.02


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"topology": "ring"}, "topology"),
        ({"loss_prob": 1.0}, "loss_prob"),
        ({"latency_s": -1.0}, "latency_s"),
        ({"range_m": 0.0}, "range_m"),
        ({"topology": {0: [0]}}, "itself"),
    ],
)
def test_network_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NetworkConfig(**kwargs)
