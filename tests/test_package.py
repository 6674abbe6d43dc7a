"""The package's import-time setup: a numba cache folder where numba would find none."""

from __future__ import annotations

import os
from pathlib import Path

import genexplore


def test_a_writable_package_folder_leaves_numba_alone(tmp_path):
    env = {}
    assert genexplore._ensure_numba_cache_dir(tmp_path, env) is None and env == {}


def test_a_user_setting_is_never_changed(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "access", lambda *a, **k: False)
    env = {"NUMBA_CACHE_DIR": "/somewhere"}
    assert genexplore._ensure_numba_cache_dir(tmp_path, env) is None
    assert env == {"NUMBA_CACHE_DIR": "/somewhere"}


def test_no_writable_location_gets_a_private_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "access", lambda *a, **k: False)  # read-only install, no home
    monkeypatch.setattr(genexplore._tempfile, "gettempdir", lambda: str(tmp_path))
    env = {}
    folder = genexplore._ensure_numba_cache_dir(Path("/nonexistent/pkg"), env)
    assert folder is not None and env["NUMBA_CACHE_DIR"] == folder
    assert Path(folder).is_dir() and Path(folder).parent == tmp_path
    assert (Path(folder).stat().st_mode & 0o777) == 0o700
