"""Atomic file output: a file is absent, its old version or complete, never half-written.

Every labqc output (library HDF5 and its checkpoint, QC JSON/CSV/register, PDF report) goes
through here. The temporary file is created exclusively (``O_CREAT | O_EXCL`` by
:func:`tempfile.mkstemp`, unpredictable name ``.<name>.<random>.tmp``) in the target's
folder, so an existing file or symlink is never opened or followed, and the final
``os.replace`` stays on one file system. The data are fsynced before the rename and the
folder after it; on any failure the temporary file is removed and the target is left as it
was. A target that is a symlink is replaced by the new file (the link itself, never what it
points to).
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from labqc.errors import LabqcError

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes"]


def _check_target(path: str | Path) -> Path:
    """The target as a Path, its folder created; a directory or an empty name is refused."""
    path = Path(path)
    if not path.name or path.name in (".", ".."):
        raise LabqcError(f"cannot write to {str(path)!r}: the output must be a file name")
    if path.is_dir():
        raise LabqcError(f"cannot write to {path}: it is a directory; give a file path "
                         "inside it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise LabqcError(f"cannot write to {path}: {path.parent} is not a directory") from None
    return path


def _mode_for(path: Path) -> int:
    """Permissions of the new file: those of the file it replaces, else 0o666 & ~umask
    (mkstemp's 0o600 would make a shared report private)."""
    try:
        st = os.lstat(path)
        if stat.S_ISREG(st.st_mode):
            return stat.S_IMODE(st.st_mode)
    except FileNotFoundError:
        pass
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(folder: Path) -> None:
    """Make the rename durable (not possible on every platform: then skipped)."""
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


@contextlib.contextmanager
def _temporary(path: Path) -> Iterator[tuple[int, Path]]:
    """(open descriptor, path) of a new exclusive temporary file beside ``path``; on a clean
    exit the file is fsynced and renamed onto ``path``, otherwise removed."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(name)
    try:
        try:
            os.fchmod(fd, _mode_for(path))
        except (AttributeError, OSError):  # no fchmod (Windows): keep mkstemp's mode
            pass
        yield fd, tmp
        # a writer given the path (h5py, matplotlib) wrote through its own descriptor:
        # fsync through ours, which names the same file
        os.fsync(fd)
        os.close(fd)
        fd = -1
        os.replace(tmp, path)
        tmp = None
        _fsync_dir(path.parent)
    finally:
        if fd >= 0:
            os.close(fd)
        if tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a new temporary file beside ``path``; on success it replaces ``path`` atomically.

    For writers that need a file name (h5py, matplotlib): they open the yielded path, which
    exists (empty) and was created exclusively, so it is never a symlink planted by someone
    else. The folder is created if needed. If the block raises, the temporary file is
    removed and ``path`` is left as it was.

    Raises
    ------
    LabqcError
        ``path`` is a directory, or its folder cannot be a directory.
    """
    path = _check_target(path)
    with _temporary(path) as (_fd, tmp):
        yield tmp


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (exclusive temporary file, fsync, rename).

    Returns
    -------
    Path
        ``path``.
    """
    path = _check_target(path)
    view = memoryview(data)
    with _temporary(path) as (fd, _tmp):
        while view:
            view = view[os.write(fd, view):]
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically (see
    :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))
