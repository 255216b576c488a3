"""The three elementary patterns against the analytic densities of docs/design.md §2."""

import numpy as np
import pytest

from robotpolish.planning.patterns import PATTERNS, corner_halfwidth, covering_density, pattern_uv, tri, wear_density

R, A = 0.012, 0.006


def test_triangle_wave_and_phase():
    assert tri(np.array([0, 0.25, 0.5, 0.75, 1.0])) == pytest.approx([0, 1, 0, -1, 0], abs=1e-12)
    for kind in PATTERNS:
        U1, U2 = pattern_uv(kind, np.array([0.0]), R, A)
        assert U1[0] == pytest.approx(0, abs=1e-15) and U2[0] == pytest.approx(0, abs=1e-15)


@pytest.mark.parametrize("kind", PATTERNS)
def test_one_loop_is_one_unit_of_u(kind):
    u = np.linspace(0, 3, 301)
    U1, U2 = pattern_uv(kind, u, R, A)
    U1b, U2b = pattern_uv(kind, u + 1, R, A)
    np.testing.assert_allclose(U1b - U1, A, atol=1e-12)  # one feed a per loop
    np.testing.assert_allclose(U2b, U2, atol=1e-12)  # periodic along the tool axis
    assert U2.min() == pytest.approx(-R) and U2.max() == pytest.approx(R)


def test_triangular_is_eq_15():
    u = np.linspace(0, 2, 1001)
    f = np.mod(u, 1)
    expected = np.where(f < 0.5, 4 * R * f, 4 * R * (1 - f)) + A * u
    np.testing.assert_allclose(pattern_uv("triangular", u, R, A)[0], expected, atol=1e-12)


def _hist(x, lo, hi, bins):
    h, e = np.histogram(x, bins=bins, range=(lo, hi), density=True)
    return h, 0.5 * (e[1:] + e[:-1])


@pytest.mark.parametrize("kind", PATTERNS)
def test_wear_density(kind):
    """Time-uniform samples of U2 over one loop follow the arcsine law (trochoid) or 1/(2R)."""
    u = (np.arange(400_000) + 0.5) / 400_000
    _, U2 = pattern_uv(kind, u, R, A)
    h, c = _hist(U2, -R, R, 40)
    p = wear_density(kind, c, R)
    inner = np.abs(c) < 0.85 * R  # the arcsine law is singular at the ends; compare bins away from them
    np.testing.assert_allclose(h[inner], p[inner], rtol=0.02)
    if kind != "trochoid":
        np.testing.assert_allclose(h, 1 / (2 * R), rtol=0.01)
    assert np.trapezoid(wear_density(kind, np.linspace(-R, R, 200001), R), np.linspace(-R, R, 200001)) \
        == pytest.approx(1, abs=0.01)


@pytest.mark.parametrize("kind", PATTERNS)
def test_first_half_loop_covering_density(kind):
    """U1 over u in [0, 1/2] follows eq. 13 (trochoid, Spade) or the constant of eq. 14 (Triangular)."""
    u = (np.arange(400_000) + 0.5) / 400_000 * 0.5
    U1, _ = pattern_uv(kind, u, R, A)
    vmax = 2 * R + A / 2
    h, c = _hist(U1, 0, vmax, 40)
    # bin averages of the analytic density (it varies steeply near the ends of the half loop)
    width = vmax / 40
    sub = c[:, None] + width * ((np.arange(200) + 0.5) / 200 - 0.5)[None, :]
    p = covering_density(kind, sub, R, A).mean(axis=1)
    np.testing.assert_allclose(h, p, rtol=0.01)
    if kind == "triangular":
        np.testing.assert_allclose(h, 1 / vmax, rtol=0.01)
    else:  # the trochoid dwells at the ends of the half loop: the density there is 2/a, mid-way 2/(2πR + a)
        assert p[0] > 3 * p[len(p) // 2]


def test_corner_rounding_keeps_amplitude_and_rounds():
    d = corner_halfwidth(0.002, R)
    assert d == pytest.approx(0.002 / (4 * R + 2 * 0.002))  # ρ = 4Rδ / (1 - 2δ)
    u = np.linspace(0, 1, 20001)
    w = tri(u, d)
    assert w.max() == pytest.approx(1, abs=1e-6) and w.min() == pytest.approx(-1, abs=1e-6)
    slope = np.diff(w) / np.diff(u)
    assert np.abs(np.diff(slope)).max() < 0.05  # no slope jump: the corner is rounded
    # acceleration at constant du/dt equals v^2 / radius: d2(R*tri)/du2 = (4R)^2 / (4 R d) / R ... in loops
    acc = np.abs(np.diff(R * w, 2)).max() / (u[1] - u[0]) ** 2
    # the stroke speed is 4R / (1 - 2δ) per loop: v² / A = the radius asked for
    assert acc == pytest.approx((4 * R / (1 - 2 * d)) ** 2 / 0.002, rel=0.01)
