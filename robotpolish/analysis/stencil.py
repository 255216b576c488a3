"""The general contact stencil of :func:`robotpolish.analysis.contact.contact_map`, node by node.

For each polishing sample a stencil of grid nodes round its contact centre is tested for
interference with the tool's cylinder (:func:`_stencil_nodes`, pruned row by row with
:func:`_line_bounds`), and the hits' pressure, dwell, contact time and tool wear are added up
(:func:`_accumulate`). Works on any grid (curved node lines: a sphere cap, a mesh, a cylinder
round its arc); :mod:`robotpolish.analysis.stencil_rows` is the faster kernel for straight lines.

Units: SI (m, s, Pa).
"""

from __future__ import annotations

import numpy as np

_FAR = 1e6  # [m] the general stencil's coordinates of the nodes off the surface (no interference)


def _accumulate(acc, ii, counts, dts, zh, rho2h, r, half, h, k, force, areap, tool_edges, speed=None, home=None,
                norm=None, kept=None):
    """Add the contributions of stencil hits (flat padded node ``ii``, axial ``z`` [m], ``ρ²`` [m²]) to
    ``(load = ∫ p s dt, dwell = ∫ p/F s dt, contact time, tool wear = ∫ p dA s dt per bin, force x time and
    contact time per sample)``. The hits come sample after sample: ``counts`` hits of each sample, of
    time step ``dts`` [s] and sliding speed over the spindle's surface speed ``speed`` (``s``, default
    1; samples without hits have count 0). ``home`` (bool per sample, default all): the samples whose
    tool wear and sums count (the others add to the nodes' fields only). ``norm`` (per sample, default
    none): the ``∫ δ dA`` [m³] to scale by where it is finite and positive (a footprint seen whole
    elsewhere); ``kept``: ``(array, index per sample)``, where each sample's own ``∫ δ dA`` is kept.
    ``rho2h`` is overwritten."""
    removal, dwell, ctime, tool_wear, fdt, cdt, ext = acc
    if not len(ii):
        return
    some = counts > 0
    counts, dts = counts[some], dts[some]
    mine = None if home is None else np.asarray(home)[some]
    sdts = dts if speed is None else dts * speed[some]  # sliding-weighted time steps [s]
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
    if kept is not None:
        kept[0][kept[1][some]] = S
    if norm is not None:
        given = np.asarray(norm)[some]
        S = np.where(np.isfinite(given) & (given > 0), given, S)
    touched = S > 0
    inv = 1.0 / np.where(touched, S, 1.0)
    scale = force * inv if force is not None else k  # pressure per interference, per sample
    rd = np.repeat(dts, counts)  # each hit's time step
    w = np.repeat(sdts * scale, counts) if force is not None else np.repeat(sdts * k, counts)
    w *= delta  # p s dt
    lo = int(ii.min())
    jj = ii - lo
    n = int(jj.max()) + 1
    removal[lo:lo + n] += np.bincount(jj, weights=w, minlength=n)
    t = np.repeat(sdts * inv, counts)
    t *= delta
    dwell[lo:lo + n] += np.bincount(jj, weights=t, minlength=n)
    on = delta > 0  # the footprint's axial extent per sample, time-weighted
    all_on = bool(on.all())  # the hits have ρ < r and |z| < L/2 + h/2: δ > 0 but for rounding
    ctime[lo:lo + n] += np.bincount(jj, weights=rd if all_on else np.where(on, rd, 0.0), minlength=n)
    Fs = S * scale
    if mine is not None:
        touched = touched & mine
    fdt[0] += float(np.sum(Fs[touched] * dts[touched]))
    cdt[0] += float(np.sum(dts[touched]))
    zlo = np.minimum.reduceat(zh if all_on else np.where(on, zh, np.inf), starts)
    zhi = np.maximum.reduceat(zh if all_on else np.where(on, zh, -np.inf), starts)
    ok = np.isfinite(zlo) & np.isfinite(zhi)
    if mine is not None:
        ok &= mine
    ext[0] += float(np.sum(0.5 * (zhi[ok] - zlo[ok]) * dts[ok]))
    nz = len(tool_wear)
    # the tool-wear bin of each hit (uniform bins; hits beyond the end edges go to the end bins)
    e0, bw = tool_edges[0], (tool_edges[-1] - tool_edges[0]) / nz
    zb = np.subtract(zh, e0)
    zb *= 1.0 / bw
    np.floor(zb, out=zb)
    np.clip(zb, 0, nz - 1, out=zb)
    w *= area
    if mine is not None:
        w *= np.repeat(mine, counts)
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
    """The general stencil of :func:`~robotpolish.analysis.contact.contact_map`, node by node: for
    each chunk of ``chunk`` samples of ``grp`` (their row shifts ``slope`` per stencil row
    ``m_off``, ``2K+1`` nodes per row along the flat padded index step ``step_min``, rows along
    ``step_maj``, anchored at the flat padded nodes ``base`` of all samples), the hits
    ``ρ² < r²``, ``|z| < lim`` [m] against the TCPs ``P`` and axes ``V``: yields ``(samples (n,),
    flat padded node, row of the sample in the chunk, z [m], ρ² [m²], samples whose footprint
    reaches the stencil's edge)``, the hits of each sample one after the other (stencil row by
    stencil row, node by node along it).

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
