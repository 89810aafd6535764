"""Master-curve library: dimensionless groups, grids, sweep builder (local/Dask), HDF5 format,
interpolation with error estimates, the bundled library file and its plots.

``groups`` (THE definitions of the Π groups and Hertz scales), ``grid`` (tables and axes),
``builder`` (``build_library``), ``store`` (HDF5 schema), ``interp`` (interpolation, error
estimate), ``lookup`` (``load_library``, ``MasterCurveLibrary``), ``plots`` (figures).
Dask and matplotlib are imported only when used.
"""

from labqc.library.builder import BuildReport, BuildSettings, build_library, bundled_path
from labqc.library.grid import GridSpec, TableSpec, default_grid, quick_grid
from labqc.library import groups as _groups
from labqc.library.groups import RESPONSES, ElasticScales, elastic_scales, pi_groups
from labqc.library.lookup import MasterCurveLibrary, load_library


def __getattr__(name: str):
    # MODELS, SHAPE_KEYS, MODULUS_KEYS follow the model registry (computed at each access)
    if name in ("MODELS", "SHAPE_KEYS", "MODULUS_KEYS"):
        return getattr(_groups, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "load_library",
    "MasterCurveLibrary",
    "build_library",
    "BuildSettings",
    "BuildReport",
    "bundled_path",
    "GridSpec",
    "TableSpec",
    "default_grid",
    "quick_grid",
    "MODELS",
    "SHAPE_KEYS",
    "MODULUS_KEYS",
    "RESPONSES",
    "ElasticScales",
    "elastic_scales",
    "pi_groups",
]
