"""The removal map on the unwrapped surface of a mesh part (``<pattern>-removal-unwrapped.png``).

A mesh part's removal map drawn over the part frame's xy plane squeezes a steep wall into a thin
strip and folds a wrap over itself. The unwrapped map is parameterised by the carrier instead:

- sides: the passes are first grouped into sides, from their geometry alone (no cell key). The
  nearest-pass distance of a pass is the distance from its middle to the nearest point of any other
  pass; two passes are neighbours when the middle of either is within ``NEIGHBOURS`` (2.5) times
  the median (over all passes) nearest-pass distance from the nearest point of the other, and the
  normals at those two points face the same way (positive dot product); a side is a connected set
  of neighbours. A wrap's passes are one side however far round it goes (each faces as its
  neighbours do); a blade's faces are two sides (their passes a thickness apart facing opposite
  ways); a pocket's walls, split at its corners, are one side each. Side 1 holds the first pass
  (the lowest number), side 2 the first of the rest, and so on.
- across (y): within a side, the passes in their order across (a chain of their middles from the one
  least along their main direction, each next the nearest not yet taken: :func:`_order_across`;
  pass numbers up the map), the
  surface distance across the passes. Pass ``k`` sits at ``c_k``: ``c_0 = 0`` and
  ``c_{k+1} = c_k +`` the median, over the middle half of pass ``k``, of the distance from its
  points to the nearest point of pass ``k + 1``, taken as an arc (chord ``|PQ|`` times
  ``θ / (2 sin(θ/2))``, ``θ`` the angle between the two normals). The surface point ``δ`` across
  from a pass is on the circle from its carrier point along the tool axis ``V`` (tangent to the
  surface, across the pass) that bends as the normals do across the gap on that side (``θ`` over
  the arc; the outer gap's beyond the outer passes): exact on a cylinder or a 180° wrap. The sides
  are stacked up the map, side 1 lowest: each side's band reaches the margin (the larger of the
  pattern's R and the median gap between neighbouring passes of a side) beyond its outer passes,
  and a clear strip one median gap wide (white, no pixel of any side) parts two bands, so the
  outer passes of two sides lie ``2 margin + gap`` apart in y. One side: no strip, the layout as
  it has always been.
- along (x): the arc length along the pass's carrier, each pass turned the way of the one before
  on its side (a serpentine's passes run both ways) and shifted so that the point nearest the
  previous pass's middle lines up with it. A later side is turned the way of side 1 (its first
  pass's tangent against side 1's first pass's) and centred on side 1's extent along x.

Each pixel (one grid step square) of a side's band is the surface point of the side's nearest pass
at that arc length, ``δ`` across along ``V``; its value is that of the analysis grid's nearest node
(the removal the analysis computed, nothing recomputed), where the node is within
``0.75 (h + area / h)`` (``h`` the grid step, ``area`` the node's area: ``h² / |n · d|`` on a slope,
``d`` the direction the grid, or the node's chart, is seen along) and faces the same way (normals
within 72°: never the other side of a blade); else the pixel is grey (not in the analysis grid:
beyond the part, or a part of it the grid does not see). Nothing in the layout depends on the
grid: a side the grid does not cover is a grey band.

Units: SI (m) inside; the figure in mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from robotpolish.model.surfaces import Mesh
from robotpolish.runtime.heavy import pyplot

#: pixels of the unwrapped map at most (the pixel grows beyond the grid step above it)
MAX_PIXELS = 400_000
#: a node faces the pixel's way when their normals' dot product is above this
FACING = 0.3
#: two passes are neighbours (on one side, if they face the same way) within this many median
#: nearest-pass distances
NEIGHBOURS = 2.5


@dataclass(frozen=True)
class UnwrappedMap:
    """The removal over the carrier's coordinates.

    Attributes:
        x: (nx,) pixel centres along the passes (arc length) [m]. y: (ny,) across (surface distance) [m].
        values: (ny, nx) the analysis grid's values (NaN: not in the grid, or between two sides).
        passes: (n,) ``c_k``, each pass's y [m], in their order up the map; index: (n,) their pass numbers.
        start: (n,) x of each pass's start [m]; direction: (n,) +1 or -1 (x grows along the pass or
            against it); lengths: (n,) each pass's carrier arc length [m].
        side: (n,) each pass's side (0: side 1, 1: side 2, ...); rows: (ny,) each pixel row's side
            (-1: the clear strip between two sides' bands).
        pixel: pixel size [m].
    """

    x: np.ndarray
    y: np.ndarray
    values: np.ndarray
    passes: np.ndarray
    index: np.ndarray
    start: np.ndarray
    direction: np.ndarray
    lengths: np.ndarray
    side: np.ndarray
    rows: np.ndarray
    pixel: float


def _sampled(carrier, h: float):
    """(s (m,), P, t, v, n (m, 3)) of a carrier every ``h`` or closer."""
    s = np.linspace(0.0, carrier.length, max(2, int(np.ceil(carrier.length / h)) + 1))
    return (s, *carrier.evaluate(s))


def pass_sides(samples) -> np.ndarray:
    """(n,) the side of each pass (0, 1, ...: side 0 holds the first pass given, side 1 the first of
    the rest, ...) from their samples ``(s, P, t, v, n)``: connected sets of neighbours facing the
    same way (see the module docstring)."""
    n = len(samples)
    if n < 2:
        return np.zeros(n, dtype=int)
    trees = [cKDTree(smp[1]) for smp in samples]
    dist, facing = np.full((n, n), np.inf), np.zeros((n, n), dtype=bool)
    for i, (s, P, _, _, N) in enumerate(samples):
        m = len(s) // 2
        for j in range(n):
            if j != i:
                dist[i, j], k = trees[j].query(P[m])
                facing[i, j] = float(np.dot(N[m], samples[j][4][k])) > 0.0
    linked = (dist <= NEIGHBOURS * float(np.median(dist.min(1)))) & facing
    label = connected_components(linked | linked.T, directed=False)[1]
    first = {int(lab): i for i, lab in reversed(list(enumerate(label)))}
    rank = {lab: r for r, lab in enumerate(sorted(first, key=first.__getitem__))}
    return np.array([rank[int(lab)] for lab in label])


def _order_across(samples, index: np.ndarray) -> np.ndarray:
    """The positions of one side's passes in their order across, pass numbers up the map: a chain of
    their middles from the one least along their main direction, each next the nearest middle not
    yet taken (the order along that direction where the middles lie on a line; a wrap past 180°,
    whose middles fold back along it, is followed round)."""
    order = np.arange(len(samples))
    if len(samples) > 1:
        mids = np.array([s[1][len(s[0]) // 2] for s in samples])
        axis = np.linalg.svd(mids - mids.mean(0))[2][0]
        chain = [int(np.argsort(mids @ axis, kind="stable")[0])]
        left = np.ones(len(mids), bool)
        left[chain[0]] = False
        while left.any():
            d = np.linalg.norm(mids - mids[chain[-1]], axis=1)
            chain.append(int(np.flatnonzero(left)[np.argmin(d[left])]))
            left[chain[-1]] = False
        order = np.array(chain)
    return order[::-1] if index[order[0]] > index[order[-1]] else order


def _layout(samples):
    """The passes' ``c_k`` [m], x starts [m], directions (+1/-1), across signs (+1/-1) and the
    surface's curvature across each gap (n - 1,) [1/m] (the normals' turn per unit of arc, positive
    where they spread), from their samples (in their order across)."""
    n = len(samples)
    c, start, sign, across, kappa = np.zeros(n), np.zeros(n), np.ones(n), np.ones(n), np.zeros(max(0, n - 1))
    for k in range(n - 1):
        s, P, t, v, N = samples[k]
        s2, P2, t2, v2, N2 = samples[k + 1]
        tree = cKDTree(P2)
        m = len(s) // 2
        jm = int(tree.query(P[m])[1])
        across[k] = 1.0 if np.dot(v[m], P2[jm] - P[m]) >= 0 else -1.0
        if k == n - 2:  # the last pass: across away from the one before it
            across[k + 1] = 1.0 if np.dot(v2[jm], P2[jm] - P[m]) >= 0 else -1.0
        mid = slice(len(s) // 4, max(len(s) // 4 + 1, 3 * len(s) // 4))
        chord, j = tree.query(P[mid])
        th = np.arctan2(np.einsum("ij,ij->i", N2[j], across[k] * v[mid]), np.einsum("ij,ij->i", N2[j], N[mid]))
        a = np.abs(th)
        arc = chord * np.where(a > 1e-6, a / (2 * np.sin(np.maximum(a, 1e-6) / 2)), 1.0)
        c[k + 1] = c[k] + float(np.median(arc))
        kappa[k] = float(np.median(th / np.maximum(arc, 1e-12)))
        sign[k + 1] = sign[k] * (1.0 if np.dot(t[m], t2[jm]) >= 0 else -1.0)
        # x of pass k's middle = x of pass k + 1's nearest point
        start[k + 1] = start[k] + sign[k] * s[m] - sign[k + 1] * s2[jm]
    return c, start, sign, across, kappa


def _tangent(sample) -> np.ndarray:
    s, _, t, _, _ = sample
    return t[len(s) // 2]


def _sides_layout(samples, index: np.ndarray, side: np.ndarray, lengths: np.ndarray, R: float):
    """The layout of every side, stacked up the map (see the module docstring): the passes' order
    (positions in ``samples``), then per pass in that order ``c`` [m], x start [m], direction, across
    sign, the curvature below and above it [1/m], and the margin [m] and the clear strip [m]."""
    parts = []
    for sd in range(int(side.max()) + 1):
        pos = np.flatnonzero(side == sd)
        pos = pos[_order_across([samples[i] for i in pos], index[pos])]
        c, start, sign, across, kappa = _layout([samples[i] for i in pos])
        at = np.arange(len(pos))
        lo, hi = (kappa[np.clip(at + d, 0, len(kappa) - 1)] if len(kappa) else np.zeros(len(pos)) for d in (-1, 0))
        parts.append([pos, c, start, sign, across, lo, hi])
    gaps = np.concatenate([np.diff(p[1]) for p in parts])
    margin = max(R, float(np.median(gaps)) if len(gaps) else 0.0)
    strip = float(np.median(gaps)) if len(gaps) else margin
    ref = parts[0]
    t0 = ref[3][0] * _tangent(samples[ref[0][0]])

    def middle(p):
        ends = np.concatenate([p[2], p[2] + p[3] * lengths[p[0]]])
        return 0.5 * (ends.min() + ends.max())

    for prev, p in zip(parts, parts[1:]):  # turned the way of side 1, centred on it, above the one before
        if np.dot(t0, p[3][0] * _tangent(samples[p[0][0]])) < 0:
            p[2], p[3] = -p[2], -p[3]
        p[2] = p[2] + middle(ref) - middle(p)
        p[1] = p[1] + prev[1][-1] + 2 * margin + strip
    return [np.concatenate(col) for col in zip(*parts)], margin, strip


def _across(C, v, n, d, kappa):
    """Points ``d`` (m,) [m] of surface arc across from ``C`` (m, 3) along ``v`` on a circle of
    curvature ``kappa`` (m,) [1/m] in the plane of ``v`` and the normal ``n`` (a line where it is 0)."""
    kd = kappa * d
    small = np.abs(kd) < 1e-6
    k = np.where(small, 1.0, kappa)
    along = np.where(small, d, np.sin(kd) / k)
    down = np.where(small, 0.5 * kappa * d * d, (1 - np.cos(kd)) / k)
    return C + along[:, None] * v - down[:, None] * n


def _nearest_pass(y: np.ndarray, c: np.ndarray, side: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel row's side (-1: between two bands) and nearest pass of that side (its position)."""
    rows, near = np.full(len(y), -1), np.zeros(len(y), dtype=int)
    for sd in range(int(side.max()) + 1):
        pos = np.flatnonzero(side == sd)
        cs = c[pos]
        r = (y >= cs[0] - margin) & (y <= cs[-1] + margin)
        rows[r] = sd
        near[r] = pos[np.clip(np.searchsorted(0.5 * (cs[1:] + cs[:-1]), y[r]), 0, len(cs) - 1)]
    return rows, near


