"""The surface grid of the contact model: a regular grid of points of the polished surface.

:func:`surface_grid` grids the cell's surface (plane, cylinder, sphere cap, mesh) with one step
along the carrier and across it; on a plane or a cylinder the grid is a lattice whose nearest
nodes and straight node lines are known in closed form (:class:`_Lattice`, :func:`_row_lines`).
A height-field mesh is gridded seen from +z; any other mesh (a blade's two sides, a wrap past
180°) in charts, each a height field seen along its own direction (:mod:`robotpolish.analysis.charts`):
the grid is the charts' owned nodes stacked row block by row block (:class:`Chart`).

Units: SI (m).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from scipy.spatial import cKDTree

from robotpolish.analysis.charts import chart_rays
from robotpolish.model.freeform import FreeformMesh
from robotpolish.model.surfaces import Cylinder, Mesh, Plane, Sphere, make_surface

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SurfaceGrid:
    """A regular grid of surface points for the contact model, world frame.

    The grid parameters are ``(a, b)`` [m]: ``a`` along the carrier direction, ``b`` across it
    (along the tool axis), both with step ``spacing``. Plane, sphere and mesh: ``a, b`` are the part
    frame's xy coordinates along ``d`` (carrier direction) and ``e = z x d``; cylinder: axial ``x``
    and arc length ``r θ`` (which is ``a`` depends on the carrier direction).

    Attributes:
        a: (na,) [m]. b: (nb,) [m].
        points: (na, nb, 3) surface points, world frame [m] (NaN where not valid).
        normals: (na, nb, 3) outward unit normals, world frame.
        area: (na, nb) surface area per node [m^2] (0 where not valid).
        valid: (na, nb) bool, the node is on the surface.
        ta, tb: (na, nb, 3) surface displacement per unit of ``a`` / ``b``, world frame [m/m].
        spacing: grid step [m].
        part: (4, 4) part frame in the world frame.
        charts: a free-form mesh's :class:`Chart` s (empty otherwise): the grid holds their owned
            nodes, chart after chart along ``a`` (one row off the surface between two), and ``a``,
            ``b`` are then only the row and column times the step.
    """

    a: np.ndarray
    b: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    area: np.ndarray
    valid: np.ndarray
    ta: np.ndarray
    tb: np.ndarray
    spacing: float
    part: np.ndarray
    lattice: _Lattice | None = None
    charts: tuple = ()

    @property
    def shape(self) -> tuple[int, int]:
        return self.area.shape

    def nearest_nodes(self, points: np.ndarray) -> np.ndarray:
        """Flat index (into ``(na, nb)``) of the valid node nearest to each of ``points`` (n, 3), world [m]:
        a k-d tree of the valid nodes, or on a plane or a cylinder (where the squared distance to a node
        is a sum of a term in its ``a`` offset and one in its ``b`` offset) the nearest node along each
        axis, the same node, where that is valid and not within 1e-9 of a step of a tie."""
        points = np.asarray(points, float)
        out = np.full(len(points), -1, np.int64)
        if self.lattice is not None and len(points):
            fa, fb = self.lattice.fractional(points)
            na, nb = self.shape
            i, j = np.rint(fa), np.rint(fb)
            ok = (i >= 0) & (i < na) & (j >= 0) & (j < nb) & (np.abs(np.abs(fa - i) - 0.5) > 1e-9) \
                & (np.abs(np.abs(fb - j) - 0.5) > 1e-9)
            ok &= np.isfinite(fa) & np.isfinite(fb)
            flat = np.where(ok, np.clip(i, 0, na - 1) * nb + np.clip(j, 0, nb - 1), 0).astype(np.int64)
            ok &= self.valid.ravel()[flat]
            out[ok] = flat[ok]
        rest = np.flatnonzero(out < 0)
        if len(rest):
            flat_valid = np.flatnonzero(self.valid.ravel())
            tree = cKDTree(self.points.reshape(-1, 3)[flat_valid], leafsize=64)
            out[rest] = flat_valid[tree.query(points[rest])[1]]
        return out


@dataclass(frozen=True)
class Chart:
    """One chart of a free-form mesh's grid (:mod:`robotpolish.analysis.charts`).

    Attributes:
        grid: the chart with its margin, a :class:`SurfaceGrid` of its own (``valid``: every hit).
        owned: (na_k, nb_k) bool, the nodes the chart owns (the stacked grid's valid nodes).
        row0: the chart's first row in the stacked grid (its columns are the first ``nb_k``).
    """

    grid: SurfaceGrid
    owned: np.ndarray
    row0: int


@dataclass(frozen=True)
class _Lattice:
    """Fractional grid indices of world points on a plane or cylinder grid (see
    :meth:`SurfaceGrid.nearest_nodes`): ``kind`` ``plane`` (``d``: the carrier direction in the part's
    xy) or ``cylinder`` (radius ``r``, ``along_x``: ``a`` is the axial x), part frame ``(Rw, tw)``,
    first node ``(a0, b0)`` [m], step ``h`` [m]."""

    kind: str
    Rw: np.ndarray
    tw: np.ndarray
    a0: float
    b0: float
    h: float
    d: np.ndarray = field(default_factory=lambda: np.zeros(2))
    r: float = 0.0
    along_x: bool = True

    def fractional(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = (points - self.tw) @ self.Rw  # part frame
        if self.kind == "plane":
            e = np.array([-self.d[1], self.d[0]])
            ua, ub = q[:, :2] @ self.d, q[:, :2] @ e
        else:
            x, s = q[:, 0], self.r * np.arctan2(q[:, 1], q[:, 2])
            ua, ub = (x, s) if self.along_x else (s, x)
        return (ua - self.a0) / self.h, (ub - self.b0) / self.h

    def frame(self, a: np.ndarray, b: np.ndarray):
        """Surface point, outward normal and unit tangents along ``a`` and ``b`` at grid parameters
        ``(a, b)`` (n,) [m], world frame, whether or not the node is on the part: ``(P, N, ta, tb)``
        (n, 3) each (as :func:`surface_grid` makes them)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        if self.kind == "plane":
            d = np.array([self.d[0], self.d[1], 0.0])
            e = np.array([-self.d[1], self.d[0], 0.0])
            P = a[:, None] * d + b[:, None] * e
            N = np.broadcast_to([0.0, 0.0, 1.0], P.shape)
            ta, tb = np.broadcast_to(d, P.shape), np.broadcast_to(e, P.shape)
        else:
            x, s = (a, b) if self.along_x else (b, a)
            th = s / self.r
            sn, cs = np.sin(th), np.cos(th)
            zero = np.zeros_like(th)
            P = np.stack([x, self.r * sn, self.r * cs], -1)
            N = np.stack([zero, sn, cs], -1)
            tx, ts = np.broadcast_to([1.0, 0.0, 0.0], P.shape), np.stack([zero, cs, -sn], -1)
            ta, tb = (tx, ts) if self.along_x else (ts, tx)
        return P @ self.Rw.T + self.tw, N @ self.Rw.T, ta @ self.Rw.T, tb @ self.Rw.T

    def lines(self, major_b: bool, h: float):
        """How the grid's lines of nodes along the minor axis (``a`` when ``major_b``) follow each
        other, when they are straight: the node ``m`` lines further along the major axis is at
        ``C(m) N + S(m) T`` from its line's node (``N`` the normal, ``T`` the major unit tangent of
        that line): ``(C, S)`` as functions of ``m`` [m], or None (curved lines: a cylinder's arcs)."""
        if self.kind == "plane":
            return (lambda m: np.zeros(np.shape(m))), (lambda m: np.asarray(m, float) * h)
        if major_b != self.along_x:
            return None  # the lines along the minor axis are arcs
        r = self.r
        return (lambda m: -2.0 * r * np.sin(np.asarray(m, float) * h / (2 * r)) ** 2), \
            (lambda m: r * np.sin(np.asarray(m, float) * h / r))


def surface_grid(cell, spacing: float | None = None, bounds=None, surface=None) -> SurfaceGrid:
    """The polished surface of ``cell`` as a :class:`SurfaceGrid`.

    Args:
        spacing: grid step [m]; default ``min(1 mm, sqrt(2 r d0) / 3)`` (three nodes per nominal
            contact half-width on a flat part).
        bounds: optional ``(a_min, a_max, b_min, b_max)`` [m] to grid only part of the surface (not
            taken by a mesh in charts: its charts have coordinates of their own).
        surface: the surface object (default: made from the cell).
    """
    tool = cell.tool
    if spacing is None:
        spacing = min(1e-3, np.sqrt(2 * tool.radius * tool.penetration) / 3)
    h = float(spacing)
    surf = surface if surface is not None else make_surface(cell.workpiece.surface, cell.length_scale)
    direction = _grid_direction(cell)
    T = cell.workpiece.pose.matrix
    Rw, tw = T[:3, :3], T[:3, 3]

    def axis_range(lo, hi, k):
        if bounds is not None:
            lo, hi = max(lo, bounds[2 * k]), min(hi, bounds[2 * k + 1])
        n0, n1 = int(np.floor(lo / h + 1e-9)), int(np.ceil(hi / h - 1e-9))
        return np.arange(n0, n1 + 1) * h

    if isinstance(surf, FreeformMesh):
        return _charted_grid(surf, direction, h, _footprint_reach(tool, h), T)
    if isinstance(surf, Cylinder):
        r = surf.r
        along_x = abs(direction[0]) >= abs(direction[1])
        xr = (-surf.L / 2, surf.L / 2)
        br = (-r * surf.span / 2, r * surf.span / 2)
        a = axis_range(*(xr if along_x else br), 0)
        b = axis_range(*(br if along_x else xr), 1)
        A, B = np.meshgrid(a, b, indexing="ij")
        X, S = (A, B) if along_x else (B, A)
        th = S / r
        P = np.stack([X, r * np.sin(th), r * np.cos(th)], -1)
        N = np.stack([np.zeros_like(th), np.sin(th), np.cos(th)], -1)
        tx = np.broadcast_to([1.0, 0, 0], P.shape)
        ts = np.stack([np.zeros_like(th), np.cos(th), -np.sin(th)], -1)
        ta, tb = (tx, ts) if along_x else (ts, tx)
        valid = (np.abs(X) <= surf.L / 2 + 1e-12) & (np.abs(th) <= surf.span / 2 + 1e-12)
        area = np.where(valid, h * h, 0.0)
    else:
        d = np.array([direction[0], direction[1], 0.0])
        d /= np.linalg.norm(d)
        e = np.cross([0, 0, 1.0], d)
        cx = _outline(surf)
        pa, pb = cx @ d[:2], cx @ e[:2]
        a = axis_range(pa.min(), pa.max(), 0)
        b = axis_range(pb.min(), pb.max(), 1)
        A, B = np.meshgrid(a, b, indexing="ij")
        XY = A[..., None] * d[:2] + B[..., None] * e[:2]
        if isinstance(surf, Plane):
            P = np.concatenate([XY, np.zeros(A.shape + (1,))], -1)
            N = np.broadcast_to([0, 0, 1.0], P.shape).copy()
            valid = (np.abs(XY[..., 0]) <= surf.Lx / 2 + 1e-12) & (np.abs(XY[..., 1]) <= surf.Ly / 2 + 1e-12)
        elif isinstance(surf, Sphere):
            if surf.alpha > np.pi / 2:
                log.warning("sphere cap beyond the equator: the contact grid covers the upper hemisphere only")
            rr = np.sum(XY ** 2, -1)
            valid = rr <= (surf.r * np.sin(min(surf.alpha, np.pi / 2))) ** 2 + 1e-15
            z = np.sqrt(np.maximum(surf.r ** 2 - rr, 0))
            P = np.concatenate([XY, z[..., None]], -1)
            N = P / surf.r
            valid &= N[..., 2] > 0.2
        else:
            P, N, hit = cast(Mesh, surf).raycast(XY.reshape(-1, 2))  # a mesh (_outline)
            P, N, valid = P.reshape(A.shape + (3,)), N.reshape(A.shape + (3,)), hit.reshape(A.shape)
        nz = np.where(valid, np.abs(N[..., 2]), 1.0)
        area = np.where(valid, h * h / np.maximum(nz, 0.2), 0.0)
        # displacement on the surface per unit of a (b): d (e) plus the rise of the height field
        slope = -N[..., :2] / np.maximum(nz, 0.2)[..., None]
        ta = np.concatenate([np.broadcast_to(d[:2], A.shape + (2,)), (slope @ d[:2])[..., None]], -1)
        tb = np.concatenate([np.broadcast_to(e[:2], A.shape + (2,)), (slope @ e[:2])[..., None]], -1)
    P = np.where(valid[..., None], P, np.nan)
    lattice = None
    if isinstance(surf, Cylinder):
        lattice = _Lattice("cylinder", Rw, tw, float(a[0]), float(b[0]), h, r=float(surf.r), along_x=bool(along_x))
    elif isinstance(surf, Plane):
        lattice = _Lattice("plane", Rw, tw, float(a[0]), float(b[0]), h, d=d[:2].copy())
    return SurfaceGrid(a, b, P @ Rw.T + tw, N @ Rw.T, area, valid, ta @ Rw.T, tb @ Rw.T, h, T, lattice)


def _footprint_reach(tool, h: float, depth_cap: float = 3.0) -> float:
    """The farthest two nodes of one footprint can be apart [m]: the tool's length along its axis
    and the contact's width at ``depth_cap`` times the penetration across, plus two steps."""
    w = np.sqrt(2 * tool.radius * depth_cap * max(tool.penetration, 1e-6))
    return float(np.hypot(tool.length, 2 * w)) + 2 * h


def _charted_grid(surf, direction: np.ndarray, h: float, reach: float, T: np.ndarray) -> SurfaceGrid:
    """A free-form mesh's grid in charts (:mod:`robotpolish.analysis.charts`), world frame."""
    Rw, tw = T[:3, :3], T[:3, 3]
    rays = chart_rays(surf, np.asarray(direction, float), h, reach)
    nb = max(len(c.b) for c in rays)
    na = sum(len(c.a) + 1 for c in rays) - 1
    P = np.full((na, nb, 3), np.nan)
    N, ta, tb = np.zeros((na, nb, 3)), np.zeros((na, nb, 3)), np.zeros((na, nb, 3))
    area, valid = np.zeros((na, nb)), np.zeros((na, nb), bool)
    charts, row = [], 0
    for c in rays:
        world = (c.points @ Rw.T + tw, c.normals @ Rw.T, c.ta @ Rw.T, c.tb @ Rw.T)
        sub = SurfaceGrid(c.a, c.b, world[0], world[1], c.area, c.hit, world[2], world[3], h, T)
        rows, cols = slice(row, row + len(c.a)), slice(0, len(c.b))
        own = c.owned
        P[rows, cols] = np.where(own[..., None], world[0], np.nan)
        for dst, src in ((N, world[1]), (ta, world[2]), (tb, world[3])):
            dst[rows, cols] = np.where(own[..., None], src, 0.0)
        area[rows, cols] = np.where(own, c.area, 0.0)
        valid[rows, cols] = own
        charts.append(Chart(sub, own, row))
        row += len(c.a) + 1
    log.info("contact grid in %d charts, %d nodes", len(charts), int(valid.sum()))
    return SurfaceGrid(np.arange(na) * h, np.arange(nb) * h, P, N, area, valid, ta, tb, h, T, None, tuple(charts))


def _outline(surf) -> np.ndarray:
    """Points of the part frame's xy plane [m] whose extent along the grid's directions is the
    extent of a plane, sphere cap or mesh surface."""
    if isinstance(surf, Plane):
        return np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([surf.Lx / 2, surf.Ly / 2])
    if isinstance(surf, Sphere):
        rho = surf.r * np.sin(min(surf.alpha, np.pi / 2))
        return np.array([[-rho, -rho], [rho, rho]])
    if isinstance(surf, Mesh):
        return surf.V[:, :2]
    raise ValueError(f"no contact grid for surface {type(surf).__name__}")


def _grid_direction(cell) -> np.ndarray:
    """Carrier direction in the part frame (raster direction; else x)."""
    c = cell.carrier
    if c.type == "raster" and c.direction is not None:
        return np.asarray(c.direction, float)
    return np.array([1.0, 0.0, 0.0])


def _row_lines(grid: SurfaceGrid, minor_a: bool):
    """The grid as straight lines of equally spaced nodes along its minor axis (``a`` when ``minor_a``,
    else ``b``), when it is one (a plane both ways, a cylinder along its axis: a grid with a
    :class:`_Lattice` whose lines are straight): every node ``(major M, minor N)`` is
    ``lines[M] + N step``, the valid nodes of each line are one run ``first[M] <= N <= last[M]``,
    and the lines follow each other as :meth:`_Lattice.lines` says. Returns ``(first, last (n_major,)
    int, line_ok (n_major,) bool (the line has a valid node), step (3,) [m], (C, S))``, or None."""
    v = grid.valid
    if not v.any() or grid.lattice is None:
        return None
    cs = grid.lattice.lines(minor_a, grid.spacing)
    if cs is None:
        return None
    h = grid.spacing
    t = (grid.ta if minor_a else grid.tb)[v]
    if np.ptp(t, axis=0).max() > 1e-12:
        return None
    step = t[0] * h
    Pm = grid.points if not minor_a else grid.points.transpose(1, 0, 2)  # (n_major, n_minor, 3)
    vm = v if not minor_a else v.T
    n_major, n_minor = vm.shape
    line_ok = vm.any(axis=1)
    first = np.argmax(vm, axis=1)
    last = n_minor - 1 - np.argmax(vm[:, ::-1], axis=1)
    if np.any((vm.sum(axis=1) != last - first + 1)[line_ok]):
        return None  # a line with a gap in its valid nodes
    lines = np.full((n_major, 3), np.nan)
    rows = np.flatnonzero(line_ok)
    lines[rows] = Pm[rows, first[rows]] - first[rows, None] * step
    I, N = np.nonzero(vm)
    err = np.abs(lines[I] + N[:, None] * step - Pm[I, N]).max()
    if not err <= 1e-12 * max(1.0, float(np.abs(Pm[vm]).max())):
        return None
    return first, last, line_ok, step, cs
