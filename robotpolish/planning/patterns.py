"""Elementary polishing patterns (paper §2–4, with the slips corrected in docs/design.md §2).

``u`` is the pattern parameter: one loop per unit of ``u``; the toolpath is sampled so that ``u``
is proportional to time. ``U1`` runs along the carrier in the pattern plane, ``U2`` along the tool
axis; ``R`` is the half amplitude along the tool axis and ``a`` the feed per loop [m].

All three patterns start together at ``u = 0`` (``U1 = U2 = 0``) and differ only in distortion:

============  ======================================  =================
pattern       U1                                      U2
============  ======================================  =================
trochoid      R (1 - cos 2πu) + a u                   -R sin 2πu
spade         R (1 - cos 2πu) + a u                   -R tri(u)
triangular    R (1 + tri(u - 1/4)) + a u              -R tri(u)
============  ======================================  =================

``tri`` is the unit triangle wave, ``tri(0) = 0``, ``tri(1/4) = 1``, period 1. The triangular U1
is the paper's eq. 15 (``4R f + a u`` for ``f < 1/2``, ``4R (1 - f) + a u`` otherwise, ``f = u mod 1``).

Corner rounding: the sharp reversals of ``tri`` need unbounded acceleration at constant ``du/dt``.
``corner`` is the half-width ``δ`` [loops] of a parabolic (constant-acceleration) blend at each
corner of ``tri`` (one for all, or one per corner: :func:`tri`); the wave is rescaled so that its amplitude
stays 1. A blend of half-width ``δ``
on a stroke of half amplitude ``R`` has the rounding radius ``ρ = 4 R δ / (1 - 2δ)`` (independent
of the loop time), see :func:`corner_radius` and :func:`corner_halfwidth`.
"""

from __future__ import annotations

import numpy as np

PATTERNS = ("trochoid", "spade", "triangular")


def tri(u, corner=0.0, shift: float = 0.0) -> np.ndarray:
    """Unit triangle wave at ``x = u - shift``: ``tri(0) = 0``, ``tri(0.25) = 1``, ``tri(0.75) = -1``, period 1.

    Args:
        u: pattern parameter [loops], any shape.
        corner: half-width of the parabolic corner blend [loops], ``0 <= corner < 0.125``: one
            number for every corner, or an array of half-widths per quarter loop of ``u``
            (:func:`corner_quarters`): the corner at ``u = q/4`` is blended over ``corner[q]``
            (indices beyond the array take its end values). Each stroke between two corners is
            rescaled so that both reach their apex (``±1``) whatever their blends.
        shift: [loops], the wave's offset in ``u`` (the Triangular ``U1`` is ``tri(u - 1/4)``).
    """
    x = np.asarray(u, dtype=float) - shift
    if np.ndim(corner) == 0:
        corner = float(corner)
        d = np.abs(np.mod(x + 0.25, 1.0) - 0.5)  # 0 at the peaks (tri = 1), 0.5 at the troughs
        if corner <= 0.0:
            return 1.0 - 4.0 * d
        if corner >= 0.125:
            raise ValueError("corner half-width must be < 0.125 loop")
        near_peak = d < 0.25
        e = np.where(near_peak, d, 0.5 - d)  # distance to the nearest corner [loops]
        e = np.where(e < corner, (e * e + corner * corner) / (2.0 * corner), e)
        h = np.where(near_peak, e, 0.5 - e)
        return (1.0 - 4.0 * h) / (1.0 - 2.0 * corner)
    c = np.asarray(corner, dtype=float)
    if c.ndim != 1 or not len(c) or np.any(c < 0) or np.any(c >= 0.125):
        raise ValueError("corner half-widths must be a 1-D array in [0, 0.125) loop")
    k = np.floor((x - 0.25) / 0.5)  # the corner before x: corner k at x = 0.25 + k/2 (even: a peak)
    xa = 0.25 + 0.5 * k
    qa = np.rint(4.0 * (xa + shift)).astype(np.int64)
    da = c[np.clip(qa, 0, len(c) - 1)]
    db = c[np.clip(qa + 2, 0, len(c) - 1)]
    sa = 1.0 - 2.0 * np.mod(k, 2.0)  # +1 leaving a peak, -1 leaving a trough
    ea = x - xa  # distance from the corner before [loops], 0 <= ea < 0.5
    eb = 0.5 - ea  # to the corner after
    with np.errstate(divide="ignore", invalid="ignore"):
        ea_b = np.where(ea < da, (ea * ea + da * da) / (2.0 * np.where(da > 0, da, 1.0)), ea)
        eb_b = np.where(eb < db, (eb * eb + db * db) / (2.0 * np.where(db > 0, db, 1.0)), eb)
    raw = np.where(ea < da, sa * (1.0 - 4.0 * ea_b), np.where(eb < db, -sa * (1.0 - 4.0 * eb_b), sa * (1.0 - 4.0 * ea)))
    alpha = 1.0 / (1.0 - da - db)  # maps the stroke's raw apexes sa(1 - 2da), -sa(1 - 2db) to +-1
    return alpha * raw + sa * alpha * (da - db)


