"""The contact stencil on a grid of straight node lines (a plane, a cylinder along its axis).

:func:`_stencil_rows` gives the same nodes, hits and weights as the general stencil
(:mod:`robotpolish.analysis.stencil`) without visiting the nodes that cannot touch: along a
straight line of nodes ``z`` is linear and ``ρ²`` quadratic in the node index, so the hits of a
stencil row are one interval, from the roots.

Units: SI (m, s, Pa).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from robotpolish.analysis.grid import SurfaceGrid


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


@dataclass(frozen=True)
class Footprint:
    """What the stencil kernels of :func:`robotpolish.analysis.contact.contact_map` share: the
    tool, the pressure law and the padded grid.

    Attributes:
        P: (m, 3) TCP positions of the polishing samples, world [m].
        V: (m, 3) unit tool axes.
        dt: (m,) time steps [s].
        ia, ib: (m,) grid indices of each sample's anchor node.
        pad: nodes of padding round the grid; nbp: padded nodes along ``b``.
        r: tool radius [m]; half: half the tool length [m]; h: grid step [m].
        k: the foundation modulus [Pa/m] (relative: ``1 / d0``); force: the flange's normal
            force [N], or None (position control).
        area: the valid nodes' one area [m²] (the row kernel), or (padded nodes,) per node [m²].
        tool_edges: (nz+1,) tool-wear bin edges along the tool axis [m].
        chunk: samples evaluated at once.
        speed: (m,) sliding speed over the spindle's surface speed [-] (the removal, dwell and tool
            wear weights); None: 1.
        home: (m,) bool, the samples whose tool wear and sums count (the general stencil, on a
            chart: :func:`robotpolish.analysis.contact._charted`); None: all.
        norm: (m,) each sample's ``∫ δ dA`` [m³] to scale by (NaN or 0: its own), the general
            stencil's; None: their own. norm_kept: ``(array, index (m,))``: keep each sample's own
            ``∫ δ dA`` in ``array[index]``; None: not kept.
    """

    P: np.ndarray
    V: np.ndarray
    dt: np.ndarray
    ia: np.ndarray
    ib: np.ndarray
    pad: int
    nbp: int
    r: float
    half: float
    h: float
    k: float
    force: float | None
    area: Any
    tool_edges: np.ndarray
    chunk: int
    speed: np.ndarray | None = None
    home: np.ndarray | None = None
    norm: np.ndarray | None = None
    norm_kept: tuple | None = None


@dataclass(frozen=True)
class RowStencil:
    """One group of samples through :func:`_stencil_rows`.

    Attributes:
        grid: the surface grid; rowgrid: its straight node lines (:func:`~robotpolish.analysis.grid._row_lines`).
        use_b: the stencil rows are numbered along ``b`` (the grid direction closest to the axes).
        grp: (n,) the samples (indices into :class:`Footprint`'s arrays).
        slope: (n,) each sample's row shift per stencil row.
        m_off: (2M+1,) the stencil rows' offsets; K: half the nodes of a row.
        along: the rows run along the tool axis (see :func:`_stencil_rows`).
    """

    grid: SurfaceGrid
    rowgrid: tuple
    use_b: bool
    grp: np.ndarray
    slope: np.ndarray
    m_off: np.ndarray
    K: int
    along: bool = False


class _Rows:
    """The per-call constants of :func:`_stencil_rows` and its reused scratch (a chunk's hits:
    no fresh pages per chunk)."""

    def __init__(self, st: RowStencil, fp: Footprint, acc):
        first, last, line_ok, step, (Cf, Sf) = st.rowgrid
        grid, pad, K, m_off = st.grid, fp.pad, st.K, st.m_off
        assert grid.lattice is not None  # straight node lines: a lattice (_row_lines)
        self.lat = grid.lattice
        self.n_major = n_major = len(first)
        self.n_minor = n_minor = grid.shape[0] if st.use_b else grid.shape[1]
        self.whole = bool(line_ok.all() and np.all(first == 0) and np.all(last == n_minor - 1))  # every node valid
        big = 1 << 40
        self.vlo = np.full(n_major + 2 * pad, big)
        self.vhi = np.full(n_major + 2 * pad, -big)
        self.vlo[pad:pad + n_major] = np.where(line_ok, first + pad, big)  # padded minor index of the valid run
        self.vhi[pad:pad + n_major] = np.where(line_ok, last + pad, -big)
        self.amaj, self.amin = (fp.ib, fp.ia) if st.use_b else (fp.ia, fp.ib)
        self.step_maj, self.step_min = (1, fp.nbp) if st.use_b else (fp.nbp, 1)
        self.removal, self.dwell, self.tool_wear, self.cdiff, self.ndiff, self.sums = acc
        self.step = step
        self.M2, self.K2 = len(m_off), 2 * K + 1
        self.tt = float(step @ step)
        self.lim = fp.half + fp.h / 2
        self.r2 = fp.r * fp.r
        self.nz = nz = len(self.tool_wear)
        self.e0, self.bw = fp.tool_edges[0], (fp.tool_edges[-1] - fp.tool_edges[0]) / nz
        Cm, Sm = Cf(m_off), Sf(m_off)
        self.G3 = np.stack([np.ones(self.M2), Cm, Sm], 1)  # (2M+1, 3): each row's offset in D, N, T
        self.G6 = np.stack([np.ones(self.M2), Cm, Sm, Cm * Cm, Sm * Sm, Cm * Sm], 1)
        self.mf = m_off.astype(float)[:, None]
        K2 = self.K2
        self.tcol = [np.arange(c, dtype=float)[:, None] for c in range(K2 + 1)]  # node t of a run (dense blocks)
        self.tstep = [(np.arange(c) * self.step_min).astype(np.intp)[:, None] for c in range(K2 + 1)]
        self.delta: np.ndarray = np.empty(0)
        self.zb: np.ndarray | None = np.empty(0)
        self.ii: np.ndarray = np.empty(0, np.intp)
        self.wt: np.ndarray = np.empty(0)
        # each line's node at minor index 0, its normal and major tangent
        if st.use_b:
            self.L0, self.N0, _, self.T0 = self.lat.frame(np.full(n_major, grid.a[0]), grid.b)
        else:
            self.L0, self.N0, self.T0, _ = self.lat.frame(grid.a, np.full(n_major, grid.b[0]))

    def reserve(self, nh: int, along: bool) -> None:
        """Scratch for ``nh`` hits at least."""
        if nh > len(self.delta):
            m = int(1.25 * nh)
            self.delta, self.ii, self.wt = np.empty(m), np.empty(m, np.intp), np.empty(m)
            self.zb = np.empty(m, np.intp) if along else None


class _Chunk:
    """One chunk's stencil rows with hits, from step to step of :func:`_stencil_rows` (per sample:
    ``g``, ``dts``, ``beta``, ``q2s``; per stencil row and sample: ``J``; per row with hits the
    rest, sorted by :func:`_sort_runs` where it says so)."""

    g: np.ndarray
    n: int
    dts: np.ndarray
    beta: np.ndarray
    q2s: np.ndarray
    J: np.ndarray
    mi: np.ndarray
    sn: np.ndarray
    q0: np.ndarray
    q1: np.ndarray
    z0: np.ndarray
    q2: np.ndarray
    lms: np.ndarray
    jp: np.ndarray
    ka: np.ndarray
    kb: np.ndarray
    cnt: np.ndarray
    bs: np.ndarray
    kaf: np.ndarray
    zka: np.ndarray
    zkb: np.ndarray
    base: np.ndarray
    cc0: np.ndarray
    cc1: np.ndarray
    key: np.ndarray
    wbin: np.ndarray
    order: np.ndarray
    rs: np.ndarray
    off: np.ndarray
    stride: np.ndarray
    blocks: list


def _row_quadratics(c: _Rows, st: RowStencil, fp: Footprint, c0: int, ch: _Chunk):
    """Per stencil row and sample of the chunk: ``z`` and ``ρ²`` of its first node, the linear
    coefficient of ``ρ²``, and which rows meet the tool's cylinder."""
    g = st.grp[c0:c0 + fp.chunk]
    ch.g, ch.n = g, len(g)
    Vg = fp.V[g]
    line = c.amaj[g]
    N, T = c.N0[line], c.T0[line]
    step = c.step
    D = c.L0[line] + (c.amin[g] - st.K)[:, None] * step - fp.P[g]  # the stencil's corner node (row m = 0, j = 0) - TCP
    beta = Vg @ step  # dz per node along the rows (n,)
    q2s = np.maximum(c.tt - beta * beta, 0.0)  # >= tt / 2 unless ``along``

    # rows (2M+1, n): z and ρ² of their first node, half the linear coefficient of ρ² in j
    J = np.rint(c.mf * st.slope[c0:c0 + fp.chunk])  # each row's shift along the minor axis
    Z0 = c.G3 @ np.stack([_dots(D, Vg), _dots(N, Vg), _dots(T, Vg)])
    Z0 += J * beta
    Q1 = c.G3 @ np.stack([D @ step, N @ step, T @ step])  # row . step at no shift
    Q0 = c.G6 @ np.stack([_dots(D, D), 2 * _dots(D, N), 2 * _dots(D, T), _dots(N, N), _dots(T, T), 2 * _dots(N, T)])
    Q0 += J * (J * c.tt + 2.0 * Q1)  # |row|²
    Q1 += J * c.tt
    Q1 -= Z0 * beta
    Q0 -= Z0 * Z0
    P1 = Q1 * Q1
    disc = P1 - q2s * (Q0 - c.r2)
    P1 *= 1e-9
    P1 += q2s * (1e-9 * c.r2)
    P1 += disc
    near = P1 > 0  # the row line meets the tool's cylinder (to rounding)
    if st.along:  # or runs inside it, parallel to the axis
        near |= Q0 < c.r2
    ch.beta, ch.q2s, ch.J = beta, q2s, J
    return Q0, Q1, Z0, disc, np.flatnonzero(near)


