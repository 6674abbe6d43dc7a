"""genexplore: multi-robot exploration with generative map prediction and generative entropy.

The data flow reads off the folders: ``world`` (towns, floor plans, maps) -> ``robot``
(lidar, planner) -> ``datagen`` (robots, snapshots, data sets) -> ``predictors`` ->
``uncertainty`` (signals) -> ``allocation`` (tasks, rewards, ACBBA, frontier baselines) ->
``mission`` -> ``experiment`` / ``interfaces``; ``core`` holds what they share and ``cli`` the
commands.  Heavy dependencies (torch, diffusers, ray) are imported lazily inside the modules
that need them, so ``import genexplore`` is cheap.

The numba kernels are compiled once and cached (``cache=True``).  numba stores the cache in
the package's ``__pycache__`` or, when that is read-only, under ``~/.cache/numba``; with
neither writable (a read-only install run by a user without a home folder) it refuses to
define a cached kernel at all.  :func:`_ensure_numba_cache_dir` then points
``NUMBA_CACHE_DIR`` at a private folder in the temporary directory before any kernel is
defined.  A ``NUMBA_CACHE_DIR`` the user set is never changed.
"""

import os as _os
import tempfile as _tempfile
from pathlib import Path as _Path


def _writable(folder: _Path) -> bool:
    """True when ``folder`` exists and this process may create files in it, or when it does
    not exist yet and its nearest existing parent allows creating it."""
    for candidate in (folder, *folder.parents):
        if candidate.exists():
            return _os.access(candidate, _os.W_OK | _os.X_OK)
    return False


def _ensure_numba_cache_dir(package_dir: _Path, environ=_os.environ) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` when numba would find no writable cache location; returns the
    folder set, or None when nothing was changed."""
    if environ.get("NUMBA_CACHE_DIR"):
        return None
    if _writable(package_dir) or _writable(_Path.home() / ".cache" / "numba"):
        return None
    folder = _Path(_tempfile.gettempdir()) / f"genexplore-numba-{_os.getuid() if hasattr(_os, 'getuid') else 0}"
    folder.mkdir(mode=0o700, exist_ok=True)
    environ["NUMBA_CACHE_DIR"] = str(folder)
    return str(folder)


_ensure_numba_cache_dir(_Path(__file__).resolve().parent)

from genexplore.world.grid import CellState, OccupancyGrid  # noqa: E402

__version__ = "0.1.0"
__all__ = ["CellState", "OccupancyGrid", "__version__"]
