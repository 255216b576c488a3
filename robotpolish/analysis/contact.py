"""The contact model (beyond the paper): removal on the real surface and tool wear along the tool axis.

An elastic foundation (Winkler) model of the abrasive cylinder on the real surface
(:func:`contact_map`), evaluated on a regular grid of the surface (:func:`surface_grid`). The
interference depth of a surface point is measured *radially*: ``δ = r - ρ`` where ``ρ`` is its
distance to the tool axis line, for points with ``|z| <= L/2`` (``z`` the axial coordinate from the
TCP), else 0. Pressure ``p = k δ`` (``k`` the abrasive's Winkler modulus, ``tool.stiffness``) or,
under a force-controlled flange (``process.force``), ``p = F δ / ∫ δ dA`` at each instant (the
pressure field scaled so that its integral is the force). Preston's law gives the removal depth rate
``K_p p v_s`` with ``v_s`` the spindle surface speed (``process.preston``), and the tool wears
``1/G`` of the removed volume (``tool.g_ratio``), spread round its circumference. Integrated over
time: the removal map on the grid, the dwell map ``∫ p/F dt`` (the time density of the footprint
[s/m²], independent of the pressure scale), the contact time and the tool-wear profile along the tool
axis. Uniformity figures are taken over the removal nodes inside the passes' steady band.

Without a Preston coefficient, or without a force or a stiffness, the removal and the tool wear have
no physical unit: they are given relative to their mean (metric keys ending in ``_relative``).

Units: SI (m, s, Pa).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from robotpolish.analysis.densities import MARGIN, cv, max_min
from robotpolish.analysis.motion import ToolMotion
from robotpolish.model.surfaces import Cylinder, Mesh, Plane, Sphere, make_surface

log = logging.getLogger(__name__)

_FAR = 1e6  # [m] the general stencil's coordinates of the nodes off the surface (no interference)

# =============================================================================== surface grid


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
    d: np.ndarray | None = None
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
        bounds: optional ``(a_min, a_max, b_min, b_max)`` [m] to grid only part of the surface.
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
        if isinstance(surf, Plane):
            cx = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([surf.Lx / 2, surf.Ly / 2])
        elif isinstance(surf, Sphere):
            rho = surf.r * np.sin(min(surf.alpha, np.pi / 2))
            cx = np.array([[-rho, -rho], [rho, rho]])
        elif isinstance(surf, Mesh):
            cx = surf.V[:, :2]
        else:
            raise ValueError(f"no contact grid for surface {type(surf).__name__}")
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
            P, N, hit = surf.raycast(XY.reshape(-1, 2))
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


def _grid_direction(cell) -> np.ndarray:
    """Carrier direction in the part frame (raster direction; else x)."""
    c = cell.carrier
    if c.type == "raster" and c.direction is not None:
        return np.asarray(c.direction, float)
    return np.array([1.0, 0.0, 0.0])


# =============================================================================== contact model


@dataclass(frozen=True)
class ContactModel:
    """Elastic foundation contact and Preston removal.

    Attributes:
        stiffness: foundation (Winkler) modulus ``k`` [Pa/m = N/m³], ``p = k δ``; None: unknown.
        preston: Preston coefficient ``K_p`` [m²/N = 1/Pa]; removal depth rate ``K_p p v_s`` [m/s];
            None: unknown.
        force: normal force of a force-controlled flange [N]: at each instant the pressure field is
            scaled so that its integral is ``force`` (overrides ``stiffness``); None: position control.
        g_ratio: part volume removed per tool volume worn [-]; None: unknown.
        depth_cap: the footprint stencil covers interference up to ``depth_cap * d0`` on flat parts.

    Without ``force`` or ``stiffness`` the pressure is relative (``δ / d0``, 1 at the nominal
    penetration): see :attr:`physical`.
    """

    stiffness: float | None = None
    preston: float | None = None
    force: float | None = None
    g_ratio: float | None = None
    depth_cap: float = 3.0

    @classmethod
    def from_cell(cls, cell) -> ContactModel:
        """The cell's ``process.preston``, ``process.force``, ``tool.stiffness``, ``tool.g_ratio``."""
        return cls(getattr(cell.tool, "stiffness", None), getattr(cell.process, "preston", None),
                   getattr(cell.process, "force", None), getattr(cell.tool, "g_ratio", None))

    @property
    def pressure_known(self) -> bool:
        """Whether the pressure has a unit (a force or a stiffness given)."""
        return self.force is not None or self.stiffness is not None

    @property
    def physical(self) -> bool:
        """Whether the removal is a depth in metres (Preston coefficient and pressure known)."""
        return self.preston is not None and self.pressure_known


@dataclass(frozen=True)
class ContactMap:
    """Time-integrated contact results on a :class:`SurfaceGrid`.

    Attributes:
        grid: the surface grid.
        removal: (na, nb) removal depth [m] when ``physical``, else ``∫ p dt`` in relative units.
        region: (na, nb) bool, the steady polished region used for the figures.
        tool_edges: (nz+1,) bin edges along the tool axis from the TCP [m].
        tool_wear: (nz,) radial tool wear depth [m] when ``physical`` and ``g_ratio`` is known, else
            pressure x area x time per unit tool length (``∫ p dA dt / dz``, relative).
        contact_time: (na, nb) time each node was in contact [s].
        dwell: (na, nb) ``∫ p / F dt``, the time density of the footprint [s/m²] (removal depth =
            ``K_p F v_s dwell`` at a constant force ``F``).
        across_profile: (nb,) removal averaged along the carrier over the steady region, between
            the outermost pass centres (NaN outside).
        along_profile: (na,) removal averaged across the carrier over the steady band (NaN outside).
        pass_centres: across-carrier coordinates ``b`` of the passes' mean contact centres [m].
        tool_window: ``(z_lo, z_hi)`` [m]: the part of the tool that touches, less the footprint's
            fall-off at the stroke ends (where the tool-wear figures are taken).
        physical: the removal is a depth [m]; tool_wear_physical: the tool wear is a depth [m].
        metrics: over the steady region: ``removal_cv``, ``removal_max_min``, ``removal_along_cv``
            (CV of the along-carrier profile: covering with the footprint), ``removal_share_90``
            (area share reaching 90 % of the mean removal), ``stripe_ratio`` (deepest dip of the
            across profile over its flanks, :func:`_stripe_ratio`), ``dwell_max_s_per_mm2``;
            ``contact_time_s`` (polishing time with the tool touching); with a force or stiffness
            ``normal_force_mean_n``; physical: ``removal_mean_um``, ``removal_max_um``,
            ``removal_volume_mm3``, else ``removal_max_relative`` (max / mean); ``tool_wear_cv``,
            ``tool_wear_max_min`` over ``tool_window``; ``tool_wear_max_um`` (physical with a G
            ratio) or ``tool_wear_max_relative`` (max / mean); ``truncated_share`` (share of samples
            whose footprint reaches the stencil's edge); ``region_area_m2``.
    """

    grid: SurfaceGrid
    removal: np.ndarray
    region: np.ndarray
    tool_edges: np.ndarray
    tool_wear: np.ndarray
    contact_time: np.ndarray
    across_profile: np.ndarray
    dwell: np.ndarray | None = None
    along_profile: np.ndarray | None = None
    pass_centres: tuple = ()
    tool_window: tuple = (0.0, 0.0)
    physical: bool = False
    tool_wear_physical: bool = False
    metrics: dict = field(default_factory=dict)


