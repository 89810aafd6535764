"""The sensor checks before FIRE: the right sensor, a target in view, the sled at rest."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from labqc.acquisition.settings import AcquisitionError

__all__ = ["check_identity", "check_at_rest"]


def check_identity(rig, info, port: str) -> None:
    """The sensor on ``port`` is the rig file's model with its measuring range.

    Parameters
    ----------
    rig : labqc.rig.Rig
    info : drivers.sensor.SensorInfo
        What the sensor said about itself.
    port : str

    Raises
    ------
    AcquisitionError
        Another model, or another (or no) measuring range [m].
    """
    if info.model.upper() != rig.sensor.model.upper():
        raise AcquisitionError(
            f"the sensor on {port} is {info.model!r} but the rig file {rig.source or '(rig)'} "
            f"expects {rig.sensor.model!r}; use the matching calibration file")
    mr = info.measuring_range
    if mr is None or not math.isclose(mr, rig.sensor.measuring_range, rel_tol=1e-6):
        raise AcquisitionError(
            f"the sensor on {port} reports a measuring range of {mr!r} m but the rig file "
            f"expects {rig.sensor.measuring_range} m")


def check_at_rest(pre: dict[str, np.ndarray], settings, error_codes) -> float:
    """Check the pre-trigger block; return the sled's rest position [m] (median).

    Parameters
    ----------
    pre : block
        The pre-trigger samples (``valid``, ``distance``, ``position``).
    settings : AcquisitionSettings
        ``min_valid_fraction``, ``max_rest_motion_m``.
    error_codes : mapping
        The sensor's error values -> meaning, to name the most frequent one.

    Raises
    ------
    AcquisitionError
        Too few valid samples (no target, misaligned) or the sled moving.
    """
    frac = float(np.mean(pre["valid"]))
    if frac < settings.min_valid_fraction:
        bad = Counter(int(v) for v in pre["distance"][~pre["valid"]]).most_common(1)
        code = bad[0][0] if bad else 0
        raise AcquisitionError(
            f"sensor check failed, not fired: only {100 * frac:.0f} % of the pre-trigger "
            f"samples are valid (most frequent error value {code}: "
            f"{error_codes.get(code, '?')}); check the laser's alignment and target")
    xs = pre["position"][pre["valid"]]
    if np.ptp(xs) > settings.max_rest_motion_m:
        raise AcquisitionError(
            f"sensor check failed, not fired: the sled moves by {np.ptp(xs) * 1e3:.2f} mm "
            f"before FIRE (allowed {settings.max_rest_motion_m * 1e3:.2f} mm)")
    return float(np.median(xs))
