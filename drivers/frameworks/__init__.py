"""The drivers from lab frameworks: PyMeasure and Bluesky/ophyd (optional extras).

``adapters`` (no extra needed): :class:`~drivers.frameworks.adapters.AdapterPort`, the
serial-port calls the drivers make on top of a PyMeasure adapter. ``pymeasure``
(``labqc[pymeasure]``): PyMeasure ``Instrument`` classes for the ILD1420 and the launcher.
``ophyd`` (``labqc[bluesky]``): an ophyd device for the laser position and the shot. See
``docs/frameworks.md``.
"""

__all__: list[str] = []