def corner_quarters(kind: str, loops: int) -> np.ndarray:
    """Quarter-loop indices ``q`` (corner at ``u = q/4``) of a pass's corners, ``0 <= u <= loops``."""
    return np.array([q for q in range(4 * loops + 1) if (q / 4) % 1.0 in corner_parameters(kind)], dtype=np.int64)


def corner_widths(kind: str, loops: int, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(quarters, half-widths)`` of a pass's corners from per-quarter-loop ``widths`` [loops] (as
    :func:`tri` reads them: indices beyond the array take its end values)."""
    q = corner_quarters(kind, loops)
    return q, np.asarray(widths, dtype=float)[np.clip(q, 0, len(widths) - 1)]


def corner_radius(R: float, halfwidth: float) -> float:
    """Rounding radius ``v²/A`` [m] of a blend of half-width ``halfwidth`` [loops] on amplitude ``R`` [m].

    The blended wave is rescaled by ``1/(1 - 2δ)`` to keep its amplitude, so at constant ``du/dt``
    the stroke speed along the tool axis is ``v = 4R/((1 - 2δ) T)`` and the blend reverses it over
    ``2δT`` seconds with ``A = 4R/((1 - 2δ) δ T²)``: ``v²/A = 4Rδ/(1 - 2δ)`` (independent of ``T``).
    """
    return 4.0 * R * halfwidth / (1.0 - 2.0 * halfwidth) if halfwidth > 0 else 0.0


def corner_halfwidth(radius: float, R: float) -> float:
    """Blend half-width ``δ`` [loops] for a corner rounding radius ``radius`` [m] on amplitude ``R`` [m]:
    the inverse of :func:`corner_radius`, ``δ = ρ / (4R + 2ρ)``. Capped at 0.12 loop (blends must not
    overlap)."""
    return float(min(radius / (4.0 * R + 2.0 * radius), 0.12)) if radius > 0 else 0.0


def pattern_uv(kind: str, u, R: float, a: float, corner=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pattern coordinates ``(U1, U2)`` [m] at ``u`` [loops] (vectorised).

    Args:
        kind: ``trochoid``, ``spade`` or ``triangular``.
        R: half amplitude along the tool axis [m].
        a: feed per loop in the pattern plane [m].
        corner: corner blend half-width [loops] for the triangle waves (ignored by the trochoid):
            one number, or per quarter loop (see :func:`tri`).
    """
    u = np.asarray(u, dtype=float)
    if kind == "trochoid":
        return R * (1.0 - np.cos(2 * np.pi * u)) + a * u, -R * np.sin(2 * np.pi * u)
    if kind == "spade":
        return R * (1.0 - np.cos(2 * np.pi * u)) + a * u, -R * tri(u, corner)
    if kind == "triangular":
        return R * (1.0 + tri(u, corner, shift=0.25)) + a * u, -R * tri(u, corner)
    raise ValueError(f"unknown pattern {kind!r}; expected one of {', '.join(PATTERNS)}")


