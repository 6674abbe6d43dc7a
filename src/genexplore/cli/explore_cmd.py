"""``genexplore explore --map PATH --out DIR``: one exploration mission on the user's own map.

The map (any file :mod:`genexplore.world.mapio` reads: a ROS map_server YAML with its PGM/PNG,
``.npy``, ``.npz``) is the simulation's ground truth.  Cells unknown in the file (a ROS map's
unmapped surroundings) are outside the world: walls to the robots and never counted (see
:class:`genexplore.mission.loop._World`).  The robots start at ``--start X,Y`` (metres, map
frame), or together at a seeded random cell of the largest free region (``start="region"``),
so a floor plan walled all round works.  Every option is checked before anything is written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from genexplore.cli.experiment_cmd import (
    ALLOCATOR_HELP,
    COMM_RANGE_HELP,
    DT_HELP,
    LARGE_MAPS_HELP,
    MISSION_OPTIONS,
    N_SAMPLES_HELP,
    PREDICTOR_HELP,
    SIGNALS_HELP,
    SPEED_HELP,
    default_text,
    mission_default,
    options_named,
)
from genexplore.core.errors import InputError

#: The team sizes ``--robots`` accepts: 1 to 30, the team sizes ACBBA is benchmarked for.
MAX_ROBOTS = 30

#: Animation frame period: one frame per prediction step of the default config.
FRAME_PERIOD_S = 2.5


def parse_start(text: str) -> tuple[float, float]:
    """``--start X,Y``: two finite numbers in metres."""
    import math

    parts = [p.strip() for p in str(text).split(",")]
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(f"--start must be X,Y in metres (for example 12.5,3), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"--start must be finite X,Y in metres, got {text!r}")
    return x, y




#: MissionConfig fields set from explore's options: a field's error is shown under the option.
OPTION_OF_FIELD = {**MISSION_OPTIONS, "robot_radius_m": "--robot-radius-m"}


def stall_summary(log) -> str:
    """One line on the stall detector: whether the team stalled, how often and how long."""
    stalls = log.meta.get("stalls_s") or []
    if not stalls:
        return "no stall: the team kept seeing new cells or reaching tasks while a frontier remained"
    lengths = [b - a for a, b in stalls]
    react = ("; the reward raised its visible-entropy floor while stalled"
             if log.config.stall_floor_weight > log.config.reward_fallback_weight and log.config.reward == "generative"
             else "")
    return (f"the team stalled {len(stalls)} time(s) (no new area and no task reached for "
            f"{log.config.stall_window_s:g} s with a frontier left): {sum(lengths):g} s in all, the longest "
            f"{max(lengths):g} s from t = {stalls[lengths.index(max(lengths))][0]:g} s{react}")


def retirement_summary(log) -> str | None:
    """One line on the task life cycle, when it was on: goals retired because a robot pursued
    them far longer than their travel time without progress, and retired areas reopened
    because the map there changed."""
    counts = log.meta.get("tasks_retired")
    if not counts:
        return None
    return (f"task life cycle: {counts.get('goal_timeout', 0)} stale goal(s) retired, "
            f"{counts.get('areas_reopened', 0)} retired area(s) reopened after the map there changed")


def explore(
    map_path: Path = typer.Option(..., "--map", help="Map file: ROS map_server .yaml (+ PGM/PNG), .npy or .npz."),
    out: Path = typer.Option(..., "--out", help="Output folder (trial log, figures, animation)."),
    reward: str = typer.Option("generative", "--reward",
                               help="Reward setting: constant, visible, generative (this project's method), "
                                    "generative-paper, or any registered reward."),
    entropy: Optional[str] = typer.Option(None, "--entropy", help=SIGNALS_HELP),
    predictor: str = typer.Option("auto", "--predictor", help=PREDICTOR_HELP),
    robots: Optional[int] = typer.Option(None, "--robots",
                                         help=f"Team size, 1-{MAX_ROBOTS} (default: the number of --start, "
                                              f"else {mission_default('n_robots')})."),
    start: Optional[list[str]] = typer.Option(None, "--start",
                                              help="A robot's start X,Y in metres in the map frame; repeat it once "
                                                   "per robot (default: random cells of the largest free region)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the starts, the tasks, the network and the predictor."),
    speed_mps: Optional[float] = typer.Option(None, "--speed-mps", help=SPEED_HELP),
    robot_radius_m: Optional[float] = typer.Option(
        None, "--robot-radius-m",
        help=f"Robot radius (m) the planner keeps from walls ({default_text(mission_default('robot_radius_m'))})."),
    time_cap_s: Optional[float] = typer.Option(
        None, "--time-cap-s", help=f"Simulated seconds ({default_text(mission_default('time_cap_s'))})."),
    dt_s: Optional[float] = typer.Option(None, "--dt-s", help=DT_HELP),
    n_samples: Optional[int] = typer.Option(None, "--n-samples", help=N_SAMPLES_HELP),
    comm_range_m: Optional[float] = typer.Option(None, "--comm-range-m", help=COMM_RANGE_HELP),
    large_maps: str = typer.Option("tile", "--large-maps", help=LARGE_MAPS_HELP),
    allocator: Optional[str] = typer.Option(None, "--allocator", help=ALLOCATOR_HELP),
    score_signals: bool = typer.Option(
        False, "--score-signals/--no-score-signals",
        help="Also compute every uncertainty signal at the coverage snapshots, for scoring them "
             "(default: no; the trial is the same either way, about 10 % faster without)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Explore one map with a team of robots; write the trial log, figures and an animation.

    Cells unknown in the map file are outside the world (not traversable, not counted)."""
    import dataclasses

    import numpy as np

    from genexplore.core.config import check_choice, check_int
    from genexplore.mission import MissionConfig, apply_setting, available_settings
    from genexplore.mission.trial import check_predictor_name, check_starts, choose_starts, scale_to_resolution

    # -- every option is checked here, before any work or any file --------------------------
    from genexplore.predictors.registry import AUTO_PREDICTOR, INDOOR_PREDICTOR, predictor_for_maps
    from genexplore.predictors.resampled import LARGE_MODES
    from genexplore.world.grid import UNKNOWN
    from genexplore.world.mapio import load_map

    check_choice("--reward", reward, available_settings())
    if allocator is not None:
        from genexplore.mission.plugins import ALLOCATORS

        check_choice("--allocator", allocator, ALLOCATORS.names())
    check_choice("--large-maps", large_maps, LARGE_MODES)
    if entropy is not None:
        from genexplore.uncertainty.signals import available_signals

        check_choice("--entropy", entropy, available_signals())
    starts = [parse_start(s) for s in (start or [])]
    if robots is None:
        robots = len(starts) or MissionConfig().n_robots
    check_int("--robots", robots, 1, MAX_ROBOTS)
    if starts and len(starts) != robots:
        raise InputError(f"--robots {robots} but {len(starts)} --start given; give one --start per robot")
    from genexplore.core.fileio import check_path_text

    check_path_text(out, "--out")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    if predictor != AUTO_PREDICTOR:
        check_predictor_name(predictor)
    grid = load_map(map_path)
    chosen = predictor_for_maps([grid]) if predictor == AUTO_PREDICTOR else predictor
    why = ""
    if predictor == AUTO_PREDICTOR:
        why = " (auto: " + ("a building: walled all round or cells finer than 0.25 m"
                            if chosen == INDOOR_PREDICTOR else "not a building") + ")"
    predictor = chosen
    overrides = {k: v for k, v in (("speed_mps", speed_mps), ("time_cap_s", time_cap_s), ("dt_s", dt_s),
                                   ("n_samples", n_samples), ("robot_radius_m", robot_radius_m))
                 if v is not None}
    base = MissionConfig(predictor=predictor, n_robots=robots, start="region", frame_period_s=FRAME_PERIOD_S)
    if comm_range_m is not None:
        from genexplore.cli.experiment_cmd import comm_network

        overrides["network"] = comm_network(base.network, comm_range_m)
    with options_named(OPTION_OF_FIELD):
        config = dataclasses.replace(base, **overrides)
    if entropy is not None:
        config = dataclasses.replace(config, entropy=dataclasses.replace(config.entropy, signal=entropy))
    if allocator is not None:
        config = dataclasses.replace(config, allocator=allocator)
    if not score_signals:  # only experiments score the signals (uncertainty.csv); a trial is the same
        config = dataclasses.replace(config, scored_signals=())
    elif not config.scored_signals:  # asked for, and the config names none: every signal
        from genexplore.mission.config import SCORED_SIGNALS

        config = dataclasses.replace(config, scored_signals=SCORED_SIGNALS)
    config = scale_to_resolution(apply_setting(config, reward), grid.resolution_m)
    rng = np.random.default_rng(seed)
    if starts:
        try:
            starts_m = check_starts(grid, starts, robots, config.robot_radius_m)
        except InputError as exc:
            raise InputError(f"--start: {exc}".replace("(robot_radius_m)", "(--robot-radius-m)")) from None
    else:
        # drawn as run_trial draws them (from the trial's start stream), so the log's starts are these
        from genexplore.mission.world import mission_streams

        try:
            starts_m = choose_starts(grid, config, mission_streams(np.random.default_rng(seed)).starts)
        except InputError as exc:
            if "start_spacing_m" not in str(exc):
                raise InputError(f"--map {map_path}: {exc}") from None
            raise InputError(
                f"--map {map_path}: its largest free region has no {robots} cells "
                f"{config.start_spacing_m:g} m apart for the team's starts; use fewer --robots or "
                "give each robot a --start") from None
    n_outside = int((grid.cells == UNKNOWN).sum())
    res = grid.resolution_m
    (ox, oy), (w, h) = grid.origin_m, grid.size_m
    typer.echo(f"map {map_path}: {grid.shape[1]} x {grid.shape[0]} cells of {res:g} m "
               f"({w:g} m x {h:g} m, origin {ox:g}, {oy:g})")
    if n_outside:
        typer.echo(f"{n_outside} cells unknown in the map are outside the world: not traversable, not counted")
    from genexplore.predictors import load_predictor
    from genexplore.predictors.resampled import TRAINING_RESOLUTION_M, ResampledPredictor

    model = ResampledPredictor(load_predictor(predictor), res, large=large_maps)
    if not model.passthrough(grid.shape):
        how = (f"on tiles of {model.tile_cells} cells where the map is larger" if large_maps == "tile"
               else "downscaled whole where the map is larger than its input")
        typer.echo(f"predictor {predictor}{why}: run at its training resolution {TRAINING_RESOLUTION_M:g} m "
                   f"(x{model.factor} by area), {how}")
    else:
        typer.echo(f"predictor {predictor}{why}")
    sampler = ""
    if config.sampler:
        since = (f" from {config.sampler_from_explored:.0%} explored"
                 if config.sampler_from_explored > 0 else "")
        if config.sampler_below_entropy_bits > 0:
            since += (f"{' and' if since else ''} once the predictor's mean entropy over the unknown cells is below "
                      f"{config.sampler_below_entropy_bits:g} bits")
        sampler = f", signal from {config.sampler_samples} samples of {config.sampler}{since}"
    typer.echo(f"setting {reward}: reward {config.reward}, allocator {config.allocator}{sampler}")
    if config.network.range_m is not None:
        typer.echo(f"communication range {config.network.range_m:g} m: task-allocation messages reach only "
                   f"teammates within it, relayed through the team")
    typer.echo("starts: " + "; ".join(f"({x:.2f}, {y:.2f})" for x, y in starts_m))

    # -- the mission, with the output folder locked: a second explore on it is refused ------
    from genexplore.core.fileio import exclusive_lock, remove_atomic_leftovers

    out.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out / ".lock", f"output folder {out}"):
        remove_atomic_leftovers(out)  # a figure half-written by a killed explore
        _run_and_write(grid, config, rng, model, progress, starts_m, out, reward)


