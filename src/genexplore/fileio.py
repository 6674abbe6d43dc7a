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
from typing import Iterator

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


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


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