def _steady_region(grid, removal, pass_index, steady, anchors):
    """The steady polished region and the across-carrier removal profile.

    Along the carrier: the range of the steady contact centres of each pass (``steady`` marks the
    samples in :func:`steady_range`, whose removal has the contributions of all loops). Across:
    between the outermost pass centres (their mean contact centres), so that the outer edges of the
    polished band are left out; a single pass: where its across profile is at least half its maximum.
    Returns ``(region (na, nb) bool, across (nb,) profile, stripe ratio, along (na,) profile,
    pass centres)``; the stripe ratio is the deepest dip of the profile between the outermost pass
    centres over its flanks; the along profile is the removal averaged over the band's columns, on the
    rows every pass covers steadily (NaN elsewhere).
    """
    ia, ib = anchors
    na, nb = grid.shape
    boxes, centres = [], []
    for index in np.unique(pass_index):
        sel = steady & (pass_index == index)
        if not sel.any():
            continue
        amin, amax = grid.a[ia[sel]].min(), grid.a[ia[sel]].max()
        if amax > amin:
            boxes.append((amin, amax))
            centres.append(float(np.mean(grid.b[ib[sel]])))
    region = np.zeros((na, nb), bool)
    across = np.full(nb, np.nan)
    along = np.full(na, np.nan)
    if not boxes:
        return region, across, float("nan"), along, ()
    alo, ahi = max(bx[0] for bx in boxes), min(bx[1] for bx in boxes)
    rows = (grid.a >= alo) & (grid.a <= ahi)
    if not rows.any():
        return region, across, float("nan"), along, tuple(sorted(centres))
    vr = grid.valid[rows]
    cnt = vr.sum(axis=0)
    prof = np.where(cnt > 0, np.where(vr, removal[rows], 0.0).sum(axis=0) / np.maximum(cnt, 1), np.nan)
    order = np.argsort(centres)
    c = np.asarray(centres)[order]
    if len(c) > 1:
        blo, bhi = c[0], c[-1]
    else:
        good = np.flatnonzero(np.nan_to_num(prof) >= 0.5 * np.nanmax(prof))
        blo, bhi = grid.b[good[0]], grid.b[good[-1]]
    for (amin, amax) in boxes:
        region |= (grid.a[:, None] >= amin) & (grid.a[:, None] <= amax) & (grid.b[None, :] >= blo) & (
            grid.b[None, :] <= bhi)
    region &= grid.valid
    cols = (grid.b >= blo) & (grid.b <= bhi)
    across = np.where(cols, prof, np.nan)
    p = prof[cols & np.isfinite(prof)]
    vc = grid.valid[:, cols]
    n_c = vc.sum(axis=1)
    al = np.where(vc, removal[:, cols], 0.0).sum(axis=1) / np.maximum(n_c, 1)
    along = np.where(rows & (n_c > 0), al, np.nan)
    return region, across, _stripe_ratio(p), along, tuple(float(x) for x in c)


def _stripe_ratio(p: np.ndarray) -> float:
    """Depth of the deepest dip of an across-carrier removal profile: each local minimum over the
    mean of the highest points on either side of it (1 = no dip). A profile that only falls towards
    the edges of the band (many close passes) has no dip and gives 1."""
    if len(p) < 3 or not np.any(p > 0):
        return float("nan")
    worst = 1.0
    for i in range(1, len(p) - 1):
        if p[i] <= p[i - 1] and p[i] < p[i + 1] or p[i] < p[i - 1] and p[i] <= p[i + 1]:
            left, right = p[:i].max(), p[i + 1:].max()
            worst = min(worst, float(p[i] / (0.5 * (left + right))))
    return worst


def _accumulate(acc, ii, counts, dts, zh, rho2h, r, half, h, k, force, areap, tool_edges):
    """Add the contributions of stencil hits (flat padded node ``ii``, axial ``z`` [m], ``ρ²`` [m²]) to
    ``(load = ∫ p dt, dwell = ∫ p/F dt, contact time, tool wear = ∫ p dA dt per bin, force x time and
    contact time per sample)``. The hits come sample after sample: ``counts`` hits of each sample, of
    time step ``dts`` [s] (samples without hits have count 0). ``rho2h`` is overwritten."""
    removal, dwell, ctime, tool_wear, fdt, cdt, ext = acc
    if not len(ii):
        return
    some = counts > 0
    counts, dts = counts[some], dts[some]
    # radial interference; the tool's end faces cut the contact line: a node is shared by a
    # linear ramp over one grid step there (not counted whole or not at all)
    delta = np.maximum(rho2h, 0.0, out=rho2h)
    np.sqrt(delta, out=delta)
    np.subtract(r, delta, out=delta)
    az = np.abs(zh)
    end = np.flatnonzero(az > half - 0.5 * h)  # the ramp is 1 elsewhere
    if len(end):
        delta[end] *= np.clip((half - az[end]) / h + 0.5, 0.0, 1.0)
    area = areap if np.isscalar(areap) else areap[ii]
    starts = np.cumsum(counts) - counts  # each sample's first hit
    S = np.add.reduceat(delta * area, starts)  # ∫ δ dA per sample [m³]
    touched = S > 0
    inv = 1.0 / np.where(touched, S, 1.0)
    scale = force * inv if force is not None else k  # pressure per interference, per sample
    rd = np.repeat(dts, counts)  # each hit's time step
    w = np.repeat(dts * scale, counts) if force is not None else rd * k
    w *= delta  # p dt
    lo = int(ii.min())
    jj = ii - lo
    n = int(jj.max()) + 1
    removal[lo:lo + n] += np.bincount(jj, weights=w, minlength=n)
    t = np.repeat(dts * inv, counts)
    t *= delta
    dwell[lo:lo + n] += np.bincount(jj, weights=t, minlength=n)
    on = delta > 0  # the footprint's axial extent per sample, time-weighted
    all_on = bool(on.all())  # the hits have ρ < r and |z| < L/2 + h/2: δ > 0 but for rounding
    ctime[lo:lo + n] += np.bincount(jj, weights=rd if all_on else np.where(on, rd, 0.0), minlength=n)
    Fs = S * scale
    fdt[0] += float(np.sum(Fs[touched] * dts[touched]))
    cdt[0] += float(np.sum(dts[touched]))
    zlo = np.minimum.reduceat(zh if all_on else np.where(on, zh, np.inf), starts)
    zhi = np.maximum.reduceat(zh if all_on else np.where(on, zh, -np.inf), starts)
    ok = np.isfinite(zlo) & np.isfinite(zhi)
    ext[0] += float(np.sum(0.5 * (zhi[ok] - zlo[ok]) * dts[ok]))
    nz = len(tool_wear)
    # the tool-wear bin of each hit (uniform bins; hits beyond the end edges go to the end bins)
    e0, bw = tool_edges[0], (tool_edges[-1] - tool_edges[0]) / nz
    zb = np.subtract(zh, e0)
    zb *= 1.0 / bw
    np.floor(zb, out=zb)
    np.clip(zb, 0, nz - 1, out=zb)
    w *= area
    tool_wear += np.bincount(zb.astype(np.intp), weights=w, minlength=nz)


