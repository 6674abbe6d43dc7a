"""``genexplore experiment``: the paper's exploration experiment (rewards x trials).

Runs every reward setting on the same towns and robot starts, in parallel, resumable (a rerun
into the same ``--out`` skips finished trials and refuses a different config), and writes the
results figure, the threshold table, the entropy figure and an animation into ``--out``.
``--maps`` runs it on the user's map files instead of towns (one trial per map),
``--robots 1,3,5,10`` sweeps the team size (one sub-experiment per size, paired trials) and
``--comm-range-m`` limits who hears whom.

The defaults the help texts state (the uncertainty signal, speed, time cap, time step, samples,
team size, trials) are read from the config classes' source (:func:`source_defaults`), not
written here a second time: importing :mod:`genexplore.mission.config` loads numba and scipy
(the lidar, the task kernels), which ``genexplore --help`` must not.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Optional

import typer

from genexplore.core.errors import InputError


@functools.lru_cache(maxsize=None)
def source_defaults(module: str, class_name: str) -> dict[str, Any]:
    """The defaults of the dataclass ``class_name`` of ``genexplore.<module>`` that its source
    gives as literals, or as the name of a module-level literal constant (then under the
    field's name as well as the constant's), read with :mod:`ast` without importing the module.
    A field whose default is computed (``field(default_factory=...)``) is left out; ``{}`` when
    the source cannot be read (an installation without ``.py`` files)."""
    import ast

    import genexplore

    path = Path(genexplore.__file__).parent.joinpath(*module.split(".")).with_suffix(".py")
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError):
        return {}

    def literal(node: ast.expr, known: dict[str, Any]) -> Any:
        if isinstance(node, ast.Name):
            return known.get(node.id, ValueError)
        try:
            return ast.literal_eval(node)
        except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
            return ValueError

    out: dict[str, Any] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            value = literal(node.value, out)
            if value is not ValueError:
                out[node.targets[0].id] = value
        elif isinstance(node, ast.ClassDef) and node.name == class_name:
            for item in node.body:
                if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name) and item.value is not None:
                    value = literal(item.value, out)
                    if value is not ValueError:
                        out[item.target.id] = value
    return out


def mission_default(name: str) -> Any:
    """:class:`genexplore.mission.MissionConfig`'s default of the field ``name``, or for
    ``"signal"`` the default uncertainty signal (``DEFAULT_SIGNAL``, the signal of
    ``MissionConfig().entropy``, which the ``generative`` setting keeps); ``None`` when unknown."""
    defaults = source_defaults("mission.config", "MissionConfig")
    return defaults.get("DEFAULT_SIGNAL" if name == "signal" else name)


def default_text(value: Any) -> str:
    """``"default VALUE"`` for a help text (``"default: MissionConfig's"`` for ``None``)."""
    if value is None:
        return "default: MissionConfig's"
    return f"default {value:g}" if isinstance(value, float) else f"default {value}"


SPEED_HELP = f"Robot speed in m/s ({default_text(mission_default('speed_mps'))})."
TIME_CAP_HELP = f"Simulated seconds per trial ({default_text(mission_default('time_cap_s'))})."
DT_HELP = f"Simulation time step in s ({default_text(mission_default('dt_s'))})."
N_SAMPLES_HELP = f"Predicted samples per prediction step ({default_text(mission_default('n_samples'))})."
SIGNALS_HELP = ("Uncertainty signal of the generative setting: paper, predictive, stream, samples, oracle "
                "(a ground-truth upper bound), error-head (the learned error head of lama's predictions); "
                f"{default_text(mission_default('signal'))}.")


def parse_rewards(text: str) -> tuple[str, ...]:
    """``--rewards``: comma-separated reward settings (every reward registered in
    :mod:`genexplore.allocation.rewards`, and ``generative-paper``)."""
    from genexplore.mission import available_settings

    allowed = available_settings()
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [n for n in names if n not in allowed]
    if not names or bad:
        raise InputError(
            f"--rewards must be a comma-separated list of {', '.join(allowed)}, got {text!r}"
        )
    return names


#: Largest ``--comm-range-m``: beyond the diagonal of the largest map (2,000 cells of 1 m)
#: every robot hears every other anyway, so a larger value is a unit mistake.
MAX_COMM_RANGE_M = 10_000.0


def parse_robots(text: str) -> tuple[int, ...]:
    """``--robots``: one team size, or a comma-separated list of them (a sweep), each 1-30."""
    from genexplore.experiment.sweep import MAX_ROBOTS, check_team_sizes

    parts = [p.strip() for p in str(text).split(",")]
    try:
        sizes = tuple(int(p) for p in parts)
    except ValueError:
        raise InputError(f"--robots must be a team size or a comma-separated list of them, each 1-{MAX_ROBOTS} "
                         f"(for example 3 or 1,3,5,10), got {text!r}") from None
    if any(not 1 <= n <= MAX_ROBOTS for n in sizes) or len(set(sizes)) != len(sizes):
        raise InputError(f"--robots must be distinct team sizes, each 1-{MAX_ROBOTS}, got {text!r}")
    return check_team_sizes(sizes)


def comm_network(network, range_m: float | None):
    """``network`` (a :class:`genexplore.allocation.acbba.NetworkConfig`) with ``range_m`` set from
    ``--comm-range-m`` (metres, > 0); ``None`` keeps it as it is (everyone hears everyone)."""
    import dataclasses

    from genexplore.core.config import check_number, check_positive

    if range_m is None:
        return network
    check_positive("--comm-range-m", range_m)
    check_number("--comm-range-m", range_m, high=MAX_COMM_RANGE_M)
    return dataclasses.replace(network, range_m=float(range_m))


COMM_RANGE_HELP = ("Robots exchange task-allocation (ACBBA) messages only within this many metres, "
                   "relayed through teammates in range (default: everyone hears everyone).")


PREDICTOR_HELP = ("Predictor name (prior, lama, lama-indoor, repaint, ldm, sd, default), a checkpoint folder, "
                  "or auto (default): lama-indoor on buildings (maps walled all round or with cells finer "
                  "than 0.25 m), else default (lama).")
LARGE_MAPS_HELP = ("How the predictor handles a map larger than its input: tile (overlapping tiles of "
                   "the training town's size; the more accurate, docs/predictors.md) or downscale (the "
                   "whole map brought down to the input; faster).")


ALLOCATOR_HELP = ("Task allocator of every setting that does not pick its own: acbba (the paper's, the "
                  "default), nearest-frontier (Yamauchi 1997), coordinated-frontier (Burgard et al. 2005), "
                  "or a registered one. The settings nearest-frontier and coordinated-frontier pick theirs.")


def experiment(
    out: Path = typer.Option(..., "--out", help="Output folder (trials, figures, tables)."),
    rewards: str = typer.Option("constant,visible,generative", "--rewards",
                                help="Comma-separated reward settings: constant, visible, generative "
                                     "(this project's method), generative-paper (the paper's literal "
                                     "belief and task set), or any registered reward."),
    entropy: Optional[str] = typer.Option(None, "--entropy", help=SIGNALS_HELP),
    trials: Optional[int] = typer.Option(
        None, "--trials",
        help=f"Trials per reward (the same towns for every reward; "
             f"{default_text(source_defaults('experiment.config', 'ExperimentConfig').get('trials'))}). "
             "With --maps: one trial per map."),
    maps: Optional[str] = typer.Option(None, "--maps",
                                       help="Run on these map files instead of towns: a folder (its .yaml, .yml, "
                                            ".npy, .npz files), one map file or a glob; each map is one trial."),
    robots: Optional[str] = typer.Option(None, "--robots",
                                         help=f"Team size 1-30 ({default_text(mission_default('n_robots'))}), "
                                              "or a comma-separated sweep such as "
                                              "1,3,5,10: one sub-experiment per size in OUT/robots-N on the same "
                                              "towns and seeds, and team_size.png/.csv/.md."),
    comm_range_m: Optional[float] = typer.Option(None, "--comm-range-m", help=COMM_RANGE_HELP),
    large_maps: str = typer.Option("tile", "--large-maps", help=LARGE_MAPS_HELP),
    starts_per_map: int = typer.Option(1, "--starts-per-map", min=1, max=100,
                                       help="With --maps: trials per map, each from its own seeded start "
                                            "(default 1)."),
    allocator: Optional[str] = typer.Option(None, "--allocator", help=ALLOCATOR_HELP),
    score_signals: bool = typer.Option(
        True, "--score-signals/--no-score-signals",
        help="Score every uncertainty signal at the coverage snapshots (uncertainty.csv, "
             "reliability.png; default: yes, as the reproduction needs). The trials are the same "
             "either way; without it they run about 10 % faster."),
    predictor: str = typer.Option("auto", "--predictor", help=PREDICTOR_HELP),
    seed: int = typer.Option(0, "--seed", min=0, help="Base seed: trial i uses town seed (seed, i)."),
    speed_mps: Optional[float] = typer.Option(None, "--speed-mps", help=SPEED_HELP),
    time_cap_s: Optional[float] = typer.Option(None, "--time-cap-s", help=TIME_CAP_HELP),
    dt_s: Optional[float] = typer.Option(None, "--dt-s", help=DT_HELP),
    n_samples: Optional[int] = typer.Option(None, "--n-samples", help=N_SAMPLES_HELP),
    size_m: Optional[float] = typer.Option(None, "--size-m", help="Square town side (m); default 100."),
    workers: Optional[int] = typer.Option(None, "--workers",
                                         help="Parallel processes / Ray tasks (default: CPU count)."),
    backend: str = typer.Option("local", "--backend", help="local (processes) or ray."),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster address (with --backend ray)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    mcap: bool = typer.Option(False, "--mcap", help="Also write trial.mcap (a ROS 2 recording) into "
                                                    "each trial folder that lacks one."),
) -> None:
    """Run the exploration experiment: reward settings x trials (resumable).

    Runs (or resumes) every reward on the same towns and robot starts, then lists the
    outputs it wrote."""
    import dataclasses

    from genexplore.core.parallel import check_backend
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.experiment.maps import grid_digest, load_maps, resolve_maps
    from genexplore.experiment.run import run_experiment
    from genexplore.experiment.sweep import run_sweep
    from genexplore.mission import MissionConfig
    from genexplore.world.town import TownConfig

    check_backend(backend, workers, address)
    names = parse_rewards(rewards)
    sizes = parse_robots(robots) if robots is not None else None
    from genexplore.core.config import check_choice
    from genexplore.predictors.resampled import LARGE_MODES

    check_choice("--large-maps", large_maps, LARGE_MODES)
    if maps is None and large_maps != "tile":
        raise InputError("--large-maps applies to --maps (the generated towns fit the predictor's input)")
    if maps is None and starts_per_map != 1:
        raise InputError("--starts-per-map applies to --maps (give --trials for towns)")
    if allocator is not None:
        from genexplore.mission.plugins import ALLOCATORS

        check_choice("--allocator", allocator, ALLOCATORS.names())
    map_paths: list = []
    digests: tuple[str, ...] = ()
    if maps is not None:
        if size_m is not None:
            raise InputError("--size-m sets the generated towns' size; it does not go with --maps")
        map_paths = [p for p in resolve_maps(maps) for _ in range(starts_per_map)]
        if trials is not None and trials != len(map_paths):
            raise InputError(f"--trials {trials} but --maps {maps} gives {len(map_paths)} map(s); each trial is "
                             f"one map (leave --trials out)")
        digests = tuple(grid_digest(g) for g in load_maps(map_paths))
        trials = len(map_paths)
    elif trials is None:
        trials = next(f.default for f in dataclasses.fields(ExperimentConfig) if f.name == "trials")
    overrides = {k: v for k, v in (("speed_mps", speed_mps), ("time_cap_s", time_cap_s), ("dt_s", dt_s),
                                   ("n_samples", n_samples)) if v is not None}
    if entropy is not None:
        from genexplore.core.config import check_choice
        from genexplore.uncertainty.signals import available_signals

        check_choice("--entropy", entropy, available_signals())
        overrides["entropy"] = dataclasses.replace(MissionConfig().entropy, signal=entropy)
    if sizes is not None and len(sizes) == 1:
        overrides["n_robots"] = sizes[0]
    if maps is not None:
        overrides["start"] = "region"  # a floor plan walled all round has no free edge cell
    if allocator is not None:
        overrides["allocator"] = allocator
    from genexplore.mission.config import SCORED_SIGNALS

    overrides["scored_signals"] = SCORED_SIGNALS if score_signals else ()
    from genexplore.predictors.registry import AUTO_PREDICTOR, predictor_for_maps

    if predictor == AUTO_PREDICTOR:
        predictor = predictor_for_maps(load_maps(map_paths)) if map_paths else "default"
        why = ("every map is a building: walled all round or cells finer than 0.25 m"
               if predictor != "default" else "towns or open maps")
        typer.echo(f"predictor {predictor} (auto: {why})")
    base = MissionConfig(predictor=predictor)
    if comm_range_m is not None:
        overrides["network"] = comm_network(base.network, comm_range_m)
    with options_named(MISSION_OPTIONS):
        mission = dataclasses.replace(base, **overrides)
    town = TownConfig() if size_m is None else TownConfig(size_m=(size_m, size_m))
    config = ExperimentConfig(
        rewards=names, trials=trials, seed=seed, mission=mission, town=town,
        maps=tuple(str(p) for p in map_paths), map_digests=digests, large_maps=large_maps)
    kwargs = dict(workers=workers, backend=backend, address=address, progress=progress)
    if sizes is not None and len(sizes) > 1:
        sweep = run_sweep(config, sizes, out, **kwargs)
        for n, result in sweep.experiments.items():
            typer.echo(f"robots {n}: trials {len(result.computed)} run, {len(result.skipped)} already finished "
                       f"(in {result.out})")
        if mcap:
            for result in sweep.experiments.values():
                _write_mcap(result.out, names, trials)
        typer.echo(f"outputs in {sweep.out}:")
        for path in sweep.outputs:
            typer.echo(f"  {path}")
        return
    result = run_experiment(config, out, **kwargs)
    typer.echo(f"trials: {len(result.computed)} run, {len(result.skipped)} already finished")
    if mcap:
        _write_mcap(result.out, names, trials)
    typer.echo(f"outputs in {result.out}:")
    for path in result.outputs:
        typer.echo(f"  {path}")
    echo_headline(result.out, config)


#: MissionConfig fields that experiment's (and explore's) options set: a library error about
#: one of them is shown under its option.
MISSION_OPTIONS = {"speed_mps": "--speed-mps", "time_cap_s": "--time-cap-s", "dt_s": "--dt-s",
                   "n_samples": "--n-samples"}


@contextlib.contextmanager
def options_named(fields: dict[str, str]) -> Iterator[None]:
    """Prefix a library :class:`InputError` with the option it came from: the option of the
    field its message starts with (``fields``: field -> option; the library names fields and
    files, never options)."""
    try:
        yield
    except InputError as exc:
        text = str(exc)
        field = next((f for f in fields if text.startswith(f) and not text[len(f):][:1].isalnum()
                      and text[len(f):][:1] != "_"), None)
        if field is None:
            raise
        raise type(exc)(f"{fields[field]}: {text}") from None


def echo_headline(out: Path, config) -> None:
    """Print the headline of the threshold table of the experiment ``config`` in ``out``
    (:func:`genexplore.experiment.tables.headline_lines`): the median time to each
    predicted-map accuracy threshold per setting."""
    from genexplore.experiment.run import load_logs
    from genexplore.experiment.tables import headline_lines

    for line in headline_lines(load_logs(out, config)):
        typer.echo(line)


def _write_mcap(out: Path, names: tuple[str, ...], trials: int) -> None:
    """``trial.mcap`` into each finished trial folder of ``out`` that lacks one."""
    from genexplore.experiment.run import trial_dir
    from genexplore.interfaces.mcap import export_mcap

    written = 0
    for name in names:
        for i in range(trials):
            folder = trial_dir(out, name, i)
            if (folder / "log.json").is_file() and not (folder / "trial.mcap").is_file():
                export_mcap(folder, folder / "trial.mcap")
                written += 1
    typer.echo(f"trial.mcap: {written} written")
