"""Rig and sensor calibration files (TOML) -- the names kept from before :mod:`labqc.rig`.

The rig description and its loader live in :mod:`labqc.rig`; this module re-exports them
under their earlier names: ``RigCalibration`` is :class:`labqc.rig.Rig`,
``SensorCalibration`` is :class:`labqc.rig.Sensor`, ``SpecimenInfo`` is
:class:`labqc.rig.Specimen`.
"""

from labqc.rig import Rig as RigCalibration
from labqc.rig import Sensor as SensorCalibration
from labqc.rig import Specimen as SpecimenInfo
from labqc.rig import load_rig, load_sensor, parse_rig, reference_rig, reference_rig_path

__all__ = [
    "RigCalibration",
    "SensorCalibration",
    "SpecimenInfo",
    "load_rig",
    "load_sensor",
    "parse_rig",
    "reference_rig",
    "reference_rig_path",
]
