"""Instrument drivers (laser displacement sensor, sled launcher) and the simulated rig.

``sensor`` (the ``Sensor`` protocol acquisition uses), ``registry`` (sensor model -> driver
class), ``optoncdt`` (ILD1420-class laser sensor: codec and driver), ``launcher`` (sled
launcher), ``errors``, ``testing`` (byte-level protocol tests), ``sim`` (``sim://`` and
``replay://`` pyserial URL handlers, firmware emulation, physics, pty bridge). See
``drivers/README.md``.
"""

__all__: list[str] = []
