import math

import numpy as np
import pytest

from genexplore.allocation.rewards import (
    REWARDS,
    ConstantReward,
    UncertaintyBoxReward,
    VisibleEntropyReward,
    make_reward,
)
from genexplore.world.grid import CellState, OccupancyGrid
from tests.helpers.registries import scratch_registry

RES = 0.5


def _grid(cells, origin=(0.0, 0.0)):
    return OccupancyGrid(cells, resolution_m=RES, origin_m=origin)


def test_registry_and_unknown_names():
    assert set(REWARDS) == {"constant", "visible", "generative", "generative-joint"}
    assert isinstance(make_reward("constant"), ConstantReward)
    assert make_reward("visible", range_m=5.0).range_m == 5.0
    assert make_reward("generative", box_m=4.0).box_m == 4.0
    with pytest.raises(ValueError, match="allowed: constant, visible, generative"):
        make_reward("mutual")
    with pytest.raises(ValueError, match="allowed: box_m"):
        make_reward("generative", size=3)
    assert make_reward("generative").needs_entropy and not make_reward("visible").needs_entropy


def test_constant_reward():
    obs = _grid(np.zeros((10, 10), np.uint8))
    r = make_reward("constant")(obs, None, np.array([[1.0, 1.0], [2.0, 3.0]]))
    assert np.array_equal(r, [1.0, 1.0])
    assert r.dtype == np.float64
    assert make_reward("constant")(obs, None, np.zeros((0, 2))).shape == (0,)


def test_generative_box_sums_known_answer():
    obs = _grid(np.zeros((20, 20), np.uint8), origin=(10.0, 0.0))
    ent = np.zeros((20, 20))
    ent[10, 10] = 1.0
    ent[10, 13] = 0.5
    ent[2, 2] = 0.25
    reward = UncertaintyBoxReward(box_m=2.0)  # half-width 2 cells, 5 x 5 box
    xy = np.array(
        [
            [10.0 + 10.5 * RES, 10.5 * RES],  # centred on (10, 10): sees (10,10) and not (10,13)
            [10.0 + 12.5 * RES, 10.5 * RES],  # centred on (10, 12): sees both
            [10.0 + 0.5 * RES, 0.5 * RES],  # corner cell (0, 0): box clipped, sees (2, 2)
            [10.0 + 19.5 * RES, 19.5 * RES],  # far corner: nothing
        ]
    )
    r = reward(obs, ent, xy)
    assert np.allclose(r * 25, [1.0, 1.5, 0.25, 0.0])
    # brute force over random entropy fields agrees with the integral image
    rng = np.random.default_rng(0)
    ent = rng.random((20, 20))
    cells_rc = rng.integers(0, 20, size=(30, 2))
    xy = np.column_stack([10.0 + (cells_rc[:, 1] + 0.5) * RES, (cells_rc[:, 0] + 0.5) * RES])
    got = reward(obs, ent, xy)
    padded = np.pad(ent, 2)
    want = [padded[r:r + 5, c:c + 5].sum() / 25 for r, c in cells_rc]
    assert np.allclose(got, want)
    assert np.all((got >= 0) & (got <= 1))


def test_generative_needs_entropy_of_matching_shape():
    obs = _grid(np.zeros((8, 8), np.uint8))
    reward = make_reward("generative")
    with pytest.raises(ValueError, match="entropy=None"):
        reward(obs, None, np.array([[1.0, 1.0]]))
    with pytest.raises(ValueError, match="shape"):
        reward(obs, np.zeros((4, 4)), np.array([[1.0, 1.0]]))
    with pytest.raises(ValueError, match=r"\[N, 2\]"):
        reward(obs, np.zeros((8, 8)), np.array([1.0, 2.0, 3.0]))


def test_visible_reward_counts_unknown_in_line_of_sight():
    n = 41
    cells = np.full((n, n), CellState.FREE, dtype=np.uint8)
    cells[:, 30:] = CellState.UNKNOWN  # unknown block on the right
    obs = _grid(cells)
    reward = VisibleEntropyReward(range_m=5.0, n_rays=720)  # 10 cells
    near = np.array([[(25 + 0.5) * RES, (20 + 0.5) * RES]])  # 5 cells from the unknown block
    far = np.array([[(5 + 0.5) * RES, (20 + 0.5) * RES]])  # 25 cells away: sees none
    in_unknown = np.array([[(35 + 0.5) * RES, (20 + 0.5) * RES]])
    r_near, r_far, r_in = (reward(obs, None, p)[0] for p in (near, far, in_unknown))
    assert r_far == 0.0
    assert 0.0 < r_near < r_in <= 1.0 + 1e-9
    # the disc segment beyond a chord at distance 4.5 of radius 10: about 22 % of the disc
    segment = (math.acos(0.45) * 100 - 4.5 * math.sqrt(100 - 4.5**2)) / (math.pi * 100)
    assert r_near == pytest.approx(segment, abs=0.05)
    # an occupied wall between the task and the unknown block hides it
    walled = cells.copy()
    walled[:, 28] = CellState.OCCUPIED
    assert reward(_grid(walled), None, near)[0] == 0.0


