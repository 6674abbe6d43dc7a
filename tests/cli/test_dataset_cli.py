"""``genexplore dataset``: generate / info / rollout-gif, errors, and resume after kill -9."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zarr

from genexplore.cli import main
from genexplore.cli.dataset_cmd import resolve_config
from genexplore.core.config import save_config
from genexplore.datagen.generate import generate_dataset
from genexplore.datagen.store import SnapshotStore
from tests.helpers.datasets import tiny_dataset_config as tiny_config


@pytest.fixture
def config_file(tmp_path):
    return save_config(tmp_path / "tiny.json", tiny_config(seed=0))


def _arrays(path):
    root = zarr.open_group(str(path), mode="r")
    return {f"{s}/{k}": np.asarray(root[s][k][:]) for s in ("train", "test")
            for k in ("truth", "labels", "snapshots", "coverage", "time_s", "valid", "done")}


def test_generate_then_info(tmp_path, config_file, capsys):
    out = tmp_path / "ds.zarr"
    rc = main(["dataset", "generate", "--config", str(config_file), "--out", str(out),
               "--train-maps", "2", "--test-rollouts", "2", "--seed", "4", "--workers", "1",
               "--no-progress"])
    assert rc == 0
    assert "wrote 4 map(s)" in capsys.readouterr().out
    ds = SnapshotStore.open(out)
    assert ds.n_maps("train") == 2 and ds.n_rollouts("test") == 2 and ds.attrs["seed"] == 4
    assert main(["dataset", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "train: 2/2 maps done, 2 rollouts, 40x40 cells, 12 snapshots" in text
    assert "level 0.35: 4 snapshots" in text and "town-v" in text
    assert main(["dataset", "info", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["splits"]["test"]["done_maps"] == 2
    # the same command again resumes (nothing left to do); another seed is refused
    assert main(["dataset", "generate", "--config", str(config_file), "--out", str(out),
                 "--train-maps", "2", "--test-rollouts", "2", "--seed", "4", "--workers", "1",
                 "--no-progress"]) == 0
    assert "0 map(s)" in capsys.readouterr().out
    rc = main(["dataset", "generate", "--config", str(config_file), "--out", str(out),
               "--train-maps", "2", "--test-rollouts", "2", "--seed", "5", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "different config (config.seed: stored" in err
    assert len(err.strip().splitlines()) == 1


def test_errors_are_one_line_exit_2(tmp_path, config_file, capsys):
    assert main(["dataset", "info", str(tmp_path / "none.zarr")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["dataset", "generate", "--paper-scale", "--config", str(config_file),
                 "--out", str(tmp_path / "x.zarr")]) == 2
    assert "either --config or --paper-scale" in capsys.readouterr().err
    assert main(["dataset", "generate", "--config", str(config_file), "--out",
                 str(tmp_path / "x.zarr"), "--backend", "spark"]) == 2
    assert "unknown backend 'spark'" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: 0\nbogus: 1\n")
    assert main(["dataset", "generate", "--config", str(bad), "--out",
                 str(tmp_path / "x.zarr")]) == 2
    assert "unknown DatasetConfig option(s) bogus" in capsys.readouterr().err
    assert main(["dataset", "generate", "--train-maps", "0", "--out",
                 str(tmp_path / "x.zarr")]) == 2
    assert "n_maps must be an integer in [1, 1000000]" in capsys.readouterr().err
    assert not (tmp_path / "x.zarr").exists()


def test_paper_scale_preset_and_overrides():
    cfg = resolve_config(paper_scale=True)
    assert cfg.split("train").n_snapshots == 180_000 and cfg.split("test").n_snapshots == 30_000
    cfg = resolve_config(paper_scale=True, train_maps=10, test_rollouts=1, seed=9)
    assert cfg.split("train").n_maps == 10 and cfg.split("test").n_rollouts == 1
    assert cfg.seed == 9 and cfg.split("test").n_maps == 2000


def test_rollout_gif_command(tmp_path, config_file, capsys):
    out = tmp_path / "r.gif"
    assert main(["dataset", "rollout-gif", "--seed", "3", "--out", str(out), "--config",
                 str(config_file), "--frame-every", "10", "--scale", "1"]) == 0
    import imageio.v3 as iio

    frames = iio.imread(out)
    assert frames.shape[0] > 1 and frames.shape[1:3] == (40, 40)


@pytest.mark.slow
def test_kill_9_and_rerun_gives_the_uninterrupted_data(tmp_path):
    # the data engine marks maps done in batches of FLUSH_MAPS (32): 80 training maps leave
    # room for a kill after the first batch and before the last
    cfg = tiny_config(seed=2, n_train=80, n_test=6)
    config_file = save_config(tmp_path / "cfg.json", cfg)
    reference = tmp_path / "reference.zarr"
    generate_dataset(cfg, reference, workers=1, progress=False)

    out = tmp_path / "killed.zarr"
    cmd = [sys.executable, "-m", "genexplore", "dataset", "generate", "--config",
           str(config_file), "--out", str(out), "--workers", "2", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    done_at_kill = 0
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "train" / "done" / "zarr.json").exists():
                done_at_kill = int(np.asarray(zarr.open_array(str(out / "train" / "done"),
                                                              mode="r")[:]).sum())
                if done_at_kill >= 4:
                    break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its worker processes, mid-run
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    ds = SnapshotStore.open(out)
    n_done = int(ds.done("train").sum() + ds.done("test").sum())
    assert 4 <= n_done < 86, "the kill must land mid-run"

    rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{n_done} map(s) were already done" in rerun.stdout
    ref, got = _arrays(reference), _arrays(out)
    for key in ref:
        np.testing.assert_array_equal(ref[key], got[key], err_msg=key)
    assert not list(out.rglob("*.partial"))


def test_config_file_errors_name_the_file(tmp_path, capsys):
    """A --config file is read safely (no aliases, UTF-8 only) and every refused field names
    the file; nothing is written."""
    out = tmp_path / "x.zarr"
    big = tmp_path / "big.yaml"
    big.write_text("town:\n  size_m: [1000000.0, 1000000.0]\n")
    assert main(["dataset", "generate", "--config", str(big), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"--config file {big}:" in err and "MAX_CELLS" in err
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text('a: &a ["x","x"]\nb: &b [*a,*a]\nc: [*b,*b]\n')
    assert main(["dataset", "generate", "--config", str(bomb), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(bomb) in err and "aliases" in err
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"seed: 0 # caf\xe9\n")
    assert main(["dataset", "generate", "--config", str(latin), "--out", str(out)]) == 2
    assert f"--config file {latin} is not UTF-8" in capsys.readouterr().err
    assert main(["dataset", "generate", "--config", str(tmp_path / "none.yaml"),
                 "--out", str(out)]) == 2
    assert "none.yaml not found" in capsys.readouterr().err
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    assert main(["dataset", "generate", "--config", str(deep), "--out", str(out)]) == 2
    assert str(deep) in capsys.readouterr().err
    assert not out.exists()


def test_json_config_exponent_floats(tmp_path):
    """A .json config is parsed as JSON: YAML 1.1 would read 5e-1 as a string."""
    path = tmp_path / "c.json"
    path.write_text('{"seed": 3, "bounce": {"dt_s": 5e-1}}')
    cfg = resolve_config(config_file=path)
    assert cfg.bounce.dt_s == 0.5 and cfg.seed == 3


def test_generate_help_states_the_true_defaults():
    from genexplore.datagen.generate import DatasetConfig
    from tests.helpers.cli import option_help

    helps = option_help("dataset", "generate")
    config = DatasetConfig()
    for split in ("train", "test"):
        assert f"(default {config.split(split).n_maps};" in helps[f"--{split}-maps"]
        assert f"(default {config.split(split).n_rollouts};" in helps[f"--{split}-rollouts"]
    assert f"(default {config.seed};" in helps["--seed"]


def test_floorplan_fraction_option():
    from genexplore.cli.dataset_cmd import resolve_config
    from genexplore.core.errors import InputError

    assert resolve_config(floorplan_fraction=0.5).floorplan_fraction == 0.5
    assert resolve_config().floorplan_fraction == 0.0
    with pytest.raises(InputError, match="--floorplan-fraction: floorplan_fraction"):
        resolve_config(floorplan_fraction=2.0)