def corner_parameters(kind: str) -> tuple[float, ...]:
    """Values of ``u mod 1`` [loops] where the pattern has a slope discontinuity (unrounded)."""
    return {"trochoid": (), "spade": (0.25, 0.75), "triangular": (0.0, 0.25, 0.5, 0.75)}[kind]


# ----------------------------------------------------------------- analytic densities


def wear_density(kind: str, v, R: float) -> np.ndarray:
    """Analytic density of ``U2`` over a loop (tool wear along the tool axis) [1/m].

    Trochoid: arcsine law ``1/(π sqrt(R² - v²))`` on ``(-R, R)``; Spade and Triangular: ``1/(2R)``.
    """
    v = np.asarray(v, dtype=float)
    inside = np.abs(v) < R
    if kind == "trochoid":
        with np.errstate(divide="ignore", invalid="ignore"):
            p = 1.0 / (np.pi * np.sqrt(R * R - v * v))
        return np.where(inside, p, 0.0)
    if kind in ("spade", "triangular"):
        return np.where(inside, 1.0 / (2 * R), 0.0)
    raise ValueError(f"unknown pattern {kind!r}")


def covering_density(kind: str, v, R: float, a: float) -> np.ndarray:
    """Analytic density of ``U1`` over the first half loop ``u in [0, 1/2]`` [1/m] (eq. 13 / 14).

    ``v`` spans ``[0, 2R + a/2]``. Trochoid and Spade: ``p(v) = 2 / (2πR sin 2πu + a)`` at
    ``v = U1(u)`` (``U1`` is monotonic there since ``a > 0``); Triangular: ``2 / (4R + a)``.
    """
    v = np.asarray(v, dtype=float)
    vmax = 2 * R + a / 2
    inside = (v > 0) & (v < vmax)
    if kind == "triangular":
        return np.where(inside, 2.0 / (4 * R + a), 0.0)
    if kind in ("trochoid", "spade"):
        u = _invert_monotonic(lambda x: R * (1 - np.cos(2 * np.pi * x)) + a * x, np.clip(v, 0, vmax), 0.0, 0.5)
        return np.where(inside, 2.0 / (2 * np.pi * R * np.sin(2 * np.pi * u) + a), 0.0)
    raise ValueError(f"unknown pattern {kind!r}")


def periodic_covering(kind: str, v, R: float, a: float, corner: float = 0.0, n: int = 20000) -> np.ndarray:
    """Steady-state density of ``U1 mod a`` over many loops [1/m], normalised on ``[0, a)``.

    Over many loops the covering along the carrier is the periodic sum of the single-loop
    density with period ``a``; it is not automatically uniform (docs/design.md §2), so it is computed here
    from ``n`` time-uniform samples of one loop.
    """
    u = (np.arange(n) + 0.5) / n
    U1, _ = pattern_uv(kind, u, R, a, corner)
    hist, edges = np.histogram(np.mod(U1, a), bins=200, range=(0, a), density=True)
    centres = 0.5 * (edges[1:] + edges[:-1])
    return np.interp(np.mod(np.asarray(v, float), a), centres, hist, period=a)


def _invert_monotonic(f, y, lo, hi, iters=60):
    """Bisection inverse of an increasing function ``f`` on ``[lo, hi]`` (vectorised)."""
    a = np.full_like(y, lo, dtype=float)
    b = np.full_like(y, hi, dtype=float)
    for _ in range(iters):
        m = 0.5 * (a + b)
        below = f(m) < y
        a = np.where(below, m, a)
        b = np.where(below, b, m)
    return 0.5 * (a + b)