def _row_roots(c: _Rows, st: RowStencil, fp: Footprint, c0: int, ch: _Chunk) -> bool:
    """The run of hits ``ka..kb`` of each stencil row that meets the tool (``cnt`` nodes, 0: none);
    False when no row of the chunk does."""
    Q0, Q1, Z0, disc, sel = _row_quadratics(c, st, fp, c0, ch)
    if not len(sel):
        return False
    n, beta, q2s, K, K2, g = ch.n, ch.beta, ch.q2s, st.K, c.K2, ch.g
    mi, sn = np.divmod(sel, n)  # the row's offset and sample in the chunk
    q0, q1, z0, q2 = Q0.ravel()[sel], Q1.ravel()[sel], Z0.ravel()[sel], q2s[sn]
    sq = np.sqrt(np.maximum(disc.ravel()[sel], 0.0))
    # the roots of ρ² = r² (q2 j² + 2 q1 j + q0 - r²), stable also where q2 is ~0 (rows along the axis)
    qc = q0 - c.r2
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
    lo = np.maximum(lo, (-c.lim - zs) * iab)
    hi = np.minimum(hi, (c.lim - zs) * iab)
    lms = c.amaj[g][sn] + (fp.pad + st.m_off[mi])  # padded line
    jp = c.amin[g][sn] + (ch.J.ravel()[sel].astype(np.int64) + (fp.pad - K))  # padded minor index of node j = 0
    ka = np.ceil(np.clip(lo, 0.0, K2)).astype(np.int64)
    kb = np.floor(np.clip(hi, -1.0, K2 - 1)).astype(np.int64)
    am, an = c.amaj[g], c.amin[g]
    reach = int(np.ceil(np.max(np.abs(st.slope[c0:c0 + fp.chunk])) * c.M2 / 2)) + K + 1  # of a stencil's minor index
    if not (c.whole and am.min() - c.M2 // 2 >= 0 and am.max() + c.M2 // 2 < c.n_major and an.min() - reach >= 0
            and an.max() + reach < c.n_minor):  # a stencil off the valid nodes: each line's valid run
        np.maximum(ka, np.minimum(c.vlo[lms] - jp, K2), out=ka)
        np.minimum(kb, c.vhi[lms] - jp, out=kb)
    ch.cnt = np.maximum(kb - ka + 1, 0)  # the run of hits ka..kb (rows without: 0)
    ch.mi, ch.sn, ch.q0, ch.q1, ch.z0, ch.q2, ch.lms, ch.jp, ch.ka, ch.kb = mi, sn, q0, q1, z0, q2, lms, jp, ka, kb
    ch.bs = beta[sn]
    return True


