"""Rewrite a finished trace file with compressed chunks of one shot.

While it records, the writer keeps the sample datasets uncompressed: in SWMR mode HDF5 never
reuses the file space of a chunk it rewrites, so a compressed chunk rewritten at every append
leaves its old copies behind (a 671-sample shot grew to 644 kB that way, four times the
format-1 file). Once the file is finished and closed, :func:`repack` writes a copy whose
chunked datasets hold each one chunk of the whole record, deflate-compressed (level 4, after
byte shuffling), with every group, field and attribute (and its type, except the writer's
padded text placeholders, which become ordinary strings), compares it with the file and
renames it over the file. A failure (disk full, a kill, a file system without an atomic rename over an open
file) leaves the finished, uncompressed file as it was.
"""

from __future__ import annotations

import os
from pathlib import Path

from labqc.io.nexus import COMPRESSION

__all__ = ["repack"]

#: Longest chunk [elements] written; longer records get several chunks of this length.
MAX_CHUNK = 1 << 20
#: Fixed-length text attributes at least this long [bytes] are the writer's placeholders.
_PADDED = 256
#: Free space [bytes] the copy must leave beyond the file's own size.
_MARGIN = 1 << 20


def _copy_attrs(src, dst) -> None:
    """Copy the attributes with their types; a fixed-length text the writer padded to take
    its final value in place (1024 or 4000 bytes) becomes an ordinary (variable-length)
    UTF-8 string of that value."""
    import h5py

    for name in src.attrs:
        dt = src.attrs.get_id(name).dtype
        value = src.attrs[name]
        info = h5py.check_string_dtype(dt)
        if info is not None and info.length is not None and info.length >= _PADDED:
            raw = value if isinstance(value, bytes) else str(value).encode()
            dst.attrs.create(name, raw.rstrip(b"\0").decode("utf-8", errors="replace"),
                             dtype=h5py.string_dtype("utf-8"))
        else:
            dst.attrs.create(name, value, dtype=dt)


def _copy_group(src, dst) -> None:
    import h5py

    _copy_attrs(src, dst)
    for name in src:
        obj = src.get(name)
        if isinstance(obj, h5py.Group):
            _copy_group(obj, dst.create_group(name))
        elif isinstance(obj, h5py.Dataset) and obj.chunks is not None and obj.ndim == 1:
            n = int(obj.shape[0])
            d = dst.create_dataset(name, shape=obj.shape, maxshape=obj.maxshape,
                                   dtype=obj.dtype, chunks=(min(max(n, 1), MAX_CHUNK),),
                                   **COMPRESSION)
            for k in range(0, n, MAX_CHUNK):
                d[k:k + MAX_CHUNK] = obj[k:k + MAX_CHUNK]
            _copy_attrs(obj, d)
        else:  # scalar fields: an exact copy (type, layout, attributes)
            src.copy(obj, dst, name=name)


def repack(path, *, libver=("v110", "latest")) -> bool:
    """Rewrite the finished trace file ``path`` with one compressed chunk per dataset.

    Parameters
    ----------
    path : str or Path
        A closed, finished trace file (version 2).
    libver : tuple
        HDF5 format bounds of the copy.

    Returns
    -------
    bool
        True if the file was replaced by its compressed copy; False if it was left as it was
        (the copy could not be written; the file is still complete and readable).
    """
    import h5py

    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.repack")
    try:
        st = os.statvfs(path.parent)
        if st.f_bavail * st.f_frsize < path.stat().st_size + _MARGIN:
            return False  # a nearly full disk: keep the file as it is
        with h5py.File(path, "r") as src:
            with h5py.File(tmp, "w", libver=libver) as dst:
                _copy_group(src, dst)
                dst.flush()  # raises on a failed write (closing does not)
            with h5py.File(tmp, "r") as copy:
                if not _same(src, copy):
                    return False
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return True
    except (OSError, RuntimeError, ValueError, KeyError):
        return False
    finally:  # a kill or a failure leaves the finished file, not a half copy
        tmp.unlink(missing_ok=True)


def _plain(v):
    """An attribute value comparable across the copy (padded text = its text)."""
    import numpy as np

    if isinstance(v, bytes | np.bytes_):
        return bytes(v).rstrip(b"\0").decode("utf-8", errors="replace")
    if isinstance(v, np.ndarray):
        return [_plain(e) for e in v.tolist()] if v.dtype.kind in "SOU" else v.tolist()
    return v


def _same_attrs(x, y) -> bool:
    import numpy as np

    if set(x.attrs) != set(y.attrs):
        return False
    for k in x.attrs:
        try:
            p, q = _plain(x.attrs[k]), _plain(y.attrs[k])
        except (OSError, TypeError):  # e.g. object references: compare the names only
            continue
        if isinstance(p, float) and isinstance(q, float):
            if not (p == q or (np.isnan(p) and np.isnan(q))):
                return False
        elif p != q:
            return False
    return True


def _same(a, b) -> bool:
    """Do the groups hold the same items, attributes and dataset values?"""
    import h5py
    import numpy as np

    if set(a) != set(b) or not _same_attrs(a, b):
        return False
    for name in a:
        x, y = a[name], b[name]
        if isinstance(x, h5py.Group):
            if not (isinstance(y, h5py.Group) and _same(x, y)):
                return False
        elif not (isinstance(y, h5py.Dataset) and x.shape == y.shape and x.dtype == y.dtype
                  and _same_attrs(x, y)):
            return False
        elif x.dtype.kind == "f":
            if not np.array_equal(x[()], y[()], equal_nan=True):
                return False
        elif not np.array_equal(x[()], y[()]):
            return False
    return True