def test_visible_reward_empty_and_frame():
    cells = np.zeros((20, 20), np.uint8)
    reward = make_reward("visible", range_m=2.0)
    assert reward(_grid(cells), None, np.zeros((0, 2))).shape == (0,)
    # all unknown, far from the edge: the whole sensor disc is unknown
    centre = np.array([[-5.0 + 10.5 * RES, 3.0 + 10.5 * RES]])
    r = reward(_grid(cells, origin=(-5.0, 3.0)), None, centre)
    assert r[0] == pytest.approx(1.0)
    # half the map known free: about half the footprint remains
    cells[:, :11] = CellState.FREE
    half = reward(_grid(cells, origin=(-5.0, 3.0)), None, centre)[0]
    assert 0.35 < half < 0.5
    with pytest.raises(ValueError, match="OccupancyGrid"):
        reward(cells, None, np.array([[1.0, 1.0]]))
    with pytest.raises(ValueError, match="n_rays"):
        VisibleEntropyReward(n_rays=0)


# -- fallback: a visible-entropy floor where the signal is zero ---------------------------------


def _two_rooms():
    """A map with a known-free room that still sees an unknown region and a closed room that
    sees nothing unknown; tasks in each, plus one inside the unknown region."""
    cells = np.full((40, 60), CellState.FREE, dtype=np.uint8)
    cells[:, 40:] = CellState.UNKNOWN  # unknown space on the east
    cells[:, 20] = CellState.OCCUPIED  # a wall closing the west room off
    xy = np.array([
        [(30 + 0.5) * RES, (20 + 0.5) * RES],  # east room, 10 cells from the unknown space
        [(5 + 0.5) * RES, (20 + 0.5) * RES],  # west room, behind the wall: sees no unknown cell
        [(50 + 0.5) * RES, (20 + 0.5) * RES],  # inside the unknown space
    ])
    return _grid(cells), xy


def test_fallback_gives_positive_rewards_where_unknown_cells_are_visible():
    obs, xy = _two_rooms()
    zero = np.zeros(obs.shape)  # a signal that is zero everywhere
    bare = UncertaintyBoxReward()(obs, zero, xy)
    assert np.array_equal(bare, [0.0, 0.0, 0.0])  # ACBBA would bid on nothing
    reward = make_reward("generative", fallback_weight=1e-3, range_m=10.0, n_rays=360)
    r = reward(obs, zero, xy)
    visible = VisibleEntropyReward(range_m=10.0, n_rays=360)(obs, None, xy)
    assert r[0] > 0 and r[2] > r[0] and r[1] == 0.0  # the west room has nothing left
    assert np.allclose(r, 1e-3 * visible / (1 + 1e-3))
    # a real signal still dominates: the fallback moves no reward by more than the weight
    ent = np.zeros(obs.shape)
    ent[:, 40:] = 0.5
    with_signal = reward(obs, ent, xy)
    signal = UncertaintyBoxReward()(obs, ent, xy)
    assert np.all(np.abs(with_signal - signal) <= 1e-3 + 1e-12)
    assert np.all((with_signal >= 0) & (with_signal <= 1))
    assert np.argmax(with_signal) == np.argmax(signal) == 2


def test_fallback_off_by_default_and_validated():
    obs, xy = _two_rooms()
    rng = np.random.default_rng(1)
    ent = rng.random(obs.shape)
    assert np.array_equal(UncertaintyBoxReward(fallback_weight=0.0)(obs, ent, xy),
                          UncertaintyBoxReward()(obs, ent, xy))
    for bad in (-1e-3, 2.0, float("nan"), True):
        with pytest.raises(ValueError, match="fallback_weight"):
            UncertaintyBoxReward(fallback_weight=bad)
    with pytest.raises(ValueError, match="n_rays"):
        UncertaintyBoxReward(n_rays=0)
    assert UncertaintyBoxReward(fallback_weight=np.float32(1e-3)).fallback_weight > 0  # numpy ok


# -- registry: rewards by name --------------------------------------------------------------------