def _run_ends(c: _Rows, ch: _Chunk) -> int:
    """The runs' truncation, axial extent and contact time (a difference along the minor axis);
    returns the samples whose footprint reaches the stencil's edge."""
    n, sn, mi, ka, kb, cnt, z0, bs = ch.n, ch.sn, ch.mi, ch.ka, ch.kb, ch.cnt, ch.z0, ch.bs
    on = cnt > 0
    trunc = np.zeros(n, bool)
    trunc[sn[on & ((mi == 0) | (mi == c.M2 - 1) | (ka == 0) | (kb == c.K2 - 1))]] = True
    dts = ch.dts
    # z of the runs' ends (z is linear along a row): the footprint's axial extent, the end faces
    kaf = ka.astype(float)
    zka, zkb = z0 + bs * kaf, z0 + bs * kb
    zmin, zmax = np.full(n, np.inf), np.full(n, -np.inf)
    np.minimum.at(zmin, sn, np.where(on, np.minimum(zka, zkb), np.inf))
    np.maximum.at(zmax, sn, np.where(on, np.maximum(zka, zkb), -np.inf))
    got = np.isfinite(zmin)
    c.sums[2] += float(np.sum(0.5 * (zmax[got] - zmin[got]) * dts[got]))
    base = ch.lms * c.step_maj + (ch.jp + ka) * c.step_min  # flat padded node of each run's first hit
    # contact time: + dt at each run's first node, - dt past its last, along the minor axis
    ends = np.concatenate([base, base + cnt * c.step_min])
    lo_c = int(base.min())
    ends -= lo_c
    n_c = int(ends.max()) + 1
    c.cdiff[lo_c:lo_c + n_c] += np.bincount(ends, np.concatenate([dts[sn], -dts[sn]]), n_c)
    c.ndiff[lo_c:lo_c + n_c] += np.bincount(ends[:len(base)], None, n_c) - np.bincount(ends[len(base):], None, n_c)
    ch.kaf, ch.zka, ch.zkb, ch.base = kaf, zka, zkb, base
    return int(np.count_nonzero(trunc))


