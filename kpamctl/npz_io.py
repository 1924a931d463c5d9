"""Atomic ``.npz`` writing (through :func:`kpamctl.fileio.write_atomic`: a temporary file in the
target folder, then a rename), so a reader or a resumed dataset run sees either the complete file
or none at all, even when the writer is killed half-way; and bounded ``.npz`` reading: each array's
header (shape, dtype) is read first, so a caller can refuse a lying or huge array before a byte of
its data is inflated (:func:`npz_headers`, then :func:`npz_read` of the arrays it wants)."""

from __future__ import annotations

import io
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any, Iterable, NamedTuple, cast

import numpy as np

from kpamctl.fileio import write_atomic

#: Glob of the temporary files a killed writer may leave next to its targets.
TEMP_GLOB = ".*.npz.*"
#: What reading a damaged archive raises (bad zip, bad deflate stream, an unsupported compression
#: method or an encrypted member, a truncated array).
_ARCHIVE_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, NotImplementedError, RuntimeError,
                   EOFError, KeyError, ValueError)


def npz_bytes(arrays: dict[str, np.ndarray], compress_level: int | None = None) -> bytes:
    """An ``.npz`` archive (readable by ``np.load``) of ``arrays``: stored uncompressed when
    ``compress_level`` is None, else deflated at that zlib level (1 is ~2.5× faster than
    ``np.savez_compressed``'s level for 7 % more bytes on training samples)."""
    buf = io.BytesIO()
    if compress_level is None:
        np.savez(buf, **cast("dict[str, Any]", arrays))  # array names only (mypy matches ** to allow_pickle too)
        return buf.getvalue()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compress_level) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def write_npz_atomic(
    path: str | os.PathLike[str], arrays: dict[str, np.ndarray], *, compress_level: int | None = None
) -> Path:
    """Write ``arrays`` to ``path`` (``.npz``) atomically; returns the path."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(target, npz_bytes(arrays, compress_level))
    return target


class NpzError(ValueError):
    """An ``.npz`` archive (or one of its arrays) that cannot be read; the message says why."""


class ArrayHeader(NamedTuple):
    """What an ``.npy`` header declares: ``shape``, ``dtype`` and so ``nbytes`` (bytes of data)."""

    shape: tuple[int, ...]
    dtype: np.dtype

    @property
    def size(self) -> int:
        """Number of elements."""
        return int(np.prod(self.shape, dtype=object))

    @property
    def nbytes(self) -> int:
        """Bytes of data the array holds once read."""
        return self.size * self.dtype.itemsize


def npy_header(fh) -> ArrayHeader:
    """The header of the ``.npy`` stream ``fh`` (positioned at its start); NpzError if it is not
    one numpy writes or declares Python objects."""
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise NpzError(f".npy format version {version[0]}.{version[1]}; numpy writes 1.0 or 2.0")
    except (ValueError, SyntaxError, EOFError, TypeError) as exc:
        if isinstance(exc, NpzError):
            raise
        raise NpzError(f"not a readable .npy array ({exc})") from None
    if dtype.hasobject:
        raise NpzError(f"arrays of Python objects (dtype {dtype}) are not read")
    return ArrayHeader(tuple(int(n) for n in shape), dtype)


def npz_headers(path: str | os.PathLike[str]) -> dict[str, ArrayHeader]:
    """The header of every array of the ``.npz`` at ``path`` by name, without reading any data.
    NpzError when the file is not a readable ``.npz``."""
    try:
        with zipfile.ZipFile(path) as zf:
            out: dict[str, ArrayHeader] = {}
            for name in zf.namelist():
                if not name.endswith(".npy"):
                    continue
                key = name[: -len(".npy")]
                with zf.open(name) as fh:
                    try:
                        out[key] = npy_header(fh)
                    except NpzError as exc:
                        raise NpzError(f"array '{key}': {exc}") from None
            return out
    except (*_ARCHIVE_ERRORS, OSError) as exc:
        if isinstance(exc, NpzError):
            raise
        raise NpzError(f"not a readable .npz archive ({exc})") from None


def npz_read(path: str | os.PathLike[str], keys: Iterable[str]) -> dict[str, np.ndarray]:
    """The arrays ``keys`` (those the archive has as ``KEY.npy``) of the ``.npz`` at ``path``; no
    other member is read. Check their :func:`npz_headers` first: reading allocates what a header
    declares."""
    try:
        with np.load(path, allow_pickle=False) as f:
            names = set(f.zip.namelist())
            return {key: f[f"{key}.npy"] for key in keys if f"{key}.npy" in names}
    except (*_ARCHIVE_ERRORS, OSError) as exc:
        raise NpzError(f"not a readable .npz archive ({exc})") from None


def npy_array(raw: bytes) -> np.ndarray:
    """The array of an ``.npy`` file's bytes, read only when its header declares no more data than
    the bytes hold (a lying header would allocate whatever it declares); NpzError otherwise."""
    fh = io.BytesIO(raw)
    head = npy_header(fh)
    if head.nbytes > len(raw) - fh.tell():
        raise NpzError(f"its header declares shape {head.shape} ({head.nbytes} bytes) but it holds "
                       f"{len(raw) - fh.tell()} bytes of data")
    fh.seek(0)
    try:
        return np.load(fh, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise NpzError(f"not a readable .npy array ({exc})") from None