def _surface(X, Y, rows, near, samples, layout, lengths):
    """The surface point and normal (ny, nx, 3) of each pixel (zeros between two bands)."""
    c, start, sign, across, lo, hi = layout
    P, N = np.zeros(X.shape + (3,)), np.zeros(X.shape + (3,))
    K = np.where((rows >= 0)[:, None], near[:, None], -1) + np.zeros(X.shape, dtype=int)
    for i, (s, Pk, t, v, Nk) in enumerate(samples):
        m = K == i
        si = sign[i] * (X[m] - start[i])
        sc = np.clip(si, 0.0, lengths[i])
        at = lambda A, q=sc, s=s: np.stack([np.interp(q, s, A[:, j]) for j in range(3)], -1)
        d = Y[m] - c[i]
        kap = np.where(d >= 0, hi[i], lo[i])  # the gap on that side (the outer one beyond)
        Nc = at(Nk)
        P[m] = _across(at(Pk) + (si - sc)[:, None] * at(t), across[i] * at(v), Nc, d, kap)
        N[m] = Nc * np.cos(kap * d)[:, None] + across[i] * at(v) * np.sin(kap * d)[:, None]
    return P, N, K >= 0


def _grid_values(grid, values, P, N, on) -> np.ndarray:
    """The values of the analysis grid's nearest nodes at the pixels ``on`` (NaN where none is near
    enough or faces the pixel's way, and off ``on``)."""
    h = float(grid.spacing)
    Rw, tw = grid.part[:3, :3], grid.part[:3, 3]  # the analysis grid in the part frame
    ok = grid.valid & np.isfinite(values)
    G = (grid.points[ok] - tw) @ Rw
    GN = grid.normals[ok] @ Rw
    reach = 0.75 * (h + grid.area[ok] / h)
    out = np.full(on.shape, np.nan)
    if len(G) and on.any():
        dist, j = cKDTree(G).query(P[on], distance_upper_bound=float(reach.max()))
        hit = np.isfinite(dist)
        jj = np.where(hit, j, 0)
        hit &= (dist <= reach[jj]) & (np.einsum("ij,ij->i", GN[jj], N[on]) > FACING)
        got = np.full(len(hit), np.nan)
        got[hit] = values[ok][jj[hit]]
        out[on] = got
    return out