def _sort_runs(c: _Rows, st: RowStencil, fp: Footprint, ch: _Chunk) -> int:
    """The runs sorted by length (and end face or not), with ``ρ²`` along each from its first hit
    (``c0 + t (c1 + t q2)``); returns the number of hits."""
    q1, q2, kaf, zka, zkb, cnt = ch.q1, ch.q2, ch.kaf, ch.zka, ch.zkb, ch.cnt
    cc1 = 2.0 * (q1 + q2 * kaf)
    cc0 = ch.q0 + kaf * (2.0 * q1 + q2 * kaf)
    end = np.maximum(np.abs(zka), np.abs(zkb)) > fp.half - 0.5 * fp.h  # the tool's end faces cut the run
    key = (cnt + (c.K2 + 1) * end).astype(np.int16)
    if not st.along:  # the tool-axis bin of each row's hits, or nz where they span two bins
        ba = np.clip(np.floor((zka - c.e0) * (1.0 / c.bw)), 0, c.nz - 1).astype(np.intp)
        bb = np.clip(np.floor((zkb - c.e0) * (1.0 / c.bw)), 0, c.nz - 1).astype(np.intp)
        ch.wbin = np.where(ba == bb, ba, c.nz)
    order = np.argsort(key, kind="stable")
    ch.key, ch.cnt, ch.base, ch.cc0, ch.cc1, ch.q2 = key[order], cnt[order], ch.base[order], cc0[order], \
        cc1[order], q2[order]
    ch.order = order
    return int(ch.cnt.sum())


