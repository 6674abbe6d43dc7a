"""Atomic file writes and single-writer locks.

Results appear whole or not at all (write to a temp file, then rename), and a folder that a
long run writes (a data set store, an experiment ``--out``) is held by one process at a time
through :func:`exclusive_lock`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

from genexplore.errors import InputError


@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    The temporary name keeps ``path``'s suffix (or ``suffix``) so writers that pick a format
    from the extension still work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=suffix if suffix is not None else path.suffix,
        dir=path.parent,
    )
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates 0600 files; give results the usual permissions (0666 less the umask),
    # after the writer is done, since some writers (safetensors) replace the file they get
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_text(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def read_json_file(path: str | Path, what: str = "file", *, max_bytes: int | None = None,
                   error: type[InputError] = InputError) -> Any:
    """The data of a JSON file a user gives, read with the limits of a YAML one.

    Like :func:`genexplore.mapio.read_yaml_file`: only a regular file (a fifo or ``/dev/zero``
    would be read forever) of at most ``max_bytes`` (default ``mapio.MAX_YAML_BYTES``) UTF-8
    bytes; nesting too deep for the parser is refused instead of ending in a
    ``RecursionError``.  JSON is parsed as JSON, not as YAML: PyYAML (YAML 1.1) reads JSON's
    ``1e-05`` as the string ``'1e-05'``.  Every problem is one ``error`` line (an
    :class:`InputError`; a checkpoint reader passes ``DataError``) starting with ``what`` and
    the path; a missing file is a ``FileNotFoundError``.
    """
    import json

    from genexplore.mapio import read_bounded

    path = Path(path)
    raw = read_bounded(path, what, max_bytes, error=error)
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path} is not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                    f"offset {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{what} {path} is not valid JSON ({exc.msg} at line {exc.lineno}, "
                    f"column {exc.colno})") from None
    except RecursionError:
        raise error(f"{what} {path} is nested too deeply") from None


class LockedError(InputError):
    """Another process holds the lock on a folder that this run wants to write."""


@contextlib.contextmanager
def exclusive_lock(lock_file: str | Path, what: str) -> Iterator[Path]:
    """Hold an exclusive OS lock on ``lock_file`` (``filelock``) for the ``with`` block.

    A second holder is refused at once with :class:`LockedError` naming ``what`` (e.g.
    ``"dataset store out.zarr"``) instead of waiting: two writers of one folder would ruin it.
    The lock is the operating system's (``flock`` on Unix), so it is released when its process
    dies, even by ``kill -9``, and a stale lock file never blocks a resume; the file itself is
    left in place (deleting it would let a third process lock a different inode).
    """
    import filelock

    lock_file = Path(lock_file)
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    lock = filelock.FileLock(str(lock_file), timeout=0)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise LockedError(
            f"{what} is being written by another process (lock {lock_file}); wait for it to "
            "finish or stop it"
        ) from None
    try:
        yield lock_file
    finally:
        lock.release()
