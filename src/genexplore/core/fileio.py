"""Safe file IO: bounded reads of regular files only, atomic writes and single-writer locks.

Results appear whole or not at all (write to a temp file, then rename), and a folder that a
long run writes (a data set store, an experiment ``--out``) is held by one process at a time
through :func:`exclusive_lock`.

Reading a path a user file names (a map YAML names its image) never ends in a traceback: a
path holding a NUL byte, a name longer than the system allows (``NAME_MAX``), a symlink loop
or any other path the operating system refuses to open is one :class:`InputError` line naming
the path (a missing file stays a ``FileNotFoundError``, an unreadable one a
``PermissionError``: the command line prints those as one line too).  JSON is parsed by
:func:`parse_json`, which refuses nesting deeper than :data:`MAX_JSON_DEPTH` levels: a
document nested 1e5 deep otherwise ends in a ``RecursionError`` in the parser, and one nested
just below the interpreter's limit in a ``RecursionError`` later, in whatever walks it
(``copy.deepcopy``, a config comparison).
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
#: Deepest nesting accepted in a JSON document (a trial log nests 5 levels, configs and
#: training checkpoints' state a few); far below the interpreter's recursion limit.
MAX_JSON_DEPTH = 64


def shown_path(path: str | Path) -> str:
    """``path`` as it can be printed on one line: as is, or quoted with escapes when it holds
    a control character (a NUL byte, a newline)."""
    text = str(path)
    return text if text.isprintable() else ascii(text)


def _name_max() -> int:
    try:
        return int(os.pathconf("/", "PC_NAME_MAX"))
    except (AttributeError, OSError, ValueError):  # no pathconf (Windows) or no answer
        return 255


def check_path_text(path: str | Path, what: str) -> None:
    """Refuse a path no file can have, as one :class:`InputError` line naming it, before any
    file-system call sees it: one holding a NUL byte (``os.stat`` raises ``ValueError``) or
    with a name longer than the system's ``NAME_MAX`` (``OSError``, which ``Path.is_dir`` does
    not swallow).  Names holding glob magic (``*?[``) are left to the glob."""
    import glob

    text = str(path)
    if "\0" in text:
        raise InputError(f"{what} {shown_path(text)} is not a valid path (it holds a NUL byte)")
    limit = _name_max()
    for name in text.split(os.sep):
        if not glob.has_magic(name) and len(os.fsencode(name)) > limit:
            raise InputError(f"{what} {shown_path(text)} is not a valid path (a name longer "
                             f"than {limit} bytes)")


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
        raise FileNotFoundError(f"{what} {shown_path(path)} not found") from None
    except PermissionError:
        raise PermissionError(f"{what} {shown_path(path)} is not readable (permission denied)") from None
    except IsADirectoryError:  # some systems refuse to open a folder at all
        raise InputError(f"{what} {path} is a folder, not a file") from None
    except ValueError:  # os.open refuses a path with a NUL byte before the system sees it
        raise InputError(f"{what} {shown_path(path)} is not a valid path (it holds a NUL byte)") from None
    except OSError as exc:  # a name too long, a symlink loop, a file of a component ...
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{what} {shown_path(path)} cannot be opened ({reason})") from None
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


#: What :func:`read_bounded` reads at a time.
_READ_PIECE_BYTES = 1 << 20


def read_bounded(path: str | Path, what: str, max_bytes: int | None = None, *,
                 error: type[InputError] = InputError) -> bytes:
    """The bytes of a small user file: a regular file only (a fifo or ``/dev/zero`` would be
    read forever) of at most ``max_bytes`` (default :data:`MAX_TEXT_BYTES`); one ``error`` line
    otherwise.  The YAML and JSON readers share it."""
    path = Path(path)
    limit = MAX_TEXT_BYTES if max_bytes is None else max_bytes
    chunks, total = [], 0
    with open_regular(path, what) as fh:
        # in pieces: one read(limit + 1) would reserve the whole limit for a small file
        while total <= limit:
            piece = fh.read(min(_READ_PIECE_BYTES, limit + 1 - total))
            if not piece:
                break
            chunks.append(piece)
            total += len(piece)
    raw = b"".join(chunks)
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


def remove_atomic_leftovers(folder: str | Path) -> list[Path]:
    """Delete the temporaries :func:`atomic_path` leaves in ``folder`` (not below it) when its
    process is killed between creating and renaming one: files named ``.<name>.<8 chars><suffix>``
    whose ``<name>`` ends with the same suffix (``.results.png.k2j3x9qa.png``).  Call it only
    while holding the folder's lock (:func:`exclusive_lock`), when none can be in use.  Returns
    what it removed."""
    import re

    pattern = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}(?P<suffix>\.[A-Za-z0-9]+)?$")
    removed = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for entry in folder.iterdir():
        m = pattern.match(entry.name)
        if m and entry.is_file() and not entry.is_symlink() and m.group("name").endswith(m.group("suffix") or ""):
            with contextlib.suppress(FileNotFoundError):
                entry.unlink()
                removed.append(entry)
    return removed


def atomic_write_text(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def read_json_file(path: str | Path, what: str = "file", *, max_bytes: int | None = None,
                   error: type[InputError] = InputError) -> Any:
    """The data of a JSON file a user gives, read with the limits of a YAML one.

    Like :func:`genexplore.world.mapio.read_yaml_file`: only a regular file (a fifo or ``/dev/zero``
    would be read forever) of at most ``max_bytes`` (default ``mapio.MAX_YAML_BYTES``) UTF-8
    bytes; nesting deeper than :data:`MAX_JSON_DEPTH` is refused (:func:`parse_json`) instead
    of ending in a ``RecursionError``.  JSON is parsed as JSON, not as YAML: PyYAML (YAML 1.1) reads JSON's
    ``1e-05`` as the string ``'1e-05'``.  Every problem is one ``error`` line (an
    :class:`InputError`; a checkpoint reader passes ``DataError``) starting with ``what`` and
    the path; a missing file is a ``FileNotFoundError``.
    """
    path = Path(path)
    raw = read_bounded(path, what, max_bytes, error=error)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path} is not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                    f"offset {exc.start})") from None
    return parse_json(text, f"{what} {path}", error=error)


def parse_json(text: str | bytes, what: str, *, error: type[InputError] = InputError) -> Any:
    """The data of a JSON document, or one ``error`` line starting with ``what`` (the file,
    or the file and the part of it the text came from) when it is not valid JSON or nests
    deeper than :data:`MAX_JSON_DEPTH` levels.  Every JSON text genexplore reads from a file
    (configs, trial logs, checkpoints' state, map metadata) goes through here."""
    import json

    try:
        data = json.loads(text)
    except UnicodeDecodeError as exc:
        raise error(f"{what} is not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                    f"{exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{what} is not valid JSON ({exc.msg} at line {exc.lineno}, column "
                    f"{exc.colno})") from None
    except RecursionError:
        raise error(f"{what} is nested more than {MAX_JSON_DEPTH} levels deep") from None
    if _nesting_exceeds(data, MAX_JSON_DEPTH):
        raise error(f"{what} is nested more than {MAX_JSON_DEPTH} levels deep")
    return data


def _nesting_exceeds(data: Any, limit: int) -> bool:
    """Whether lists/dicts in ``data`` nest more than ``limit`` levels (``[]`` is one level);
    walked with an explicit stack, so the walk itself cannot overflow."""
    stack = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        if depth > limit:
            return True
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return False


# -- numpy files ------------------------------------------------------------------------------
#: Most a deflate stream can expand (bytes out per byte in, about 1032 in theory): a zip member
#: that claims to expand more is damaged or built to exhaust memory, and is refused unread.
MAX_DEFLATE_RATIO = 1100


def npy_header(fh: BinaryIO) -> tuple[tuple[int, ...], Any]:
    """Shape and dtype from a ``.npy`` header, leaving ``fh`` at the first data byte; nothing
    of the data is read.  Raises ``ValueError`` (or ``EOFError``) for a malformed header."""
    from numpy.lib import format as npformat

    version = npformat.read_magic(fh)
    if version == (1, 0):
        shape, _, dtype = npformat.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, _, dtype = npformat.read_array_header_2_0(fh)
    else:  # 3.0 only differs in allowing non-Latin-1 field names, which no array of ours has
        raise ValueError(f"unsupported .npy format version {version[0]}.{version[1]}")
    return tuple(int(v) for v in shape), dtype


def check_array_bytes(what: str, shape: tuple[int, ...], dtype: Any, available: int, *,
                      max_bytes: int | None = None, error: type[InputError] = InputError) -> int:
    """Refuse an array header before its data is allocated: Python objects (never read), more
    bytes than ``max_bytes``, or more than the ``available`` bytes the file holds after the
    header (a truncated file, or a header written to make the reader allocate what the file
    cannot fill).  Returns the byte size the header implies (exact integers: no overflow)."""
    import math

    if dtype.hasobject:
        raise error(f"{what} holds Python objects (dtype {dtype}); only plain arrays are read")
    n_bytes = math.prod(shape) * dtype.itemsize
    if max_bytes is not None and n_bytes > max_bytes:
        raise error(f"{what} declares shape {shape} of {dtype} ({n_bytes} bytes), more than the "
                    f"limit of {max_bytes} bytes")
    if n_bytes > available:
        raise error(f"{what} is truncated or damaged: its header declares shape {shape} of "
                    f"{dtype} ({n_bytes} bytes) but only {max(available, 0)} bytes follow")
    return n_bytes


def check_npz_headers(npz: Any, where: str, keys: tuple[str, ...] | None = None, *,
                      check: Any = None, archive_bytes: int | None = None,
                      error: type[InputError] = InputError) -> list[str]:
    """Check the headers of the arrays ``keys`` (default: all) of an open ``numpy.load``
    archive ``npz`` before any of their data is read; returns the keys present, in order.

    Per member: it must claim no more bytes than a deflate stream of its stored size can
    produce (:data:`MAX_DEFLATE_RATIO`; nor store more than the ``archive_bytes`` of the whole
    file), then ``check(key, shape, dtype)`` (the caller's rules, e.g. a map's dtype and cell
    count), then :func:`check_array_bytes` against the member's size.  Problems are one
    ``error`` line starting with ``where`` (the file and ``": "``, or nothing where the
    caller names the file around it); a malformed header raises
    ``ValueError``/``EOFError`` for the caller to report."""
    import zipfile

    present = []
    for key in list(npz.files) if keys is None else keys:
        try:
            info = npz.zip.getinfo(key + ".npy")
        except KeyError:
            continue
        room = info.compress_size
        if info.compress_type != zipfile.ZIP_STORED:
            room *= MAX_DEFLATE_RATIO
        if info.file_size > room or (archive_bytes is not None and info.compress_size > archive_bytes):
            raise error(f"{where}array {key} claims {info.file_size} bytes from "
                        f"{info.compress_size} stored (damaged)")
        with npz.zip.open(info) as member:
            shape, dtype = npy_header(member)
            available = info.file_size - member.tell()
        if check is not None:
            check(key, shape, dtype)
        check_array_bytes(f"{where}array {key}", shape, dtype, available, error=error)
        present.append(key)
    return present


def read_npz(path: str | Path, what: str, keys: tuple[str, ...] | None = None, *,
             check: Any = None, error: type[InputError] = InputError) -> tuple[dict[str, Any], list[str]]:
    """The arrays ``keys`` (default: all) of an ``.npz`` archive, and the names of all it holds;
    every header is checked first (:func:`check_npz_headers`).  Only a regular file is read;
    every problem is one ``error`` line naming ``what`` and the path (keys that are absent are
    simply not returned)."""
    import zipfile

    import numpy as np

    path = Path(path)
    where = f"{what} {path}"
    with open_regular(path, what) as fh:
        archive_bytes = os.fstat(fh.fileno()).st_size
        try:
            with np.load(fh, allow_pickle=False) as data:
                present = check_npz_headers(data, f"{where}: ", keys, check=check,
                                            archive_bytes=archive_bytes, error=error)
                arrays = {key: data[key] for key in present}
                found = list(data.files)
        except InputError:
            raise
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            text = str(exc).strip().splitlines()
            raise error(f"{where} is not a readable .npz archive "
                        f"({text[0] if text else type(exc).__name__})") from None
    return arrays, found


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
