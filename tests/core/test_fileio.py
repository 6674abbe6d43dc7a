import os
import stat

import pytest

from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_path, atomic_write_text


def test_atomic_write_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_has_normal_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(umask)
    assert path.read_text() == "x"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_a_writer_that_replaces_the_file_still_gets_normal_permissions(tmp_path):
    # like safetensors' save_file: the writer removes the temporary file and makes its own
    umask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "w.bin") as tmp:
            tmp.unlink()
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT, 0o600)
            os.write(fd, b"w")
            os.close(fd)
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "w.bin").stat().st_mode) == 0o644


def test_exclusive_lock_refuses_a_second_holder_at_once_and_is_released(tmp_path):
    from genexplore.core.fileio import LockedError, exclusive_lock

    lock = tmp_path / "sub" / ".out.lock"
    with exclusive_lock(lock, "store out"):
        with pytest.raises(LockedError, match=r"^store out is being written by another process"):
            with exclusive_lock(lock, "store out"):
                pass
    with exclusive_lock(lock, "store out"):  # released at the end of the block
        assert lock.is_file()


def test_read_json_file_limits(tmp_path):
    from genexplore.core.errors import DataError
    from genexplore.core.fileio import read_json_file

    good = tmp_path / "c.json"
    good.write_text('{"lr": 1e-05, "n": [1, 2]}')
    assert read_json_file(good, "cfg") == {"lr": 1e-05, "n": [1, 2]}  # a float, not '1e-05'
    with pytest.raises(InputError, match="is larger than 10 bytes"):
        read_json_file(good, "cfg", max_bytes=10)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataError, match=r"checkpoint config .*bad.json is not valid JSON"):
        read_json_file(bad, "checkpoint config", error=DataError)
    bad.write_bytes(b'{"a": "caf\xe9"}')
    with pytest.raises(InputError, match="not UTF-8"):
        read_json_file(bad, "cfg")
    bad.write_text("[" * 200_000)
    with pytest.raises(InputError, match="bad.json"):
        read_json_file(bad, "cfg")
    with pytest.raises(InputError, match="is a folder"):
        read_json_file(tmp_path, "cfg")
    with pytest.raises(InputError, match="not a regular file"):
        read_json_file("/dev/zero", "cfg")
    with pytest.raises(FileNotFoundError, match="cfg .*none.json not found"):
        read_json_file(tmp_path / "none.json", "cfg")


def test_read_bounded_reads_a_small_file_without_reserving_its_limit(tmp_path):
    from genexplore.core.fileio import read_bounded
    from tests.helpers.files import peak_bytes

    path = tmp_path / "small.json"
    path.write_bytes(b"{}" * 10)
    assert read_bounded(path, "file", 1 << 30) == b"{}" * 10
    assert peak_bytes(lambda: read_bounded(path, "file", 1 << 30)) < 8 << 20
    big = tmp_path / "big.json"
    big.write_bytes(b"x" * (3 << 20))
    assert len(read_bounded(big, "file", 4 << 20)) == 3 << 20
    with pytest.raises(InputError, match="larger than 2097152 bytes"):
        read_bounded(big, "file", 2 << 20)