def _run_and_write(grid, config, rng, model, progress, starts_m, out: Path, reward: str) -> None:
    """The mission and every output of ``explore`` (called with ``out`` locked)."""
    from genexplore.experiment import figures as figs
    from genexplore.mission import run_trial

    sampler_model = None
    if config.sampler:  # the sampler sees the map at its model's cell size, like the predictor
        from genexplore.predictors import load_predictor
        from genexplore.predictors.resampled import ResampledPredictor

        sampler_model = ResampledPredictor(load_predictor(config.sampler), grid.resolution_m,
                                           large=model.large)
    log = run_trial(grid, config, rng, predictor=model, progress=progress, starts_m=starts_m,
                    sampler=sampler_model)
    written = [log.save(out / "trial")]
    written.append(figs.results_figure({reward: [log]}, out / "results.png"))
    written.append(final_map_figure(log, out / "final_map.png"))
    if log.snapshots:
        written.append(figs.entropy_figure(log, out / "figure_entropy.png"))
    else:
        typer.echo(f"no entropy pictures: the team never explored {config.snapshot_coverages[0]:.0%}")
    if log.frames:
        written.append(animation(log, out / "animation.gif"))
    final = log.series.iloc[-1]
    typer.echo(f"explored {100 * float(final['explored']):.1f} % in {log.duration_s:g} s "
               f"({log.meta['end_reason']}); predicted-map accuracy "
               f"{100 * float(final['pred_acc_observable']):.1f} %")
    typer.echo(stall_summary(log))
    retired = retirement_summary(log)
    if retired:
        typer.echo(retired)
    typer.echo(f"outputs in {out}:")
    for path in written:
        typer.echo(f"  {path}")


