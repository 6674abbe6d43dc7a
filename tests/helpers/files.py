"""The first bytes of image and array files, for tests of readers that must refuse a file by
its header before decoding it (a few hundred bytes that declare gigabytes)."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
"""The eight bytes every PNG file starts with."""

PGM_MAGIC = b"P5"
"""The magic number of a binary (raw) PGM file."""


def png_header(width: int, height: int) -> bytes:
    """A PNG whose header declares ``width x height`` 8-bit gray pixels, with a one-byte IDAT
    (so the file is tiny, whatever it declares)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (PNG_SIGNATURE + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0"))
            + chunk(b"IEND", b""))


def pgm_bytes(width: int, height: int, pixels: bytes = b"") -> bytes:
    """A binary PGM (maximum value 255) declaring ``width x height`` pixels, followed by
    ``pixels`` (fewer than declared, for a header-only file)."""
    return PGM_MAGIC + b"\n%d %d\n255\n" % (width, height) + pixels


def npy_header(shape: tuple[int, ...], dtype) -> bytes:
    """The header of a ``.npy`` file declaring an array of ``shape`` and ``dtype``, without the
    data (append bytes for a file with some)."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False,
              "shape": shape})
    return buf.getvalue()


def peak_bytes(fn) -> int:
    """Peak memory traced while ``fn`` runs (numpy reports its array buffers to tracemalloc)."""
    import tracemalloc

    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak
