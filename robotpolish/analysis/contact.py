"""The contact model (beyond the paper): removal on the real surface and tool wear along the tool axis.

An elastic foundation (Winkler) model of the abrasive cylinder on the real surface
(:func:`contact_map`), evaluated on a regular grid of the surface (:func:`surface_grid`). The
interference depth of a surface point is measured *radially*: ``δ = r - ρ`` where ``ρ`` is its
distance to the tool axis line, for points with ``|z| <= L/2`` (``z`` the axial coordinate from the
TCP), else 0. Pressure ``p = k δ`` (``k`` the abrasive's Winkler modulus, ``tool.stiffness``) or,
under a force-controlled flange (``process.force``), ``p = F δ / ∫ δ dA`` at each instant (the
pressure field scaled so that its integral is the force). Preston's law gives the removal depth rate
``K_p p v`` (``process.preston``) with ``v`` the sliding speed: the spindle's surface velocity ``v_s``
plus the feed, as vectors (:func:`sliding_speed`), and the tool wears
``1/G`` of the removed volume (``tool.g_ratio``), spread round its circumference. Integrated over
time: the removal map on the grid, the dwell map ``∫ p/F (v/v_s) dt`` (the time density of the
footprint [s/m²], weighted by the sliding speed, independent of the pressure scale), the contact time
and the tool-wear profile along the tool
axis. Uniformity figures are taken over the removal nodes inside the passes' steady band.

Without a Preston coefficient, or without a force or a stiffness, the removal and the tool wear have
no physical unit: they are given relative to their mean (metric keys ending in ``_relative``).

Units: SI (m, s, Pa).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from robotpolish.analysis.densities import MARGIN, cv, max_min
from robotpolish.analysis.grid import SurfaceGrid, _row_lines, surface_grid
from robotpolish.analysis.motion import ToolMotion
from robotpolish.analysis.region import steady_regions
from robotpolish.analysis.stencil import _FAR, _accumulate, _stencil_nodes
from robotpolish.analysis.stencil_rows import Footprint, RowStencil, _stencil_rows

__all__ = ["ContactModel", "ContactMap", "SurfaceGrid", "contact_map", "surface_grid"]

log = logging.getLogger(__name__)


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
        dwell: (na, nb) ``∫ p / F (v / v_s) dt``, the time density of the footprint weighted by the
            sliding speed ``v`` over the spindle's ``v_s`` [s/m²] (removal depth = ``K_p F v_s dwell``
            at a constant force ``F``).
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
            across profile over its flanks, :func:`stripe_ratio`), ``dwell_max_s_per_mm2``;
            ``contact_time_s`` (polishing time with the tool touching); with a force or stiffness
            ``normal_force_mean_n``; physical: ``removal_mean_um``, ``removal_max_um``,
            ``removal_volume_mm3``, else ``removal_max_relative`` (max / mean); ``tool_wear_cv``,
            ``tool_wear_max_min`` over ``tool_window``; ``tool_wear_max_um`` (physical with a G
            ratio) or ``tool_wear_max_relative`` (max / mean); ``truncated_share`` (share of samples
            whose footprint reaches the stencil's edge); ``region_area_m2``; ``footprint_length_mm``
            (the footprint's mean length along the tool axis, time-weighted over the contact).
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


def _anchor_nodes(grid: SurfaceGrid, P: np.ndarray, V: np.ndarray):
    """The grid indices ``(ia, ib)`` of the anchor nodes of TCPs ``P`` (n, 3) [m] with axes ``V``
    (the foot of the TCP along the axis) and the axis's components ``(ca, cb)`` along the grid
    directions (per grid step)."""
    h = grid.spacing
    nb = grid.shape[1]
    Pflat = grid.points.reshape(-1, 3)
    node = grid.nearest_nodes(P)
    ia, ib = np.divmod(node, nb)
    ta, tb = grid.ta.reshape(-1, 3)[node], grid.tb.reshape(-1, 3)[node]
    ca = np.einsum("nk,nk->n", V, ta) / np.einsum("nk,nk->n", ta, ta)
    cb = np.einsum("nk,nk->n", V, tb) / np.einsum("nk,nk->n", tb, tb)
    # move the anchor to the foot of the TCP along the axis (z = 0): on a convex part the node
    # nearest to the TCP lies between that foot and the contact, which stays at the carrier point
    z0 = np.einsum("nk,nk->n", Pflat[node] - P, V)
    ia = ia - np.rint(z0 * ca / h).astype(int)
    ib = ib - np.rint(z0 * cb / h).astype(int)
    return ia, ib, ca, cb


def sliding_speed(motion: ToolMotion, pol: np.ndarray, grid: SurfaceGrid, surface_speed: float) -> np.ndarray:
    """Sliding speed [m/s] of the abrasive on the part at the polishing samples ``pol``: the spindle's
    surface velocity at the contact plus the feed (the TCP's velocity), as vectors.

    The spindle turns clockwise seen from the spindle towards the abrasive's free end (``M3``; the
    tool z axis ``V`` points into the spindle), so the flank's material at the contact (``-r n`` from
    the axis, ``n`` the surface normal at the node nearest the TCP) moves at ``v_s (V × n)``. The feed
    is the TCP's velocity by central differences in time within each pass (one-sided at its ends);
    the tool axis' own turning is left out (its share is the axis' angular rate times ``r``)."""
    P, V, t = motion.positions[pol], motion.axes[pol], motion.t[pol]
    n = grid.normals.reshape(-1, 3)[grid.nearest_nodes(P)]
    feed = np.zeros_like(P)
    idx = motion.pass_index[pol]
    cut = np.flatnonzero(np.diff(idx) != 0) + 1
    for s in np.split(np.arange(len(pol)), cut):
        if len(s) < 2:
            continue
        lo = np.concatenate([[s[0]], s[:-1]])
        hi = np.concatenate([s[1:], [s[-1]]])
        dt_ = t[hi] - t[lo]
        ok = dt_ > 0
        feed[s[ok]] = (P[hi[ok]] - P[lo[ok]]) / dt_[ok, None]
    return np.linalg.norm(surface_speed * np.cross(V, n) + feed, axis=1)


def _groups(ca, cb, L: float, h: float) -> list[tuple[bool, np.ndarray, int]]:
    """The samples grouped by the grid direction closest to the tool axis (``use_b``), with the
    half number of stencil rows ``M`` each needs: ``[(use_b, samples, M)]``."""
    major_b = np.abs(cb) >= np.abs(ca)
    groups = []
    for use_b in (True, False):
        grp = np.flatnonzero(major_b == use_b)
        if len(grp):
            cmaj = (cb if use_b else ca)[grp]
            groups.append((use_b, grp, int(np.ceil(L / 2 * np.max(np.abs(cmaj)) / h)) + 1))
    return groups


def _padded_area(grid: SurfaceGrid, pad: int):
    """The nodes' area on the padded grid (flat), or one area for all when the valid nodes share it
    (hits are on valid nodes only)."""
    na, nb = grid.shape
    areap = np.zeros((na + 2 * pad, nb + 2 * pad))
    areap[pad:pad + na, pad:pad + nb] = grid.area
    area_v = grid.area[grid.valid]
    if len(area_v) and np.ptp(area_v) <= 1e-12 * area_v.max():
        return float(area_v[0])
    return areap.ravel()


def _row_group(grid: SurfaceGrid, fp: Footprint, use_b: bool, grp, slope, m_off, M: int, K: int):
    """The group through the row kernel (:class:`RowStencil`), or None (the general stencil)."""
    rowgrid = _row_lines(grid, minor_a=use_b) if np.isscalar(fp.area) else None
    # a plane's stencil unsheared (every row's shift 0) and longer along the tool axis than across:
    # its rows taken along the axis instead (the same nodes; fewer rows under line contact)
    along = rowgrid is not None and grid.lattice is not None and grid.lattice.kind == "plane" and M > K \
        and float(np.max(np.abs(slope))) * M < 0.5 - 1e-9
    if along:
        rowgrid = _row_lines(grid, minor_a=not use_b)
        along = rowgrid is not None
    if rowgrid is None:
        return None
    rows_b = use_b != along  # the grid direction the rows are numbered along
    return RowStencil(grid, rowgrid, rows_b, grp, np.zeros(len(grp)) if along else slope,
                      np.arange(-K, K + 1) if along else m_off, M if along else K, along)


def _through_rows(st: RowStencil, fp: Footprint, acc, shape: tuple[int, int]) -> int:
    """One group through the row kernel, its contact time summed along the rows into ``acc``;
    returns the samples whose footprint was truncated."""
    removal, dwell, ctime, tool_wear, fdt, cdt, ext = acc
    nap, nbp = shape
    cdiff, ndiff, sums = np.zeros(nap * nbp), np.zeros(nap * nbp, np.int64), np.zeros(3)
    truncated = _stencil_rows(st, fp, (removal, dwell, tool_wear, cdiff, ndiff, sums))
    axis = 0 if st.use_b else 1  # the rows' axis: the contact time's differences run along it
    on = np.cumsum(ndiff.reshape(nap, nbp), axis=axis) > 0.5
    ctime += np.where(on, np.cumsum(cdiff.reshape(nap, nbp), axis=axis), 0.0).ravel()
    fdt[0] += sums[0]
    cdt[0] += sums[1]
    ext[0] += sums[2]
    return truncated


def _padded_coordinates(grid: SurfaceGrid, pad: int) -> list[np.ndarray]:
    """The general stencil's coordinates per component of the padded grid (flat), off-surface
    nodes at ``_FAR`` (no interference)."""
    na, nb = grid.shape
    comp = []
    for c in range(3):
        x = np.full((na + 2 * pad, nb + 2 * pad), _FAR)
        x[pad:pad + na, pad:pad + nb] = np.where(grid.valid, grid.points[..., c], _FAR)
        comp.append(x.ravel())
    return comp


def _integrate(grid: SurfaceGrid, fp: Footprint, groups, ca, cb, K: int, acc) -> int:
    """Every group of samples through its stencil (rows, else node by node), into ``acc``;
    returns the samples whose footprint was truncated."""
    na, nb = grid.shape
    nap, nbp = na + 2 * fp.pad, fp.nbp
    truncated = 0
    comp = None
    for use_b, grp, M in groups:
        cmaj = (cb if use_b else ca)[grp]
        slope = (ca if use_b else cb)[grp] / np.where(cmaj == 0, 1.0, cmaj)
        m_off = np.arange(-M, M + 1)
        st = _row_group(grid, fp, use_b, grp, slope, m_off, M, K)
        if st is not None:
            truncated += _through_rows(st, fp, acc, (nap, nbp))
            continue
        if comp is None:  # coordinates per component of the padded grid
            comp = _padded_coordinates(grid, fp.pad)
        step_maj, step_min = (1, nbp) if use_b else (nbp, 1)
        base = (fp.ia + fp.pad) * nbp + (fp.ib + fp.pad)
        hits = _stencil_nodes(comp, grp, slope, m_off, K, step_maj, step_min, base, fp.P, fp.V,
                              fp.r, fp.half + fp.h / 2, fp.chunk)
        for g, ii, row, zh, rho2h, edge in hits:
            truncated += edge
            _accumulate(acc, ii, np.bincount(row, minlength=len(g)), fp.dt[g], zh, rho2h, fp.r, fp.half, fp.h,
                        fp.k, fp.force, fp.area, fp.tool_edges, None if fp.speed is None else fp.speed[g],
                        None if fp.home is None else fp.home[g], None if fp.norm is None else fp.norm[g],
                        None if fp.norm_kept is None else (fp.norm_kept[0], fp.norm_kept[1][g]))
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
    elsewhere node by node. A grid in charts (a free-form mesh) is integrated chart by chart
    (:func:`_charted`).

    Args:
        tool: :class:`~robotpolish.cell.spec.ToolSpec` (radius, length, penetration, surface speed).
        steady: optional (m,) bool, samples whose contact centres define the steady region along
            the carrier (default: all polishing samples; :func:`analyse` uses :func:`steady_range`).
        R: pattern half amplitude [m], for the steady region across the passes and ``tool_wear_cv``.
    """
    pol = np.flatnonzero(motion.polishing)
    P, V, dt = motion.positions[pol], motion.axes[pol], motion.dt[pol]
    speed = sliding_speed(motion, pol, grid, tool.surface_speed) / max(tool.surface_speed, 1e-300)
    st = np.ones(len(pol), bool) if steady is None else np.asarray(steady)[pol]
    if grid.charts:
        fields_, tool_wear, tool_edges, sums, truncated, steady_ = _charted(grid, P, V, dt, speed, tool, model, chunk,
                                                                           motion.pass_index[pol], st, R)
    else:
        ia, ib, ca, cb = _anchor_nodes(grid, P, V)
        fields_, tool_wear, tool_edges, sums, truncated = _fields(grid, (P, V, dt, ia, ib, ca, cb, speed), tool,
                                                                  model, chunk)
        ia, ib = np.clip(ia, 0, grid.shape[0] - 1), np.clip(ib, 0, grid.shape[1] - 1)
        steady_ = steady_regions(grid, fields_[0] * _removal_scale(model, tool), motion.pass_index[pol], st,
                                  (ia, ib), R)
    if truncated:
        log.warning("contact footprint truncated in %d of %d samples (interference deeper than %.1f d0 "
                    "or a concave surface); raise ContactModel.depth_cap", truncated, len(pol), model.depth_cap)
    out = _contact_map(grid, tool, model, pol, fields_, tool_wear / np.diff(tool_edges), tool_edges, sums,
                       truncated, steady_, R, margin)
    if len(speed):
        out.metrics.update({"sliding_speed_min_ratio": float(speed.min()),
                            "sliding_speed_max_ratio": float(speed.max()),
                            "sliding_speed_mean_m_s": float(np.sum(speed * dt) / max(np.sum(dt), 1e-300))
                            * tool.surface_speed})
    return out


