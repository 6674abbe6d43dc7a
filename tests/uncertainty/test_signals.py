import math

import numpy as np
import pytest

from genexplore.mission.config import ERROR_HEAD_SIGNAL  # the mission registers the error head
from genexplore.uncertainty.signals import (
    GenerativeEntropy,
    SignalConfig,
    binary_entropy_bits,
    logodds_entropy_bits,
)
from genexplore.world.grid import CellState, OccupancyGrid


def _unknown(shape=(4, 5)):
    return np.zeros(shape, dtype=np.uint8)


def test_binary_entropy_known_values():
    h = binary_entropy_bits(np.array([0.0, 0.5, 1.0, 0.25]))
    expected_quarter = -(0.25 * math.log2(0.25) + 0.75 * math.log2(0.75))
    assert np.allclose(h, [0.0, 1.0, 0.0, expected_quarter])
    logits = np.linspace(-40, 40, 401)
    assert np.allclose(logodds_entropy_bits(logits), binary_entropy_bits(1 / (1 + np.exp(-logits))))


def test_fresh_belief_is_the_prior():
    g = GenerativeEntropy((3, 3), SignalConfig(prior=0.3))
    assert np.allclose(g.belief, 0.3)
    assert np.allclose(g.entropy, binary_entropy_bits(np.array(0.3)))


def test_one_binary_prediction_is_one_hit_or_miss():
    cfg = SignalConfig(p_hit=0.8, p_miss=0.35)
    g = GenerativeEntropy((1, 2), cfg)
    g.update(np.array([[1.0, 0.0]]), _unknown((1, 2)))
    # from prior 0.5 the posterior after one observation is the sensor probability itself
    assert np.allclose(g.belief, [[0.8, 0.35]])
    # probabilistic predictions interpolate the sensor model: q = 0.5 -> s = 0.575
    g.reset()
    g.update(np.array([[0.5, 0.0]]), _unknown((1, 2)))
    assert np.isclose(g.belief[0, 0], 0.575)
    assert g.n_updates == 1


def test_bounds_hold_for_random_streams():
    rng = np.random.default_rng(0)
    g = GenerativeEntropy((20, 20), SignalConfig(saturation_logodds=2.0))
    obs = _unknown((20, 20))
    for step in range(30):
        pred = rng.random((3, 20, 20)) if step % 2 else (rng.random((20, 20)) < 0.5)
        g.update(pred, obs)
        p, h = g.belief, g.entropy
        assert np.all((p > 0) & (p < 1))
        assert np.all((h >= 0) & (h <= 1))
        # saturation: the belief never leaves [sigmoid(-L), sigmoid(L)]
        assert p.max() <= 1 / (1 + math.exp(-2.0)) + 1e-12
        assert p.min() >= 1 / (1 + math.exp(2.0)) - 1e-12


def test_saturation_caps_confidence():
    cfg = SignalConfig(p_hit=0.7, p_miss=0.3, saturation_logodds=3.5)
    g = GenerativeEntropy((1, 1), cfg)
    for _ in range(50):
        g.update(np.ones((1, 1)), _unknown((1, 1)))
    assert np.isclose(g.belief[0, 0], 1 / (1 + math.exp(-3.5)))
    assert np.isclose(g.entropy[0, 0], g.saturated_entropy_bits)
    assert g.saturated_entropy_bits > 0.1
    # saturation keeps the belief responsive: a handful of opposite predictions flips it
    for _ in range(5):
        g.update(np.zeros((1, 1)), _unknown((1, 1)))
    assert g.belief[0, 0] < 0.5


