"""Writing output files so that a failure never leaves a partial file behind.

Every output goes through :func:`write_atomic` (a temporary file in the target's folder, renamed
into place). Inside :func:`all_or_nothing` the renames wait until the block finishes: a command
that writes several files (a trajectory, its report, a bundle, a page) leaves either all of them or
none. :func:`check_outputs` refuses unusable output paths before a command does any work.
"""

from __future__ import annotations

import contextvars
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kpamctl.errors import InputError


@dataclass
class _Staged:
    """Temporary files written inside one :func:`all_or_nothing` block, by final path."""

    temps: dict[Path, Path] = field(default_factory=dict)


_STAGED: contextvars.ContextVar[_Staged | None] = contextvars.ContextVar("kpamctl_staged_outputs", default=None)


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename it into
    place (readable like a normally created file). Inside :func:`all_or_nothing` the rename waits
    for the block's end. InputError (exit 3) naming ``path`` when it cannot be written."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", dir=folder)
    except OSError as exc:
        raise InputError(f"{path}: cannot write it: {exc.strerror or exc}") from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        staged = _STAGED.get()
        if staged is None:
            os.replace(tmp, path)
        else:
            earlier = staged.temps.pop(path, None)
            if earlier is not None:
                earlier.unlink(missing_ok=True)
            staged.temps[path] = tmp
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write it: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def all_or_nothing() -> Iterator[None]:
    """Hold back every :func:`write_atomic` rename in the block; put them all in place when it ends
    normally, remove every temporary file when it raises (nothing of the outputs appears). A block
    inside another joins the outer one."""
    if _STAGED.get() is not None:  # inside another block: its end decides for these files too
        yield
        return
    staged = _Staged()
    token = _STAGED.set(staged)
    try:
        yield
    except BaseException:
        for tmp in staged.temps.values():
            tmp.unlink(missing_ok=True)
        raise
    finally:
        _STAGED.reset(token)
    _commit(staged)


def _commit(staged: _Staged) -> None:
    """Rename the staged files into place; if one rename fails, undo nothing already renamed
    (each is a complete file) but remove the temporaries left and say which outputs are missing."""
    items = list(staged.temps.items())
    for i, (path, tmp) in enumerate(items):
        try:
            os.replace(tmp, path)
        except OSError as exc:
            for _, left in items[i:]:
                left.unlink(missing_ok=True)
            missing = ", ".join(str(p) for p, _ in items[i:])
            raise InputError(f"{path}: cannot write it: {exc.strerror or exc} (not written: {missing})") from None


# ------------------------------------------------------------------------------ output paths


def _same(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (the same inode where both exist)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder above ``path`` (or ``path`` itself) that exists."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_file_output(option: str, path: Path) -> None:
    """InputError (exit 3) naming ``option`` when ``path`` cannot be written as a file: it is a
    folder, its folder does not exist or cannot be written."""
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    if path.exists() and not path.is_file():
        raise InputError(f"{option} {path}: exists and is not a regular file")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{option} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: folder {parent} is not writable")


def check_folder_output(option: str, path: Path) -> None:
    """InputError (exit 3) naming ``option`` when ``path`` cannot be used as an output folder: it is
    a file, or neither it nor the nearest existing folder above it (where it is created) is writable."""
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: is a file; give a folder")
    base = _existing_ancestor(path)
    if not base.is_dir():
        raise InputError(f"{option} {path}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: folder {base} is not writable")


def check_outputs(files: Mapping[str, str | Path | None], inputs: Iterable[str | os.PathLike[str] | None] = (),
                  folders: Mapping[str, str | Path | None] | None = None) -> None:
    """Before any work: every output file (option → path) and output folder can be written, no
    two outputs are the same path and no output is one of the command's ``inputs``. ``None`` entries
    are options not given. InputError (exit 3) naming the option otherwise."""
    outs = [(opt, Path(p), False) for opt, p in files.items() if p is not None]
    outs += [(opt, Path(p), True) for opt, p in (folders or {}).items() if p is not None]
    ins = [Path(p) for p in inputs if p is not None]
    for opt, path, is_folder in outs:
        (check_folder_output if is_folder else check_file_output)(opt, path)
        for src in ins:
            if _same(path, src):
                raise InputError(f"{opt} {path}: is also an input of this command; write the output elsewhere")
    for i, (opt_a, a, _) in enumerate(outs):
        for opt_b, b, _ in outs[i + 1:]:
            if _same(a, b):
                raise InputError(f"{opt_a} and {opt_b} name the same path {a}; give each output its own")


# ------------------------------------------------------------------------------ small JSON inputs


def read_json(path: str | Path, what: str, max_bytes: int | None = None) -> Any:
    """A small JSON file (keypoints, a dataset or trial record) as data: at most ``max_bytes``
    (default MAX_DOCUMENT_BYTES, looked at before reading), UTF-8, no NaN or Infinity, nesting
    Python can parse. InputError (exit 3) naming the file (and ``line:col`` for a syntax error)
    otherwise; ``what`` names the kind of file."""
    import json

    from kpamctl.limits import MAX_DOCUMENT_BYTES

    limit = MAX_DOCUMENT_BYTES if max_bytes is None else max_bytes
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(limit + 1)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None
    if len(raw) > limit:
        raise InputError(f"{path}: a {what} has at most {limit} bytes")

    def refuse(literal: str) -> None:
        raise ValueError(f"{literal} is not a number JSON allows")

    try:
        return json.loads(raw.decode("utf-8"), parse_constant=refuse)
    except UnicodeDecodeError:
        raise InputError(f"{path}: the {what} is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON in the {what}: {exc.msg}") from None
    except ValueError as exc:  # NaN/Infinity, or an integer beyond Python's digit limit
        raise InputError(f"{path}: invalid JSON in the {what}: {exc}") from None
    except RecursionError:
        raise InputError(f"{path}: the {what} nests too deeply to read") from None