def test_register_reward_and_options(monkeypatch):
    from genexplore.allocation import rewards

    scratch_registry(monkeypatch, rewards.REWARDS)

    class Half:
        needs_entropy = False

        def __init__(self, scale=0.5):
            self.scale = scale

        def __call__(self, observed, entropy, task_positions_m):
            return np.full(len(task_positions_m), self.scale)

    rewards.register_reward("half", Half)
    assert rewards.available_rewards()[-1] == "half"
    assert make_reward("half", scale=0.25).scale == 0.25
    # offered options go only to rewards that take them
    offer = {"range_m": 4.0, "n_rays": 90}
    assert make_reward("half", offer=offer).scale == 0.5
    vis = make_reward("visible", offer=offer)
    assert (vis.range_m, vis.n_rays) == (4.0, 90)
    assert make_reward("visible", offer=offer, range_m=6.0).range_m == 6.0
    gen = make_reward("generative", offer=offer)
    assert (gen.range_m, gen.fallback_weight) == (4.0, 0.0)
    assert rewards.reward_options("constant") == ()
    with pytest.raises(ValueError, match="already registered"):
        rewards.register_reward("half", lambda **kw: Half(**kw))
    rewards.register_reward("half", Half)  # the same factory again is fine
    for bad in ("", "a,b", "two words", "-x", 3):
        with pytest.raises(ValueError, match="reward name"):
            rewards.register_reward(bad, Half)
    with pytest.raises(ValueError, match="callable"):
        rewards.register_reward("nope", 3)
    # a factory taking **kwargs receives every offered option
    rewards.register_reward("anything", lambda **kw: kw)
    assert rewards.reward_options("anything") is None
    assert make_reward("anything", offer={"a": 1}, b=2) == {"a": 1, "b": 2}


class _Doubled(ConstantReward):
    """A plug-in reward: every task is worth 2 (importable, for the lazy target below)."""

    def __call__(self, observed, entropy, task_positions_m):
        return 2.0 * super().__call__(observed, entropy, task_positions_m)


def test_a_taken_reward_name_is_refused_unless_replaced_and_a_plugin_runs_a_mission(monkeypatch):
    from genexplore.allocation import rewards
    from genexplore.mission import MissionConfig, apply_setting

    scratch_registry(monkeypatch, rewards.REWARDS)
    with pytest.raises(ValueError, match="reward 'constant' is already registered; pass replace=True"):
        rewards.register_reward("constant", _Doubled)
    assert isinstance(make_reward("constant"), ConstantReward) and not isinstance(make_reward("constant"), _Doubled)
    rewards.register_reward("constant", _Doubled, replace=True)
    assert isinstance(make_reward("constant"), _Doubled)
    assert rewards.available_rewards() == ("constant", "visible", "generative", "generative-joint")  # in place
    # a new name, as a lazy "module:attr" target, works through the mission config and a setting
    rewards.register_reward("doubled", f"{__name__}:_Doubled")
    assert MissionConfig(reward="doubled").reward == "doubled"
    assert apply_setting(MissionConfig(), "doubled").reward == "doubled"
    grid = _grid(np.zeros((4, 4), np.uint8))
    assert make_reward("doubled")(grid, None, [[0.5, 0.5], [1.0, 1.0]]).tolist() == [2.0, 2.0]
    with pytest.raises(ValueError,
                       match="unknown reward 'zz'; allowed: constant, visible, generative, generative-joint, doubled"):
        MissionConfig(reward="zz")


