"""The removal map on the unwrapped surface of a mesh part: over the carrier's coordinates (arc
length along each pass, surface distance across the passes), its values the analysis grid's."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from conftest import write_cell

from robotpolish.analysis.grid import surface_grid
from robotpolish.cell.parse import load_cell
from robotpolish.outputs.figure_unwrapped import pass_sides, unwrapped_axes, unwrapped_map
from robotpolish.planning.toolpath import build_toolpath
from robotpolish.runtime.heavy import pyplot

SMALL = {"carrier.passes": 3, "pattern.samples_per_loop": 24, "export.formats": ["csv"]}


@pytest.fixture(scope="module")
def wrap(tmp_path_factory):
    """(cell, toolpath, grid) of the 180 deg wrap (radius 35 mm about x), three passes 5 mm apart around it."""
    cell = load_cell(write_cell(tmp_path_factory.mktemp("wrap"), SMALL, base="parts/wrap.yaml"))
    return cell, build_toolpath(cell), surface_grid(cell)


def test_the_wrap_unwrapped_keeps_its_surface_distances(wrap):
    """A field equal to the arc length around the wrap's axis reads, on the unwrapped map, as its
    y plus a constant (to a grid step); the passes sit one surface step-over (5 mm) apart; each runs
    its carrier's arc length; the map reaches R = 12 mm beyond them."""
    cell, toolpath, g = wrap
    Rw, tw = g.part[:3, :3], g.part[:3, 3]
    P = (np.nan_to_num(g.points) - tw) @ Rw
    arc = np.where(g.valid, 0.035 * np.arctan2(P[..., 1], P[..., 2]), np.nan)  # [m] around x, from +z
    um = unwrapped_map(g, arc, toolpath)
    np.testing.assert_allclose(um.passes, [0.0, 5e-3, 10e-3], atol=5e-6)
    lengths = sorted(geo.carrier.length for geo in toolpath.geometries)
    np.testing.assert_allclose(sorted(um.lengths), lengths, rtol=1e-12)
    assert list(um.index) == [0, 1, 2] and (um.direction == 1).all() and np.allclose(um.start, 0.0, atol=1e-9)
    assert (um.side == 0).all() and (um.rows == 0).all()  # one side: no strip, the layout as before
    margin, px = cell.pattern.R, um.pixel
    assert um.x[0] - px / 2 == pytest.approx(-margin) and um.y[0] - px / 2 == pytest.approx(-margin)
    assert um.x[-1] + px / 2 == pytest.approx(max(lengths) + margin, abs=px)
    assert um.y[-1] + px / 2 == pytest.approx(10e-3 + margin, abs=px)
    ok = np.isfinite(um.values)
    Y = np.broadcast_to(um.y[:, None], um.values.shape)
    offset = um.values[ok] - Y[ok]
    assert np.abs(offset - np.median(offset)).max() < g.spacing
    # every pixel over the part (60 mm long about x, the passes 3 mm in from its ends) is on the grid
    over = (um.x > -2e-3) & (um.x < max(lengths) + 2e-3)
    assert ok[:, over].all()
    assert not ok[:, um.x < -4e-3].any()  # beyond the part's end: grey
    # nodes facing the other way (the far side of a blade, a few mm behind) never lend their values
    from dataclasses import replace

    assert np.isnan(unwrapped_map(replace(g, normals=-g.normals), arc, toolpath).values).all()


def test_the_unwrapped_removal_shows_the_passes_and_the_report_draws_it(wrap):
    """The analysis' own removal, unwrapped: across the steady middle of the passes it peaks within a
    pixel of each pass and dips between them; the figure is drawn for the mesh part only."""
    from robotpolish.analysis.motion import ToolMotion
    from robotpolish.analysis.summary import analyse
    from robotpolish.outputs.figures import analysis_figures
    from robotpolish.planning.toolpath import pass_geometries

    cell, toolpath, _ = wrap
    an = analyse(ToolMotion.from_toolpath(toolpath), cell, pass_geometries(cell), contact=True)
    cm = an.contact
    um = unwrapped_map(cm.grid, np.where(cm.grid.valid, cm.removal, np.nan), toolpath)
    steady = (um.x > 15e-3) & (um.x < 40e-3)
    profile = np.nanmean(um.values[:, steady], axis=1)
    peaks = [i for i in range(1, len(profile) - 1) if profile[i] >= profile[i - 1] and profile[i] > profile[i + 1]
             and profile[i] > 0.9 * profile.max()]
    np.testing.assert_allclose(um.y[peaks], um.passes, atol=um.pixel)
    between = np.abs(um.y - 2.5e-3) < 1.5e-3
    assert profile[between].min() < 0.85 * profile.max()  # the stripe between passes 0 and 1
    figs = {f.name: f for f in analysis_figures(an, toolpath)}
    png = figs["triangular-removal-unwrapped.png"].png
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and struct.unpack(">II", png[16:24]) == (880, 550)  # 8 x 5 in, 110 dpi


def test_analytic_surfaces_keep_their_map(tmp_path):
    cell = load_cell(write_cell(tmp_path, {**SMALL, "carrier.passes": 2}))  # the plate: a plane
    g = surface_grid(cell)
    assert unwrapped_map(g, np.zeros(g.shape), build_toolpath(cell)) is None