def _interference(c: _Rows, st: RowStencil, fp: Footprint, ch: _Chunk, nh: int) -> None:
    """The interference ``δ`` of every hit, in dense blocks of the rows of one run length (and end
    face or not): ``ch.blocks``, the row sums ``ch.rs``, where each row's first hit is and its stride."""
    along, h, half, r = st.along, fp.h, fp.half, fp.r
    order, key, cnt, zka, bs = ch.order, ch.key, ch.cnt, ch.zka, ch.bs
    # nodes of a run within one grid step of z (the end faces' ramp): |z| changes by |beta| per node
    n_end = int(np.ceil(h / max(float(np.min(np.abs(ch.beta))), 1e-300))) + 1 if along else 0
    c.reserve(nh, along)
    delta, ii, wt, zb = c.delta, c.ii, c.wt, c.zb
    rs = np.zeros(len(order))
    off = np.zeros(len(order), np.int64)  # where each row's first hit is, and its stride (the block's rows)
    stride = np.ones(len(order), np.int64)
    blocks = []
    o = 0
    bounds = np.concatenate([[0], np.flatnonzero(key[1:] != key[:-1]) + 1, [len(key)]])
    for s, e in zip(bounds[:-1], bounds[1:]):  # rows of one run length (and end face or not)
        n_run, ng = int(cnt[s]), int(e - s)
        if not n_run:
            continue
        blk = delta[o:o + n_run * ng].reshape(n_run, ng)
        np.multiply(c.tcol[n_run], ch.q2[s:e], out=blk)
        blk += ch.cc1[s:e]
        blk *= c.tcol[n_run]
        blk += ch.cc0[s:e]
        np.maximum(blk, 0.0, out=blk)
        np.sqrt(blk, out=blk)
        np.subtract(r, blk, out=blk)  # radial interference δ
        if along:  # the tool-wear bin of each hit: z / bin width is linear along the row
            _wear_bins(c, ch, order[s:e], o, n_run, ng, wt, zb)
        if key[s] > c.K2:  # the end faces: a node is shared by a linear ramp over one grid step
            rows = order[s:e]
            # along the axis only the first and last few nodes of a run can be within h / 2 of an end
            parts = ((0, n_run),) if not along or 2 * n_end >= n_run else ((0, n_end), (n_run - n_end, n_run))
            for t0, t1 in parts:
                ze = np.abs(zka[rows] + bs[rows] * c.tcol[n_run][t0:t1])
                blk[t0:t1] *= np.clip((half - ze) / h + 0.5, 0.0, 1.0)
        np.add(c.tstep[n_run], ch.base[s:e], out=ii[o:o + n_run * ng].reshape(n_run, ng))
        np.add.reduce(blk, axis=0, out=rs[s:e])
        off[s:e] = o + np.arange(ng)
        stride[s:e] = ng
        blocks.append((s, e, o, n_run, ng))
        o += n_run * ng
    ch.rs, ch.off, ch.stride, ch.blocks = rs, off, stride, blocks


def _wear_bins(c: _Rows, ch: _Chunk, rows, o: int, n_run: int, ng: int, wt, zb) -> None:
    """The tool-wear bin of each hit of a dense block (rows along the tool axis)."""
    zf = wt[o:o + n_run * ng].reshape(n_run, ng)  # (scratch until the weights)
    np.multiply(c.tcol[n_run], ch.bs[rows] * (1.0 / c.bw), out=zf)
    zf += (ch.zka[rows] - c.e0) * (1.0 / c.bw)
    np.floor(zf, out=zf)
    np.clip(zf, 0, c.nz - 1, out=zf)
    zb[o:o + n_run * ng].reshape(n_run, ng)[...] = zf


