"""Atomic file writes: a file a user keeps is either the previous one or the complete new one.

Each writer writes to a hidden temporary file in the target's folder
(``.NAME.XXXXXXXX.tmp.SUFFIX``), flushes and ``fsync``s it, then renames it over the target
with :func:`os.replace` (atomic on POSIX and Windows when both are on one file system — hence
the same folder) and ``fsync``s the folder. A process killed at any point leaves the old file
or the new one, never a torn one; at worst a stray hidden ``.tmp`` file, which nothing reads.
On an exception inside the block the temporary file is removed and the target is untouched.

Which one to call:

* text or bytes you have in memory: :func:`write_text`, :func:`write_bytes`;
* a stream you write row by row (``csv.writer``, ``json.dump``): ``with atomic_write(path,
  newline="") as fh: ...``;
* a library that writes by file name (``Figure.savefig``, ``pyarrow.parquet.write_table``,
  e.g. a ``to_parquet``): ``with atomic_path(path) as tmp: pq.write_table(table, tmp)`` —
  ``tmp`` keeps the target's suffix so format detection by extension still works.

The new file gets the permissions of the file it replaces, or the usual ``0o666 & ~umask``
of a new file (``tempfile.mkstemp`` alone would leave it ``0o600``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_path", "atomic_write", "write_bytes", "write_text"]


def _mode_for(path: Path) -> int:
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _fsync_dir(folder: Path) -> None:
    """Make the rename itself durable (POSIX; a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _temp_name(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}"
    )
    os.close(fd)
    return Path(tmp)


def _commit(tmp: Path, path: Path) -> None:
    os.chmod(tmp, _mode_for(path))
    os.replace(tmp, path)
    _fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; after the block it is ``fsync``ed and renamed
    over ``path`` (on an exception it is removed and ``path`` is untouched)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # the library closed it; make its bytes durable
            os.fsync(fh.fileno())
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_write(
    path: str | Path,
    mode: str = "w",
    *,
    encoding: str | None = "utf-8",
    newline: str | None = None,
) -> Iterator[IO]:
    """``open(path, mode)`` that commits atomically when the block ends without an exception.

    ``mode`` is ``"w"`` (text, ``encoding``/``newline`` as for :func:`open`) or ``"wb"``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path)
    try:
        kwargs = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
        with open(tmp, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str, *, encoding: str = "utf-8") -> Path:
    """Atomic :meth:`pathlib.Path.write_text`."""
    with atomic_write(path, encoding=encoding) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomic :meth:`pathlib.Path.write_bytes`."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return Path(path)