def unwrapped_map(grid, values: np.ndarray, toolpath) -> UnwrappedMap | None:
    """The unwrapped map of ``values`` ((na, nb) on the contact ``grid``, NaN off the part) over the
    passes of ``toolpath`` (see the module docstring); None unless the part is a mesh and the
    toolpath has its pass geometries."""
    geoms = [g for g in getattr(toolpath, "geometries", ()) if g is not None]
    if not geoms or not isinstance(geoms[0].surface, Mesh):
        return None
    h = float(grid.spacing)
    samples = [_sampled(g.carrier, h) for g in geoms]
    index = np.array([g.index for g in geoms])
    lengths = np.array([g.carrier.length for g in geoms])
    side = pass_sides(samples)
    (order, *layout), margin, _ = _sides_layout(samples, index, side, lengths, max(g.R for g in geoms))
    samples, index, lengths, side = [samples[i] for i in order], index[order], lengths[order], side[order]
    c, start, sign = layout[0], layout[1], layout[2]
    ends = np.concatenate([start, start + sign * lengths])
    x0, x1 = float(ends.min()) - margin, float(ends.max()) + margin
    y0, y1 = float(c[0]) - margin, float(c[-1]) + margin
    px = max(h, np.sqrt((x1 - x0) * (y1 - y0) / MAX_PIXELS))
    x = np.arange(x0 + px / 2, x1, px)
    y = np.arange(y0 + px / 2, y1, px)
    X, Y = np.meshgrid(x, y)
    rows, near = _nearest_pass(y, c, side, margin)
    P, N, on = _surface(X, Y, rows, near, samples, layout, lengths)
    out = _grid_values(grid, values, P, N, on)
    return UnwrappedMap(x, y, out, c, index, start, sign, lengths, side, rows, float(px))