def test_stable_stream_lowers_entropy_flickering_keeps_it_high():
    rng = np.random.default_rng(1)
    g = GenerativeEntropy((1, 3))
    obs = _unknown((1, 3))
    history = []
    for t in range(60):
        flicker = float(t % 2)
        coin = float(rng.random() < 0.5)
        g.update(np.array([[1.0, flicker, coin]]), obs)
        history.append(g.entropy[0].copy())
    h = np.array(history[10:])
    stable, alternating, random = h.mean(axis=0)
    assert stable == pytest.approx(g.saturated_entropy_bits)
    assert alternating > 0.85  # stays between p = 0.5 and 0.7
    assert random > stable + 0.2
    # monotone decrease for the stable cell until saturation
    first = np.array(history[:6])[:, 0]
    assert np.all(np.diff(first[:5]) < 0)


def test_observed_cells_have_zero_entropy_and_pinned_belief():
    g = GenerativeEntropy((2, 3))
    obs = np.array([[0, 1, 2], [0, 0, 1]], dtype=np.uint8)
    g.update(np.full((2, 3), 0.9), obs)  # the prediction disagrees with the free cells
    assert np.array_equal(g.entropy == 0, obs != 0)
    assert g.belief[0, 1] == 0.0 and g.belief[0, 2] == 1.0 and g.belief[1, 2] == 0.0
    assert np.all(g.entropy[obs == 0] > 0)
    # an OccupancyGrid is accepted as the observed map
    g.update(np.full((2, 3), 0.9), OccupancyGrid(obs))
    assert np.all(g.entropy[obs != 0] == 0)


def test_k_samples_mean_rule_is_one_observation_of_the_sample_mean():
    samples = np.zeros((4, 1, 2))
    samples[:, 0, 0] = 1.0  # all four samples agree: occupied
    samples[:2, 0, 1] = 1.0  # two of four predict occupied
    mean_rule = GenerativeEntropy((1, 2), SignalConfig(samples="mean"))
    mean_rule.update(samples, _unknown((1, 2)))
    single = GenerativeEntropy((1, 2))
    single.update(samples.mean(axis=0), _unknown((1, 2)))
    assert np.allclose(mean_rule.belief, single.belief)
    # agreeing samples: one hit; split samples: no evidence, entropy stays at 1 bit
    assert np.isclose(mean_rule.belief[0, 0], 0.7)
    assert np.isclose(mean_rule.entropy[0, 1], 1.0)


def test_k_samples_each_rule_counts_every_sample():
    cfg = SignalConfig(samples="each", saturation_logodds=10.0)
    samples = np.zeros((3, 1, 2))
    samples[:, 0, 0] = 1.0
    samples[0, 0, 1] = 1.0  # 1 of 3 occupied
    each = GenerativeEntropy((1, 2), cfg)
    each.update(samples, _unknown((1, 2)))
    seq = GenerativeEntropy((1, 2), cfg)
    for k in range(3):
        seq.update(samples[k], _unknown((1, 2)))
    assert np.allclose(each.belief, seq.belief)  # K samples at once == K sequential steps
    hit = math.log(0.7 / 0.3)
    assert np.isclose(np.log(each.belief[0, 0] / (1 - each.belief[0, 0])), 3 * hit)
    assert np.isclose(np.log(each.belief[0, 1] / (1 - each.belief[0, 1])), -hit)
    # the mean rule moves only one step's worth for the agreeing cell
    mean = GenerativeEntropy((1, 2), SignalConfig(saturation_logodds=10.0))
    mean.update(samples, _unknown((1, 2)))
    assert mean.belief[0, 0] < each.belief[0, 0]


def test_k_equal_one_matches_2d_input():
    rng = np.random.default_rng(3)
    pred = rng.random((5, 6))
    for rule in ("mean", "each"):
        a = GenerativeEntropy((5, 6), SignalConfig(samples=rule))
        b = GenerativeEntropy((5, 6), SignalConfig(samples=rule))
        a.update(pred, _unknown((5, 6)))
        b.update(pred[None], _unknown((5, 6)))
        assert np.array_equal(a.belief, b.belief)


def test_reset_forgets():
    g = GenerativeEntropy((2, 2))
    obs = _unknown((2, 2))
    obs[0, 0] = CellState.OCCUPIED
    g.update(np.ones((2, 2)), obs)
    g.reset()
    assert np.allclose(g.belief, 0.5) and np.allclose(g.entropy, 1.0) and g.n_updates == 0


