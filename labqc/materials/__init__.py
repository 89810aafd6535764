"""Linear viscoelastic creep laws: J, int J, R(t), R*(omega), tan delta, Dirichlet series.

Models ``Maxwell`` (MX), ``SLS``, ``PowerLaw`` (PL), ``SRKV``, ``LogCreep`` (LOG), ``Prony``,
``Elastic``, ``FractionalZener`` (FZ) and the factory ``material(name, **params)``;
``DirichletSeries`` (creep series with a measured error bound); ``mittag_leffler``; exact
Prony <-> Dirichlet interconversion.
"""

from labqc.materials.base import Material
from labqc.materials.dirichlet import TERMS_PER_DECADE, DirichletSeries, fit_dirichlet
from labqc.materials.fractional import FractionalZener
from labqc.materials.interconversion import dirichlet_to_prony, prony_to_dirichlet
from labqc.materials.mittag_leffler import mittag_leffler
from labqc.materials.models import (
    SLS,
    SRKV,
    Elastic,
    LogCreep,
    Maxwell,
    PowerLaw,
    Prony,
    material,
)
from labqc.materials.registry import registered_models as _registered_models

__all__ = [
    "Material",
    "Maxwell",
    "SLS",
    "PowerLaw",
    "SRKV",
    "LogCreep",
    "Prony",
    "Elastic",
    "FractionalZener",
    "material",
    "MODEL_NAMES",
    "DirichletSeries",
    "TERMS_PER_DECADE",
    "fit_dirichlet",
    "mittag_leffler",
    "prony_to_dirichlet",
    "dirichlet_to_prony",
]


def __getattr__(name: str):
    # MODEL_NAMES follows the registry (models registered after this import included)
    if name == "MODEL_NAMES":
        return _registered_models()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