def _straight_passes(points, normals, across, length=0.1, n=41):
    """Samples ``(s, P, t, v, n)`` of straight passes along x through ``points`` (k, 3) [m]."""
    s = np.linspace(0.0, length, n)
    t = np.broadcast_to([1.0, 0.0, 0.0], (n, 3))
    return [(s, np.asarray(p) + s[:, None] * t, t, np.broadcast_to(v, (n, 3)), np.broadcast_to(nz, (n, 3)))
            for p, nz, v in zip(points, normals, across)]


def test_passes_are_on_one_side_when_neighbours_face_the_same_way():
    """A 200 deg wrap (radius 20 mm, 21 passes 10 deg apart along its axis) is one side, though its
    outer passes face 160 deg apart; a slab 8 mm thick with passes 6 mm apart on each face is two,
    in whatever order the passes come; side 1 holds the first pass."""
    th = np.radians(np.arange(-100.0, 101.0, 10.0))
    ring = np.stack([np.zeros_like(th), np.sin(th), np.cos(th)], -1)
    wrap = _straight_passes(0.02 * ring, ring, np.stack([0 * th, np.cos(th), -np.sin(th)], -1))
    assert np.dot(ring[0], ring[-1]) < -0.9 and list(pass_sides(wrap)) == [0] * 21
    y = np.array([-6e-3, 0.0, 6e-3])
    top = _straight_passes(np.stack([0 * y, y, 0 * y + 4e-3], -1), [(0, 0, 1.0)] * 3, [(0, 1.0, 0)] * 3)
    bottom = _straight_passes(np.stack([0 * y, y[::-1], 0 * y - 4e-3], -1), [(0, 0, -1.0)] * 3, [(0, -1.0, 0)] * 3)
    assert list(pass_sides(top + bottom)) == [0, 0, 0, 1, 1, 1]
    mixed = [bottom[0], top[0], bottom[1], top[1], bottom[2], top[2]]
    assert list(pass_sides(mixed)) == [0, 1, 0, 1, 0, 1]


def test_the_two_sided_blade_unwraps_side_above_side(tmp_path):
    """The blade (8 mm thick) with two passes on each side, 6 mm apart: side 1 (passes 0, 1) at
    y = 0 and 6 mm, side 2 (passes 2, 3) above it, its passes 6 mm apart too, the bands (each R = 12
    mm beyond its passes) parted by a white strip one step-over wide; the root at the same x on both
    sides; a pixel takes only a node facing its side's way (here the grid's n_z: > 0 on side 1, < 0 on
    side 2, where a grid reaches it)."""
    cell = load_cell(write_cell(tmp_path, {**SMALL, "carrier.passes": 2}, base="parts/blade.yaml"))
    toolpath, g = build_toolpath(cell), surface_grid(cell)
    Rw = g.part[:3, :3]
    nz = np.where(g.valid, (np.nan_to_num(g.normals) @ Rw)[..., 2], np.nan)
    um = unwrapped_map(g, nz, toolpath)
    assert list(um.index) == [0, 1, 2, 3] and list(um.side) == [0, 0, 1, 1]
    np.testing.assert_allclose(np.diff(um.passes)[[0, 2]], 6e-3, rtol=0.03)  # across: the surface step-over
    strip = um.passes[2] - um.passes[1] - 2 * 12e-3  # between the bands' edges
    assert strip == pytest.approx(np.diff(um.passes)[0], rel=1e-9)
    gap = um.y[um.rows < 0]
    assert len(gap) >= 6 and np.isnan(um.values[um.rows < 0]).all()
    assert um.y[um.rows == 0].max() < gap.min() and gap.max() < um.y[um.rows == 1].min()  # never interleaved
    assert um.y[um.rows == 0].max() == pytest.approx(um.passes[1] + 12e-3, abs=um.pixel)
    roots = []
    for geo, x0, d, L in zip(toolpath.geometries, um.start, um.direction, um.lengths):
        ends = geo.carrier.evaluate(np.array([0.0, L]))[0][:, 0]  # part x at s = 0 and at the end
        roots.append(x0 + d * L * int(np.argmin(ends)))
    assert np.ptp(roots) < 1e-3
    one, two = um.values[um.rows == 0], um.values[um.rows == 1]
    over = (um.x > 0.0) & (um.x < um.lengths.max())
    assert np.isfinite(one[:, over]).mean() > 0.9 and (one[np.isfinite(one)] > 0.5).all()
    assert not (two[np.isfinite(two)] > 0).any()
    fig, ax = pyplot().subplots()
    unwrapped_axes(fig, ax, um, "n_z", "blade", 1.0)
    labels = [t.get_text().strip() for t in ax.texts]
    assert "side 1: passes 0-1" in labels and "side 2: passes 2-3" in labels
    assert len(ax.patches) == 1  # the white strip between the bands, in mm
    (white,) = ax.patches
    ys = ax.transData.inverted().transform(white.get_transform().transform(white.get_path().vertices))[:, 1]
    edges = np.array([gap.min() - um.pixel / 2, gap.max() + um.pixel / 2]) * 1e3
    np.testing.assert_allclose([ys.min(), ys.max()], edges)
    pyplot().close(fig)
