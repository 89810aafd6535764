"""One shot on the rig, through the ``drivers.sensor.Sensor`` protocol.

``shot`` (sequencing: check, arm, pre-trigger, fire, record, stop, save; :func:`acquire`),
``settings`` (:class:`AcquisitionSettings`, :class:`AcquisitionError`), ``result``
(:class:`AcquisitionResult`), ``ports`` (:func:`launcher_url_for`), ``check`` (sensor checks
before FIRE), ``convert`` (raw samples -> times, positions, validity), ``append`` (blocks and
their faults into the trace file), ``stop`` (the stop rule), ``quicklook`` (contact detection
and the operator's figure). See ``docs/acquisition.md``.
"""

from __future__ import annotations

from labqc.acquisition.ports import launcher_url_for
from labqc.acquisition.quicklook import detect_contact, quicklook
from labqc.acquisition.result import AcquisitionResult
from labqc.acquisition.settings import AcquisitionError, AcquisitionSettings
from labqc.acquisition.run import acquire, sensor_driver
from labqc.rig import reference_rig

__all__ = [
    "AcquisitionSettings",
    "AcquisitionResult",
    "AcquisitionError",
    "acquire",
    "launcher_url_for",
    "detect_contact",
    "quicklook",
    "sensor_driver",
]


def __getattr__(name: str):
    if name == "COUNTER_MOD":  # deprecated: the counter belongs to the sensor's driver
        import warnings

        warnings.warn("labqc.acquisition.COUNTER_MOD is deprecated; use the sensor driver's "
                      "counter_modulus (drivers.registry.driver_for(model).counter_modulus)",
                      DeprecationWarning, stacklevel=2)
        return sensor_driver(reference_rig()).counter_modulus
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