def test_installed_reward_plugins_come_through_the_entry_point_group(monkeypatch):
    import importlib.metadata

    from genexplore.allocation import rewards
    from genexplore.mission import MissionConfig

    scratch_registry(monkeypatch, rewards.REWARDS, reread_entry_points=True)
    eps = [importlib.metadata.EntryPoint("doubled", f"{__name__}:_Doubled", rewards.ENTRY_POINT_GROUP),
           importlib.metadata.EntryPoint("visible", f"{__name__}:_Doubled", rewards.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda *, group: [ep for ep in eps if ep.group == group])
    assert rewards.available_rewards() == ("constant", "visible", "generative", "generative-joint", "doubled")
    assert MissionConfig(reward="doubled").reward == "doubled"
    assert isinstance(make_reward("doubled"), _Doubled)
    assert isinstance(make_reward("visible"), VisibleEntropyReward)  # built-in names win


def test_registered_reward_accepted_by_cli_and_drawn_by_figures(monkeypatch, tmp_path):
    import types

    import pandas as pd

    from genexplore.allocation import rewards
    from genexplore.cli.experiment_cmd import parse_rewards
    from genexplore.experiment import figures as figs
    from genexplore.world import viz

    scratch_registry(monkeypatch, rewards.REWARDS)
    with pytest.raises(ValueError, match="--rewards"):
        parse_rewards("visible,tworeward")
    rewards.register_reward("tworeward", ConstantReward)
    rewards.register_reward("threereward", ConstantReward)
    assert parse_rewards("visible, tworeward,threereward") == ("visible", "tworeward", "threereward")

    def log(scale):
        t = np.arange(0.0, 50.0, 2.5)
        frac = np.minimum(1.0, scale * t / 50.0)
        return types.SimpleNamespace(series=pd.DataFrame(
            {"time_s": t, "explored": frac, "pred_acc_observable": 0.9 + 0.1 * frac, "pred_acc_all": 0.9 + 0.1 * frac}))

    drawn = {}

    def capture(fig, path, **kw):  # read what was drawn before the figure is closed
        top = fig.axes[0]
        drawn["lines"] = {line.get_label(): line.get_color() for line in top.get_lines()}
        drawn["bands"] = [tuple(b.get_facecolor()[0]) for b in top.collections]
        return viz_save(fig, path, **kw)

    viz_save = viz.save_figure
    monkeypatch.setattr(viz, "save_figure", capture)
    logs = {"visible": [log(1.0)], "tworeward": [log(1.2), log(1.1)], "threereward": [log(0.8)]}
    path = figs.results_figure(logs, tmp_path / "results.png")
    assert path.exists()
    lines = drawn["lines"]
    assert "tworeward (n=2)" in lines and "threereward (n=1)" in lines
    assert lines["Visible Entropy (n=1)"] == "tab:blue"
    colours = [lines["tworeward (n=2)"], lines["threereward (n=1)"], "tab:blue"]
    assert len(set(colours)) == 3  # new rewards get their own colours, not a fixed one
    from matplotlib.colors import to_rgba

    assert to_rgba(lines["tworeward (n=2)"], 0.25) in drawn["bands"]  # the band has its line's colour
    assert figs.reward_colours(["a", "generative", "b"]) == {"generative": "tab:red", "a": "tab:green",
                                                            "b": "tab:orange"}


def test_visible_counts_kept_between_calls_equal_a_fresh_count():
    """The cached counts (kept where the map near a task did not change) equal the counts a
    fresh reward casts from every task, over a map revealed scan by scan."""
    from genexplore.robot.lidar import Lidar, LidarConfig
    from genexplore.world.town import TownConfig, generate_town

    rng = np.random.default_rng(3)
    truth = generate_town(TownConfig(), rng).grid.cells
    lidar = Lidar(LidarConfig(range_m=10.0, n_rays=180), resolution_m=0.5)
    observed = np.zeros_like(truth)
    tasks = np.column_stack([rng.uniform(0, 100, 60), rng.uniform(0, 100, 60)])
    kept = VisibleEntropyReward(range_m=10.0, n_rays=180)
    for step in range(6):
        x, y = 10.0 + 15.0 * step, 10.0 + 14.0 * step
        lidar.scan(truth, x, y, observed)
        grid = OccupancyGrid(observed, 0.5)
        some = tasks[step % 3:: 1 + step % 2]  # tasks come and go between calls
        fresh = VisibleEntropyReward(range_m=10.0, n_rays=180)(grid, None, some)
        assert np.array_equal(kept(grid, None, some), fresh)
    weighted = make_reward("generative", fallback_weight=1e-3)
    ent = rng.random(truth.shape)
    first = weighted(OccupancyGrid(observed, 0.5), ent, tasks)
    observed[:40, :40] = CellState.FREE  # a change near some tasks only
    again = weighted(OccupancyGrid(observed, 0.5), ent, tasks)
    fresh = make_reward("generative", fallback_weight=1e-3)(OccupancyGrid(observed, 0.5), ent, tasks)
    assert np.array_equal(again, fresh)
    assert not np.array_equal(first, again)


def test_near_any_direct_and_summed_area_paths_agree():
    """Which points have a changed cell within k cells: the direct comparison (few changes) and
    the summed-area table (many) give the same answer, points off the map included."""
    from genexplore.allocation.rewards import _near_any

    rng = np.random.default_rng(5)
    for density in (0.0005, 0.01, 0.5):
        changed = rng.random((120, 90)) < density
        changed[rng.integers(120), rng.integers(90)] = True
        ch_r, ch_c = np.nonzero(changed)
        r = rng.integers(-30, 150, size=400)
        c = rng.integers(-30, 120, size=400)
        for k in (0, 3, 22):
            got = _near_any(r, c, ch_r, ch_c, k, changed)
            ref = np.array([bool(np.any((np.abs(ch_r - ri) <= k) & (np.abs(ch_c - ci) <= k)))
                            for ri, ci in zip(r, c)])
            assert np.array_equal(got, ref)
            if k > 0 and density < 0.5:  # not all one answer
                assert 0 < got.sum() < len(r)
