"""Condensation of the specimen onto the elastic compliance of its candidate contact nodes.

For unit Young's modulus (E = 1 Pa) and a given Poisson ratio, the surface compliance
``C[i, j]`` (m/N) is the downward displacement of top-surface node ``i`` caused by a unit
downward ring force (total force 1 N) on node ``j``, with the base bonded or frictionless,
the axis and the lateral face as described in :mod:`labqc.fe.assembly`. The stiffness matrix
is factorised once (sparse LU in symmetric mode) and solved for all candidate nodes at once.

With constant Poisson ratio the displacements of a linear viscoelastic specimen are
``w(t) = C (J * df)(t)`` with the creep compliance ``J`` (1/Pa) in place of ``1/E``.

Scaling: the FE solution is exactly homogeneous, ``C`` of a specimen scaled by a length
factor ``s`` is ``C / s``. The disk cache (:mod:`labqc.fe.cache`) therefore stores the
dimensionless ``C * contact_radius`` keyed by the ratios ``radius / contact_radius`` and
``thickness / contact_radius``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.fe.assembly import BASES, assemble_stiffness, constrained_dofs
from labqc.fe.mesh import DEFAULT_GROWTH, check_geometry, specimen_mesh

__all__ = [
    "DEFAULT_RESOLUTION",
    "SurfaceCompliance",
    "build_compliance",
    "check_poisson",
    "surface_compliance",
]

#: Default number of cells across the candidate contact zone radius.
DEFAULT_RESOLUTION = 24


def check_poisson(nu: float) -> float:
    """Validate a Poisson ratio: the FE model accepts ``-1 < nu < 0.5``."""
    try:
        nu = float(nu)
    except (TypeError, ValueError):
        raise LabqcError(f"Poisson ratio must be a number in (-1, 0.5), got {nu!r}") from None
    if not (math.isfinite(nu) and -1.0 < nu < 0.5):
        raise LabqcError(
            f"Poisson ratio must satisfy -1 < nu < 0.5 for the FE model (0.5 is "
            f"incompressible and not supported; elements are locking-free up to 0.49), "
            f"got {nu!r}"
        )
    return nu


@dataclass(frozen=True, eq=False)
class SurfaceCompliance:
    """Elastic compliance of the candidate contact nodes of a cylindrical specimen.

    Attributes
    ----------
    r : ndarray, shape (n,)
        Radii of the candidate contact nodes (top surface, ``r <= contact_radius``), m.
    C : ndarray, shape (n, n)
        Symmetric positive-definite compliance for ``E = 1 Pa``, m/N: downward displacement
        of node ``i`` per newton of total downward ring force on node ``j``. For modulus
        ``E`` divide by ``E``.
    radius, thickness, contact_radius : float
        Specimen radius ``Rs``, thickness ``H`` and candidate zone radius ``a_c``, m.
    nu : float
        Poisson ratio.
    base : str
        ``"bonded"`` or ``"frictionless"``.
    resolution : int
        Cells across ``a_c``.
    growth : float
        Mesh growth parameter.
    n_dofs, n_elements : int
        Size of the FE model (free dofs, elements).
    build_time_s : float
        Wall time of assembly + factorisation + solves when the matrix was built, s.
    from_cache : bool
        Whether this object was loaded from the disk cache.
    version : str
        labqc version that built the matrix.
    """

    r: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    radius: float
    thickness: float
    contact_radius: float
    nu: float
    base: str
    resolution: int
    growth: float
    n_dofs: int
    n_elements: int
    build_time_s: float
    from_cache: bool = False
    version: str = __version__

    @property
    def n(self) -> int:
        """Number of candidate contact nodes."""
        return self.r.size

    @property
    def settings(self) -> dict:
        """The settings that define the matrix (for provenance records)."""
        return {
            "radius_m": self.radius,
            "thickness_m": self.thickness,
            "contact_radius_m": self.contact_radius,
            "nu": self.nu,
            "base": self.base,
            "resolution": self.resolution,
            "growth": self.growth,
            "element": "Q9 axisymmetric, 3x3 Gauss",
            "n_dofs": self.n_dofs,
            "n_elements": self.n_elements,
            "n_contact_nodes": self.n,
            "version": self.version,
        }


def build_compliance(
    radius: float,
    thickness: float,
    nu: float,
    base: str = "bonded",
    contact_radius: float | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    growth: float = DEFAULT_GROWTH,
) -> SurfaceCompliance:
    """Build the surface compliance by FE condensation (no cache; see ``surface_compliance``).

    Parameters
    ----------
    radius, thickness : float
        Specimen radius ``Rs`` and thickness ``H``, m.
    nu : float
        Poisson ratio, ``-1 < nu < 0.5``.
    base : {"bonded", "frictionless"}
        Base condition.
    contact_radius : float
        Radius of the candidate contact zone ``a_c``, m (``0 < a_c < Rs``).
    resolution : int, optional
        Cells across ``a_c`` (default :data:`DEFAULT_RESOLUTION`); the candidate zone has
        ``2 * resolution + 1`` nodes.
    growth : float, optional
        Mesh growth parameter (see :mod:`labqc.fe.mesh`).

    Returns
    -------
    SurfaceCompliance
    """
    nu = check_poisson(nu)
    if base not in BASES:
        raise LabqcError(f"base must be one of {', '.join(map(repr, BASES))}; got {base!r}")
    if contact_radius is None:
        raise LabqcError("contact_radius (radius of the candidate contact zone, m) is required")
    t0 = time.perf_counter()
    mesh = specimen_mesh(radius, thickness, contact_radius, resolution, growth)
    K = assemble_stiffness(mesh, nu, 1.0)
    fixed = constrained_dofs(mesh, base)
    ndof = K.shape[0]
    free = np.ones(ndof, dtype=bool)
    free[fixed] = False
    free_index = np.full(ndof, -1, dtype=np.int64)
    free_index[free] = np.arange(int(free.sum()))
    Kff = K[free][:, free].tocsc()
    lu = spla.splu(
        Kff,
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    cand = mesh.candidate_nodes
    cdofs = free_index[2 * cand + 1]
    rhs = np.zeros((Kff.shape[0], cand.size))
    rhs[cdofs, np.arange(cand.size)] = 1.0
    X = lu.solve(rhs)
    C = X[cdofs, :]
    asym = np.max(np.abs(C - C.T)) / np.max(np.abs(C))
    if not asym < 1e-8:
        raise RuntimeError(f"condensed compliance is not symmetric (relative {asym:.2e})")
    C = 0.5 * (C + C.T)
    elapsed = time.perf_counter() - t0
    return SurfaceCompliance(
        r=mesh.nodes[cand, 0].copy(),
        C=C,
        radius=float(radius),
        thickness=float(thickness),
        contact_radius=float(contact_radius),
        nu=nu,
        base=base,
        resolution=int(resolution),
        growth=float(growth),
        n_dofs=int(Kff.shape[0]),
        n_elements=mesh.n_elements,
        build_time_s=elapsed,
    )


# in-process memo of dimensionless matrices: key -> (r, C, info)
_MEMO: dict[str, tuple[np.ndarray, np.ndarray, dict]] = {}
_MEMO_MAX = 32


def surface_compliance(
    radius: float,
    thickness: float,
    nu: float,
    base: str = "bonded",
    contact_radius: float | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    growth: float = DEFAULT_GROWTH,
    cache: bool = True,
) -> SurfaceCompliance:
    """Surface compliance of a specimen, from the disk cache when available.

    The matrix is built (or loaded) for the dimensionless geometry ``contact_radius = 1 m``
    and rescaled by ``1 / contact_radius``; see :mod:`labqc.fe.cache` for the location
    (``LABQC_CACHE_DIR`` overrides ``~/.cache/labqc``).

    Parameters
    ----------
    radius, thickness : float
        Specimen radius ``Rs`` and thickness ``H``, m (finite, > 0).
    nu : float
        Poisson ratio, ``-1 < nu < 0.5``.
    base : {"bonded", "frictionless"}
        Base condition.
    contact_radius : float
        Radius of the candidate contact zone, m (``0 < contact_radius < radius``).
    resolution : int, optional
        Cells across ``contact_radius`` (default :data:`DEFAULT_RESOLUTION`).
    growth : float, optional
        Mesh growth parameter.
    cache : bool, optional
        Use (read and write) the disk cache; default True.

    Returns
    -------
    SurfaceCompliance
    """
    from labqc.fe import cache as _cache

    nu = check_poisson(nu)
    if base not in BASES:
        raise LabqcError(f"base must be one of {', '.join(map(repr, BASES))}; got {base!r}")
    if contact_radius is None:
        raise LabqcError("contact_radius (radius of the candidate contact zone, m) is required")
    # validates the geometry with the user's numbers (clear messages) before scaling
    radius, thickness, contact_radius = check_geometry(radius, thickness, contact_radius)
    params = _cache.dimensionless_params(
        radius, thickness, contact_radius, nu, base, resolution, growth
    )
    key = _cache.cache_key(params)
    entry = _MEMO.get(key) if cache else None
    from_cache = entry is not None
    if entry is None and cache:
        entry = _cache.load_entry(key, params)
        from_cache = entry is not None
    if entry is None:
        unit = build_compliance(
            params["radius_over_contact_radius"],
            params["thickness_over_contact_radius"],
            nu,
            base,
            1.0,
            resolution,
            growth,
        )
        info = {
            "n_dofs": unit.n_dofs,
            "n_elements": unit.n_elements,
            "build_time_s": unit.build_time_s,
            "version": unit.version,
        }
        entry = (unit.r, unit.C, info)
        if cache:
            _cache.save_entry(key, params, unit.r, unit.C, info)
    if cache:
        if len(_MEMO) >= _MEMO_MAX:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = entry
    r_unit, C_unit, info = entry
    a = float(contact_radius)
    return SurfaceCompliance(
        r=r_unit * a,
        C=C_unit / a,
        radius=float(radius),
        thickness=float(thickness),
        contact_radius=a,
        nu=nu,
        base=base,
        resolution=int(resolution),
        growth=float(growth),
        n_dofs=int(info["n_dofs"]),
        n_elements=int(info["n_elements"]),
        build_time_s=float(info["build_time_s"]),
        from_cache=from_cache,
        version=str(info.get("version", __version__)),
    )


