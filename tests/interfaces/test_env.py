"""The exploration environment: PettingZoo's and Gymnasium's own checkers, determinism, motion
that never enters an obstacle, the observation's layout and the named rewards."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from genexplore.core.errors import InputError  # noqa: E402
from genexplore.interfaces.env import ENV_ID, ENV_REWARDS, EnvConfig, ExploreEnv, ExploreParallelEnv, make_config  # noqa: E402
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid  # noqa: E402
from genexplore.world.town import TownConfig  # noqa: E402

SMALL_TOWN = TownConfig(size_m=(30.0, 30.0), n_buildings=(1, 3), open_field_prob=0.0)


def blocks_grid(n: int = 40, seed: int = 0) -> OccupancyGrid:
    """A free square with a few random 3 x 3 blocks away from the border (edge cells free)."""
    rng = np.random.default_rng(seed)
    cells = np.full((n, n), FREE, dtype=np.uint8)
    for _ in range(n // 4):
        r, c = rng.integers(3, n - 6, size=2)
        cells[r:r + 3, c:c + 3] = OCCUPIED
    return OccupancyGrid(cells, 0.5, (0.0, 0.0))


def small_env(**kw) -> ExploreParallelEnv:
    kw.setdefault("crop_cells", 16)
    kw.setdefault("max_steps", 12)
    grid = kw.pop("grid", blocks_grid())
    return ExploreParallelEnv(grid, **kw)


def random_actions(env: ExploreParallelEnv) -> dict:
    return {a: env.action_space(a).sample() for a in env.agents}


def test_parallel_api():
    parallel_api_test(small_env(), num_cycles=15)


def test_parallel_seed_on_generated_towns():
    parallel_seed_test(lambda: ExploreParallelEnv(town=SMALL_TOWN, crop_cells=16, max_steps=6), num_cycles=6)


def test_gymnasium_wrapper_passes_check_env():
    env = ExploreEnv(blocks_grid(), crop_cells=16, max_steps=6, render_mode="rgb_array")
    check_env(env, skip_render_check=True)
    # made through the registry (a spec), so the checker also tries the render modes
    made = gymnasium.make(ENV_ID, grid=blocks_grid(), crop_cells=16, max_steps=6, render_mode="rgb_array")
    check_env(made.unwrapped)
    assert env.observation_space["map"].shape == (4, 16, 16)


def test_gymnasium_make_finds_the_env():
    env = gymnasium.make(ENV_ID, grid=blocks_grid(), crop_cells=16, max_steps=3)
    assert isinstance(env.unwrapped, ExploreEnv)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    env.close()
    # gymnasium's "module:id" form imports the module that registers the id
    env = gymnasium.make("genexplore.interfaces.env:" + ENV_ID, grid=blocks_grid(), n_robots=2, max_steps=3)
    assert env.unwrapped.par.possible_agents == ["robot_0", "robot_1"]


def test_no_arguments_builds_a_town_env_with_the_documented_spaces():
    env = ExploreParallelEnv(predict=False)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert env.observation_space("robot_0")["map"].shape == (4, 64, 64)
    assert env.action_space("robot_1").shape == (2,)
    obs, infos = env.reset(seed=0)
    assert env.team_map.shape == (200, 200)
    assert 0.0 < infos["robot_0"]["explored"] < 1.0
    assert env.observation_space("robot_2").contains(obs["robot_2"])


def _rollout(env: ExploreParallelEnv, seed: int, n: int) -> list:
    env.reset(seed=seed)
    for i, a in enumerate(env.possible_agents):
        env.action_space(a).seed(seed + i)
    out = [env.positions().copy()]
    for _ in range(n):
        if not env.agents:
            break
        obs, rew, *_ = env.step(random_actions(env))
        out.append((env.positions().copy(), rew, obs["robot_0"]["map"].copy()))
    return out


def _same(a, b) -> bool:
    if isinstance(a, tuple):
        return all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a == b
    return np.array_equal(a, b)


def test_reset_with_a_seed_is_deterministic_and_seeds_differ():
    env1 = ExploreParallelEnv(town=SMALL_TOWN, crop_cells=16, max_steps=5)
    env2 = ExploreParallelEnv(town=SMALL_TOWN, crop_cells=16, max_steps=5)
    a, b = _rollout(env1, 3, 5), _rollout(env2, 3, 5)
    assert len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    again = _rollout(env1, 3, 5)  # the same env, reset with the same seed
    assert all(_same(x, y) for x, y in zip(a, again))
    other = _rollout(env1, 4, 1)
    assert not np.array_equal(other[0], a[0]) or not np.array_equal(env1.truth, env2.truth)


def test_robots_never_enter_occupied_cells():
    from genexplore.robot.planner import segment_hits

    grid = blocks_grid(48, seed=5)
    env = ExploreParallelEnv(grid, crop_cells=16, max_steps=40, predict=False, speed_mps=3.0)
    env.reset(seed=0)
    for a in env.possible_agents:
        env.action_space(a).seed(7)
    trail = [env.positions().copy()]
    sense = env.sim.sense

    def recording_sense():  # called after every motion step of dt_s
        trail.append(env.positions().copy())
        return sense()

    env.sim.sense = recording_sense
    while env.agents:
        env.step(random_actions(env))
    trail = np.stack(trail)
    assert len(trail) == 1 + 40 * 5
    rows, cols = grid.world_to_cell(trail[..., 0], trail[..., 1])
    assert np.all(grid.cells[rows.astype(int), cols.astype(int)] != OCCUPIED)
    occupied = grid.cells == OCCUPIED
    for p, q in zip(trail[:-1].reshape(-1, 2), trail[1:].reshape(-1, 2)):
        # a motion step may turn at a waypoint, but its chord stays clear: the planner keeps
        # robot_radius_m (0.5 m) from every known obstacle and the truth check refuses the rest
        if not segment_hits(occupied, p[0], p[1], q[0], q[1], 0.0, 0.0, 0.5, -1, -1, True):
            continue
        pytest.fail(f"a motion step {p} -> {q} crosses an occupied cell")
    assert np.abs(np.diff(trail, axis=0)).sum() > 10.0  # the robots did move


def test_action_drives_toward_the_waypoint_at_speed():
    cells = np.full((40, 40), FREE, dtype=np.uint8)
    env = ExploreParallelEnv(OccupancyGrid(cells, 0.5), n_robots=1, crop_cells=16, max_steps=5, predict=False)
    env.reset(seed=0)
    start = env.positions()[0].copy()
    # east by one crop half-width (4 m), or west when the start is at the east edge
    sign = 1.0 if start[0] < 10.0 else -1.0
    env.step({"robot_0": np.array([sign, 0.0], dtype=np.float32)})
    moved = env.positions()[0] - start
    assert moved[0] * sign == pytest.approx(2.5, abs=1e-6)  # 1 m/s for 2.5 s
    assert moved[1] == pytest.approx(0.0, abs=1e-9)
    env.step({"robot_0": np.array([sign, 0.0], dtype=np.float32)})
    assert (env.positions()[0] - start)[0] * sign == pytest.approx(5.0, abs=1e-6)


def test_observation_layout():
    cells = np.full((40, 40), FREE, dtype=np.uint8)
    env = ExploreParallelEnv(OccupancyGrid(cells, 0.5), n_robots=2, crop_cells=16, max_steps=3,
                             start="together", start_spacing_m=1.0, predict=False)
    obs, _ = env.reset(seed=2)
    o = obs["robot_0"]
    pos = env.positions()
    assert o["map"][0, 8, 8] == 0.0  # the robot's own cell is known free
    assert np.allclose(o["position"], pos[0] / 20.0, atol=1e-6)
    # the teammate is marked where it stands relative to the robot
    r0, c0 = (pos[0] // 0.5).astype(int)[::-1]
    r1, c1 = (pos[1] // 0.5).astype(int)[::-1]
    marks = np.argwhere(o["map"][3] == 1.0)
    assert marks.tolist() == [[r1 - r0 + 8, c1 - c0 + 8]]
    # a start on the map's edge sees the outside as occupied and certain
    edge_rows = [r for r in (r0,) if r < 8] + [r for r in (r0,) if r > 31]
    edge_cols = [c for c in (c0,) if c < 8] + [c for c in (c0,) if c > 31]
    assert edge_rows or edge_cols
    outside = np.zeros((16, 16), dtype=bool)
    rr, cc = np.mgrid[0:16, 0:16]
    outside |= (rr + r0 - 8 < 0) | (rr + r0 - 8 >= 40) | (cc + c0 - 8 < 0) | (cc + c0 - 8 >= 40)
    assert outside.any() and np.all(o["map"][0][outside] == 1.0) and np.all(o["map"][2][outside] == 0.0)
    # without prediction the predicted channel is the observed map and the uncertainty its unknown cells
    assert np.array_equal(o["map"][1], o["map"][0])
    assert np.array_equal(o["map"][2] == 1.0, o["map"][0] == 0.5)


def test_prediction_channels_hold_the_predictor_output():
    env = small_env(n_robots=1)
    obs, infos = env.reset(seed=0)
    m = obs["robot_0"]["map"]
    assert np.all((m[1] >= 0) & (m[1] <= 1)) and np.all((m[2] >= 0) & (m[2] <= 1))
    assert 0.0 <= infos["robot_0"]["accuracy"] <= 1.0
    assert env.sim.prediction is not None and env.sim.prediction.shape == (40, 40)


@pytest.mark.parametrize("reward", ENV_REWARDS)
def test_reward_names(reward):
    env = small_env(reward=reward, predict=(reward != "entropy_reduction"))
    _, infos = env.reset(seed=1)
    start_explored = infos["robot_0"]["explored"]
    unknown0 = int(np.count_nonzero(env.team_map == 0))
    acc0 = infos["robot_0"].get("accuracy")
    total = 0.0
    for a in env.possible_agents:
        env.action_space(a).seed(3)
    while env.agents:
        _, rew, _, _, infos = env.step(random_actions(env))
        assert len(set(rew.values())) == 1  # the team's reward, the same for every robot
        total += next(iter(rew.values()))
    if reward == "new_cells":
        assert total == pytest.approx(infos["robot_0"]["explored"] - start_explored)
        assert total > 0
    elif reward == "accuracy_gain":
        assert total == pytest.approx(infos["robot_0"]["accuracy"] - acc0)
    else:
        unknown = int(np.count_nonzero(env.team_map == 0))
        assert total == pytest.approx((unknown0 - unknown) / env.team_map.size)
        assert total > 0


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="reward"):
        EnvConfig(reward="cells")
    with pytest.raises(InputError, match="crop_cells"):
        make_config(crop_cells=15)
    with pytest.raises(InputError, match="unknown environment option"):
        ExploreParallelEnv(blocks_grid(), speed=2.0)
    with pytest.raises(InputError, match="predictor"):
        ExploreParallelEnv(blocks_grid(), predictor="no-such-predictor")
    env = small_env(predict=False)
    env.reset(seed=0)
    with pytest.raises(InputError, match="robot_0"):
        env.step({"robot_0": np.array([np.nan, 0.0])})


def test_episode_ends_by_coverage_or_truncation():
    env = small_env(max_steps=4, predict=False)
    env.reset(seed=0)
    n = 0
    while env.agents:
        _, _, term, trunc, _ = env.step(random_actions(env))
        n += 1
    assert n <= 4
    assert all(term.values()) or all(trunc.values())
    with pytest.raises(InputError, match="reset"):
        env.step({})


def test_render_rgb_array():
    env = small_env(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (40, 40, 3) and img.dtype == np.uint8
    assert (img == [255, 0, 0]).all(axis=-1).any()  # the robots are drawn


@pytest.mark.slow
def test_learned_predictor_drives_the_prediction_channels():
    """The shipped default checkpoint (LaMa) through the env: same seed, same observations."""
    env = ExploreParallelEnv(blocks_grid(64), predictor="default", crop_cells=16, max_steps=3)
    assert env.config.mission.predictor == "default"
    a = _rollout(env, 0, 2)
    b = _rollout(env, 0, 2)
    assert all(_same(x, y) for x, y in zip(a, b))
    pred = env.sim.prediction
    assert pred.shape == (64, 64) and np.all((pred >= 0) & (pred <= 1))
    assert env.uncertainty is not None and float(env.uncertainty.max()) <= 1.0 + 1e-6


@pytest.mark.slow
def test_example_runs_both_policies():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, str(root / "examples" / "explore_env.py"), "--predictor", "prior", "--max-steps", "4",
         "--target", "0.9999"],
        capture_output=True, text=True, check=True, timeout=600,
        env={**__import__("os").environ, "PYTHONPATH": str(root / "src")})
    lines = out.stdout.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == ["random", "acbba"]
    # four steps of each policy ran (the target is out of reach in 10 s)
    assert all("predicted accuracy: not within 10 s" in ln for ln in lines)


def test_episode_streams_are_the_trials():
    """reset(seed=s) on a map starts where run_trial(map, config, default_rng(s)) starts, and the
    predictor draws from the trial's predictor stream (genexplore.mission.world.mission_streams)."""
    from genexplore.mission.trial import choose_starts
    from genexplore.mission.world import mission_streams

    env = small_env()
    env.reset(seed=11)
    streams = mission_streams(np.random.default_rng(11))
    assert np.array_equal(env.positions(), choose_starts(blocks_grid(), env.config.mission, streams.starts))
    assert env.sim.rng_pred.bit_generator.seed_seq.spawn_key == streams.predictor.bit_generator.seed_seq.spawn_key
    assert env.sim.motion is env.sim.scene.motion and env.sim.scene.robots is env.sim.robots