def _removal_scale(model: ContactModel, tool) -> float:
    """The removal depth per ``∫ p s dt`` (``K_p v_s``), 1 without a Preston coefficient."""
    return model.preston * tool.surface_speed if model.preston is not None else 1.0


def _fields(grid: SurfaceGrid, samples, tool, model: ContactModel, chunk: int, home=None, norms=(None, None)):
    """The contact of ``samples`` ``(P, V, dt, ia, ib, ca, cb, speed)`` integrated on ``grid``:
    ``((removal ∫ p s dt, dwell, contact time) (na, nb), tool wear per bin, bin edges, (force x
    time, contact time, footprint half-length x time), truncated samples)``. ``home`` (n,) bool: the
    samples whose tool wear and sums count here (default all; the others add to the node fields only).
    ``norms``: ``(given, kept)``: each sample's ``∫ δ dA`` to use (n,) [m³] (NaN: its own here), and
    ``(array, index)`` to keep the ones found here in ``array[index]`` (:func:`_charted`)."""
    P, V, dt, ia, ib, ca, cb, speed = samples
    r, L, d0 = tool.radius, tool.length, tool.penetration
    k = model.stiffness if model.stiffness is not None else 1.0 / max(d0, 1e-12)  # relative: δ / d0
    h = grid.spacing
    na, nb = grid.shape
    w_cap = np.sqrt(2 * r * model.depth_cap * max(d0, 1e-6))
    K = int(np.ceil(w_cap / h)) + 1
    nz_bins = max(8, round(L / (2 * h)))  # bins of two grid steps: no lattice aliasing
    tool_edges = np.linspace(-L / 2, L / 2, nz_bins + 1)
    tool_wear = np.zeros(nz_bins)
    # groups by the grid direction closest to the tool axis; stencil sizes per group
    groups = _groups(ca, cb, L, h)
    # padded grid; off-surface nodes far away (no interference)
    pad = max((g[2] for g in groups), default=0) + K + 2
    nap, nbp = na + 2 * pad, nb + 2 * pad
    areap = _padded_area(grid, pad)
    ia, ib = np.clip(ia, 0, na - 1), np.clip(ib, 0, nb - 1)
    removal = np.zeros(nap * nbp)
    dwell = np.zeros(nap * nbp)
    ctime = np.zeros(nap * nbp)
    fdt, cdt, ext = [0.0], [0.0], [0.0]
    acc = (removal, dwell, ctime, tool_wear, fdt, cdt, ext)
    fp = Footprint(P, V, dt, ia, ib, pad, nbp, r, L / 2, h, k, model.force, areap, tool_edges, chunk, speed, home,
                   *norms)
    truncated = _integrate(grid, fp, groups, ca, cb, K, acc)
    inner = (slice(pad, pad + na), slice(pad, pad + nb))
    fields_ = tuple(x.reshape(nap, nbp)[inner].copy() for x in (removal, dwell, ctime))
    return fields_, tool_wear, tool_edges, (fdt[0], cdt[0], ext[0]), truncated


