"""Graded structured mesh of a cylindrical specimen (axisymmetric half-section).

The specimen occupies ``0 <= r <= radius`` and ``-thickness <= z <= 0`` (top surface at
``z = 0``, base at ``z = -thickness``). The mesh is the tensor product of two graded 1-D
partitions. Each one is uniform with spacing ``h0 = contact_radius / resolution`` over the
fine zone (the candidate contact zone ``r <= contact_radius`` radially, the same length in
depth) and coarsens beyond it following the mesh-size function

    h(x) = (contact_radius + growth * (x - contact_radius)) / resolution,

i.e. geometric growth with ratio ``exp(growth / resolution)`` per cell. Because every cell
size scales with ``1 / resolution``, refining ``resolution`` refines the whole mesh uniformly,
which is what a convergence study needs. The number of cells grows only logarithmically with
the specimen size, so a "very thick" specimen (1000 contact radii) stays cheap.

A mesh knows geometry only: nodes, nine-node connectivity, and the node sets of the
boundaries (axis, top, lateral face, base) and of the candidate contact nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from labqc.errors import LabqcError

__all__ = ["DEFAULT_GROWTH", "SpecimenMesh", "check_geometry", "graded_edges", "specimen_mesh"]

#: Default growth parameter of the mesh-size function (dimensionless).
DEFAULT_GROWTH = 6.0


def graded_edges(length: float, fine_length: float, cells_fine: int, growth: float) -> np.ndarray:
    """Cell boundaries of a graded 1-D partition of ``[0, length]``.

    Parameters
    ----------
    length : float
        Total length, m.
    fine_length : float
        Length of the uniform fine zone starting at 0, m.
    cells_fine : int
        Number of cells in the fine zone (sets ``h0 = fine_length / cells_fine``).
    growth : float
        Growth parameter ``g`` of the mesh-size function (``h = (a + g (x - a)) / n``),
        ``g >= 0``; ``g = 0`` keeps the spacing uniform.

    Returns
    -------
    ndarray
        Increasing boundaries, first 0, last ``length`` (m).
    """
    a = float(fine_length)
    n = int(cells_fine)
    if length <= a * (1.0 + 1e-12):
        m = max(int(math.ceil(n * length / a - 1e-9)), 2)
        return np.linspace(0.0, length, m + 1)
    fine = np.linspace(0.0, a, n + 1)
    if growth <= 0.0:
        m = int(math.ceil(n * (length - a) / a - 1e-9))
        coarse = np.linspace(a, length, m + 1)
    else:
        # cell index k(x) of the continuous mesh-size function, rounded up to whole cells
        k_total = (n / growth) * math.log1p(growth * (length - a) / a)
        m = max(int(math.ceil(k_total - 1e-9)), 1)
        j = np.arange(m + 1)
        coarse = a + (a / growth) * np.expm1(growth * k_total * j / (m * n))
        coarse[-1] = length
    return np.concatenate([fine, coarse[1:]])


def _refine(edges: np.ndarray) -> np.ndarray:
    """Node lines of a quadratic mesh: cell boundaries and cell midpoints."""
    out = np.empty(2 * edges.size - 1)
    out[0::2] = edges
    out[1::2] = 0.5 * (edges[:-1] + edges[1:])
    return out


@dataclass(frozen=True, eq=False)
class SpecimenMesh:
    """Structured nine-node mesh of a cylindrical specimen; geometry only.

    Attributes
    ----------
    radius, thickness, contact_radius : float
        Specimen radius ``Rs``, thickness ``H`` and radius of the fine (candidate contact)
        zone, m.
    resolution : int
        Cells across ``contact_radius``.
    growth : float
        Growth parameter of the mesh-size function (dimensionless).
    r_edges, z_edges : ndarray
        Cell boundaries along r (increasing from 0) and along z (decreasing from 0), m.
    nodes : ndarray, shape (N, 2)
        Node coordinates ``(r, z)``, m. Node ``(i, j)`` (i along r, j downward from the top)
        has index ``j * n_r + i``.
    elements : ndarray, shape (E, 9)
        Connectivity in the local order of :mod:`labqc.fe.elements`.
    """

    radius: float
    thickness: float
    contact_radius: float
    resolution: int
    growth: float
    r_edges: np.ndarray = field(repr=False)
    z_edges: np.ndarray = field(repr=False)
    nodes: np.ndarray = field(repr=False)
    elements: np.ndarray = field(repr=False)

    @property
    def n_r(self) -> int:
        """Number of node lines along r."""
        return 2 * (self.r_edges.size - 1) + 1

    @property
    def n_z(self) -> int:
        """Number of node lines along z."""
        return 2 * (self.z_edges.size - 1) + 1

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        return self.elements.shape[0]

    @property
    def top_nodes(self) -> np.ndarray:
        """Nodes on the top surface ``z = 0``, ordered by increasing r."""
        return np.arange(self.n_r)

    @property
    def base_nodes(self) -> np.ndarray:
        """Nodes on the base ``z = -thickness``."""
        return (self.n_z - 1) * self.n_r + np.arange(self.n_r)

    @property
    def axis_nodes(self) -> np.ndarray:
        """Nodes on the symmetry axis ``r = 0``."""
        return np.arange(self.n_z) * self.n_r

    @property
    def lateral_nodes(self) -> np.ndarray:
        """Nodes on the lateral face ``r = radius``."""
        return np.arange(self.n_z) * self.n_r + self.n_r - 1

    @property
    def candidate_nodes(self) -> np.ndarray:
        """Top-surface nodes with ``r <= contact_radius`` (the candidate contact nodes)."""
        n_fine = 2 * int(np.searchsorted(self.r_edges, self.contact_radius * (1 - 1e-12))) + 1
        return np.arange(n_fine)

    def element_coords(self) -> np.ndarray:
        """Nodal coordinates per element, shape (E, 9, 2), m."""
        return self.nodes[self.elements]


def check_geometry(radius, thickness, contact_radius) -> tuple[float, float, float]:
    """Validated (radius, thickness, contact_radius) [m] of an FE specimen, with one clear
    message for each way they can be wrong."""
    vals = []
    for name, value in (("radius", radius), ("thickness", thickness)):
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = float("nan")
        if not (math.isfinite(v) and v > 0.0):
            raise LabqcError(
                f"specimen {name} must be a finite positive length in m for the FE model "
                f"(thickness <= 0 is impossible; use the half-space solver for an infinite "
                f"specimen), got {value!r}"
            )
        vals.append(v)
    radius, thickness = vals
    try:
        contact_radius = float(contact_radius)
    except (TypeError, ValueError):
        contact_radius = float("nan")
    if not (math.isfinite(contact_radius) and 0.0 < contact_radius < radius):
        raise LabqcError(
            f"contact zone radius must satisfy 0 < contact_radius < specimen radius "
            f"({radius!r} m), got {contact_radius!r} m: the contact would run into the "
            "lateral face"
        )
    return radius, thickness, contact_radius


def specimen_mesh(
    radius: float,
    thickness: float,
    contact_radius: float,
    resolution: int,
    growth: float = DEFAULT_GROWTH,
) -> SpecimenMesh:
    """Build the graded nine-node mesh of a cylindrical specimen.

    Parameters
    ----------
    radius : float
        Specimen radius ``Rs``, m (> 0, finite).
    thickness : float
        Specimen thickness ``H``, m (> 0, finite).
    contact_radius : float
        Radius ``a_c`` of the candidate contact zone, m (``0 < a_c < Rs``). The mesh is uniform
        with spacing ``a_c / resolution`` for ``r <= a_c`` and depth ``<= a_c``.
    resolution : int
        Cells across ``a_c`` (2 ... 400).
    growth : float, optional
        Growth parameter of the mesh-size function (0 ... 50), default
        :data:`DEFAULT_GROWTH`.

    Returns
    -------
    SpecimenMesh
    """
    radius, thickness, contact_radius = check_geometry(radius, thickness, contact_radius)
    if int(resolution) != resolution or not 2 <= resolution <= 400:
        raise LabqcError(f"resolution must be an integer in 2 ... 400, got {resolution!r}")
    if not (math.isfinite(growth) and 0.0 <= growth <= 50.0):
        raise LabqcError(f"growth must be in 0 ... 50, got {growth!r}")
    resolution = int(resolution)
    r_edges = graded_edges(radius, contact_radius, resolution, growth)
    depth_edges = graded_edges(thickness, contact_radius, resolution, growth)
    z_edges = -depth_edges
    r_lines = _refine(r_edges)
    z_lines = _refine(z_edges)
    n_r = r_lines.size
    rr, zz = np.meshgrid(r_lines, z_lines, indexing="xy")  # (n_z, n_r)
    nodes = np.column_stack([rr.ravel(), zz.ravel()])

    ne_r, ne_z = r_edges.size - 1, z_edges.size - 1
    ie, je = np.meshgrid(np.arange(ne_r), np.arange(ne_z), indexing="xy")
    i0 = (2 * ie).ravel()
    j0 = (2 * je).ravel()

    def nid(di, dj):
        return (j0 + dj) * n_r + (i0 + di)

    # local order: 0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left, 4 bottom-mid,
    # 5 right-mid, 6 top-mid, 7 left-mid, 8 centre (j grows downward, so "bottom" is dj=2)
    elements = np.column_stack(
        [
            nid(0, 2),
            nid(2, 2),
            nid(2, 0),
            nid(0, 0),
            nid(1, 2),
            nid(2, 1),
            nid(1, 0),
            nid(0, 1),
            nid(1, 1),
        ]
    ).astype(np.int64)
    return SpecimenMesh(
        radius=float(radius),
        thickness=float(thickness),
        contact_radius=float(contact_radius),
        resolution=resolution,
        growth=float(growth),
        r_edges=r_edges,
        z_edges=z_edges,
        nodes=nodes,
        elements=elements,
    )