def _deposit(c: _Rows, st: RowStencil, fp: Footprint, ch: _Chunk, nh: int) -> None:
    """The hits' removal, dwell and tool wear, and the chunk's force x time and contact time."""
    force, n, dts, area = fp.force, ch.n, ch.dts, fp.area
    delta, wt = c.delta, c.wt
    sn = ch.sn[ch.order]
    S = np.bincount(sn, ch.rs, n) * area  # ∫ δ dA per sample [m³]
    touched = S > 0
    inv = 1.0 / np.where(touched, S, 1.0)
    scale = force * inv if force is not None else np.full(n, float(fp.k))  # pressure per interference
    sdts = dts if fp.speed is None else dts * fp.speed[ch.g]  # sliding-weighted time steps [s]
    c1, c2 = (sdts * scale)[sn], (sdts * inv)[sn]  # p s dt and p s / F dt per interference, per row
    hits = c.ii[:nh]
    lo_i = int(ch.base.min())
    hits -= lo_i
    n_i = int(hits.max()) + 1
    dw = _weighted(delta, wt, hits, ch.blocks, c2, n_i)
    c.dwell[lo_i:lo_i + n_i] += dw
    # under a force the removal is F x the dwell
    c.removal[lo_i:lo_i + n_i] += force * dw if force is not None else _weighted(delta, wt, hits, ch.blocks, c1, n_i)
    if st.along:  # tool wear per hit: wt holds δ p dt / (F dt or k dt) of the last weighting
        zb = cast(np.ndarray, c.zb)
        c.tool_wear += np.bincount(zb[:nh], wt[:nh], c.nz) * (area * (force if force is not None else 1.0))
    else:
        _row_wear(c, ch, c1, area)
    # force x time and contact time
    c.sums[0] += float(np.sum((S * scale * dts)[touched]))
    c.sums[1] += float(np.sum(dts[touched]))


def _row_wear(c: _Rows, ch: _Chunk, c1, area) -> None:
    """Tool wear per tool-axis bin: whole rows where both ends are in one bin, else per hit
    (``c1``: ``p dt`` per interference of each row; ``area`` [m²])."""
    nz, order, cnt = c.nz, ch.order, ch.cnt
    wbin = ch.wbin[order]
    c.tool_wear += np.bincount(wbin, ch.rs * c1 * area, nz + 1)[:nz]
    two = np.flatnonzero((wbin == nz) & (cnt > 0))
    if len(two):
        c_ = cnt[two]
        t_ = np.arange(int(c_.sum())) - np.repeat(np.cumsum(c_) - c_, c_)  # node of each of their hits
        at = np.repeat(ch.off[two], c_) + t_ * np.repeat(ch.stride[two], c_)
        zt = np.repeat(ch.zka[order[two]], c_) + np.repeat(ch.bs[order[two]], c_) * t_
        zbin = np.clip(np.floor((zt - c.e0) * (1.0 / c.bw)), 0, nz - 1).astype(np.intp)
        c.tool_wear += np.bincount(zbin, c.delta[at] * np.repeat(c1[two] * area, c_), nz)


def _stencil_rows(st: RowStencil, fp: Footprint, acc) -> int:
    """The stencil of :func:`~robotpolish.analysis.contact.contact_map` on a grid of straight node
    lines (:func:`~robotpolish.analysis.grid._row_lines`: a plane, a cylinder along its axis): the
    same nodes, hits and weights as the general loop, without visiting the nodes that cannot touch.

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
    ``fp.area``: the nodes' one area [m²]; ``acc``: ``(removal, dwell, tool_wear, cdiff,
    ndiff, sums)``. ``st.along``: the rows run along the tool axis (a plane's
    unsheared stencil, taken the other way round: fewer, longer rows under line contact; the
    roots from the stable quadratic formula, ``ρ²`` nearly constant along a row; the tool wear per
    hit). Returns the number of samples whose footprint reaches the stencil's edge."""
    c = _Rows(st, fp, acc)
    truncated = 0
    for c0 in range(0, len(st.grp), fp.chunk):
        ch = _Chunk()
        if not _row_roots(c, st, fp, c0, ch):
            continue
        ch.dts = fp.dt[ch.g]
        truncated += _run_ends(c, ch)
        nh = _sort_runs(c, st, fp, ch)
        if not nh:
            continue
        _interference(c, st, fp, ch, nh)
        _deposit(c, st, fp, ch, nh)
    return truncated