def _chart_samples(grid: SurfaceGrid, P, V, tool) -> tuple[np.ndarray, list[np.ndarray]]:
    """Each sample's home chart (the owner of the node nearest its TCP) and, per chart, the samples
    whose tool cylinder can reach a node it owns: it lies within ``hypot(r, L/8)`` of one of five
    points along its axis, ``L/4`` apart."""
    nb = grid.shape[1]
    rows = np.concatenate([np.full(len(c.grid.a) + 1, i) for i, c in enumerate(grid.charts)])
    home = rows[grid.nearest_nodes(P) // nb] if len(P) else np.zeros(0, int)
    probes = (P[:, None, :] + np.linspace(-tool.length / 2, tool.length / 2, 5)[None, :, None] * V[:, None, :])
    reach = float(np.hypot(tool.radius, tool.length / 8)) + 2 * grid.spacing
    near = []
    for c in grid.charts:
        hit = np.zeros(len(P), bool)
        if c.owned.any() and len(P):
            d = cKDTree(c.grid.points[c.owned]).query(probes.reshape(-1, 3), distance_upper_bound=reach)[0]
            hit = (d < np.inf).reshape(len(P), -1).any(axis=1)
        near.append(hit)
    return home, near


def _charted(grid: SurfaceGrid, P, V, dt, speed, tool, model: ContactModel, chunk: int, pass_index, steady,
             R: float | None):
    """:func:`_fields` and :func:`steady_region` on a grid in charts (:func:`_chart_samples`).

    First each chart integrates its home samples on its own grid with its margin (which holds their
    footprints whole): their tool wear and sums count there, and their ``∫ δ dA`` is kept. Then each
    chart integrates the other samples that can reach a node it owns, with that ``∫ δ dA`` (so a
    force or the dwell is scaled by the whole footprint, not the part a chart sees). A node's fields
    are its owner's. The steady region is each chart's from its home samples; the across profile the
    chart's with the largest region; the stripe ratio the lowest."""
    na, nb = grid.shape
    fields_ = tuple(np.zeros((na, nb)) for _ in range(3))
    home, near = _chart_samples(grid, P, V, tool)
    norm = np.full(len(P), np.nan)  # each sample's ∫ δ dA [m³] in its home chart
    sums, truncated, tool_wear, tool_edges = np.zeros(3), 0, None, None
    parts = []
    for first in (True, False):  # every chart's home samples, then (their ∫ δ dA known) the others
        for i, c in enumerate(grid.charts):
            sel = np.flatnonzero(home == i) if first else np.flatnonzero(near[i] & (home != i))
            ia, ib, ca, cb = _anchor_nodes(c.grid, P[sel], V[sel])
            f, tw, tool_edges, s, tr = _fields(c.grid, (P[sel], V[sel], dt[sel], ia, ib, ca, cb, speed[sel]), tool,
                                               model, chunk, np.full(len(sel), first),
                                               (None, (norm, sel)) if first else (norm[sel], None))
            if first:
                tool_wear = tw if tool_wear is None else tool_wear + tw
                sums += s
                truncated += tr
                parts.append((c, sel, ia, ib, f))
            else:
                parts[i] = (*parts[i][:4], tuple(a + b for a, b in zip(parts[i][4], f)))
    steady_ = _charted_region(grid, parts, pass_index, steady, model, tool, R)
    for c, _, _, _, f in parts:
        block = (slice(c.row0, c.row0 + c.owned.shape[0]), slice(0, c.owned.shape[1]))
        for dst, src in zip(fields_, f):
            dst[block] = np.where(c.owned, src, 0.0)
    return fields_, tool_wear, tool_edges, tuple(sums), min(truncated, len(P)), steady_


def _charted_region(grid: SurfaceGrid, parts, pass_index, steady, model: ContactModel, tool, R):
    """The steady region of a grid in charts from each chart's home samples (``parts``: per chart
    ``(chart, home samples, their anchors ia, ib, fields)``; see :func:`_charted`)."""
    na, nb = grid.shape
    region, along, across = np.zeros((na, nb), bool), np.full(na, np.nan), np.full(nb, np.nan)
    stripes, centres, best = [], [], -1.0
    for c, sel, ia, ib, f in parts:
        if not len(sel):
            continue
        own, sub = c.owned, c.grid
        block = (slice(c.row0, c.row0 + own.shape[0]), slice(0, own.shape[1]))
        owned_grid = replace(sub, valid=own, area=np.where(own, sub.area, 0.0))
        anchors = (np.clip(ia, 0, own.shape[0] - 1), np.clip(ib, 0, own.shape[1] - 1))
        rg, ac, sr, al, cn = steady_regions(owned_grid, f[0] * _removal_scale(model, tool), pass_index[sel],
                                            steady[sel], anchors, R)
        region[block] = rg
        along[block[0]] = al
        area = float(sub.area[rg].sum())
        if area > best:
            best, across = area, np.concatenate([ac, np.full(nb - len(ac), np.nan)])
        stripes.append(sr)
        centres.extend(cn)
    stripe = float(np.nanmin(stripes)) if np.isfinite(stripes).any() else float("nan")
    return region, across, stripe, along, tuple(sorted(centres))


def _contact_map(grid: SurfaceGrid, tool, model: ContactModel, pol, fields_, tool_wear, tool_edges,
                 sums: tuple[float, float, float], truncated: int, steady_region, R, margin) -> ContactMap:
    """The :class:`ContactMap` of the integrated fields ``(∫ p s dt, dwell, contact time)`` (na, nb),
    the tool wear ``∫ p dA dt / dz`` and the steady region (:func:`steady_region`'s five results);
    ``sums``: force x contact time [N s], contact time [s], footprint half-length x time [m s]."""
    removal, dwell, ctime = fields_
    fdt, cdt, ext = sums
    r, L = tool.radius, tool.length
    physical = model.physical
    removal = removal * _removal_scale(model, tool)  # depth [m] (relative without a pressure)
    tool_physical = physical and model.g_ratio is not None
    if tool_physical:  # removed volume per unit tool length / G, spread round the circumference
        tool_wear = tool_wear * (model.preston * tool.surface_speed / model.g_ratio / (2 * np.pi * r))
    region, across, stripe, along, centres = steady_region
    foot = ext / cdt if cdt > 0 else 0.0  # mean half-length of the footprint along the axis [m]
    window = _tool_window(tool_edges, tool_wear, R if R is not None else L / 2, foot, margin)
    metrics = _contact_metrics(grid, removal, dwell, region, along, stripe, tool_edges, tool_wear, window, model,
                               physical, tool_physical, (fdt, cdt))
    metrics.update({"truncated_share": truncated / max(len(pol), 1),
                    "region_area_m2": float(grid.area[region].sum()), "footprint_length_mm": 2e3 * foot})
    return ContactMap(grid, removal, region, tool_edges, tool_wear, ctime, across, dwell, along, centres, window,
                      physical, tool_physical, metrics)


def _contact_metrics(grid, removal, dwell, region, along, stripe, tool_edges, tool_wear, window, model,
                     physical: bool, tool_physical: bool, times: tuple[float, float]) -> dict:
    """:attr:`ContactMap.metrics` but ``truncated_share`` and ``region_area_m2``; ``times``: force x
    contact time [N s] and contact time [s]."""
    fdt, cdt = times
    vals = removal[region]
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
        "contact_time_s": cdt,
    }
    if model.pressure_known:
        metrics["normal_force_mean_n"] = fdt / cdt if cdt > 0 else float("nan")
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
    return metrics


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