def _line_bounds(comp, step: int, K: int):
    """For the general stencil's rows (``2K+1`` nodes ``j + k step``, ``|k| <= K``, of the flat padded
    grid ``comp``): per centre node ``j`` the chord step ``T_j = X_{j+step} - X_j`` (3, N) [m] and a
    bound ``E_j`` (N,) [m] on how far the row's valid nodes are from the straight line
    ``X_j + k T_j`` (``inf`` where ``X_j`` or ``X_{j+step}`` is off the surface, or the row leaves the
    array). Off-surface nodes are at ``_FAR``."""
    X = np.stack(comp)
    N = X.shape[1]
    ok = comp[0] != _FAR
    T = np.zeros((3, N))
    E = np.full(N, np.inf)
    lo, hi = K * step, N - K * step
    if hi <= lo:
        return T, E
    X0 = X[:, lo:hi]
    T[:, lo:hi] = X[:, lo + step:hi + step] - X0
    Tc = T[:, lo:hi]
    e = np.zeros(hi - lo)
    for k in range(-K, K + 1):
        if k in (0, 1):
            continue
        dev = X[:, lo + k * step:hi + k * step] - X0
        dev -= k * Tc
        dist = np.sqrt(np.einsum("cn,cn->n", dev, dev))
        np.maximum(e, np.where(ok[lo + k * step:hi + k * step], dist, 0.0), out=e)
    E[lo:hi] = np.where(ok[lo:hi] & ok[lo + step:hi + step], e, np.inf)
    return T, E


