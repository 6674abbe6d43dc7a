"""Safe file IO: bounded reads of regular files only, atomic writes and single-writer locks.

Results appear whole or not at all (write to a temp file, then rename), and a folder that a
long run writes (a data set store, an experiment ``--out``) is held by one process at a time
through :func:`exclusive_lock`.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Iterator

from genexplore.core.errors import InputError

#: Largest YAML/JSON file (a map YAML, a config) read (bytes); real ones are a few hundred bytes.
MAX_TEXT_BYTES = 1_000_000


@contextlib.contextmanager
def open_regular(path: Path, what: str) -> Iterator[BinaryIO]:
    """``path`` opened for binary reading, if it is a regular file.

    A map may name any path (ROS allows absolute image paths), so devices, fifos and folders
    are refused before a byte is read: ``/dev/zero`` would be read forever.  The file is
    opened non-blocking (a fifo would otherwise block the open itself; a regular file ignores
    the flag) and its type taken from the open descriptor, so the path cannot be swapped
    between the check and the read.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path} not found") from None
    except PermissionError:
        raise PermissionError(f"{what} {path} is not readable (permission denied)") from None
    except IsADirectoryError:  # some systems refuse to open a folder at all
        raise InputError(f"{what} {path} is a folder, not a file") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise InputError(f"{what} {path} is a folder, not a file")
        if not stat.S_ISREG(mode):
            raise InputError(f"{what} {path} is not a regular file (a device, fifo or socket)")
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        yield fh


def read_bounded(path: str | Path, what: str, max_bytes: int | None = None, *,
                 error: type[InputError] = InputError) -> bytes:
    """The bytes of a small user file: a regular file only (a fifo or ``/dev/zero`` would be
    read forever) of at most ``max_bytes`` (default :data:`MAX_TEXT_BYTES`); one ``error`` line
    otherwise.  The YAML and JSON readers share it."""
    path = Path(path)
    limit = MAX_TEXT_BYTES if max_bytes is None else max_bytes
    with open_regular(path, what) as fh:
        raw = fh.read(limit + 1)
    if len(raw) > limit:
        raise error(f"{what} {path} is larger than {limit} bytes; is it the right file?")
    return raw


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

    Like :func:`genexplore.world.mapio.read_yaml_file`: only a regular file (a fifo or ``/dev/zero``
    would be read forever) of at most ``max_bytes`` (default ``mapio.MAX_YAML_BYTES``) UTF-8
    bytes; nesting too deep for the parser is refused instead of ending in a
    ``RecursionError``.  JSON is parsed as JSON, not as YAML: PyYAML (YAML 1.1) reads JSON's
    ``1e-05`` as the string ``'1e-05'``.  Every problem is one ``error`` line (an
    :class:`InputError`; a checkpoint reader passes ``DataError``) starting with ``what`` and
    the path; a missing file is a ``FileNotFoundError``.
    """
    import json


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
