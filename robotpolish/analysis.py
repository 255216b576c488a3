"""Analysis: realized tool wear, surface covering and removal from tool poses over time (DESIGN §5).

The paper proves its patterns on the ideal path with ``u`` proportional to time; what the part
gets is the robot's timed motion. Everything here starts from a :class:`ToolMotion` (tool centre
point and tool axis per time sample, world frame), made either from the ideal toolpath
(:meth:`ToolMotion.from_toolpath`) or from forward kinematics of a timed joint trajectory
(:meth:`ToolMotion.from_poses`), so the same figures measure both.

Two models:

- **Kinematic** (the paper's, §3–4): each polishing sample is projected onto its pass
  (:func:`pattern_coordinates`) to recover the pattern coordinates ``(U1, U2)``; the time spent per
  unit of ``U2`` is the tool-wear density (Fig. 7/8), the time per unit of ``U1`` the covering
  density along the carrier (Fig. 10, and its periodic sum over many loops). Between two samples
  the motion is taken as linear at constant speed, so the densities are exact for piecewise-linear
  motion (no aliasing of the sample lattice into the histogram bins).
- **Contact** (beyond the paper): an elastic foundation (Winkler) model of the abrasive cylinder
  on the real surface (:func:`contact_map`). The interference depth of a surface point is measured
  *radially*: ``δ = r - ρ`` where ``ρ`` is its distance to the tool axis line, for points with
  ``|z| <= L/2`` (``z`` the axial coordinate from the TCP), else 0. Pressure ``p = k δ``; Preston's
  law gives the removal depth rate ``K_p p v_s`` with ``v_s`` the spindle surface speed. Integrated
  over time: the removal map on a grid of the surface and the tool-wear profile along the tool axis.

Uniformity figures are coefficients of variation (CV = standard deviation / mean) and max/min of a
density over its *steady-state region*: samples more than one loop time after the start and before
the end of each pass; wear bins with ``|U2| <= R (1 - margin)``; covering bins over a whole number
of feeds ``a`` where every contributing loop is steady; removal nodes inside the passes' steady band.

Units: SI inside (m, s); figures in mm.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .patterns import covering_density, pattern_uv, periodic_covering, wear_density

log = logging.getLogger(__name__)

#: bins per half amplitude ``R`` of the wear (U2) histogram
WEAR_BINS_PER_R = 20
#: bins per feed ``a`` of the covering (U1) histogram
COVER_BINS_PER_FEED = 40
#: default share of ``R`` left out at each end of the tool's stroke for the uniformity figures
MARGIN = 0.1
#: advice thresholds
COVERING_CV_LIMIT = 0.05  # periodic covering CV of U1 mod a
STRIPE_LIMIT = 0.8  # across-carrier removal minimum / mean
PROPORTIONALITY_LIMIT = 0.01  # max |du/dt T - 1|
#: kinematic densities of the ideal toolpath match the analytic ones to this total-variation distance
IDEAL_TOLERANCE = 0.01


# =============================================================================== motion


@dataclass(frozen=True)
class ToolMotion:
    """Tool poses over time, decoupled from the robot.

    Attributes:
        t: (m,) sample time [s], non-decreasing.
        positions: (m, 3) tool centre point, world frame [m].
        axes: (m, 3) unit tool axis (tool frame z), world frame.
        pass_index: (m,) int pass number while polishing, -1 for link moves (ignored).
        dt: (m,) time each sample stands for [s] (its weight in time integrals).
    """

    t: np.ndarray
    positions: np.ndarray
    axes: np.ndarray
    pass_index: np.ndarray
    dt: np.ndarray

    def __post_init__(self):
        m = len(self.t)
        for name, shape in (("positions", (m, 3)), ("axes", (m, 3)), ("pass_index", (m,)), ("dt", (m,))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"ToolMotion.{name} must have shape {shape}, got {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def polishing(self) -> np.ndarray:
        """(m,) bool: samples on a polishing pass."""
        return self.pass_index >= 0

    @property
    def duration(self) -> float:
        """Total time the samples stand for [s]."""
        return float(self.dt.sum())

    @classmethod
    def from_toolpath(cls, toolpath, loop_time: float | None = None, link_time: float = 0.0) -> ToolMotion:
        """The ideal motion: ``u`` proportional to time, ``dt = loop_time / samples_per_loop``.

        Passes follow each other with ``link_time`` [s] between them (no link samples). The first
        and last sample of each pass stand for half a step (trapezoid rule).
        """
        T = toolpath.loop_time if loop_time is None else float(loop_time)
        step = T / toolpath.samples_per_loop
        t, P, V, idx, dt = [], [], [], [], []
        t0 = 0.0
        for p in toolpath.passes:
            tp = t0 + (p.u - p.u[0]) * T
            w = np.full(len(p), step)
            w[[0, -1]] = step / 2
            t.append(tp), P.append(p.positions), V.append(p.axes), dt.append(w)
            idx.append(np.full(len(p), p.index))
            t0 = tp[-1] + link_time
        return cls(np.concatenate(t), np.concatenate(P), np.concatenate(V), np.concatenate(idx), np.concatenate(dt))

    @classmethod
    def from_poses(cls, t, poses, pass_index) -> ToolMotion:
        """From timed tool-frame poses, e.g. forward kinematics of a :class:`~robotpolish.trajectory.Trajectory`.

        Args:
            t: (m,) time [s].
            poses: (m, 4, 4) tool frame in the world frame (origin = TCP, column 2 = tool axis).
            pass_index: (m,) pass number, -1 during link moves.

        Each sample stands for half of the intervals on either side (trapezoid rule).
        """
        t = np.asarray(t, dtype=float)
        poses = np.asarray(poses, dtype=float)
        axes = poses[:, :3, 2]
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        return cls(t, poses[:, :3, 3].copy(), axes, np.asarray(pass_index).astype(int), _trapezoid_weights(t))

    @classmethod
    def from_geometries(cls, geometries, pass_index, u, t) -> ToolMotion:
        """Evaluate the ideal pass geometry at given ``u`` [loops] and times ``t`` [s] (any time law).

        Args:
            geometries: the cell's :class:`~robotpolish.toolpath.PassGeometry` list.
            pass_index: (m,) pass of each sample (-1: link, the pose is then NaN).
            u: (m,) pattern parameter [loops].
            t: (m,) time [s].
        """
        pass_index = np.asarray(pass_index).astype(int)
        u = np.asarray(u, dtype=float)
        P = np.full((len(u), 3), np.nan)
        V = np.full((len(u), 3), np.nan)
        for g in geometries:
            sel = pass_index == g.index
            if sel.any():
                e = g.evaluate(u[sel])
                P[sel], V[sel] = e["positions"], e["axes"]
        t = np.asarray(t, dtype=float)
        return cls(t, P, V, pass_index, _trapezoid_weights(t))


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    if len(t) < 2:
        return np.ones(len(t)) * (1.0 if len(t) else 0.0)
    d = np.diff(t)
    w = np.zeros(len(t))
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


# =============================================================================== pattern coordinates


@dataclass(frozen=True)
class PatternCoordinates:
    """Polishing samples expressed in their pass's pattern frame.

    Attributes:
        sample: (k,) index into the motion of each polishing sample.
        pass_index: (k,) pass of each sample.
        t: (k,) time [s].
        s: (k,) carrier arc length of the sample [m].
        U1: (k,) pattern coordinate along the carrier, ``(s - s0) a / pitch`` [m].
        U2: (k,) pattern coordinate along the tool axis [m].
        normal_offset: (k,) TCP offset along the surface normal from its nominal ``(r - d0) n`` [m]
            (positive: away from the part, less penetration).
        axis_error: (k,) angle between the sample's tool axis and the nominal axis at ``s`` [rad].
    """

    sample: np.ndarray
    pass_index: np.ndarray
    t: np.ndarray
    s: np.ndarray
    U1: np.ndarray
    U2: np.ndarray
    normal_offset: np.ndarray
    axis_error: np.ndarray


def _carrier_table(g, spacing: float = 5e-5):
    """Nominal pattern frame along a pass, tabulated in arc length: s, Q = C + (r - d0) n, v, n, w (world)."""
    from .surfaces import Mesh

    n_s = int(np.ceil(g.carrier.length / spacing)) + 1
    s = np.linspace(0.0, g.carrier.length, n_s)
    p, _, v, nrm = g.carrier.evaluate(s)
    if not isinstance(g.surface, Mesh):
        p, nrm = g.surface.project(p)
    v = v - np.sum(v * nrm, axis=1, keepdims=True) * nrm
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    Rw, tw = g.world[:3, :3], g.world[:3, 3]
    Q = (p + g.offset * nrm) @ Rw.T + tw
    v, nrm = v @ Rw.T, nrm @ Rw.T
    w = np.cross(v, nrm)
    w *= np.sign(np.sum(w * np.gradient(Q, axis=0)))
    return s, Q, v, nrm, w


def _interp_rows(x, xp, fp):
    """Row-wise linear interpolation of (n, d) tables ``fp`` at ``x`` (uniform ``xp``)."""
    h = xp[1] - xp[0]
    f = np.clip((x - xp[0]) / h, 0, len(xp) - 1 - 1e-9)
    i = np.floor(f).astype(int)
    f = (f - i)[:, None]
    return (1 - f) * fp[i] + f * fp[i + 1], i


def pattern_coordinates(motion: ToolMotion, geometries) -> PatternCoordinates:
    """Project every polishing sample onto its pass: carrier position ``s``, ``U1`` and ``U2``.

    ``s`` solves ``(TCP - Q(s)) . w(s) = 0``, with ``Q = C + (r - d0) n`` the nominal centre line and
    ``w = v x n`` the carrier direction in the tangent plane (the sample lies in the plane spanned
    by the tool axis and the normal at ``s``): a KD-tree on the tabulated centre line (0.05 mm)
    gives the start, Newton steps along the tangent refine it. Then ``U2 = (TCP - Q(s)) . v(s)``.
    """
    from scipy.spatial import cKDTree

    geoms = {g.index: g for g in geometries}
    pol = np.flatnonzero(motion.polishing)
    k = len(pol)
    s_out, U1, U2, dn, ax = (np.zeros(k) for _ in range(5))
    for index in np.unique(motion.pass_index[pol]):
        if index not in geoms:
            raise ValueError(f"the motion has samples on pass {index}, the cell has passes "
                             f"{', '.join(str(i) for i in sorted(geoms))}")
        g = geoms[index]
        sel = np.flatnonzero(motion.pass_index[pol] == index)
        P = motion.positions[pol[sel]]
        st, Q, v, nrm, w = _carrier_table(g)
        _, j = cKDTree(Q).query(P)
        s = st[j]
        dQ = np.diff(Q, axis=0) / (st[1] - st[0])
        for _ in range(6):
            q, i = _interp_rows(s, st, Q)
            ww, _ = _interp_rows(s, st, w)
            f = np.sum((P - q) * ww, axis=1)
            s = np.clip(s + f / np.sum(dQ[i] * ww, axis=1), st[0], st[-1])
        q, _ = _interp_rows(s, st, Q)
        vv, _ = _interp_rows(s, st, v)
        nn, _ = _interp_rows(s, st, nrm)
        d = P - q
        s_out[sel], U1[sel] = s, (s - g.s0) * g.a / g.pitch
        U2[sel], dn[sel] = np.sum(d * vv, axis=1), np.sum(d * nn, axis=1)
        vv /= np.linalg.norm(vv, axis=1, keepdims=True)
        ax[sel] = np.arccos(np.clip(np.sum(motion.axes[pol[sel]] * vv, axis=1), -1, 1))
    return PatternCoordinates(pol, motion.pass_index[pol], motion.t[pol], s_out, U1, U2, dn, ax)


# =============================================================================== kinematic densities


def _segment_histogram(x0, x1, weight, edges):
    """Time per bin when each segment moves linearly from ``x0`` to ``x1`` in time ``weight``.

    Exact for piecewise-linear motion at constant speed per segment (vectorised; O(n log n)).
    """
    lo, hi = np.minimum(x0, x1), np.maximum(x0, x1)
    span = hi - lo
    point = span < 1e-15 * np.maximum(1.0, np.abs(hi))
    G = np.zeros(len(edges))
    if point.any():  # segments without extent: point masses
        G += np.cumsum(np.concatenate([[0], np.histogram(lo[point], edges, weights=weight[point])[0]]))
        G += np.sum(weight[point] * (lo[point] < edges[0]))
    r = ~point
    lo, hi, c = lo[r], hi[r], weight[r] / span[r]
    for ends, sign in ((lo, 1.0), (hi, -1.0)):
        order = np.argsort(ends)
        e, cc = ends[order], c[order]
        cs, cse = np.concatenate([[0], np.cumsum(cc)]), np.concatenate([[0], np.cumsum(cc * e)])
        m = np.searchsorted(e, edges, side="right")
        G += sign * (cs[m] * edges - cse[m])
    return np.diff(G)


def _windows(coords: PatternCoordinates, loop_time: float):
    """Per polishing sample: steady (more than a loop time from both ends of its pass), and the
    time since the start of its pass [s]."""
    steady = np.zeros(len(coords.t), bool)
    since = np.zeros(len(coords.t))
    for index in np.unique(coords.pass_index):
        sel = coords.pass_index == index
        t = coords.t[sel]
        since[sel] = t - t[0]
        tol = 1e-9 * max(1.0, abs(t[-1]))
        steady[sel] = (t >= t[0] + loop_time - tol) & (t <= t[-1] - loop_time + tol)
    return steady, since


def _segments(coords: PatternCoordinates, mask: np.ndarray):
    """Index pairs ``(i, i+1)`` of consecutive samples of the same pass, both in ``mask``."""
    i = np.arange(len(coords.t) - 1)
    ok = (coords.pass_index[i] == coords.pass_index[i + 1]) & (coords.sample[i + 1] == coords.sample[i] + 1)
    ok &= mask[i] & mask[i + 1]
    return i[ok], i[ok] + 1


def _cv(x) -> float:
    x = np.asarray(x, float)
    if len(x) == 0 or not np.isfinite(x).all() or x.mean() <= 0:
        return float("nan")
    return float(x.std() / x.mean())


def _ratio(x) -> float:
    x = np.asarray(x, float)
    if len(x) == 0:
        return float("nan")
    return float(x.max() / x.min()) if x.min() > 0 else float("inf")


def _reference_wear(kind, R, a, corner, edges):
    """Bin averages [1/m] of the ideal wear density (closed-form CDF, or dense sampling with rounding)."""
    if corner <= 0:
        c = np.clip(edges / R, -1, 1)
        F = 0.5 + np.arcsin(c) / np.pi if kind == "trochoid" else 0.5 * (c + 1)
        return np.diff(F) / np.diff(edges)
    u = np.linspace(0, 1, 8193)
    _, U2 = pattern_uv(kind, u, R, a, corner)
    h = _segment_histogram(U2[:-1], U2[1:], np.full(len(u) - 1, 1 / (len(u) - 1)), edges)
    return h / np.diff(edges)


def _reference_half_loop(kind, R, a, corner, edges):
    u = np.linspace(0, 0.5, 8193)
    U1, _ = pattern_uv(kind, u, R, a, corner)
    h = _segment_histogram(U1[:-1], U1[1:], np.full(len(u) - 1, 1 / (len(u) - 1)), edges)
    return h / np.diff(edges)


def _reference_periodic(kind, R, a, corner, edges):
    n = 32768
    u = np.linspace(0, 1, n + 1)
    U1, _ = pattern_uv(kind, u, R, a, corner)
    w = np.full(n, 1.0 / n)
    # fold each segment into [0, a): shift both ends by the same multiple of a, then histogram over
    # several periods and fold (segments may straddle a period boundary)
    k = np.floor(U1[:-1] / a)
    x0, x1 = U1[:-1] - k * a, U1[1:] - k * a
    wide = np.concatenate([edges[:-1] + j * a for j in range(-2, 3)] + [[edges[-1] + 2 * a]])
    h = _segment_histogram(x0, x1, w, wide).reshape(5, -1).sum(0)
    return h / np.diff(edges)


@dataclass(frozen=True)
class KinematicDensities:
    """Time-weighted densities of the pattern coordinates over the steady state, beside the ideal ones.

    All densities are normalised to integrate to 1 [1/m]; ``*_ref`` are bin averages of the ideal
    (analytic) density with the same bins.

    Attributes:
        wear_edges: (nw+1,) U2 bin edges [m]. wear / wear_ref: (nw,) density of U2 (tool wear).
        half_edges: U1 bin edges over the first half loop ``[0, 2R + a/2]`` [m]; half / half_ref:
            covering density of ``U1 - a k`` over the first half of every steady loop ``k``.
        periodic_edges: bin edges on ``[0, a)`` [m]; periodic / periodic_ref: density of U1 mod a
            over the steady range (over many loops).
        cover_edges: U1 bin edges of the steady range of pass ``cover_pass`` [m]; cover: (nc,)
            time per unit of U1 along it [s/m] (mean of all passes, each on its own range).
        map_U1_edges, map_U2_edges, map: 2D density of (U1, U2) over the steady loops of
            ``cover_pass`` [1/m^2] (for figures; the curve's density is singular at this scale).
        metrics: ``wear_cv``, ``wear_max_min``, ``wear_error``, ``coverage_cv``,
            ``coverage_max_min``, ``periodic_cv``, ``periodic_ref_cv``, ``periodic_error``,
            ``half_error``, ``max_normal_offset_m``, ``max_axis_error_rad``, ``steady_time_s``;
            ``*_error`` are total-variation distances to the ideal density (0 = same, 1 = disjoint).
    """

    wear_edges: np.ndarray
    wear: np.ndarray
    wear_ref: np.ndarray
    half_edges: np.ndarray
    half: np.ndarray
    half_ref: np.ndarray
    periodic_edges: np.ndarray
    periodic: np.ndarray
    periodic_ref: np.ndarray
    cover_edges: np.ndarray
    cover: np.ndarray
    map_U1_edges: np.ndarray
    map_U2_edges: np.ndarray
    map: np.ndarray
    cover_pass: int
    metrics: dict = field(default_factory=dict)


def _tv(p, q, edges) -> float:
    return float(0.5 * np.sum(np.abs(p - q) * np.diff(edges)))


def _normalise(h, edges):
    tot = h.sum()
    return h / (tot * np.diff(edges)) if tot > 0 else h * np.nan


def steady_range(R: float, a: float, loops: int) -> tuple[float, float]:
    """Steady range of ``U1`` [m] on a pass of ``loops`` loops: a whole number of feeds ``a`` where
    every loop that covers a point is neither the first nor the last loop of the pass.

    Loop ``k`` covers ``U1`` in ``[a k, a (k + 1) + 2R]``, so the range is
    ``[a ceil((2R + 2a) / a), a (loops - 1)]`` (empty when the pass is too short).
    """
    return a * np.ceil((2 * R + 2 * a) / a - 1e-9), a * (loops - 1)


def kinematic_densities(coords: PatternCoordinates, geometries, loop_time: float,
                        margin: float = MARGIN) -> KinematicDensities:
    """Tool-wear and covering densities of the recovered pattern coordinates (steady state).

    Args:
        coords: from :func:`pattern_coordinates`.
        geometries: the cell's pass geometries (pattern kind, ``R``, ``a``, loops, corner rounding).
        loop_time: nominal time per loop [s] (defines the steady window and the loop phase).
        margin: share of ``R`` left out at each end of the stroke for ``wear_cv``.
    """
    g0 = geometries[0]
    kind, R, a, corner = g0.kind, g0.R, g0.a, g0.corner
    loops = {g.index: g.loops for g in geometries}
    steady, since = _windows(coords, loop_time)
    i, j = _segments(coords, steady)
    dtseg = coords.t[j] - coords.t[i]

    # tool wear: U2
    wear_edges = np.arange(-int(1.1 * WEAR_BINS_PER_R), int(1.1 * WEAR_BINS_PER_R) + 1) * (R / WEAR_BINS_PER_R)
    wear = _normalise(_segment_histogram(coords.U2[i], coords.U2[j], dtseg, wear_edges), wear_edges)
    wear_ref = _reference_wear(kind, R, a, corner, wear_edges)
    centres = 0.5 * (wear_edges[1:] + wear_edges[:-1])
    inner = np.abs(centres) <= R * (1 - margin)

    # covering over the first half of every steady loop: U1 - a k, k = loop number from the time
    k_loop = np.floor(since / loop_time + 1e-9)
    phase = since / loop_time - k_loop
    first_half = steady & (phase <= 0.5 + 1e-9)
    hi_, hj_ = _segments(coords, first_half)
    same = k_loop[hi_] == k_loop[hj_]
    hi_, hj_ = hi_[same], hj_[same]
    half_edges = np.linspace(0, 2 * R + a / 2, 41)
    half = _normalise(_segment_histogram(coords.U1[hi_] - a * k_loop[hi_], coords.U1[hj_] - a * k_loop[hj_],
                                         coords.t[hj_] - coords.t[hi_], half_edges), half_edges)
    half_ref = _reference_half_loop(kind, R, a, corner, half_edges)

    # covering along the carrier over the steady range, each pass on its own range
    nb = COVER_BINS_PER_FEED
    per_edges = np.linspace(0, a, nb + 1)
    per_sum = np.zeros(nb)
    cover_bins, cover_pass, cover_edges, cover_curve = [], None, None, None
    for index in np.unique(coords.pass_index):
        x_lo, x_hi = steady_range(R, a, loops[int(index)])
        if x_hi - x_lo < a - 1e-12:
            continue
        m = coords.pass_index[i] == index
        edges = x_lo + np.arange(round((x_hi - x_lo) / a) * nb + 1) * (a / nb)
        h = _segment_histogram(coords.U1[i][m], coords.U1[j][m], dtseg[m], edges) / np.diff(edges)
        cover_bins.append(h)
        per_sum += h.reshape(-1, nb).sum(0)
        if cover_pass is None:
            cover_pass, cover_edges, cover_curve = int(index), edges, h
    if cover_bins:
        allbins = np.concatenate(cover_bins)
        coverage_cv, coverage_mm = _cv(allbins), _ratio(allbins)
        n_min = min(len(b) for b in cover_bins)
        cover_curve = np.mean([b[:n_min] for b in cover_bins], axis=0)
        cover_edges = cover_edges[:n_min + 1]
    else:
        log.warning("passes too short for a steady covering range (need more than %d loops)",
                    int(np.ceil((2 * R + 3 * a) / a)))
        coverage_cv = coverage_mm = float("nan")
        cover_edges, cover_curve, cover_pass = np.array([0.0, a]), np.array([np.nan]), int(coords.pass_index[0])
    periodic = _normalise(per_sum, per_edges)
    periodic_ref = _reference_periodic(kind, R, a, corner, per_edges)

    # 2D (U1, U2) density of the steady loops of one pass, for figures (segments subdivided)
    m = coords.pass_index[i] == cover_pass
    f = np.linspace(0, 1, 8, endpoint=False)
    X = (coords.U1[i][m, None] * (1 - f) + coords.U1[j][m, None] * f).ravel()
    Y = (coords.U2[i][m, None] * (1 - f) + coords.U2[j][m, None] * f).ravel()
    W = np.repeat(dtseg[m] / len(f), len(f))
    map_U1 = np.arange(np.floor(X.min() / a) * a if len(X) else 0, (np.ceil(X.max() / a) * a if len(X) else a)
                       + 1e-12, a / 8)
    map_U2 = np.linspace(-1.1 * R, 1.1 * R, 45)
    if len(map_U1) < 2:
        map_U1 = np.array([0.0, a])
    H, _, _ = np.histogram2d(X, Y, bins=(map_U1, map_U2), weights=W)
    H = H / (H.sum() * (map_U1[1] - map_U1[0]) * (map_U2[1] - map_U2[0])) if H.sum() > 0 else H

    metrics = {
        "wear_cv": _cv(wear[inner]), "wear_max_min": _ratio(wear[inner]), "wear_error": _tv(wear, wear_ref, wear_edges),
        "wear_ref_cv": _cv(wear_ref[inner]),
        "coverage_cv": coverage_cv, "coverage_max_min": coverage_mm,
        "periodic_cv": _cv(periodic), "periodic_ref_cv": _cv(periodic_ref),
        "periodic_error": _tv(periodic, periodic_ref, per_edges),
        "half_error": _tv(half, half_ref, half_edges),
        "max_normal_offset_m": float(np.max(np.abs(coords.normal_offset))) if len(coords.t) else float("nan"),
        "max_axis_error_rad": float(np.max(coords.axis_error)) if len(coords.t) else float("nan"),
        "steady_time_s": float(dtseg.sum()),
    }
    return KinematicDensities(wear_edges, wear, wear_ref, half_edges, half, half_ref, per_edges, periodic,
                              periodic_ref, cover_edges, cover_curve, map_U1, map_U2, H, cover_pass, metrics)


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

    @property
    def shape(self) -> tuple[int, int]:
        return self.area.shape


def surface_grid(cell, spacing: float | None = None, bounds=None, surface=None) -> SurfaceGrid:
    """The polished surface of ``cell`` as a :class:`SurfaceGrid`.

    Args:
        spacing: grid step [m]; default ``min(1 mm, sqrt(2 r d0) / 3)`` (three nodes per nominal
            contact half-width on a flat part).
        bounds: optional ``(a_min, a_max, b_min, b_max)`` [m] to grid only part of the surface.
        surface: the surface object (default: made from the cell).
    """
    from .surfaces import Cylinder, Mesh, Plane, Sphere, make_surface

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
    return SurfaceGrid(a, b, P @ Rw.T + tw, N @ Rw.T, area, valid, ta @ Rw.T, tb @ Rw.T, h, T)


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
        stiffness: foundation stiffness ``k`` [Pa/m], ``p = k δ``; default ``1 / d0`` so that the
            pressure is relative (1 at the nominal penetration).
        preston: Preston coefficient ``K_p`` [1/Pa]; removal depth rate ``K_p p v_s`` [m/s]. With the
            defaults the removal map is the sliding distance at nominal pressure [m].
        depth_cap: the footprint stencil covers interference up to ``depth_cap * d0`` on flat parts.
    """

    stiffness: float | None = None
    preston: float = 1.0
    depth_cap: float = 3.0


def interference(points, tcp, axis, radius: float, length: float):
    """Radial interference of surface points with the tool cylinder (broadcasting).

    Args:
        points: (..., 3) surface points [m]; tcp: (..., 3) tool centre point [m]; axis: (..., 3) unit.
    Returns:
        ``(δ, z)``: depth inside the cylinder ``max(0, r - ρ)`` for ``|z| <= L/2`` else 0 [m], and the
        axial coordinate ``z = (P - TCP) . V`` [m].
    """
    d = points - tcp
    z = np.sum(d * axis, axis=-1)
    rho2 = np.maximum(np.sum(d * d, axis=-1) - z * z, 0.0)
    delta = np.where((np.abs(z) <= length / 2) & (rho2 < radius * radius), radius - np.sqrt(rho2), 0.0)
    return np.nan_to_num(delta), z


@dataclass(frozen=True)
class ContactMap:
    """Time-integrated contact results on a :class:`SurfaceGrid`.

    Attributes:
        grid: the surface grid.
        removal: (na, nb) removal depth [m] (relative with the default :class:`ContactModel`).
        region: (na, nb) bool, the steady polished region used for the figures.
        tool_edges: (nz+1,) bin edges along the tool axis from the TCP [m].
        tool_wear: (nz,) pressure x area x time per unit tool length (``∫ p dA dt / dz``) [N s/m].
        contact_time: (na, nb) time each node was in contact [s].
        metrics: ``removal_cv``, ``removal_max_min``, ``stripe_ratio`` (deepest dip of the
            along-averaged across-carrier removal over its flanks, :func:`_stripe_ratio`), ``removal_volume_m3``, ``tool_wear_cv`` (over
            ``|z| <= R (1 - margin)``), ``mean_contact_width_m``, ``truncated_share``.
    """

    grid: SurfaceGrid
    removal: np.ndarray
    region: np.ndarray
    tool_edges: np.ndarray
    tool_wear: np.ndarray
    contact_time: np.ndarray
    across_profile: np.ndarray
    metrics: dict = field(default_factory=dict)


def _steady_region(grid, removal, pass_index, steady, anchors):
    """The steady polished region and the across-carrier removal profile.

    Along the carrier: the range of the steady contact centres of each pass (``steady`` marks the
    samples in :func:`steady_range`, whose removal has the contributions of all loops). Across:
    between the outermost pass centres (their mean contact centres), so that the outer edges of the
    polished band are left out; a single pass: where its across profile is at least half its maximum.
    Returns ``(region (na, nb) bool, across (nb,) profile [m], stripe ratio)``; the stripe ratio is
    the deepest dip of the profile between the outermost pass centres over its flanks.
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
    if not boxes:
        return region, across, float("nan")
    alo, ahi = max(bx[0] for bx in boxes), min(bx[1] for bx in boxes)
    rows = (grid.a >= alo) & (grid.a <= ahi)
    if not rows.any():
        return region, across, float("nan")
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
    return region, across, _stripe_ratio(p)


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


def _affine_grid(grid: SurfaceGrid):
    """``(origin, step_a, step_b)`` [m] (world) when every valid node is ``origin + i step_a + j step_b``
    (node ``(i, j)``; a plane), else None: then a stencil's node offsets do not depend on where it is."""
    v = grid.valid
    if not v.any():
        return None
    h = grid.spacing
    ta, tb = grid.ta[v], grid.tb[v]
    if np.ptp(ta, axis=0).max() > 1e-12 or np.ptp(tb, axis=0).max() > 1e-12:
        return None
    sa, sb = ta[0] * h, tb[0] * h
    I, J = np.nonzero(v)
    Pv = grid.points[v]
    p0 = Pv[0] - I[0] * sa - J[0] * sb
    err = np.abs(p0 + I[:, None] * sa + J[:, None] * sb - Pv).max()
    if not err <= 1e-12 * max(1.0, float(np.abs(Pv).max())):
        return None
    return p0, sa, sb


def _accumulate(acc, ii, zh, rho2h, dth, r, half, h, rate, k, areap, tool_edges):
    """Add the contributions of stencil hits (flat padded node ``ii``, axial ``z``, ``ρ²``, weight
    ``dt``) to ``(removal, contact time, tool wear)``."""
    removal, ctime, tool_wear = acc
    if not len(ii):
        return
    # radial interference; the tool's end faces cut the contact line: a node is shared by a
    # linear ramp over one grid step there (not counted whole or not at all)
    delta = r - np.sqrt(np.maximum(rho2h, 0.0))
    az = np.abs(zh)
    end = np.flatnonzero(az > half - 0.5 * h)  # the ramp is 1 elsewhere
    if len(end):
        delta[end] *= np.clip((half - az[end]) / h + 0.5, 0.0, 1.0)
    w = delta * dth
    lo = int(ii.min())
    jj = ii - lo
    n = int(jj.max()) + 1
    removal[lo:lo + n] += np.bincount(jj, weights=w, minlength=n) * rate
    ctime[lo:lo + n] += np.bincount(jj, weights=dth * (delta > 0), minlength=n)
    nz = len(tool_wear)
    # the tool-wear bin of each hit (uniform bins; hits beyond the end edges go to the end bins)
    e0, bw = tool_edges[0], (tool_edges[-1] - tool_edges[0]) / nz
    zb = np.clip(np.floor((zh - e0) * (1.0 / bw)), 0, nz - 1).astype(np.intp)
    if np.isscalar(areap):  # the same area at every node (a plane)
        tool_wear += np.bincount(zb, weights=w, minlength=nz) * (k * areap)
    else:
        tool_wear += np.bincount(zb, weights=w * areap[ii], minlength=nz) * k


def _stencil_affine(affine, use_b, grp, slope, m_off, K, P, V, dt, ia, ib, pad, nbp, step_maj, step_min, validp,
                    r, half, h, rate, k, areap, tool_edges, acc, chunk) -> int:
    """The stencil loop of :func:`contact_map` on an affine grid (a plane): the same nodes, hits and
    weights as the general loop, but each node's offset from the TCP is ``c + m t_maj + j t_min``, so
    ``z`` and ``ρ²`` are quadratics in the across index with per-row coefficients (no gathers of
    node coordinates). Returns the number of samples whose footprint reaches the stencil's edge."""
    p0, sa, sb = affine
    t_maj, t_min = (sb, sa) if use_b else (sa, sb)
    M2, K2 = len(m_off), 2 * K + 1
    kf = np.arange(K2, dtype=float)
    tt = float(t_min @ t_min)
    lim = half + h / 2
    truncated = 0
    for c0 in range(0, len(grp), chunk):
        g = grp[c0:c0 + chunk]
        Vg = V[g]
        c = p0 + ia[g, None] * sa + ib[g, None] * sb - P[g]  # anchor node - TCP (n, 3)
        shift = np.rint(slope[c0:c0 + chunk, None] * m_off[None, :]).astype(np.int64)
        j0 = shift - K  # across index of the first node of each stencil row (n, 2M+1)
        row = c[:, None, :] + m_off[None, :, None] * t_maj + j0[:, :, None] * t_min  # (n, 2M+1, 3)
        beta = Vg @ t_min  # dz per across step (n,)
        Z0 = np.einsum("nmk,nk->nm", row, Vg)
        Q0 = np.einsum("nmk,nmk->nm", row, row) - Z0 * Z0
        Q1 = 2.0 * (row @ t_min) - 2.0 * Z0 * beta[:, None]
        Q2 = tt - beta * beta  # > 0: the across direction is the one farther from the axis
        # across indices that can hit in this chunk: the roots of rho2(k) = r^2 per row, widened by
        # one node (the hits are then tested exactly as below; the columns left out have none)
        qc = Q0 - r * r
        disc = Q1 * Q1 - 4.0 * Q2[:, None] * qc
        near = disc > -1e-9 * (Q1 * Q1 + 4.0 * Q2[:, None] * r * r)
        if not near.any():
            continue
        sq = np.sqrt(np.maximum(disc[near], 0.0))
        q2n = 2.0 * np.broadcast_to(Q2[:, None], disc.shape)[near]
        k_lo = max(0, int(np.floor(np.min((-Q1[near] - sq) / q2n))) - 1)
        k_hi = min(K2 - 1, int(np.ceil(np.max((-Q1[near] + sq) / q2n))) + 1)
        if k_hi < k_lo:
            continue
        kc = kf[k_lo:k_hi + 1]
        KC = len(kc)
        # the (n, 2M+1, KC) box in single precision (~2x faster; rho^2 to ~1e-11 m^2, i.e. the
        # interference to ~1e-9 m, against d0 >= 1e-5 m)
        k32 = kc.astype(np.float32)
        z = Z0.astype(np.float32)[:, :, None] + beta.astype(np.float32)[:, None, None] * k32
        rho2 = Q0.astype(np.float32)[:, :, None] + k32 * (Q1.astype(np.float32)[:, :, None]
                                                          + k32 * Q2.astype(np.float32)[:, None, None])
        hit = (rho2 < np.float32(r * r)) & (np.abs(z) < np.float32(lim))
        f = np.flatnonzero(hit)
        rows = f // KC
        rowbase = ((ia[g] + pad) * nbp + (ib[g] + pad))[:, None] + m_off * step_maj + (j0 + k_lo) * step_min
        ii = rowbase.ravel()[rows] + (f - rows * KC) * step_min
        ok = validp[ii]
        if not ok.all():  # nodes off the surface do not touch
            hit.ravel()[f[~ok]] = False
            f, rows, ii = f[ok], rows[ok], ii[ok]
        edge = hit[:, [0, -1], :].any(axis=(1, 2))
        if k_lo == 0:
            edge |= hit[:, :, 0].any(axis=1)
        if k_hi == K2 - 1:
            edge |= hit[:, :, -1].any(axis=1)
        truncated += int(np.count_nonzero(edge))
        _accumulate(acc, ii, z.ravel()[f], rho2.ravel()[f], dt[g][rows // M2], r, half, h, rate, k, areap, tool_edges)
    return truncated


def contact_map(motion: ToolMotion, grid: SurfaceGrid, tool, model: ContactModel = ContactModel(),
                steady: np.ndarray | None = None, R: float | None = None, margin: float = MARGIN,
                chunk: int = 4096) -> ContactMap:
    """Integrate the elastic-foundation contact over the polishing samples of ``motion``.

    For each sample the nearest grid node to the TCP (the contact centre) anchors a stencil of
    nodes: along the tool axis up to ``L/2``, across it up to the contact half-width at
    ``depth_cap * d0`` (sheared with the axis direction, so no node is counted twice). Vectorised
    over samples in chunks of ``chunk``.

    Args:
        tool: :class:`~robotpolish.cell.ToolSpec` (radius, length, penetration, surface speed).
        steady: optional (m,) bool, samples whose contact centres define the steady region along
            the carrier (default: all polishing samples; :func:`analyse` uses :func:`steady_range`).
        R: pattern half amplitude [m], for the steady region across the passes and ``tool_wear_cv``.
    """
    from scipy.spatial import cKDTree

    r, L, d0 = tool.radius, tool.length, tool.penetration
    k = model.stiffness if model.stiffness is not None else 1.0 / max(d0, 1e-12)
    rate = model.preston * k * tool.surface_speed  # removal depth rate per metre of interference [1/s]
    h = grid.spacing
    na, nb = grid.shape
    flat_valid = np.flatnonzero(grid.valid.ravel())
    Pflat = grid.points.reshape(-1, 3)
    tree = cKDTree(Pflat[flat_valid])
    pol = np.flatnonzero(motion.polishing)
    P, V, dt = motion.positions[pol], motion.axes[pol], motion.dt[pol]
    _, nearest = tree.query(P)
    node = flat_valid[nearest]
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
    # padded grid, coordinates per component; off-surface nodes far away (no interference)
    pad = max((g[2] for g in groups), default=0) + K + 2
    nap, nbp = na + 2 * pad, nb + 2 * pad
    comp = []
    for c in range(3):
        x = np.full((nap, nbp), 1e6)
        x[pad:pad + na, pad:pad + nb] = np.where(grid.valid, grid.points[..., c], 1e6)
        comp.append(x.ravel())
    X, Y, Z = comp
    areap = np.zeros((nap, nbp))
    areap[pad:pad + na, pad:pad + nb] = grid.area
    areap = areap.ravel()
    area_v = grid.area[grid.valid]
    if len(area_v) and np.ptp(area_v) <= 1e-12 * area_v.max():
        areap = float(area_v[0])  # hits are on valid nodes only: one area for all
    ia, ib = np.clip(ia, 0, na - 1), np.clip(ib, 0, nb - 1)
    removal = np.zeros(nap * nbp)
    ctime = np.zeros(nap * nbp)
    half = L / 2
    affine = _affine_grid(grid)
    validp = np.zeros((nap, nbp), bool)
    validp[pad:pad + na, pad:pad + nb] = grid.valid
    validp = validp.ravel()
    acc = (removal, ctime, tool_wear)
    for use_b, grp, M in groups:
        cmaj = (cb if use_b else ca)[grp]
        slope = (ca if use_b else cb)[grp] / np.where(cmaj == 0, 1.0, cmaj)
        m_off = np.arange(-M, M + 1)
        k_off = np.arange(-K, K + 1)
        step_maj, step_min = (1, nbp) if use_b else (nbp, 1)
        if affine is not None:
            truncated += _stencil_affine(affine, use_b, grp, slope, m_off, K, P, V, dt, ia, ib, pad, nbp,
                                         step_maj, step_min, validp, r, half, h, rate, k, areap, tool_edges, acc,
                                         max(64, chunk // 8))
            continue
        for c0 in range(0, len(grp), chunk):
            g = grp[c0:c0 + chunk]
            base = (ia[g] + pad) * nbp + (ib[g] + pad)
            shift = np.rint(slope[c0:c0 + chunk, None] * m_off[None, :]).astype(np.int64)  # (n, 2M+1)
            idx = (base[:, None, None] + (m_off * step_maj)[None, :, None] + (shift * step_min)[:, :, None]
                   + (k_off * step_min)[None, None, :])  # (n, 2M+1, 2K+1) flat padded node index
            Pg, Vg = P[g], V[g]
            dx = X[idx] - Pg[:, 0, None, None]
            dy = Y[idx] - Pg[:, 1, None, None]
            dz = Z[idx] - Pg[:, 2, None, None]
            z = dx * Vg[:, 0, None, None] + dy * Vg[:, 1, None, None] + dz * Vg[:, 2, None, None]
            rho2 = dx * dx + dy * dy + dz * dz - z * z
            hit = (rho2 < r * r) & (np.abs(z) < half + h / 2)
            edge = hit[:, :, [0, -1]].any(axis=(1, 2)) | hit[:, [0, -1], :].any(axis=(1, 2))
            truncated += int(np.count_nonzero(edge))
            ii = idx[hit]
            dth = np.broadcast_to(dt[g][:, None, None], hit.shape)[hit]
            _accumulate(acc, ii, z[hit], rho2[hit], dth, r, half, h, rate, k, areap, tool_edges)
    removal = removal.reshape(nap, nbp)[pad:pad + na, pad:pad + nb].ravel()
    ctime = ctime.reshape(nap, nbp)[pad:pad + na, pad:pad + nb].ravel()
    if truncated:
        log.warning("contact footprint truncated in %d of %d samples (interference deeper than %.1f d0 "
                    "or a concave surface); raise ContactModel.depth_cap", truncated, len(pol), model.depth_cap)
    removal = removal.reshape(na, nb)
    ctime = ctime.reshape(na, nb)
    tool_wear = tool_wear / np.diff(tool_edges)

    st = np.ones(len(pol), bool) if steady is None else np.asarray(steady)[pol]
    anchors = (np.clip(ia, 0, na - 1), np.clip(ib, 0, nb - 1))
    region, across, stripe = _steady_region(grid, removal, motion.pass_index[pol], st, anchors)
    vals = removal[region]
    zc = 0.5 * (tool_edges[1:] + tool_edges[:-1])
    zin = np.abs(zc) <= (R * (1 - margin) if R is not None else L / 2)
    metrics = {
        "removal_cv": _cv(vals), "removal_max_min": _ratio(vals), "stripe_ratio": stripe,
        "removal_mean_m": float(vals.mean()) if len(vals) else float("nan"),
        "removal_volume_m3": float(np.sum(removal * grid.area)),
        "tool_wear_cv": _cv(tool_wear[zin]), "tool_wear_max_min": _ratio(tool_wear[zin]),
        "truncated_share": truncated / max(len(pol), 1),
        "region_area_m2": float(grid.area[region].sum()),
    }
    return ContactMap(grid, removal, region, tool_edges, tool_wear, ctime, across, metrics)


# =============================================================================== whole analysis


@dataclass(frozen=True)
class Analysis:
    """Kinematic and contact analysis of one motion on one cell.

    Attributes:
        pattern: pattern kind; R, a, pitch [m]; loop_time [s].
        coords: recovered pattern coordinates.
        kinematic: densities and their figures.
        contact: contact-model results (None when skipped).
        metrics: union of the kinematic and contact metrics.
        label: free text for tables and figures (e.g. ``ideal`` or ``timed``).
    """

    pattern: str
    R: float
    a: float
    pitch: float
    loop_time: float
    coords: PatternCoordinates
    kinematic: KinematicDensities
    contact: ContactMap | None
    metrics: dict
    label: str = ""


def analyse(motion: ToolMotion, cell, geometries=None, contact: bool = True, grid: SurfaceGrid | None = None,
            model: ContactModel = ContactModel(), margin: float = MARGIN, label: str = "") -> Analysis:
    """Kinematic densities and (optionally) the contact model of ``motion`` on ``cell``.

    Args:
        geometries: the cell's pass geometries (default: :func:`~robotpolish.toolpath.pass_geometries`;
            pass the ones the motion was made from if the corner rounding differs).
        grid: contact grid (default: :func:`surface_grid` of the cell).
    """
    import time

    from .toolpath import pass_geometries

    t0 = time.perf_counter()
    geoms = pass_geometries(cell) if geometries is None else geometries
    T = cell.process.loop_time
    coords = pattern_coordinates(motion, geoms)
    kin = kinematic_densities(coords, geoms, T, margin)
    metrics = dict(kin.metrics)
    cm = None
    if contact:
        loops = {g.index: g.loops for g in geoms}
        lo_hi = np.zeros((len(coords.pass_index), 2))
        for i in np.unique(coords.pass_index):  # one steady range per pass
            lo_hi[coords.pass_index == i] = steady_range(cell.pattern.R, cell.pattern.a, loops[int(i)])
        steady = np.zeros(len(motion), bool)
        steady[coords.sample] = (coords.U1 >= lo_hi[:, 0]) & (coords.U1 <= lo_hi[:, 1])
        if grid is None:
            grid = surface_grid(cell)
        cm = contact_map(motion, grid, cell.tool, model, steady=steady, R=cell.pattern.R, margin=margin)
        metrics.update(cm.metrics)
    metrics["analysis_time_s"] = time.perf_counter() - t0
    log.info("analysed %d samples in %.2f s", len(motion), metrics["analysis_time_s"])
    g = geoms[0]
    return Analysis(g.kind, g.R, g.a, g.pitch, T, coords, kin, cm, metrics, label)


# =============================================================================== comparison and advice

#: columns of :func:`compare_table`: (key, header, format, scale)
COMPARE_COLUMNS = (
    ("cycle_time_s", "cycle [s]", "{:.1f}", 1.0),
    ("time_proportionality_error", "u∝t err [%]", "{:.2f}", 100.0),
    ("wear_cv", "wear CV", "{:.3f}", 1.0),
    ("coverage_cv", "cover CV", "{:.3f}", 1.0),
    ("removal_cv", "removal CV", "{:.3f}", 1.0),
    ("min_loop_time_s", "min loop [s]", "{:.3f}", 1.0),
)


def compare_table(rows) -> str:
    """A fixed-width text table, one row per variant (e.g. pattern x ideal/timed).

    Args:
        rows: iterable of mappings with a ``name`` (or ``pattern``) and any of the keys
            ``cycle_time_s``, ``time_proportionality_error`` (a fraction; shown in %), ``wear_cv``,
            ``coverage_cv``, ``removal_cv``, ``min_loop_time_s`` (the minimum feasible loop time).
            Missing or non-finite values print as ``-``.
    """
    rows = list(rows)
    head = ["variant"] + [c[1] for c in COMPARE_COLUMNS]
    body = []
    for r in rows:
        name = str(r.get("name", r.get("pattern", "?")))
        cells = [name]
        for key, _, fmt, scale in COMPARE_COLUMNS:
            v = r.get(key)
            ok = isinstance(v, (int, float, np.floating)) and np.isfinite(v)
            cells.append(fmt.format(float(v) * scale) if ok else "-")
        body.append(cells)
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    line = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))
    out = [line(head), "  ".join("-" * w for w in widths)] + [line(b) for b in body]
    return "\n".join(out)


def analysis_row(analysis: Analysis, name: str | None = None, timing: dict | None = None) -> dict:
    """A :func:`compare_table` row from an analysis and optional timing metrics
    (``cycle_time_s``, ``time_proportionality_error``, ``min_loop_time_s``)."""
    row = {"name": name or (f"{analysis.pattern} {analysis.label}".strip())}
    row.update({k: analysis.metrics.get(k) for k in ("wear_cv", "coverage_cv", "removal_cv")})
    row.update(timing or {})
    return row


def advice(analysis: Analysis, cell, timing: dict | None = None) -> list[str]:
    """One-line findings where the figures show a problem, each with its number.

    Args:
        timing: optional timing metrics: ``time_proportionality_error`` (max ``|du/dt T - 1|``),
            ``time_share_off_rate`` (share of polishing time off the rate), ``min_loop_time_s``.
    """
    m = analysis.metrics
    out = []
    _pat, R, a, _pitch = cell.pattern, analysis.R, analysis.a, analysis.pitch
    ref_cv = m.get("periodic_ref_cv", float("nan"))
    if np.isfinite(ref_cv) and ref_cv > COVERING_CV_LIMIT:
        out.append(f"covering along the carrier is not uniform for {analysis.pattern} with R = {R * 1e3:g} mm, "
                   f"a = {a * 1e3:g} mm: periodic covering CV of U1 mod a is {ref_cv:.3f} "
                   f"(limit {COVERING_CV_LIMIT}); {_feed_hint(analysis.pattern, R, a)}")
    if np.isfinite(m.get("wear_cv", np.nan)) and m["wear_cv"] > 0.1:
        if analysis.pattern == "trochoid":
            why = "the Spade or Triangular pattern wears the tool evenly"
        else:
            why = ("the corner rounding slows the stroke at its ends; a longer loop time needs less rounding "
                   "(pattern.corner_radius)")
        out.append(f"tool wear is not uniform along the tool axis: wear CV {m['wear_cv']:.3f} over "
                   f"|U2| <= {R * (1 - MARGIN) * 1e3:.1f} mm (max/min {m['wear_max_min']:.2f}); {why}")
    err = m.get("wear_error", 0.0)
    if np.isfinite(err) and err > 2 * IDEAL_TOLERANCE:
        out.append(f"the realized motion departs from the ideal pattern: wear density {err:.3f} and covering "
                   f"{m.get('periodic_error', float('nan')):.3f} (total-variation distance) from the analytic ones")
    stripe = m.get("stripe_ratio", float("nan"))
    if np.isfinite(stripe) and stripe < STRIPE_LIMIT:
        so = cell.carrier.step_over
        what = f"step-over {so * 1e3:g} mm" if so else "the pass spacing"
        out.append(f"{what} leaves stripes: between passes the removal dips to {stripe:.2f} of its flanks "
                   f"(limit {STRIPE_LIMIT}); reduce the step-over")
    if m.get("truncated_share", 0) > 0:
        out.append(f"contact deeper than modelled in {m['truncated_share'] * 100:.1f} % of the samples; "
                   "the removal map underestimates there (raise ContactModel.depth_cap)")
    if timing:
        e = timing.get("time_proportionality_error")
        if e is not None and np.isfinite(e) and e > PROPORTIONALITY_LIMIT:
            share = timing.get("time_share_off_rate")
            tmin = timing.get("min_loop_time_s", timing.get("min_feasible_loop_time_s"))
            s = (f"loop time {cell.process.loop_time:g} s breaks u ∝ t: max |du/dt·T - 1| = {e * 100:.1f} %")
            if share is not None and np.isfinite(share):
                s += f" over {share * 100:.1f} % of the polishing time"
            if tmin is not None and np.isfinite(tmin):
                s += f"; the robot holds the rate from a loop time of {tmin:.3f} s"
            out.append(s)
    return out


def _feed_hint(kind: str, R: float, a: float) -> str:
    """Suggest a feed ``a`` near the current one with a more uniform periodic covering."""
    cands = a * np.linspace(0.5, 1.5, 41)
    v = np.linspace(0, 1, 200, endpoint=False)
    cvs = np.array([_cv(periodic_covering(kind, v * c, R, c, n=4000)) for c in cands])
    best = int(np.argmin(cvs))
    if cvs[best] < 0.8 * _cv(periodic_covering(kind, v * a, R, a, n=4000)):
        return f"a = {cands[best] * 1e3:.2f} mm gives CV {cvs[best]:.3f}"
    return "no feed within ±50 % does much better"


# =============================================================================== figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def analysis_figures(analysis: Analysis, out_dir) -> list[tuple[str, Path]]:
    """Write the analysis figures as PNG files into ``out_dir``; returns ``[(title, path)]``.

    Figures: the pattern in its plane (two steady loops, recovered vs ideal), the wear density
    along the tool axis, the covering densities (first half loop and periodic), the (U1, U2) density,
    and, with the contact model, the removal map and the tool wear profile.
    """
    from .report import PNG_OPTIONS, fixed_layout

    plt = _plt()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    kin, co = analysis.kinematic, analysis.coords
    name = f"{analysis.pattern}{'-' + analysis.label if analysis.label else ''}"
    R, a, T = analysis.R, analysis.a, analysis.loop_time
    mm = 1e3
    figs = []

    def save(fig, key, title, **margins):
        path = out_dir / f"{name}-{key}.png"
        fixed_layout(fig, **{"left": 0.7, "right": 0.2, "top": 0.4, "bottom": 0.55, **margins})
        fig.savefig(path, dpi=110, pil_kwargs=PNG_OPTIONS)
        plt.close(fig)
        figs.append((title, path))

    # pattern in its plane: loops 1 and 2 of the first pass
    p0 = int(co.pass_index[0]) if len(co.t) else 0
    sel = co.pass_index == p0
    ts = co.t[sel] - co.t[sel][0]
    w = (ts >= T - 1e-9) & (ts <= 3 * T + 1e-9)
    g_u = np.linspace(1, 3, 801)
    U1i, U2i = pattern_uv(analysis.pattern, g_u, R, a)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(U1i * mm, U2i * mm, "-", color="0.7", lw=3, label="ideal pattern")
    ax.plot(co.U1[sel][w] * mm, co.U2[sel][w] * mm, ".-", ms=3, lw=0.8, label="measured")
    ax.set(xlabel="U1 along the carrier, pattern plane [mm]", ylabel="U2 along the tool axis [mm]",
           title=f"{name}: pattern in its plane (loops 2–3 of pass {p0})")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    save(fig, "pattern", "pattern in its plane")

    # wear density
    e = kin.wear_edges
    v = np.linspace(-R * 0.999, R * 0.999, 600)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.stairs(kin.wear / mm, e * mm, fill=True, alpha=0.5, label="measured (time-weighted U2)")
    ax.stairs(kin.wear_ref / mm, e * mm, color="k", lw=1, label="analytic, bin average")
    ax.plot(v * mm, wear_density(analysis.pattern, v, R) / mm, "k--", lw=0.8, label="analytic density")
    ax.set_ylim(0, 2.5 * np.nanmax(kin.wear_ref[np.abs(0.5 * (e[1:] + e[:-1])) < 0.9 * R]) / mm)
    ax.set(xlabel="position along the tool axis U2 [mm]", ylabel="density [1/mm]",
           title=f"{name}: tool wear density, CV {analysis.metrics['wear_cv']:.3f}, "
                 f"TV distance {analysis.metrics['wear_error']:.3f}")
    ax.legend(fontsize=8)
    save(fig, "wear", "tool wear density")

    # covering densities
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    he = kin.half_edges
    axs[0].stairs(kin.half / mm, he * mm, fill=True, alpha=0.5, label="measured")
    axs[0].stairs(kin.half_ref / mm, he * mm, color="k", label="analytic, bin average")
    vv = np.linspace(he[0], he[-1], 400)[1:-1]
    if analysis.pattern in ("trochoid", "spade", "triangular"):
        axs[0].plot(vv * mm, covering_density(analysis.pattern, vv, R, a) / mm, "k--", lw=0.8, label="eq. 13/14")
    axs[0].set(xlabel="U1 - a k over the first half loop [mm]", ylabel="density [1/mm]",
               title="covering, first half of each loop")
    pe = kin.periodic_edges
    axs[1].stairs(kin.periodic / mm, pe * mm, fill=True, alpha=0.5, label="measured")
    axs[1].stairs(kin.periodic_ref / mm, pe * mm, color="k", label="analytic (periodic sum)")
    axs[1].set_ylim(0, None)
    axs[1].set(xlabel="U1 mod a [mm]", ylabel="density [1/mm]",
               title=f"covering over many loops, CV {analysis.metrics['periodic_cv']:.3f}")
    for x in axs:
        x.legend(fontsize=8)
    fig.suptitle(name)
    save(fig, "covering", "covering density", top=0.6, wspace=0.8)

    # (U1, U2) density
    fig, ax = plt.subplots(figsize=(9, 3.5))
    im = ax.pcolormesh(kin.map_U1_edges * mm, kin.map_U2_edges * mm, kin.map.T / mm ** 2, shading="flat")
    fig.colorbar(im, ax=ax, label="density [1/mm²]")
    ax.set(xlabel="U1 [mm]", ylabel="U2 [mm]",
           title=f"{name}: time density in the pattern plane, pass {kin.cover_pass}, steady loops")
    save(fig, "covering2d", "covering in the pattern plane", right=0.1)

    cm = analysis.contact
    if cm is not None:
        G = cm.grid
        fig, ax = plt.subplots(figsize=(8, 5))
        rem = np.where(G.valid, cm.removal, np.nan)
        im = ax.pcolormesh(G.a * mm, G.b * mm, rem.T * mm, shading="nearest")
        fig.colorbar(im, ax=ax, label="removal [mm, relative: K_p p0 = 1]")
        if cm.region.any():
            ax.contour(G.a * mm, G.b * mm, cm.region.T.astype(float), [0.5], colors="w", linewidths=0.8)
        ax.set_aspect("equal")
        ax.set(xlabel="along the carrier a, part frame [mm]", ylabel="across the carrier b, part frame [mm]",
               title=f"{name}: removal map, CV {cm.metrics['removal_cv']:.3f}, "
                     f"stripes min/mean {cm.metrics['stripe_ratio']:.2f} (white: steady region)")
        save(fig, "removal", "removal map", right=0.1)

        fig, ax = plt.subplots(figsize=(7, 4))
        te = cm.tool_edges
        tw = cm.tool_wear / max(np.sum(cm.tool_wear * np.diff(te)), 1e-300)
        ax.stairs(tw / mm, te * mm, fill=True, alpha=0.5, label="contact model (pressure x area x time)")
        ax.stairs(kin.wear / mm, -kin.wear_edges[::-1] * mm, color="k", lw=0.8, baseline=None,
                  label="kinematic (U2 density, mirrored)")
        ax.set(xlabel="position along the tool axis from the TCP z [mm]", ylabel="density [1/mm]",
               title=f"{name}: tool wear profile, CV {cm.metrics['tool_wear_cv']:.3f}")
        ax.legend(fontsize=8)
        save(fig, "toolwear", "tool wear profile")
    return figs


def compare_figure(analyses, path) -> Path:
    """Side-by-side figure of several analyses (columns): wear density, periodic covering, removal map."""
    plt = _plt()
    analyses = list(analyses)
    n = len(analyses)
    rows = 3 if any(x.contact is not None for x in analyses) else 2
    fig, axs = plt.subplots(rows, n, figsize=(4.2 * n, 3.2 * rows), squeeze=False)
    mm = 1e3
    for j, an in enumerate(analyses):
        k = an.kinematic
        title = f"{an.pattern} {an.label}".strip()
        axs[0, j].stairs(k.wear / mm, k.wear_edges * mm, fill=True, alpha=0.5)
        axs[0, j].stairs(k.wear_ref / mm, k.wear_edges * mm, color="k")
        axs[0, j].set_ylim(0, 3 / (2 * an.R) / mm)
        axs[0, j].set(title=f"{title}\nwear CV {an.metrics['wear_cv']:.3f}", xlabel="U2 [mm]", ylabel="[1/mm]")
        axs[1, j].stairs(k.periodic / mm, k.periodic_edges * mm, fill=True, alpha=0.5)
        axs[1, j].stairs(k.periodic_ref / mm, k.periodic_edges * mm, color="k")
        axs[1, j].set_ylim(0, None)
        axs[1, j].set(title=f"covering CV {an.metrics['coverage_cv']:.3f}", xlabel="U1 mod a [mm]", ylabel="[1/mm]")
        if rows == 3:
            cm = an.contact
            if cm is None:
                axs[2, j].axis("off")
                continue
            G = cm.grid
            axs[2, j].pcolormesh(G.a * mm, G.b * mm, np.where(G.valid, cm.removal, np.nan).T * mm, shading="nearest")
            axs[2, j].set_aspect("equal")
            axs[2, j].set(title=f"removal CV {cm.metrics['removal_cv']:.3f}", xlabel="a [mm]", ylabel="b [mm]")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
