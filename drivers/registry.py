"""Which driver serves which sensor model: one line per driver in :data:`DRIVERS`.

Model names are matched case-insensitively against shell-style patterns (``ILD1420-*``);
the rig file's ``[sensor] model`` picks the driver. A driver is named ``"module:Class"`` and
imported only when asked for, so this module imports no driver.

>>> driver_for("ILD1420-50").__name__
'ILD1420'
"""

from __future__ import annotations

import importlib
from fnmatch import fnmatchcase

from drivers.errors import DriverError
from drivers.sensor import missing_members

__all__ = ["DRIVERS", "driver_for", "register", "unregister", "known_models"]

#: Sensor model pattern -> driver class (or ``"module:Class"``). A new sensor adds one line.
DRIVERS: dict[str, type | str] = {
    "ILD1420-*": "drivers.optoncdt.ild1420:ILD1420",
    "ILD2300-*": "drivers.optoncdt.ild2300:ILD2300",
}


def _load(ref: type | str) -> type:
    if not isinstance(ref, str):
        return ref
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def _check(pattern: str, cls: type) -> None:
    missing = missing_members(cls)
    if missing:
        raise DriverError(f"driver {getattr(cls, '__name__', cls)!r} for sensor models "
                          f"{pattern!r} lacks the Sensor member(s) {', '.join(missing)}")


def known_models() -> tuple[str, ...]:
    """The model patterns a driver is registered for."""
    return tuple(DRIVERS)


def driver_for(model: str) -> type:
    """The driver class for a sensor model name (the most recently registered match wins).

    Raises
    ------
    DriverError
        No pattern matches ``model``, or the matching class is not a :class:`Sensor` driver.
    """
    for pattern in reversed(DRIVERS):
        if fnmatchcase(str(model).upper(), pattern.upper()):
            cls = _load(DRIVERS[pattern])
            _check(pattern, cls)
            return cls
    raise DriverError(f"no driver for sensor model {model!r}; drivers exist for "
                      f"{', '.join(DRIVERS) or 'no model'} (drivers/registry.py)")


def register(pattern: str, driver: type | str) -> None:
    """Serve the models matching ``pattern`` with ``driver`` (a class or ``"module:Class"``).

    Registering a pattern again replaces its driver and makes it the most recent match.
    """
    if not isinstance(pattern, str) or not pattern.strip():
        raise DriverError(f"a sensor model pattern must be a non-empty string; got {pattern!r}")
    if not isinstance(driver, str):
        _check(pattern, driver)
    DRIVERS.pop(pattern, None)
    DRIVERS[pattern] = driver


def unregister(pattern: str) -> None:
    """Forget the driver registered for ``pattern`` (nothing happens if there is none)."""
    DRIVERS.pop(pattern, None)
