"""The steady polished region of a contact map and its removal profiles.

:func:`steady_region` takes one raster's passes: along the carrier the range of the steady
contact centres each pass shares, across between the outermost pass centres.
:func:`steady_regions` first groups the passes into rasters (:func:`pass_groups`: a pocket's
walls, each side of a blade) and takes each group on its own.

Units: SI (m).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def steady_region(grid, removal, pass_index, steady, anchors):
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
    return region, across, stripe_ratio(p), along, tuple(float(x) for x in c)


class _Axes(NamedTuple):
    """What :func:`steady_region` reads of a grid, its axes maybe swapped (``a`` across)."""

    a: np.ndarray
    b: np.ndarray
    valid: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape


def pass_groups(grid, pass_index, steady, anchors, R: float | None) -> list[tuple[bool, np.ndarray]]:
    """The passes grouped into rasters: ``[(along_b, passes)]``. A pass runs along ``b`` when its
    steady anchors spread more along ``b`` than along ``a``. Passes running the same way are taken
    in their order across (their mean across coordinate), and a group ends where the next is farther
    across than three times the median gap and ``2R``, or where the two overlap along by less than
    half the shorter: a pocket's walls are a group each, a raster is one."""
    ia, ib = anchors
    rows = []
    for index in np.unique(pass_index):
        sel = steady & (pass_index == index)
        if sel.any():
            a, b = grid.a[ia[sel]], grid.b[ib[sel]]
            along_b = bool(np.ptp(b) > np.ptp(a))
            x, y = (b, a) if along_b else (a, b)
            rows.append((along_b, float(np.mean(y)), float(x.min()), float(x.max()), index))
    groups = []
    for way in (False, True):
        mine = sorted((r for r in rows if r[0] == way), key=lambda r: r[1])
        if not mine:
            continue
        gaps = np.diff([r[1] for r in mine])
        far = max(3.0 * float(np.median(gaps)) if len(gaps) else 0.0, 2.0 * R if R is not None else 0.0)
        start = 0
        for k in range(1, len(mine) + 1):
            if k < len(mine):
                (_, c0, lo0, hi0, _), (_, c1, lo1, hi1, _) = mine[k - 1], mine[k]
                overlap = min(hi0, hi1) - max(lo0, lo1)
                if not (c1 - c0 > far or overlap < 0.5 * min(hi0 - lo0, hi1 - lo1)):
                    continue
            groups.append((way, np.array([r[4] for r in mine[start:k]])))
            start = k
    return groups


def steady_regions(grid, removal, pass_index, steady, anchors, R: float | None = None):
    """:func:`steady_region` of each group of passes (:func:`pass_groups`): the union of their
    regions; the across and along profiles of the largest group that runs along ``a`` (NaN without
    one); the lowest stripe ratio; all pass centres. One group: :func:`steady_region` itself."""
    groups = pass_groups(grid, pass_index, steady, anchors, R)
    if len(groups) <= 1:
        return steady_region(grid, removal, pass_index, steady, anchors)
    na, nb = grid.shape
    region, across, along = np.zeros((na, nb), bool), np.full(nb, np.nan), np.full(na, np.nan)
    stripes, centres, best = [], [], -1.0
    ia, ib = anchors
    for along_b, passes in groups:
        sel = steady & np.isin(pass_index, passes)
        if along_b:  # the group's axes swapped: along the passes is b
            g, rem, anc = _Axes(grid.b, grid.a, grid.valid.T), removal.T, (ib, ia)
        else:
            g, rem, anc = _Axes(grid.a, grid.b, grid.valid), removal, (ia, ib)
        rg, ac, sr, al, cn = steady_region(g, rem, pass_index, sel, anc)
        rg = rg.T if along_b else rg
        region |= rg
        stripes.append(sr)
        centres.extend(cn)
        if not along_b and rg.sum() > best:
            best, across, along = float(rg.sum()), ac, al
    stripe = float(np.nanmin(stripes)) if np.isfinite(stripes).any() else float("nan")
    return region, across, stripe, along, tuple(sorted(centres))


def stripe_ratio(p: np.ndarray) -> float:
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