def final_map_figure(log, path: Path) -> Path:
    """The team's final map with every robot's path (start circle, end triangle), beside the truth."""
    from genexplore.world.grid import OccupancyGrid
    from genexplore.world.viz import draw_grid, draw_paths, new_figure, save_figure

    truth = OccupancyGrid(log.truth, log.resolution_m, log.origin_m)
    team = OccupancyGrid(log.team_map, log.resolution_m, log.origin_m)
    h, w = truth.shape
    panel_w = 6.0
    panel_h = min(max(panel_w * h / w, 1.5), 8.0)
    fig, axes = new_figure(2, 1, size_in=(panel_w + 0.8, 2 * panel_h + 1.2))
    paths = [log.trajectory_m[:, i] for i in range(log.trajectory_m.shape[1])]
    for ax, grid, title in ((axes[0], team, f"team map at t = {log.duration_s:g} s, robots' paths"),
                            (axes[1], truth, "ground truth (outside the world drawn as wall)")):
        draw_grid(ax, grid, title=title)
        draw_paths(ax, paths, grid, linewidth=1.0)
        ax.title.set_fontsize(9)
    return save_figure(fig, path)


def animation(log, path: Path, fps: float = 8.0) -> Path:
    """:func:`genexplore.experiment.figures.animation` (frames of a large map taken at every
    k-th cell, a frame's longest side within
    :data:`genexplore.experiment.figures.MAX_FRAME_PIXELS`)."""
    from genexplore.experiment.figures import animation as draw

    return draw(log, path, fps=fps)