def _stencil_nodes(comp, grp, slope, m_off, K: int, step_maj: int, step_min: int, base, P, V, r: float, lim: float,
                   chunk: int, block: int = 131072):
    """The general stencil of :func:`contact_map`, node by node: for each chunk of ``chunk`` samples of
    ``grp`` (their row shifts ``slope`` per stencil row ``m_off``, ``2K+1`` nodes per row along the
    flat padded index step ``step_min``, rows along ``step_maj``, anchored at the flat padded nodes
    ``base`` of all samples), the hits ``ρ² < r²``, ``|z| < lim`` [m] against the TCPs ``P`` and
    axes ``V``: yields ``(samples (n,), flat padded node, row of the sample in the chunk, z [m], ρ² [m²],
    samples whose footprint reaches the stencil's edge)``, the hits of each sample one after the other
    (stencil row by stencil row, node by node along it).

    Not every node of a stencil row is evaluated: its nodes ``X_k = X_0 + k T + e_k`` with
    ``|e_k| <= E`` (:func:`_line_bounds`) are at least ``ρ(X_0 + k T) - E`` from the tool axis (the
    distance to a line is 1-Lipschitz), and ``ρ²(X_0 + k T)`` is a quadratic in ``k``: only the nodes
    where it is below ``(r + E)²`` (with a margin far above rounding) can touch, one interval of ``k``
    per row (the whole row where its centre or the next node is off the surface, or where the row is
    nearly along the axis). In blocks of about
    ``block`` stencil nodes, the rows with candidates are evaluated over windows of ``k`` as wide as the
    block's widest interval (the whole rows in several windows), with the same operations in the same
    order as a whole-stencil evaluation (the same hits and values, bit for bit). The padding keeps
    every stencil index on the padded grid (``mode="clip"`` only for speed: no index is ever clamped);
    the nodes of a split row's last window that its previous window took already point at the padded
    grid's first node (off the surface: never a hit)."""
    X, Y, Z = comp
    M2, K2 = len(m_off), 2 * K + 1
    S = M2 * K2
    sub = max(1, min(chunk, block // S))  # samples per block
    mm = m_off * step_maj
    r2 = r * r
    T, E = _line_bounds(comp, step_min, K)
    TX, TY, TZ = T
    TT = np.einsum("cn,cn->n", T, T)
    with np.errstate(over="ignore"):
        R2 = (E + (r + 1e-9 * (1.0 + r))) ** 2  # the reach of a row's line [m²], inf: the whole row
    for c0 in range(0, len(grp), chunk):
        g = grp[c0:c0 + chunk]
        parts, edge = [], 0
        for s0 in range(0, len(g), sub):
            gs = g[s0:s0 + sub]
            n = len(gs)
            shift = np.rint(slope[c0 + s0:c0 + s0 + n, None] * m_off[None, :]).astype(np.int64)  # (n, M2)
            rb = shift * step_min
            rb += mm
            rb += base[gs][:, None]  # each stencil row's centre node
            rb = rb.ravel()
            Pg, Vg = P[gs], V[gs]
            px, py, pz = Pg[:, 0], Pg[:, 1], Pg[:, 2]
            vx, vy, vz = Vg[:, 0], Vg[:, 1], Vg[:, 2]
            # ρ² on the row's line: qa k² + 2 qb k + qc, (M2, n) (the samples' values along the rows)
            r_ = rb.reshape(n, M2).T
            ex, ey, ez = np.take(X, r_) - px, np.take(Y, r_) - py, np.take(Z, r_) - pz
            tx, ty, tz = np.take(TX, r_), np.take(TY, r_), np.take(TZ, r_)
            ze = ex * vx + ey * vy + ez * vz
            tv = tx * vx + ty * vy + tz * vz
            tt = np.take(TT, r_)
            qa = tt - tv * tv
            qb = ex * tx + ey * ty + ez * tz - ze * tv
            qc = ex * ex + ey * ey + ez * ez - ze * ze
            whole = ~(qa > 1e-6 * tt)
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                disc = qb * qb - qa * (qc - np.take(R2, r_))
                sq = np.sqrt(np.maximum(disc, 0.0))
                qa[whole] = 1.0
                k1 = np.clip((-qb - sq) / qa - 1e-6, -K - 1, K + 1)
                k2 = np.clip((-qb + sq) / qa + 1e-6, -K - 1, K + 1)
            k1[whole], k2[whole] = -K, K
            klo = np.maximum(np.ceil(k1), -K)
            khi = np.minimum(np.floor(k2), K)
            cnt = khi - klo + 1
            cnt[(disc < 0) & ~whole] = 0
            cnt, klo = cnt.T.ravel(), klo.T.ravel()  # by sample, then stencil row
            sel = np.flatnonzero(cnt > 0)  # rows with candidates
            if not len(sel):
                continue
            cnt_s, klo_s = cnt[sel].astype(np.int64), klo[sel].astype(np.int64)
            W = int(np.where(cnt_s < K2, cnt_s, 0).max())
            W = W or K2
            npc = (cnt_s + (W - 1)) // W  # windows per row: several for a whole row
            if W < K2 and np.any(npc > 1):
                row = np.repeat(sel, npc)
                p = np.arange(len(row)) - np.repeat(np.cumsum(npc) - npc, npc)
                start = np.repeat(klo_s, npc) + p * W
            else:
                row, start, p = sel, klo_s, None
            shifted = np.minimum(start, K - W + 1)  # every window inside its stencil row
            ps = row // M2  # sample of each window in the block
            # node by window, window by window (the windows' values broadcast along the rows)
            idx = (rb[row] + shifted * step_min)[None, :] + (np.arange(W) * step_min)[:, None]  # (W, windows)
            if p is not None:  # the last window of a split row, moved back: drop the nodes already taken
                w_ = np.flatnonzero((p > 0) & (shifted < start))
                if len(w_):
                    part = idx[:, w_]
                    part[shifted[w_] + np.arange(W)[:, None] < start[w_]] = 0
                    idx[:, w_] = part
            start = shifted
            dx = np.take(X, idx, mode="clip")
            dx -= np.take(Pg[:, 0], ps)
            dy = np.take(Y, idx, mode="clip")
            dy -= np.take(Pg[:, 1], ps)
            dz = np.take(Z, idx, mode="clip")
            dz -= np.take(Pg[:, 2], ps)
            z = dx * np.take(Vg[:, 0], ps)  # z = d . V
            t = dy * np.take(Vg[:, 1], ps)
            z += t
            np.multiply(dz, np.take(Vg[:, 2], ps), out=t)
            z += t
            rho2 = dx  # ρ² = |d|² - z²
            rho2 *= dx
            np.multiply(dy, dy, out=t)
            rho2 += t
            np.multiply(dz, dz, out=t)
            rho2 += t
            np.multiply(z, z, out=t)
            rho2 -= t
            hit = rho2 < r2
            np.abs(z, out=t)
            hit &= t < lim
            per = np.count_nonzero(hit, axis=0)  # hits per window
            if not per.any():
                continue
            # samples with a hit in the stencil's first or last row or column
            mi = row - ps * M2
            on_edge = ((mi == 0) | (mi == M2 - 1)) & (per > 0)
            on_edge |= (start == -K) & hit[0]
            on_edge |= (start + (W - 1) == K) & hit[W - 1]
            se = ps[on_edge]
            if len(se):
                edge += 1 + int(np.count_nonzero(se[1:] != se[:-1]))
            fw = np.flatnonzero(hit.T)  # window by window, node by node along it
            wf = fw // W
            at = fw - wf * W
            at *= len(row)
            at += wf  # where in the (W, windows) arrays
            parts.append((np.take(idx, at), np.repeat(ps + s0, per), np.take(z, at), np.take(rho2, at)))
        if not parts:
            parts = [(np.empty(0, np.int64), np.empty(0, np.intp), np.empty(0), np.empty(0))]
        yield (g, *(np.concatenate([p_[i] for p_ in parts]) for i in range(4)), edge)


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


def _dots(X, Y):
    """Row-wise dot products of two (n, 3) arrays."""
    return np.einsum("nk,nk->n", X, Y)


def _weighted(delta, wt, hits, blocks, w_row, n: int) -> np.ndarray:
    """``Σ δ w`` per node (``n`` nodes from the chunk's first) over the hits of :func:`_stencil_rows`'
    dense blocks ``(first row, end row, offset, run length, rows)`` in ``delta``, ``w_row`` per row;
    ``wt`` the scratch for the weights."""
    for s, e, o, c, ng in blocks:
        np.multiply(delta[o:o + c * ng].reshape(c, ng), w_row[s:e], out=wt[o:o + c * ng].reshape(c, ng))
    return np.bincount(hits, wt[:len(hits)], n)


def _stencil_rows(grid, rowgrid, use_b, grp, slope, m_off, K, P, V, dt, ia, ib, pad, nbp, r, half, h, k, force,
                  area, tool_edges, acc, chunk, along: bool = False) -> int:
    """The stencil of :func:`contact_map` on a grid of straight node lines (:func:`_row_lines`: a
    plane, a cylinder along its axis): the same nodes, hits and weights as the general loop, without
    visiting the nodes that cannot touch.

    Each stencil row lies on one line, ``m`` lines from the anchor's along the major axis, so its
    node ``j`` is at ``D + C(m) N + S(m) T + (shift + j) step`` from the TCP (``D``: the stencil's
    corner node, ``N``, ``T`` the anchor line's normal and major tangent): ``z`` is linear and ``ρ²``
    quadratic in ``j``, with coefficients that are small matrix products of per-sample dot products
    and per-row constants. The nodes with ``ρ < r`` and ``|z| < L/2 + h/2``, on the stencil and on
    the line's run of valid nodes, form one interval, from the roots (a node on a root to within
    rounding may fall either way: its interference is 0 there). Per row then: the interference of
    its hits (the rows of one run length in one dense block), the row sums (the force per sample,
    the tool wear where the row stays in one tool-axis bin), the contact time as a difference along
    the line (``acc``'s ``cdiff``/``ndiff``, summed along the minor axis afterwards); per hit, the
    removal and the dwell by ``bincount`` (under a force, the removal is the force times the dwell).
    ``area``: the nodes' one area [m²]. ``along``: the rows run along the tool axis (a plane's
    unsheared stencil, taken the other way round: fewer, longer rows under line contact; the
    roots from the stable quadratic formula, ``ρ²`` nearly constant along a row; the tool wear per
    hit). Returns the number of samples whose footprint reaches the stencil's edge."""
    first, last, line_ok, step, (Cf, Sf) = rowgrid
    lat = grid.lattice
    n_major = len(first)
    n_minor = grid.shape[0] if use_b else grid.shape[1]
    whole = bool(line_ok.all() and np.all(first == 0) and np.all(last == n_minor - 1))  # every node valid
    big = 1 << 40
    vlo = np.full(n_major + 2 * pad, big)
    vhi = np.full(n_major + 2 * pad, -big)
    vlo[pad:pad + n_major] = np.where(line_ok, first + pad, big)  # padded minor index of the valid run
    vhi[pad:pad + n_major] = np.where(line_ok, last + pad, -big)
    amaj, amin = (ib, ia) if use_b else (ia, ib)
    step_maj, step_min = (1, nbp) if use_b else (nbp, 1)
    removal, dwell, tool_wear, cdiff, ndiff, sums = acc
    M2, K2 = len(m_off), 2 * K + 1
    tt = float(step @ step)
    lim = half + h / 2
    r2 = r * r
    nz = len(tool_wear)
    e0, bw = tool_edges[0], (tool_edges[-1] - tool_edges[0]) / nz
    Cm, Sm = Cf(m_off), Sf(m_off)
    G3 = np.stack([np.ones(M2), Cm, Sm], 1)  # (2M+1, 3): each row's offset in D, N, T
    G6 = np.stack([np.ones(M2), Cm, Sm, Cm * Cm, Sm * Sm, Cm * Sm], 1)
    mf = m_off.astype(float)[:, None]
    tcol = [np.arange(c, dtype=float)[:, None] for c in range(K2 + 1)]  # node t of a run (dense blocks (t, row))
    tstep = [(np.arange(c) * step_min).astype(np.intp)[:, None] for c in range(K2 + 1)]
    delta = zb = np.empty(0)
    ii, wt = np.empty(0, np.intp), np.empty(0)  # a chunk's hits (reused: no fresh pages per chunk)
    # each line's node at minor index 0, its normal and major tangent
    if use_b:
        L0, N0, _, T0 = lat.frame(np.full(n_major, grid.a[0]), grid.b)
    else:
        L0, N0, T0, _ = lat.frame(grid.a, np.full(n_major, grid.b[0]))
    truncated = 0
    for c0 in range(0, len(grp), chunk):
        g = grp[c0:c0 + chunk]
        n = len(g)
        Vg = V[g]
        line = amaj[g]
        N, T = N0[line], T0[line]
        D = L0[line] + (amin[g] - K)[:, None] * step - P[g]  # the stencil's corner node (row m = 0, j = 0) - TCP
        beta = Vg @ step  # dz per node along the rows (n,)
        q2s = np.maximum(tt - beta * beta, 0.0)  # >= tt / 2 unless ``along``

        # rows (2M+1, n): z and ρ² of their first node, half the linear coefficient of ρ² in j
        J = np.rint(mf * slope[c0:c0 + chunk])  # each row's shift along the minor axis
        Z0 = G3 @ np.stack([_dots(D, Vg), _dots(N, Vg), _dots(T, Vg)])
        Z0 += J * beta
        Q1 = G3 @ np.stack([D @ step, N @ step, T @ step])  # row . step at no shift
        Q0 = G6 @ np.stack([_dots(D, D), 2 * _dots(D, N), 2 * _dots(D, T), _dots(N, N), _dots(T, T), 2 * _dots(N, T)])
        Q0 += J * (J * tt + 2.0 * Q1)  # |row|²
        Q1 += J * tt
        Q1 -= Z0 * beta
        Q0 -= Z0 * Z0
        P1 = Q1 * Q1
        disc = P1 - q2s * (Q0 - r2)
        P1 *= 1e-9
        P1 += q2s * (1e-9 * r2)
        P1 += disc
        near = P1 > 0  # the row line meets the tool's cylinder (to rounding)
        if along:  # or runs inside it, parallel to the axis
            near |= Q0 < r2
        sel = np.flatnonzero(near)
        if not len(sel):
            continue
        mi, sn = np.divmod(sel, n)  # the row's offset and sample in the chunk
        q0, q1, z0, q2 = Q0.ravel()[sel], Q1.ravel()[sel], Z0.ravel()[sel], q2s[sn]
        sq = np.sqrt(np.maximum(disc.ravel()[sel], 0.0))
        # the roots of ρ² = r² (q2 j² + 2 q1 j + q0 - r²), stable also where q2 is ~0 (rows along the axis)
        qc = q0 - r2
        tq = -(q1 + np.copysign(sq, q1))
        with np.errstate(divide="ignore", invalid="ignore"):
            k1, k2 = tq * (1.0 / q2s)[sn], qc / tq
        lo, hi = np.fmin(k1, k2), np.fmax(k1, k2)
        flat = np.flatnonzero(tq == 0)  # q1 = 0 and no root: ρ² constant along the row, or touching it
        if len(flat):
            inside = (q2[flat] == 0) & (qc[flat] < 0)
            lo[flat], hi[flat] = np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
        # and |z0 + bs j| < lim: with zs = sign(bs) z0, (-lim - zs) / |bs| < j < (lim - zs) / |bs|
        sg = np.where(beta < 0, -1.0, 1.0)
        zs = z0 * sg[sn]
        iab = (1.0 / np.maximum(np.abs(beta), 1e-300))[sn]
        lo = np.maximum(lo, (-lim - zs) * iab)
        hi = np.minimum(hi, (lim - zs) * iab)
        bs = beta[sn]
        lms = amaj[g][sn] + (pad + m_off[mi])  # padded line
        jp = amin[g][sn] + (J.ravel()[sel].astype(np.int64) + (pad - K))  # padded minor index of node j = 0
        ka = np.ceil(np.clip(lo, 0.0, K2)).astype(np.int64)
        kb = np.floor(np.clip(hi, -1.0, K2 - 1)).astype(np.int64)
        am, an = amaj[g], amin[g]
        reach = int(np.ceil(np.max(np.abs(slope[c0:c0 + chunk])) * M2 / 2)) + K + 1  # of a stencil's minor index
        if not (whole and am.min() - M2 // 2 >= 0 and am.max() + M2 // 2 < n_major and an.min() - reach >= 0
                and an.max() + reach < n_minor):  # a stencil off the valid nodes: each line's valid run
            np.maximum(ka, np.minimum(vlo[lms] - jp, K2), out=ka)
            np.minimum(kb, vhi[lms] - jp, out=kb)
        cnt = np.maximum(kb - ka + 1, 0)  # the run of hits ka..kb (rows without: 0)
        on = cnt > 0
        trunc = np.zeros(n, bool)
        trunc[sn[on & ((mi == 0) | (mi == M2 - 1) | (ka == 0) | (kb == K2 - 1))]] = True
        truncated += int(np.count_nonzero(trunc))
        dts = dt[g]
        # z of the runs' ends (z is linear along a row): the footprint's axial extent, the end faces
        kaf = ka.astype(float)
        zka, zkb = z0 + bs * kaf, z0 + bs * kb
        zmin, zmax = np.full(n, np.inf), np.full(n, -np.inf)
        np.minimum.at(zmin, sn, np.where(on, np.minimum(zka, zkb), np.inf))
        np.maximum.at(zmax, sn, np.where(on, np.maximum(zka, zkb), -np.inf))
        got = np.isfinite(zmin)
        sums[2] += float(np.sum(0.5 * (zmax[got] - zmin[got]) * dts[got]))
        base = lms * step_maj + (jp + ka) * step_min  # flat padded node of each run's first hit
        # contact time: + dt at each run's first node, - dt past its last, along the minor axis
        ends = np.concatenate([base, base + cnt * step_min])
        lo_c = int(base.min())
        ends -= lo_c
        n_c = int(ends.max()) + 1
        cdiff[lo_c:lo_c + n_c] += np.bincount(ends, np.concatenate([dts[sn], -dts[sn]]), n_c)
        ndiff[lo_c:lo_c + n_c] += np.bincount(ends[:len(base)], None, n_c) - np.bincount(ends[len(base):], None, n_c)
        # ρ² along each run from its first hit: c0 + t (c1 + t q2)
        cc1 = 2.0 * (q1 + q2 * kaf)
        cc0 = q0 + kaf * (2.0 * q1 + q2 * kaf)
        end = np.maximum(np.abs(zka), np.abs(zkb)) > half - 0.5 * h  # the tool's end faces cut the run
        key = (cnt + (K2 + 1) * end).astype(np.int16)
        if not along:  # the tool-axis bin of each row's hits, or nz where they span two bins
            ba = np.clip(np.floor((zka - e0) * (1.0 / bw)), 0, nz - 1).astype(np.intp)
            bb = np.clip(np.floor((zkb - e0) * (1.0 / bw)), 0, nz - 1).astype(np.intp)
            wbin = np.where(ba == bb, ba, nz)
        order = np.argsort(key, kind="stable")
        key, cnt, base, cc0, cc1, q2 = key[order], cnt[order], base[order], cc0[order], \
            cc1[order], q2[order]
        nh = int(cnt.sum())
        if not nh:
            continue
        # nodes of a run within one grid step of z (the end faces' ramp): |z| changes by |beta| per node
        n_end = int(np.ceil(h / max(float(np.min(np.abs(beta))), 1e-300))) + 1 if along else 0
        if nh > len(delta):
            delta, ii, wt = np.empty(int(1.25 * nh)), np.empty(int(1.25 * nh), np.intp), np.empty(int(1.25 * nh))
            zb = np.empty(int(1.25 * nh), np.intp) if along else None
        rs = np.zeros(len(order))
        off = np.zeros(len(order), np.int64)  # where each row's first hit is, and its stride (the block's rows)
        stride = np.ones(len(order), np.int64)
        blocks = []
        o = 0
        bounds = np.concatenate([[0], np.flatnonzero(key[1:] != key[:-1]) + 1, [len(key)]])
        for s, e in zip(bounds[:-1], bounds[1:]):  # rows of one run length (and end face or not)
            c, ng = int(cnt[s]), int(e - s)
            if not c:
                continue
            blk = delta[o:o + c * ng].reshape(c, ng)
            np.multiply(tcol[c], q2[s:e], out=blk)
            blk += cc1[s:e]
            blk *= tcol[c]
            blk += cc0[s:e]
            np.maximum(blk, 0.0, out=blk)
            np.sqrt(blk, out=blk)
            np.subtract(r, blk, out=blk)  # radial interference δ
            if along:  # the tool-wear bin of each hit: z / bin width is linear along the row
                rows = order[s:e]
                zf = wt[o:o + c * ng].reshape(c, ng)  # (scratch until the weights)
                np.multiply(tcol[c], bs[rows] * (1.0 / bw), out=zf)
                zf += (zka[rows] - e0) * (1.0 / bw)
                np.floor(zf, out=zf)
                np.clip(zf, 0, nz - 1, out=zf)
                zb[o:o + c * ng].reshape(c, ng)[...] = zf
            if key[s] > K2:  # the end faces: a node is shared by a linear ramp over one grid step
                rows = order[s:e]
                # along the axis only the first and last few nodes of a run can be within h / 2 of an end
                parts = ((0, c),) if not along or 2 * n_end >= c else ((0, n_end), (c - n_end, c))
                for t0, t1 in parts:
                    ze = np.abs(zka[rows] + bs[rows] * tcol[c][t0:t1])
                    blk[t0:t1] *= np.clip((half - ze) / h + 0.5, 0.0, 1.0)
            np.add(tstep[c], base[s:e], out=ii[o:o + c * ng].reshape(c, ng))
            np.add.reduce(blk, axis=0, out=rs[s:e])
            off[s:e] = o + np.arange(ng)
            stride[s:e] = ng
            blocks.append((s, e, o, c, ng))
            o += c * ng
        sn = sn[order]
        S = np.bincount(sn, rs, n) * area  # ∫ δ dA per sample [m³]
        touched = S > 0
        inv = 1.0 / np.where(touched, S, 1.0)
        scale = force * inv if force is not None else np.full(n, float(k))  # pressure per interference
        c1, c2 = (dts * scale)[sn], (dts * inv)[sn]  # p dt and p / F dt per interference, per row
        hits = ii[:nh]
        lo_i = int(base.min())
        hits -= lo_i
        n_i = int(hits.max()) + 1
        dw = _weighted(delta, wt, hits, blocks, c2, n_i)
        dwell[lo_i:lo_i + n_i] += dw
        # under a force the removal is F x the dwell
        removal[lo_i:lo_i + n_i] += force * dw if force is not None else _weighted(delta, wt, hits, blocks, c1, n_i)
        if along:  # tool wear per hit: wt holds δ p dt / (F dt or k dt) of the last weighting
            tool_wear += np.bincount(zb[:nh], wt[:nh], nz) * (area * (force if force is not None else 1.0))
            sums[0] += float(np.sum((S * scale * dts)[touched]))
            sums[1] += float(np.sum(dts[touched]))
            continue
        # tool wear per tool-axis bin: whole rows where both ends are in one bin, else per hit
        wbin = wbin[order]
        tool_wear += np.bincount(wbin, rs * c1 * area, nz + 1)[:nz]
        two = np.flatnonzero((wbin == nz) & (cnt > 0))
        if len(two):
            c_ = cnt[two]
            t_ = np.arange(int(c_.sum())) - np.repeat(np.cumsum(c_) - c_, c_)  # node of each of their hits
            at = np.repeat(off[two], c_) + t_ * np.repeat(stride[two], c_)
            zt = np.repeat(zka[order[two]], c_) + np.repeat(bs[order[two]], c_) * t_
            zbin = np.clip(np.floor((zt - e0) * (1.0 / bw)), 0, nz - 1).astype(np.intp)
            tool_wear += np.bincount(zbin, delta[at] * np.repeat(c1[two] * area, c_), nz)
        # force x time and contact time
        sums[0] += float(np.sum((S * scale * dts)[touched]))
        sums[1] += float(np.sum(dts[touched]))
    return truncated


def contact_map(motion: ToolMotion, grid: SurfaceGrid, tool, model: ContactModel = ContactModel(),
                steady: np.ndarray | None = None, R: float | None = None, margin: float = MARGIN,
                chunk: int = 2048) -> ContactMap:
    """Integrate the elastic-foundation contact over the polishing samples of ``motion``.

    For each sample the nearest grid node to the TCP (the contact centre) anchors a stencil of
    nodes: along the tool axis up to ``L/2``, across it up to the contact half-width at
    ``depth_cap * d0`` (sheared with the axis direction, so no node is counted twice). Vectorised
    over samples in chunks of ``chunk``: on a grid of straight node lines (a plane, a cylinder along
    its axis) the stencil is taken row by row, each row's hits an interval (:func:`_stencil_rows`);
    elsewhere node by node.

    Args:
        tool: :class:`~robotpolish.cell.spec.ToolSpec` (radius, length, penetration, surface speed).
        steady: optional (m,) bool, samples whose contact centres define the steady region along
            the carrier (default: all polishing samples; :func:`analyse` uses :func:`steady_range`).
        R: pattern half amplitude [m], for the steady region across the passes and ``tool_wear_cv``.
    """
    r, L, d0 = tool.radius, tool.length, tool.penetration
    k = model.stiffness if model.stiffness is not None else 1.0 / max(d0, 1e-12)  # relative: δ / d0
    force = model.force
    h = grid.spacing
    na, nb = grid.shape
    Pflat = grid.points.reshape(-1, 3)
    pol = np.flatnonzero(motion.polishing)
    P, V, dt = motion.positions[pol], motion.axes[pol], motion.dt[pol]
    node = grid.nearest_nodes(P)
    ia, ib = np.divmod(node, nb)
    ca = np.einsum("nk,nk->n", V, grid.ta.reshape(-1, 3)[node]) / np.einsum(
        "nk,nk->n", grid.ta.reshape(-1, 3)[node], grid.ta.reshape(-1, 3)[node])
    cb = np.einsum("nk,nk->n", V, grid.tb.reshape(-1, 3)[node]) / np.einsum(
        "nk,nk->n", grid.tb.reshape(-1, 3)[node], grid.tb.reshape(-1, 3)[node])
    # move the anchor to the foot of the TCP along the axis (z = 0): on a convex part the node
    # nearest to the TCP lies between that foot and the contact, which stays at the carrier point
    z0 = np.einsum("nk,nk->n", Pflat[node] - P, V)
    ia = ia - np.rint(z0 * ca / h).astype(int)
    ib = ib - np.rint(z0 * cb / h).astype(int)
    major_b = np.abs(cb) >= np.abs(ca)
    w_cap = np.sqrt(2 * r * model.depth_cap * max(d0, 1e-6))
    K = int(np.ceil(w_cap / h)) + 1
    nz_bins = max(8, round(L / (2 * h)))  # bins of two grid steps: no lattice aliasing
    tool_edges = np.linspace(-L / 2, L / 2, nz_bins + 1)
    tool_wear = np.zeros(nz_bins)
    truncated = 0
    # groups by the grid direction closest to the tool axis; stencil sizes per group
    groups = []
    for use_b in (True, False):
        grp = np.flatnonzero(major_b == use_b)
        if len(grp):
            cmaj = (cb if use_b else ca)[grp]
            groups.append((use_b, grp, int(np.ceil(L / 2 * np.max(np.abs(cmaj)) / h)) + 1))
    # padded grid; off-surface nodes far away (no interference)
    pad = max((g[2] for g in groups), default=0) + K + 2
    nap, nbp = na + 2 * pad, nb + 2 * pad
    areap = np.zeros((nap, nbp))
    areap[pad:pad + na, pad:pad + nb] = grid.area
    areap = areap.ravel()
    area_v = grid.area[grid.valid]
    if len(area_v) and np.ptp(area_v) <= 1e-12 * area_v.max():
        areap = float(area_v[0])  # hits are on valid nodes only: one area for all
    ia, ib = np.clip(ia, 0, na - 1), np.clip(ib, 0, nb - 1)
    removal = np.zeros(nap * nbp)
    dwell = np.zeros(nap * nbp)
    ctime = np.zeros(nap * nbp)
    fdt, cdt, ext = [0.0], [0.0], [0.0]
    half = L / 2
    acc = (removal, dwell, ctime, tool_wear, fdt, cdt, ext)
    comp = None
    for use_b, grp, M in groups:
        cmaj = (cb if use_b else ca)[grp]
        slope = (ca if use_b else cb)[grp] / np.where(cmaj == 0, 1.0, cmaj)
        m_off = np.arange(-M, M + 1)
        step_maj, step_min = (1, nbp) if use_b else (nbp, 1)
        rowgrid = _row_lines(grid, minor_a=use_b) if np.isscalar(areap) else None
        # a plane's stencil unsheared (every row's shift 0) and longer along the tool axis than across:
        # its rows taken along the axis instead (the same nodes; fewer rows under line contact)
        along = rowgrid is not None and grid.lattice.kind == "plane" and M > K \
            and float(np.max(np.abs(slope))) * M < 0.5 - 1e-9
        if along:
            rowgrid = _row_lines(grid, minor_a=not use_b)
            along = rowgrid is not None
        if rowgrid is not None:
            cdiff, ndiff, sums = np.zeros(nap * nbp), np.zeros(nap * nbp, np.int64), np.zeros(3)
            rows_b = use_b != along  # the grid direction the rows are numbered along
            truncated += _stencil_rows(grid, rowgrid, rows_b, grp, np.zeros(len(grp)) if along else slope,
                                       np.arange(-K, K + 1) if along else m_off, M if along else K, P, V, dt, ia,
                                       ib, pad, nbp, r, half, h, k, force, areap, tool_edges,
                                       (removal, dwell, tool_wear, cdiff, ndiff, sums), chunk, along)
            axis = 0 if rows_b else 1  # the rows' axis: the contact time's differences run along it
            on = np.cumsum(ndiff.reshape(nap, nbp), axis=axis) > 0.5
            ctime += np.where(on, np.cumsum(cdiff.reshape(nap, nbp), axis=axis), 0.0).ravel()
            fdt[0] += sums[0]
            cdt[0] += sums[1]
            ext[0] += sums[2]
            continue
        if comp is None:  # coordinates per component of the padded grid
            comp = []
            for c in range(3):
                x = np.full((nap, nbp), _FAR)
                x[pad:pad + na, pad:pad + nb] = np.where(grid.valid, grid.points[..., c], _FAR)
                comp.append(x.ravel())
        hits = _stencil_nodes(comp, grp, slope, m_off, K, step_maj, step_min, (ia + pad) * nbp + (ib + pad), P, V,
                              r, half + h / 2, chunk)
        for g, ii, row, zh, rho2h, edge in hits:
            truncated += edge
            _accumulate(acc, ii, np.bincount(row, minlength=len(g)), dt[g], zh, rho2h, r, half, h, k, force, areap,
                        tool_edges)
    removal = removal.reshape(nap, nbp)[pad:pad + na, pad:pad + nb].ravel()
    ctime = ctime.reshape(nap, nbp)[pad:pad + na, pad:pad + nb].ravel()
    dwell = dwell.reshape(nap, nbp)[pad:pad + na, pad:pad + nb].reshape(na, nb)
    if truncated:
        log.warning("contact footprint truncated in %d of %d samples (interference deeper than %.1f d0 "
                    "or a concave surface); raise ContactModel.depth_cap", truncated, len(pol), model.depth_cap)
    removal = removal.reshape(na, nb)
    ctime = ctime.reshape(na, nb)
    tool_wear = tool_wear / np.diff(tool_edges)  # ∫ p dA dt / dz
    physical = model.physical
    if model.preston is not None:
        removal = removal * (model.preston * tool.surface_speed)  # depth [m] (relative without a pressure)
    tool_physical = physical and model.g_ratio is not None
    if tool_physical:  # removed volume per unit tool length / G, spread round the circumference
        tool_wear = tool_wear * (model.preston * tool.surface_speed / model.g_ratio / (2 * np.pi * r))

    st = np.ones(len(pol), bool) if steady is None else np.asarray(steady)[pol]
    region, across, stripe, along, centres = _steady_region(grid, removal, motion.pass_index[pol], st, (ia, ib))
    vals = removal[region]
    foot = ext[0] / cdt[0] if cdt[0] > 0 else 0.0  # mean half-length of the footprint along the axis [m]
    window = _tool_window(tool_edges, tool_wear, R if R is not None else L / 2, foot, margin)
    zc = 0.5 * (tool_edges[1:] + tool_edges[:-1])
    zin = (zc >= window[0]) & (zc <= window[1])
    mean = float(vals.mean()) if len(vals) else float("nan")
    al = along[np.isfinite(along)]
    metrics = {
        "removal_cv": cv(vals), "removal_max_min": max_min(vals), "removal_along_cv": cv(al),
        "removal_share_90": float(np.sum(grid.area[region] * (vals >= 0.9 * mean))
                                  / max(grid.area[region].sum(), 1e-300)) if len(vals) else float("nan"),
        "stripe_ratio": stripe,
        "dwell_max_s_per_mm2": float(dwell[region].max()) * 1e-6 if len(vals) else float("nan"),
        "contact_time_s": cdt[0],
    }
    if model.pressure_known:
        metrics["normal_force_mean_n"] = fdt[0] / cdt[0] if cdt[0] > 0 else float("nan")
    if physical:
        metrics.update({"removal_mean_um": mean * 1e6, "removal_max_um": float(vals.max()) * 1e6 if len(vals)
                        else float("nan"), "removal_volume_mm3": float(np.sum(removal * grid.area)) * 1e9})
    else:
        metrics["removal_max_relative"] = float(vals.max()) / mean if len(vals) and mean > 0 else float("nan")
    tw_in = tool_wear[zin]
    metrics.update({"tool_wear_cv": cv(tw_in), "tool_wear_max_min": max_min(tw_in)})
    if tool_physical:
        metrics["tool_wear_max_um"] = float(tool_wear.max()) * 1e6
    else:
        metrics["tool_wear_max_relative"] = float(tool_wear.max() / tw_in.mean()) if len(tw_in) and tw_in.mean() > 0 \
            else float("nan")
    metrics.update({"truncated_share": truncated / max(len(pol), 1),
                    "region_area_m2": float(grid.area[region].sum())})
    return ContactMap(grid, removal, region, tool_edges, tool_wear, ctime, across, dwell, along, centres, window,
                      physical, tool_physical, metrics)


def _tool_window(edges, wear, R: float, foot: float, margin: float) -> tuple[float, float]:
    """Where the tool-wear figures are taken: the part of the tool that touches (profile above 1 %
    of its peak, centred on it), less the footprint's fall-off at the stroke ends. The stroke spans
    ``±R`` and the footprint reaches ``foot`` [m] either side of the contact centre along the axis,
    so even the ideal profile is flat only over ``|z| <= R - foot``. Never wider than
    ``R (1 - margin)``; never narrower than two bins."""
    zc = 0.5 * (edges[1:] + edges[:-1])
    on = np.flatnonzero(wear > 0.01 * np.max(wear)) if np.max(wear) > 0 else np.array([], int)
    mid = 0.5 * (zc[on[0]] + zc[on[-1]]) if len(on) else 0.0
    keep = float(np.clip(R - foot, np.diff(edges).max(), R * (1 - margin)))
    return mid - keep, mid + keep