# -- bad input: one InputError line, at construction or at the step -------------------------
@pytest.mark.parametrize("actions, match", [
    (None, "actions must be a dict"),
    ([[0.1, 0.2]], "actions must be a dict"),
    ({"robot_0": "up"}, "action for robot_0 must be 2 finite real numbers"),
    ({"robot_0": object()}, "action for robot_0"),
    ({"robot_0": np.array([1 + 2j, 0.0])}, "action for robot_0"),
    ({"robot_0": [0.1]}, "action for robot_0"),
    ({"robot_0": [np.nan, 0.0]}, "action for robot_0"),
    ({"robot_9": [0.1, 0.2]}, "unknown agent"),
])
def test_bad_actions_are_one_input_error(actions, match):
    from genexplore.core.errors import InputError

    env = ExploreParallelEnv(predict=False, max_steps=3)
    env.reset(seed=0)
    with pytest.raises(InputError, match=match):
        env.step(actions)


def test_a_predictor_that_is_no_predictor_is_refused_at_construction():
    from genexplore.core.errors import InputError

    with pytest.raises(InputError, match="predictor must be a predictor name"):
        ExploreParallelEnv(predictor=123)


def test_a_walled_floor_plan_resets_in_its_largest_free_region():
    from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid

    cells = np.full((60, 80), OCCUPIED, np.uint8)
    cells[2:-2, 2:-2] = FREE
    env = ExploreParallelEnv(OccupancyGrid(cells, 0.5), predict=False, max_steps=2)
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents) and env.config.mission.start == "region"
    env.step({a: env.action_space(a).sample() for a in env.agents})
