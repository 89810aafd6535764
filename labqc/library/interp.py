"""Interpolation of master-curve tables and its a-posteriori error estimate.

Method (documented in ``docs/library.md``):

* x = log10 Pi_tau_theta: piecewise cubic Hermite with Fritsch-Carlson (PCHIP) slopes,
  i.e. monotone between nodes wherever the tabulated data are monotone, no overshoot;
* every other axis (shape parameter in its coordinate, chi, nu): not-a-knot cubic spline
  (smooth, C2) through the valid run of nodes containing the query's cell;
* responses are interpolated as log(value) (all are positive) except Pi_rest, which is
  interpolated linearly because it tends to 0 at the no-rebound limit;
* nodes without a result (no rebound, solver failure) are NaN; a query whose stencil needs
  them returns NaN and the lookup reports why.

Error estimate ("h versus 2h"): each odd-numbered node along an axis is predicted by the
same scheme from the even-numbered nodes only. That coarse-grid error, divided by 2**p
with p = 2 (a deliberately pessimistic order: the schemes are third/fourth order where the
curves are smooth, second order at extrema), is the estimated error of the fine grid in the
neighbouring cells; the contributions of the axes add up. The benchmark checks how often
the true error at random off-grid points exceeds it.
"""

from __future__ import annotations

import numpy as np

from labqc.errors import LabqcError
from labqc.library import _interp_kernels as K

__all__ = [
    "pchip_slopes",
    "TableInterpolator",
    "LOG_RESPONSES",
    "ERROR_ORDER",
    "subgrid_error",
]

#: Responses interpolated as log(value); the others (Pi_rest) linearly.
LOG_RESPONSES = ("Pi_u", "Pi_a", "t_u_theta", "t_a_theta", "t_contact_theta")

#: Convergence order assumed by the error estimate (pessimistic; see module docstring).
ERROR_ORDER = 2


def _pchip_1d(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson slopes of finite data y(x) (n >= 2), as scipy's PchipInterpolator."""
    n = x.size
    h = np.diff(x)
    d = np.diff(y) / h
    m = np.zeros(n)
    if n == 2:
        m[:] = d[0]
        return m
    w1 = 2.0 * h[1:] + h[:-1]
    w2 = h[1:] + 2.0 * h[:-1]
    dl, dr = d[:-1], d[1:]
    same = (np.sign(dl) * np.sign(dr)) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        hm = (w1 + w2) / (w1 / dl + w2 / dr)
    m[1:-1] = np.where(same, hm, 0.0)

    def edge(h0, h1, m0, m1):
        e = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
        if np.sign(e) != np.sign(m0):
            return 0.0
        if np.sign(m0) != np.sign(m1) and abs(e) > abs(3.0 * m0):
            return 3.0 * m0
        return e

    m[0] = edge(h[0], h[1], d[0], d[1])
    m[-1] = edge(h[-1], h[-2], d[-1], d[-2])
    return m


def pchip_slopes(x, y) -> np.ndarray:
    """PCHIP node slopes of ``y`` along its last axis over nodes ``x``, NaN-aware.

    Each run of consecutive finite values gets its own monotone slopes (a run of one node
    gets slope 0; it is never used, because a cell needs two finite ends). NaN nodes get NaN.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    flat = y.reshape(-1, x.size)
    out = np.full(flat.shape, np.nan)
    for r in range(flat.shape[0]):
        row = flat[r]
        ok = np.isfinite(row)
        if ok.all():
            out[r] = _pchip_1d(x, row) if x.size >= 2 else 0.0
            continue
        k = 0
        n = x.size
        while k < n:
            if not ok[k]:
                k += 1
                continue
            e = k
            while e + 1 < n and ok[e + 1]:
                e += 1
            out[r, k:e + 1] = _pchip_1d(x[k:e + 1], row[k:e + 1]) if e > k else 0.0
            k = e + 1
    return out.reshape(y.shape)


def _transform(name: str, v: np.ndarray) -> np.ndarray:
    if name in LOG_RESPONSES:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(v > 0, np.log(np.where(v > 0, v, 1.0)), np.nan)
    return np.asarray(v, dtype=float)


def _untransform(name: str, z: np.ndarray) -> np.ndarray:
    return np.exp(z) if name in LOG_RESPONSES else z


class TableInterpolator:
    """Interpolate the responses of one table at arbitrary points of its grid.

    Parameters
    ----------
    coords : sequence of 1-D arrays
        Node coordinates of the smooth axes (0 to 3 of them), in interpolation coordinates.
    x : 1-D array
        Node coordinates of the x axis (log10 Pi_tau_theta), strictly increasing.
    values : dict
        Response name -> array of shape (len(c) for c in coords) + (len(x),); NaN where
        there is no result.
    """

    def __init__(self, coords, x, values: dict[str, np.ndarray]):
        coords = [np.ascontiguousarray(c, dtype=float) for c in coords]
        if len(coords) > 3:
            raise LabqcError("at most three smooth axes are supported besides Pi_tau_theta")
        self.n_axes = len(coords)
        self.coords = coords
        self.x = np.ascontiguousarray(x, dtype=float)
        if self.x.size < 2:
            raise LabqcError("the Pi_tau_theta axis needs at least two nodes")
        self.names = tuple(values)
        shape = tuple(c.size for c in coords) + (self.x.size,)
        Z = []
        for name in self.names:
            v = np.asarray(values[name], dtype=float)
            if v.shape != shape:
                raise LabqcError(f"response {name} has shape {v.shape}, expected {shape}")
            Z.append(_transform(name, v))
        Z = np.stack(Z, axis=-1)  # shape + (R,)
        # a node is valid only if every response is
        bad = ~np.all(np.isfinite(Z), axis=-1)
        Z[bad] = np.nan
        D = np.moveaxis(pchip_slopes(self.x, np.moveaxis(Z, -1, 0)), 0, -1)
        pad = (1,) * (3 - self.n_axes)
        self.Z = np.ascontiguousarray(Z.reshape(shape[:-1] + pad + (self.x.size, len(self.names))))
        self.D = np.ascontiguousarray(D.reshape(self.Z.shape))
        self._c = coords + [np.zeros(1)] * (3 - self.n_axes)
        self._S = []
        for c in self._c:
            S = np.zeros((c.size, c.size))
            K._slope_matrix(c, S)
            self._S.append(S)
        self.valid = ~bad
        self._transpose()

    def _transpose(self) -> None:
        """The kernel's layout of Z and D: per x cell, both ends' values and slopes
        (``_interp_kernels._cells``)."""
        Zt = np.ascontiguousarray(np.moveaxis(self.Z, 3, 0))
        Dt = np.ascontiguousarray(np.moveaxis(self.D, 3, 0))
        self._C = np.empty((Zt.shape[0] - 1, 4) + Zt.shape[1:])
        K._cells(Zt, Dt, self._C)

    def contract(self, axis: int, coord: float) -> TableInterpolator:
        """This interpolator with smooth axis ``axis`` fixed at ``coord`` (interpolation
        coordinate): one smooth axis less, the others in their order.

        The kernel's value is a weighted sum over every node of each smooth axis (spline
        weights) of Hermite values along x, linear in the node values and x-slopes; summing
        values and slopes over one axis with its weights first gives the same interpolant
        (to rounding) on a smaller table (a layer table at a fixed Poisson ratio costs a
        fifth). The kernel contracts the last smooth axis first, so for that axis the
        contraction is done per x cell with the weights of the valid-run spline the kernel
        would use there (``_interp_kernels._contract_cells``): the same interpolant in every
        cell, also next to missing nodes. For another axis it holds where the kernel takes
        its weighted-sum path, i.e. in the x cells where the whole table is complete.
        ``complete_cells`` (per x cell) says where the contracted interpolant is the full
        one; a query elsewhere must use this (full) interpolator. ``Z`` and ``D`` of the
        result are the node values and slopes contracted with the full-axis weights (NaN
        where a node along the axis is missing).
        """
        if not 0 <= axis < self.n_axes:
            raise LabqcError(f"axis {axis} is not a smooth axis (0..{self.n_axes - 1})")
        c, S = self._c[axis], self._S[axis]
        w = np.empty(c.size)
        K._weights(c, S, K._locate(c, float(coord)), float(coord), w)
        ti = object.__new__(TableInterpolator)
        ti.__dict__.update(self.__dict__)
        with np.errstate(invalid="ignore"):
            ti.Z = np.ascontiguousarray(np.expand_dims(
                np.tensordot(np.moveaxis(self.Z, axis, -1), w, axes=([-1], [0])), -3))
            ti.D = np.ascontiguousarray(np.expand_dims(
                np.tensordot(np.moveaxis(self.D, axis, -1), w, axes=([-1], [0])), -3))
        order = [i for i in range(3) if i != axis]  # the contracted axis: last, size 1
        ti._c = [self._c[i] for i in order] + [np.zeros(1)]
        ti._S = [self._S[i] for i in order] + [np.zeros((1, 1))]
        ti.n_axes = self.n_axes - 1
        ti.coords = [self.coords[i] for i in order if i < self.n_axes]
        ti._transpose()
        fin = np.isfinite(self.Z).all(axis=(0, 1, 2, 4)) & np.isfinite(self.D).all(
            axis=(0, 1, 2, 4))
        ti.complete_cells = fin[:-1] & fin[1:]
        if axis == self.n_axes - 1 and not ti.complete_cells.all():
            # the axes after it are padding (size 1): the cells flatten to (.., M, n, R)
            nc, R = self._C.shape[0], self._C.shape[-1]
            Cf = self._C.reshape(nc, 4, -1, c.size, R)
            out = np.empty((nc, 4, Cf.shape[2], R))
            if K._contract_cells(c, S, float(coord), Cf, out):
                ti._C = out.reshape(ti._C.shape)
                ti.complete_cells = np.ones(nc, dtype=bool)
        return ti

    def subset(self, names) -> TableInterpolator:
        """This interpolator for the responses ``names`` only (the kernel's cost is
        proportional to their number; values identical to the full interpolator's: every
        response is interpolated on its own, and a node is valid for all or none)."""
        idx = [self.names.index(k) for k in names]
        ti = object.__new__(TableInterpolator)
        ti.__dict__.update(self.__dict__)
        ti.names = tuple(self.names[i] for i in idx)
        ti.Z = np.ascontiguousarray(self.Z[..., idx])
        ti.D = np.ascontiguousarray(self.D[..., idx])
        ti._C = np.ascontiguousarray(self._C[..., idx])
        return ti

    def __call__(self, qcoords, qx) -> dict[str, np.ndarray]:
        """Responses at the query points (already in interpolation coordinates, in range).

        ``qcoords``: one array per smooth axis; ``qx``: log10 Pi_tau_theta. All 1-D, equal
        length. Returns response name -> 1-D array (NaN where the stencil lacks data).
        """
        qx = np.ascontiguousarray(qx, dtype=float).ravel()
        qs = [np.ascontiguousarray(q, dtype=float).ravel() for q in qcoords]
        qs += [np.zeros(qx.size)] * (3 - len(qs))
        out = np.empty((qx.size, len(self.names)))
        K._interp(self._c[0], self._c[1], self._c[2], self._S[0], self._S[1], self._S[2],
                  self.x, self._C, qs[0], qs[1], qs[2], qx, out)
        return {name: _untransform(name, out[:, r]) for r, name in enumerate(self.names)}


def _coarse_prediction(coords, x, values, axis: int) -> np.ndarray:
    """Predict the odd nodes along ``axis`` (len(coords) means x) from the even ones."""
    full = list(coords) + [x]
    n = full[axis].size
    if n < 3:
        return {k: np.full(np.shape(v), np.nan) for k, v in values.items()}
    even = np.arange(0, n, 2)
    odd = np.arange(1, n, 2)
    sub = [c for c in full]
    sub[axis] = full[axis][even]
    sub_vals = {k: np.take(v, even, axis=axis) for k, v in values.items()}
    ti = TableInterpolator(sub[:-1], sub[-1], sub_vals)
    # query every node that is odd along `axis`
    grids = np.meshgrid(*[full[k] if k != axis else full[axis][odd] for k in range(len(full))],
                        indexing="ij")
    res = ti([g.ravel() for g in grids[:-1]], grids[-1].ravel())
    pred = {}
    for k, v in values.items():
        p = np.full(v.shape, np.nan)
        shape_odd = list(v.shape)
        shape_odd[axis] = odd.size
        idx = [slice(None)] * v.ndim
        idx[axis] = odd
        p[tuple(idx)] = res[k].reshape(shape_odd)
        pred[k] = p
    return pred


def subgrid_error(coords, x, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Estimated absolute interpolation error per cell, for every response.

    Returns arrays of the cell shape (each axis one shorter than the node shape). For each
    axis, |f - f_2h| at the odd nodes (f_2h: the same scheme on the even nodes only) is
    scaled by 2**-ERROR_ORDER and assigned to the cells adjacent to that node along the axis
    (in the 2h grid's cell that contains it); cells then take the maximum of their corner
    nodes' estimates and the axes add up. NaN where no estimate is available (treated as
    unknown by the lookup).
    """
    full = list(coords) + [np.asarray(x, float)]
    nd = len(full)
    node_shape = tuple(c.size for c in full)
    cell_shape = tuple(max(s - 1, 1) for s in node_shape)
    total = {k: np.zeros(cell_shape) for k in values}
    for axis in range(nd):
        n = node_shape[axis]
        if n < 3:
            continue
        pred = _coarse_prediction(coords, x, values, axis)
        for k, v in values.items():
            e = np.abs(pred[k] - v) * 2.0**-ERROR_ORDER  # node-wise, NaN at even nodes
            # spread each odd node's estimate to its even neighbours along the axis (the 2h
            # cell it was predicted in), so that every node carries an estimate
            e_nodes = np.full(v.shape, np.nan)
            for j in range(n):
                idx = [slice(None)] * nd
                idx[axis] = j
                if j % 2 == 1:
                    e_nodes[tuple(idx)] = e[tuple(idx)]
                else:
                    nb = [m for m in (j - 1, j + 1) if 0 <= m < n]
                    stack = []
                    for m in nb:
                        idm = list(idx)
                        idm[axis] = m
                        stack.append(e[tuple(idm)])
                    e_nodes[tuple(idx)] = np.fmax.reduce(stack) if len(stack) > 1 else stack[0]
            # a cell's estimate: the largest of its 2**nd corner nodes
            cell = None
            for corner in np.ndindex(*(2,) * nd):
                sl = tuple(slice(c, c + cell_shape[a]) if node_shape[a] > 1 else slice(0, 1)
                           for a, c in enumerate(corner))
                part = e_nodes[sl]
                cell = part if cell is None else np.fmax(cell, part)
            total[k] = total[k] + _fill_nan_max(cell)
    return total


def _fill_nan_max(a: np.ndarray, passes: int = 3) -> np.ndarray:
    """Fill NaN cells with the largest finite neighbour (3**d stencil), ``passes`` times;
    what is left takes the array's largest finite value (a pessimistic, honest default)."""
    a = np.array(a, dtype=float)
    for _ in range(passes):
        bad = np.isnan(a)
        if not bad.any():
            return a
        pad = np.pad(a, 1, mode="constant", constant_values=np.nan)
        best = np.full(a.shape, np.nan)
        for off in np.ndindex(*(3,) * a.ndim):
            sl = tuple(slice(o, o + s) for o, s in zip(off, a.shape, strict=True))
            best = np.fmax(best, pad[sl])
        a = np.where(bad, best, a)
    if np.isnan(a).any():
        fin = a[np.isfinite(a)]
        a = np.where(np.isnan(a), fin.max() if fin.size else np.inf, a)
    return a
