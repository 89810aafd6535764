"""A lot on disk: the folder of trace files, who tested it, which trace belongs to which specimen.

A lot folder holds one trace file per impact (``.h5``/``.hdf5`` labqc trace files or ``.csv``
with ``time_s,position_m``) and, optionally, a manifest ``lot.toml``::

    [lot]
    id = "2026-117"            # default: the traces' lot_id, else the folder name
    operator = "A. Tester"     # default: the traces' operator
    notes = "free text"

    [auxiliary]                # optional auxiliary data of this lot (override the spec's)
    Y_Pa = 162e3               # e.g. from the lot's indentation relaxation test
    Y_rel_std = 0.02

    [conditions]               # optional: how this lot was tested (shown in the report)
    standard = "ISO 6603-2 (adapted)"
    conditioning_temperature_C = 23.1
    conditioning_humidity_percent = 49
    conditioning_time_h = 24
    density_kg_m3 = 112

The specimen of a trace is the file's ``specimen_id`` attribute (set by ``labqc acquire
--specimen``); without it, the file name ``<specimen>_<n>.<ext>`` (or ``<specimen>-<n>``)
gives the specimen and the impact number; otherwise the file is a specimen of its own.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from labqc.errors import LabqcError
from labqc.io.h5 import read_root_attrs

__all__ = ["LotFile", "LotInput", "discover_lot", "TRACE_EXTENSIONS", "MANIFEST_NAME"]

TRACE_EXTENSIONS = (".h5", ".hdf5", ".csv")
MANIFEST_NAME = "lot.toml"
_NAME_RE = re.compile(r"^(?P<specimen>.+?)[_-](?P<impact>\d+)$")
_AUX_KEYS = {"Y_Pa", "Y_rel_std", "lambda_over_E0_per_Pa", "lambda_over_E0_rel_std", "beta",
             "beta_std"}


@dataclass(frozen=True)
class LotFile:
    """One trace file of a lot.

    Attributes
    ----------
    path : Path
    name : str
        File name.
    sha256 : str
        SHA-256 of the file's bytes (hex).
    size : int
        Size [bytes].
    specimen : str
        Specimen ID.
    impact : int or None
        Impact number within the specimen, from the file name.
    specimen_source : str
        ``file attribute``, ``file name`` or ``one file per specimen``.
    attrs : dict
        Context attributes read from a labqc ``.h5`` file (``specimen_id``, ``lot_id``,
        ``operator``, ``created_utc``, ``status``, ``end_reason``, ``kind``, ``replay_of``,
        ``replay_of_sha256``, ``acquisition_id``; text), empty otherwise.
    """

    path: Path
    name: str
    sha256: str
    size: int
    specimen: str
    impact: int | None
    specimen_source: str
    attrs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LotInput:
    """The lot folder as found on disk.

    Attributes
    ----------
    directory : Path
    lot_id : str
    lot_id_source : str
        ``option``, ``lot.toml``, ``trace files`` or ``folder name``.
    operator : str
    files : tuple of LotFile
        Sorted by specimen, impact number and name.
    manifest : dict
        The parsed ``lot.toml`` (empty if absent).
    auxiliary : dict
        Auxiliary data of the lot (``[auxiliary]`` of the manifest).
    notes : tuple of str
        Remarks on the lot's content (inconsistent lot IDs, ignored files).
    """

    directory: Path
    lot_id: str
    lot_id_source: str
    operator: str
    files: tuple[LotFile, ...]
    manifest: dict[str, Any] = field(default_factory=dict)
    auxiliary: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def specimens(self) -> tuple[str, ...]:
        """Specimen IDs in order of first appearance."""
        out: list[str] = []
        for f in self.files:
            if f.specimen not in out:
                out.append(f.specimen)
        return tuple(out)


def _natural(s: str):
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", s)]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: Root attributes of a labqc trace file kept in :attr:`LotFile.attrs`.
_CONTEXT_ATTRS = ("specimen_id", "lot_id", "operator", "created_utc", "status", "end_reason",
                  "kind", "replay_of", "replay_of_sha256", "acquisition_id")


def _h5_attrs(path: Path) -> dict[str, Any]:
    """Context attributes of a labqc trace file (also of one whose writer died or still
    writes it); {} if the file cannot be opened."""
    try:
        attrs = read_root_attrs(path)
    except Exception:  # noqa: BLE001 - a broken file is reported by the analysis, not here
        return {}
    return {k: str(attrs[k]) for k in _CONTEXT_ATTRS if k in attrs}


#: ``[conditions]`` keys of ``lot.toml`` and their allowed ranges (the spec's keys).
_CONDITION_KEYS = {"conditioning_temperature_C": (-100.0, 300.0),
                   "conditioning_humidity_percent": (0.0, 100.0),
                   "conditioning_time_h": (0.0, 1e5), "density_kg_m3": (0.0, 1e5)}


def _check_conditions(path: Path, cond: Any) -> None:
    if not isinstance(cond, dict):
        raise LabqcError(f"{path}: [conditions] must be a table")
    allowed = sorted({"standard", *_CONDITION_KEYS})
    for k, v in cond.items():
        if k == "standard":
            if not isinstance(v, str) or not v.strip():
                raise LabqcError(f"{path}: conditions.standard = {v!r} must be a non-empty "
                                 "string")
            continue
        if k not in _CONDITION_KEYS:
            raise LabqcError(f"{path}: unknown key conditions.{k}; allowed: "
                             + ", ".join(allowed))
        lo, hi = _CONDITION_KEYS[k]
        if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
            raise LabqcError(f"{path}: conditions.{k} = {v!r} must be a number in "
                             f"[{lo:g}, {hi:g}]")


def _read_manifest(path: Path) -> dict[str, Any]:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise LabqcError(f"{path}: not valid TOML ({exc})") from None
    extra = sorted(set(data) - {"lot", "auxiliary", "conditions"})
    if extra:
        raise LabqcError(f"{path}: unknown table [{extra[0]}]; allowed: [lot], [auxiliary], "
                         "[conditions]")
    _check_conditions(path, data.get("conditions", {}))
    lot = data.get("lot", {})
    if not isinstance(lot, dict):
        raise LabqcError(f"{path}: [lot] must be a table")
    bad = sorted(set(lot) - {"id", "operator", "notes", "date"})
    if bad:
        raise LabqcError(f"{path}: unknown key lot.{bad[0]}; allowed: id, operator, notes, date")
    for k in ("id", "operator", "notes"):
        if k in lot and not isinstance(lot[k], str):
            raise LabqcError(f"{path}: lot.{k} must be a string, got {lot[k]!r}")
    aux = data.get("auxiliary", {})
    if not isinstance(aux, dict):
        raise LabqcError(f"{path}: [auxiliary] must be a table")
    bad = sorted(set(aux) - _AUX_KEYS)
    if bad:
        raise LabqcError(f"{path}: unknown key auxiliary.{bad[0]}; allowed: "
                         + ", ".join(sorted(_AUX_KEYS)))
    for k, v in aux.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise LabqcError(f"{path}: auxiliary.{k} = {v!r} must be a number > 0")
    if "date" in lot:  # a TOML date or datetime: kept as ISO text (JSON-able)
        lot["date"] = lot["date"].isoformat() if hasattr(lot["date"], "isoformat") else str(
            lot["date"])
    return data


def discover_lot(lot_dir: str | Path, *, lot_id: str | None = None,
                 operator: str | None = None) -> LotInput:
    """Find the trace files of a lot folder and assign them to specimens.

    Parameters
    ----------
    lot_dir : path
        The lot folder (not searched recursively); made absolute (``LotInput.directory`` and
        every ``LotFile.path``), so that worker processes in another working folder, or on
        another machine mounting the folder at the same path, find the files.
    lot_id, operator : str, optional
        Override the manifest and the files' attributes.

    Raises
    ------
    LabqcError
        The folder does not exist or holds no trace file; a bad ``lot.toml``.
    """
    d = Path(lot_dir).absolute()  # workers (Dask, other machines) have their own cwd
    if not d.is_dir():
        raise LabqcError(f"lot folder {d} does not exist or is not a folder")
    manifest: dict[str, Any] = {}
    mpath = d / MANIFEST_NAME
    if mpath.is_file():
        manifest = _read_manifest(mpath)
    notes: list[str] = []
    paths = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() in TRACE_EXTENSIONS)
    if not paths:
        raise LabqcError(f"no trace files ({', '.join(TRACE_EXTENSIONS)}) in the lot folder {d}")
    files: list[LotFile] = []
    for p in paths:
        attrs = _h5_attrs(p) if p.suffix.lower() in (".h5", ".hdf5") else {}
        m = _NAME_RE.match(p.stem)
        impact = int(m.group("impact")) if m else None
        if attrs.get("specimen_id", "").strip():
            specimen, source = attrs["specimen_id"].strip(), "file attribute"
        elif m:
            specimen, source = m.group("specimen"), "file name"
        else:
            specimen, source = p.stem, "one file per specimen"
        files.append(LotFile(path=p, name=p.name, sha256=_sha256(p), size=p.stat().st_size,
                             specimen=specimen, impact=impact, specimen_source=source,
                             attrs=attrs))
    files.sort(key=lambda f: (_natural(f.specimen), f.impact if f.impact is not None else -1,
                              _natural(f.name)))

    lot_meta = manifest.get("lot", {})
    ids = sorted({f.attrs["lot_id"].strip() for f in files if f.attrs.get("lot_id", "").strip()})
    if lot_id:
        lid, src = lot_id, "option"
    elif lot_meta.get("id"):
        lid, src = lot_meta["id"], MANIFEST_NAME
    elif len(ids) == 1:
        lid, src = ids[0], "trace files"
    else:
        lid, src = d.resolve().name, "folder name"
    if len(ids) > 1:
        notes.append(f"the trace files name {len(ids)} different lots ({', '.join(ids)}); "
                     f"the lot is taken as {lid!r} ({src})")
    ops = sorted({f.attrs["operator"].strip() for f in files if f.attrs.get("operator", "")
                  .strip()})
    op = operator or lot_meta.get("operator") or ", ".join(ops)
    return LotInput(directory=d, lot_id=str(lid), lot_id_source=src, operator=str(op or ""),
                    files=tuple(files), manifest=manifest,
                    auxiliary={k: float(v) for k, v in manifest.get("auxiliary", {}).items()},
                    notes=tuple(notes))