def unwrapped_axes(fig, ax, um: UnwrappedMap, label: str, title: str, title_y: float) -> None:
    """Draw ``um`` on ``ax`` (mm; grey where not in the grid; each pass's centre line dashed white;
    with two sides or more, the strips between their bands white and each band labelled)."""
    mm = 1e3
    cmap = pyplot().get_cmap("viridis").with_extremes(bad="#c8c8c8")
    ext = [(um.x[0] - um.pixel / 2) * mm, (um.x[-1] + um.pixel / 2) * mm,
           (um.y[0] - um.pixel / 2) * mm, (um.y[-1] + um.pixel / 2) * mm]
    im = ax.imshow(np.ma.masked_invalid(um.values), origin="lower", extent=ext, cmap=cmap, aspect="equal",
                   interpolation="nearest")
    fig.colorbar(im, ax=ax, label=label)
    for c, i, x0, d, L in zip(um.passes, um.index, um.start, um.direction, um.lengths):
        ax.plot(np.array([x0, x0 + d * L]) * mm, [c * mm, c * mm], color="w", lw=0.6, ls="--")
        ax.annotate(f"pass {i}", (min(x0, x0 + d * L) * mm, c * mm), xytext=(2, 2), textcoords="offset points",
                    fontsize=6, color="w")
    if um.side.max() > 0:
        _sides_drawn(ax, um)
    ax.set(xlabel="along the passes: carrier arc length [mm]", ylabel="across the passes: surface distance [mm]")
    ax.set_title(title, y=title_y, fontsize=10)


def _sides_drawn(ax, um: UnwrappedMap) -> None:
    """The strips between the sides' bands white, each band labelled at its top right (mm)."""
    mm, half = 1e3, um.pixel / 2
    gap = um.rows < 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], gap.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axhspan((um.y[a] - half) * mm, (um.y[b - 1] + half) * mm, color="w", lw=0, zorder=2)
    for sd in range(int(um.side.max()) + 1):
        top = um.y[um.rows == sd].max() + half
        shown = np.sort(um.index[um.side == sd])
        which = f"{shown[0]}-{shown[-1]}" if np.all(np.diff(shown) == 1) else ", ".join(map(str, shown))
        ax.text((um.x[-1] + half) * mm, top * mm, f"side {sd + 1}: pass{'es' * (len(shown) > 1)} {which} ",
                va="top", ha="right", fontsize=7, zorder=3,
                bbox={"facecolor": "w", "edgecolor": "none", "alpha": 0.8, "pad": 1})