def test_outputs_are_read_only():
    g = GenerativeEntropy((2, 2))
    with pytest.raises(ValueError):
        g.entropy[0, 0] = 0.3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"p_hit": 1.0}, "p_hit"),
        ({"p_miss": 0.0}, "p_miss"),
        ({"p_hit": 0.4, "p_miss": 0.6}, "greater than p_miss"),
        ({"prior": 0.999, "saturation_logodds": 2.0}, "saturation"),
        ({"saturation_logodds": 0.0}, "saturation_logodds"),
        ({"saturation_logodds": float("inf")}, "finite"),
        ({"samples": "median"}, "allowed: mean, each"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SignalConfig(**kwargs)


def test_update_input_validation():
    g = GenerativeEntropy((2, 2))
    with pytest.raises(ValueError, match="shape"):
        g.update(np.zeros((3, 3)), _unknown((2, 2)))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        g.update(np.full((2, 2), 1.5), _unknown((2, 2)))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        g.update(np.full((2, 2), np.nan), _unknown((2, 2)))
    with pytest.raises(ValueError, match="observed_cells"):
        g.update(np.zeros((2, 2)), _unknown((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        GenerativeEntropy((0, 4))


def test_config_json_round_trip():
    from genexplore.core.config import from_dict, to_dict

    cfg = SignalConfig(p_hit=0.8, samples="each")
    assert from_dict(SignalConfig, to_dict(cfg)) == cfg


# -- the signals registry: signals chosen by name ---------------------------------------
from genexplore.core.errors import InputError  # noqa: E402
from genexplore.uncertainty.signals import (  # noqa: E402
    SIGNAL_NAMES,
    SIGNALS,
    PredictiveEntropy,
    UncertaintySignal,
    available_signals,
    make_signal,
    register_signal,
)
from tests.helpers.registries import scratch_registry  # noqa: E402


class _Halved(PredictiveEntropy):
    """A plug-in signal: half the predictive entropy (importable, for the lazy target below)."""

    name = "halved"

    def _raw(self):
        return 0.5 * super()._raw()


def test_register_signal_refuses_a_taken_name_and_make_signal_builds_a_plugin(monkeypatch):
    from genexplore.mission import MissionConfig

    scratch_registry(monkeypatch, SIGNALS)
    with pytest.raises(InputError, match="signal 'predictive' is already registered; pass replace=True"):
        register_signal("predictive", _Halved)
    assert type(make_signal("predictive", (2, 2))) is PredictiveEntropy
    with pytest.raises(InputError, match="unknown signal 'halved'"):
        SignalConfig(signal="halved")
    register_signal("halved", f"{__name__}:_Halved")  # a lazy target
    assert available_signals() == (*SIGNAL_NAMES, "joint-box", ERROR_HEAD_SIGNAL, "halved")
    s = make_signal("halved", (1, 2))
    assert type(s) is _Halved and s.config.signal == "halved"
    s.update(np.array([[[0.5, 0.1]]]), _unknown((1, 2)))
    assert np.allclose(s.entropy, [[0.5, 0.5 * binary_entropy_bits(np.array(0.1))]])
    cfg = MissionConfig(entropy=SignalConfig(signal="halved"))  # the mission takes it too
    assert type(make_signal(None, (2, 2), cfg.entropy)) is _Halved
    register_signal("predictive", _Halved, replace=True)
    assert type(make_signal("predictive", (2, 2))) is _Halved
    with pytest.raises(InputError, match="callable"):
        register_signal("bad", 3)
    with pytest.raises(InputError, match="non-empty string"):
        register_signal("", _Halved)


def test_installed_signal_plugins_come_through_the_entry_point_group(monkeypatch):
    import importlib.metadata

    from genexplore.uncertainty import signals

    scratch_registry(monkeypatch, SIGNALS, reread_entry_points=True)
    eps = [importlib.metadata.EntryPoint("halved", f"{__name__}:_Halved", signals.ENTRY_POINT_GROUP),
           importlib.metadata.EntryPoint("paper", f"{__name__}:_Halved", signals.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda *, group: [ep for ep in eps if ep.group == group])
    assert SignalConfig(signal="halved").signal == "halved"  # found on first use
    assert available_signals() == (*SIGNAL_NAMES, "joint-box", ERROR_HEAD_SIGNAL, "halved")
    assert type(make_signal("halved", (2, 2))) is _Halved
    assert type(make_signal("paper", (2, 2))) is GenerativeEntropy  # built-in names win


def test_registry_lists_every_signal_and_paper_is_the_default():
    assert available_signals() == ("paper", "predictive", "stream", "samples", "oracle", "joint-box", ERROR_HEAD_SIGNAL)
    assert SignalConfig().signal == "paper"
    assert SIGNALS.get("paper") is GenerativeEntropy
    assert SIGNALS.names() == (*SIGNAL_NAMES, "joint-box", ERROR_HEAD_SIGNAL)
    for name in available_signals():
        s = make_signal(name, (3, 4))
        assert isinstance(s, UncertaintySignal)
        assert s.config.signal == name
        assert s.entropy.shape == (3, 4)
    assert type(make_signal(None, (2, 2), SignalConfig(signal="stream"))).__name__ == "StreamEntropy"
    with pytest.raises(InputError, match="signal"):
        make_signal("nope", (2, 2))
    with pytest.raises(InputError, match="signal"):
        SignalConfig(signal="nope")
    with pytest.raises(InputError, match="stream_tau_steps"):
        SignalConfig(stream_tau_steps=0)
    with pytest.raises(InputError, match="stream_tau_steps"):
        SignalConfig(stream_tau_steps=True)
    with pytest.raises(InputError, match="samples_part"):
        SignalConfig(samples_part="both")


def test_paper_signal_is_generative_entropy_exactly():
    rng = np.random.default_rng(3)
    a = GenerativeEntropy((6, 6))
    b = make_signal("paper", (6, 6), SignalConfig())
    obs = _unknown((6, 6))
    for _ in range(6):
        pred = rng.random((2, 6, 6))
        a.update(pred, obs)
        b.update(pred, obs, truth_cells=obs)
        assert np.array_equal(a.entropy, b.entropy)


def test_predictive_is_entropy_of_the_latest_mean():
    s = make_signal("predictive", (1, 3))
    obs = _unknown((1, 3))
    s.update(np.array([[0.9, 0.9, 0.9]]), obs)
    s.update(np.array([[[0.5, 0.2, 1.0]], [[0.5, 0.4, 0.0]]]), obs)
    assert np.allclose(s.entropy, binary_entropy_bits(np.array([[0.5, 0.3, 0.5]])))
    obs[0, 0] = CellState.FREE
    s.update(np.full((1, 3), 0.5), obs)
    assert s.entropy[0, 0] == 0.0 and np.isclose(s.entropy[0, 1], 1.0)


def test_stream_constant_probability_stays_at_its_entropy():
    s = make_signal("stream", (2, 2), SignalConfig(stream_tau_steps=4.0))
    obs = _unknown((2, 2))
    for _ in range(50):
        s.update(np.full((2, 2), 0.3), obs)
    assert np.allclose(s.entropy, binary_entropy_bits(np.array(0.3)))
    # the paper belief sinks the same stream to (near) its floor instead
    g = GenerativeEntropy((2, 2))
    for _ in range(50):
        g.update(np.full((2, 2), 0.3), obs)
    assert g.entropy.max() < 0.5 * binary_entropy_bits(np.array(0.3))


def test_stream_flipping_prediction_stays_uncertain_and_tau_sets_the_memory():
    obs = _unknown((1, 2))
    s = make_signal("stream", (1, 2), SignalConfig(stream_tau_steps=4.0))
    for t in range(40):
        s.update(np.array([[float(t % 2), 0.0]]), obs)  # cell 0 flips, cell 1 is surely free
    assert s.entropy[0, 0] > 0.95 and s.entropy[0, 1] == 0.0
    # weighted mean with weights exp(-age / tau): after ones then one zero, m = 1 - a
    for tau in (1.0, 4.0, 16.0):
        s = make_signal("stream", (1, 1), SignalConfig(stream_tau_steps=tau))
        for _ in range(200):
            s.update(np.ones((1, 1)), _unknown((1, 1)))
        s.update(np.zeros((1, 1)), _unknown((1, 1)))
        a = 1 - math.exp(-1 / tau)
        assert np.isclose(s.probability[0, 0], 1 - a)
        assert np.isclose(s.entropy[0, 0], binary_entropy_bits(np.array(1 - a)))


def test_samples_splits_total_into_aleatoric_and_epistemic():
    s = make_signal("samples", (1, 3))
    obs = _unknown((1, 3))
    # cell 0: samples disagree completely (0 and 1): all epistemic
    # cell 1: both samples say 0.5: all aleatoric; cell 2: 0.2 and 0.6
    pred = np.array([[[0.0, 0.5, 0.2]], [[1.0, 0.5, 0.6]]])
    s.update(pred, obs)
    h = binary_entropy_bits
    assert np.allclose(s.total, [[1.0, 1.0, h(np.array(0.4))]])
    assert np.allclose(s.aleatoric, [[0.0, 1.0, (h(np.array(0.2)) + h(np.array(0.6))) / 2]])
    assert np.allclose(s.epistemic, s.total - s.aleatoric)
    assert np.array_equal(s.entropy, s.total)
    e = make_signal("samples", (1, 3), SignalConfig(samples_part="epistemic"))
    e.update(pred, obs)
    assert np.array_equal(e.entropy, s.epistemic)
    one = make_signal("samples", (1, 3))
    one.update(pred[:1], obs)
    assert np.all(one.epistemic == 0.0)
    obs[0, 2] = CellState.OCCUPIED
    s.update(pred, obs)
    assert s.total[0, 2] == s.aleatoric[0, 2] == s.epistemic[0, 2] == 0.0


def test_oracle_is_the_error_of_the_latest_prediction():
    truth = np.array([[CellState.OCCUPIED, CellState.FREE, CellState.FREE, CellState.UNKNOWN]],
                     np.uint8)
    obs = _unknown((1, 4))
    pred = np.array([[0.4, 0.7, 0.1, 0.5]])
    s = make_signal("oracle", (1, 4))
    with pytest.raises(InputError, match="truth_cells"):
        s.update(pred, obs)
    s.update(pred, obs, truth_cells=truth)
    assert np.array_equal(s.entropy, [[1.0, 1.0, 0.0, 1.0]])  # p >= 0.5 counts as occupied
    a = make_signal("oracle", (1, 4), SignalConfig(oracle_error="abs"))
    a.update(pred, obs, truth_cells=truth)
    assert np.allclose(a.entropy, [[0.6, 0.7, 0.1, 0.5]])


def test_signals_are_zero_on_observed_cells_read_only_and_reset():
    rng = np.random.default_rng(0)
    obs = _unknown((5, 5))
    obs[:2] = CellState.FREE
    truth = np.full((5, 5), CellState.FREE, np.uint8)
    for name in available_signals():
        s = make_signal(name, (5, 5))
        s.update(rng.random((3, 5, 5)), obs, truth_cells=truth)
        assert np.all(s.entropy[:2] == 0.0)
        assert s.n_updates == 1
        with pytest.raises(ValueError):
            s.entropy[3, 3] = 1.0
        s.reset()
        assert s.n_updates == 0
        with pytest.raises(InputError):
            s.update(np.full((5, 5), 1.5), obs, truth_cells=truth)
