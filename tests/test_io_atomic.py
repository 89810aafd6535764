"""Atomic output (labqc.io.atomic): complete or old file, never half-written or redirected."""

from __future__ import annotations

import os
import stat

import pytest

from labqc.errors import LabqcError
from labqc.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_write_text_and_bytes_round_trip(tmp_path):
    p = atomic_write_text(tmp_path / "sub" / "a.txt", "x = 1\r\nµ\n")
    assert p == tmp_path / "sub" / "a.txt"
    assert p.read_bytes() == "x = 1\r\nµ\n".encode(), "text is written as given, UTF-8"
    big = bytes(range(256)) * 40_000  # 10 MB: more than one os.write may take
    q = atomic_write_bytes(tmp_path / "b.bin", big)
    assert q.read_bytes() == big
    assert _names(tmp_path) == ["b.bin", "sub"] and _names(tmp_path / "sub") == ["a.txt"]


@pytest.mark.parametrize("writer", ["text", "path"])
def test_planted_symlink_at_old_temp_names_is_not_followed(tmp_path, writer):
    # the old writers used predictable names: .NAME.PID.tmp (qc.files), .NAME.tmp-PID
    # (library store) and NAME.tmp (builder checkpoint). Plant links there to a victim file.
    victim = tmp_path / "victim.txt"
    victim.write_text("precious", encoding="utf-8")
    target = tmp_path / "out.json"
    planted = [tmp_path / f".out.json.{os.getpid()}.tmp", tmp_path / f".out.json.tmp-{os.getpid()}",
               tmp_path / "out.json.tmp"]
    for link in planted:
        link.symlink_to(victim)
    if writer == "text":
        atomic_write_text(target, "new")
    else:
        with atomic_path(target) as tmp:
            assert tmp.is_file() and not tmp.is_symlink(), "the temporary file is our own"
            assert tmp not in planted
            tmp.write_text("new", encoding="utf-8")
    assert victim.read_text(encoding="utf-8") == "precious", "the link was followed"
    assert target.read_text(encoding="utf-8") == "new" and not target.is_symlink()
    assert all(link.is_symlink() for link in planted)
    assert _names(tmp_path) == sorted(["victim.txt", "out.json"] + [p.name for p in planted])


def test_symlink_target_is_replaced_not_written_through(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious", encoding="utf-8")
    target = tmp_path / "report.csv"
    target.symlink_to(victim)
    atomic_write_text(target, "a,b\n")
    assert victim.read_text(encoding="utf-8") == "precious"
    assert not target.is_symlink() and target.read_text(encoding="utf-8") == "a,b\n"


def test_failure_leaves_old_file_intact(tmp_path, monkeypatch):
    target = tmp_path / "lib.h5"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old" and _names(tmp_path) == ["lib.h5"]

    def no_rename(src, dst):
        raise OSError("rename refused")

    monkeypatch.setattr(os, "replace", no_rename)
    with pytest.raises(OSError, match="rename refused"):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old" and _names(tmp_path) == ["lib.h5"], \
        "temporary file left behind or target touched"


def test_directory_target_is_refused_up_front(tmp_path):
    (tmp_path / "out.pdf").mkdir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(LabqcError, match="is a directory"):
        atomic_write_text(tmp_path / "out.pdf", "x")
    with pytest.raises(LabqcError, match="is a directory"):
        with atomic_path(tmp_path):
            pytest.fail("the block must not run for a directory target")
    with pytest.raises(LabqcError, match="is not a directory"):
        atomic_write_text(tmp_path / "file" / "x.txt", "x")
    assert _names(tmp_path) == ["file", "out.pdf"] and _names(tmp_path / "out.pdf") == []


def test_permissions_follow_replaced_file_or_umask(tmp_path):
    old = tmp_path / "shared.txt"
    old.write_text("a")
    old.chmod(0o640)
    atomic_write_text(old, "b")
    assert stat.S_IMODE(old.stat().st_mode) == 0o640, "mode of the replaced file kept"
    mask = os.umask(0o022)
    try:
        new = atomic_write_text(tmp_path / "new.txt", "c")
    finally:
        os.umask(mask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o644, "new file: 0o666 & ~umask, not 0o600"


def test_temporary_names_are_unique(tmp_path):
    target = tmp_path / "x.txt"
    with atomic_path(target) as a, atomic_path(target) as b:
        assert a != b and a.parent == b.parent == tmp_path
        assert a.name.startswith(".x.txt.") and a.name.endswith(".tmp")
        a.write_text("a")
        b.write_text("b")
    assert target.read_text() == "a", "the last block to finish (the outer one) wins"


def test_qc_files_keeps_its_names():
    from labqc.qc import files

    assert files.atomic_path is atomic_path and files.atomic_write_text is atomic_write_text
