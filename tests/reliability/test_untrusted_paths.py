"""Paths read from data files are not trusted: a stored rig text opens no file outside its
data file's folder, and every TOML read is a small regular file."""

import os
import shutil

import h5py
import pytest
from typer.testing import CliRunner

from labqc._toml import read_limited
from labqc.cli import app
from labqc.errors import LabqcError
from labqc.qc.spec import load_spec
from labqc.rig import load_rig, load_sensor, parse_rig

runner = CliRunner()
SENSOR = '[sensor]\nmodel = "ILD1420-50"\nmeasuring_range_m = 0.05\nsign = 1\n'
RIG_HEAD = '[rig]\nname = "r"\nM_kg = 6.28\nR_m = 0.025\nfriction_N = 0.4\n'


def _with_stored_rig(shot, tmp_path, text):
    path = tmp_path / "edited.h5"
    shutil.copy(shot, path)
    with h5py.File(path, "r+") as f:
        f["entry/instrument/calibration"].attrs["rig_toml"] = text
    return path


@pytest.mark.parametrize("ref", ["/dev/zero", "../../../etc/passwd", "sensor.toml"])
def test_analyse_refuses_a_sensor_file_named_by_a_stored_rig(shot, tmp_path, ref):
    (tmp_path / "sensor.toml").write_text(SENSOR)  # even one beside the trace: analyse
    path = _with_stored_rig(shot, tmp_path, RIG_HEAD + f'sensor_file = "{ref}"\n')
    res = runner.invoke(app, ["analyse", str(path)])
    assert res.exit_code == 1, res.output
    assert f"rig.sensor_file = '{ref}' names a file" in res.output, res.output
    assert "Traceback" not in res.output


def test_parse_rig_reads_a_sensor_file_only_inside_the_given_folder(tmp_path):
    (tmp_path / "sensor.toml").write_text(SENSOR)
    rig = parse_rig(RIG_HEAD + 'sensor_file = "sensor.toml"\n', source="stored",
                    base_dir=tmp_path)
    assert rig.sensor.model == "ILD1420-50"
    for ref in ("/dev/zero", "../sensor.toml", str(tmp_path / "sensor.toml")):
        with pytest.raises(LabqcError, match="outside the data file's folder"):
            parse_rig(RIG_HEAD + f'sensor_file = "{ref}"\n', source="stored",
                      base_dir=tmp_path)
    (tmp_path / "big.toml").write_text(SENSOR + "#" * 70_000 + "\n")
    with pytest.raises(LabqcError, match="larger than 64000 bytes"):
        parse_rig(RIG_HEAD + 'sensor_file = "big.toml"\n', source="stored", base_dir=tmp_path)


def test_a_rig_file_may_still_name_its_sensor_file(tmp_path):
    (tmp_path / "sensor.toml").write_text(SENSOR)
    (tmp_path / "rig.toml").write_text(RIG_HEAD + 'sensor_file = "sensor.toml"\n')
    assert load_rig(tmp_path / "rig.toml").sensor.measuring_range == 0.05


@pytest.mark.parametrize("loader, what", [(load_rig, "calibration file"),
                                          (load_sensor, "calibration file"),
                                          (load_spec, "spec file")])
def test_toml_readers_refuse_devices_fifos_folders_and_huge_files(tmp_path, loader, what):
    with pytest.raises(LabqcError, match=f"{what} /dev/zero is not a regular file"):
        loader("/dev/zero")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it for reading must not wait for a writer
    with pytest.raises(LabqcError, match="is not a regular file"):
        loader(fifo)
    with pytest.raises(LabqcError, match="is a folder"):
        loader(tmp_path)
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 110_000)
    with pytest.raises(LabqcError, match="larger than 1000000 bytes"):
        loader(big)


def test_read_limited_reads_a_small_file_whole(tmp_path):
    p = tmp_path / "a.toml"
    p.write_bytes(b"x" * 1000)
    assert read_limited(p, "file", limit=1000) == b"x" * 1000
    with pytest.raises(LabqcError, match="larger than 999 bytes"):
        read_limited(p, "file", limit=999)
