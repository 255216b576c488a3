"""The contact grid of a free-form mesh in charts: the whole surface, once, and the contact across
the charts' borders as on the analytic surface."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.spatial import cKDTree

from robotpolish.analysis.charts import chart_directions
from robotpolish.analysis.contact import ContactModel, contact_map
from robotpolish.analysis.grid import surface_grid
from robotpolish.analysis.summary import ideal_motion
from robotpolish.cell import load_cell
from robotpolish.model.surfaces import make_surface

PARTS = Path(__file__).resolve().parent.parent / "cells" / "parts"
sys.path.insert(0, str(PARTS))
import make_parts  # noqa: E402  (the parts' generator script)

WRAP = """
name: wrap220
units: mm
robot: {model: ur10}
tool: {mount: {xyz: [0, 0, 150], rpy: [0, 90, 0]}, radius: 16, length: 32, penetration: 0.2, spindle_rpm: 3000}
workpiece:
  pose: {xyz: [650, 0, 250], rpy: [0, 0, 0]}
  surface: SURFACE
carrier: {type: raster, direction: x, step_over: 12, passes: 9, margin: 3}
pattern: {type: triangular, R: 12, a: 6, pitch: 2.5, samples_per_loop: 24}
process: {loop_time: 0.6, approach: 20}
export: {formats: [csv]}
"""


def _area(V, F) -> float:
    tri = V[F]
    return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())


@pytest.fixture(scope="module")
def wraps(tmp_path_factory):
    """The 220° wrap as the analytic cylinder and as a mesh (not a height field: charts)."""
    d = tmp_path_factory.mktemp("wrap220")
    make_parts.wrap(n_th=221, span_deg=220.0).export(d / "wrap220.stl")
    (d / "cyl.yaml").write_text(WRAP.replace("SURFACE", "{type: cylinder, radius: 35, length: 60, angle: 220}"))
    (d / "mesh.yaml").write_text(WRAP.replace("SURFACE", "{type: mesh, file: wrap220.stl}"))
    return load_cell(d / "cyl.yaml"), load_cell(d / "mesh.yaml")


def test_the_charts_grid_the_whole_mesh_once(wraps):
    cell = wraps[1]
    surf = make_surface(cell.workpiece.surface, cell.length_scale)
    g = surface_grid(cell)
    assert len(g.charts) >= 2 and g.lattice is None
    # the owned nodes' area is the mesh's, and every node lies on the cylinder
    assert g.area[g.valid].sum() == pytest.approx(_area(surf.V, surf.F), rel=0.02)
    q = (g.points[g.valid] - g.part[:3, 3]) @ g.part[:3, :3]
    assert np.abs(np.hypot(q[:, 1], q[:, 2]) - 0.035).max() < 1e-5
    # no point of the surface is owned twice: owned nodes of two charts are never closer than the step
    owned = [c.grid.points[c.owned] for c in g.charts]
    for i in range(len(owned)):
        for j in range(i + 1, len(owned)):
            dist = cKDTree(owned[j]).query(owned[i])[0]
            assert np.mean(dist < 0.25 * g.spacing) < 0.01


def test_the_blade_has_two_sides_facing_away():
    V, F = np.asarray(make_parts.blade().vertices), np.asarray(make_parts.blade().faces)
    tri = V[F]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    areas = 0.5 * np.linalg.norm(cr, axis=1)
    D, owner = chart_directions(cr / (2 * areas[:, None]), areas)
    share = np.bincount(owner, weights=areas, minlength=len(D)) / areas.sum()
    big = np.argsort(share)[::-1][:2]
    assert share[big].sum() > 0.9
    assert D[big[0]] @ D[big[1]] < -0.9  # the blade's two sides
    assert np.all(np.einsum("ij,ij->i", cr / (2 * areas[:, None]), D[owner]) > np.cos(np.radians(50.0)))


def test_contact_across_the_charts_as_on_the_analytic_wrap(wraps):
    cyl, mesh = wraps
    motion = ideal_motion(cyl)
    model = ContactModel.from_cell(cyl)
    ca = contact_map(motion, surface_grid(cyl), cyl.tool, model)
    cm = contact_map(motion, surface_grid(mesh), mesh.tool, model)
    assert len(cm.grid.charts) >= 2
    assert cm.metrics["contact_time_s"] == pytest.approx(ca.metrics["contact_time_s"], rel=1e-3)
    ga, gm = ca.grid, cm.grid
    load_a = float(np.sum(ca.removal * ga.area))
    assert float(np.sum(cm.removal * gm.area)) == pytest.approx(load_a, rel=0.02)
    assert np.sum(cm.tool_wear) == pytest.approx(np.sum(ca.tool_wear), rel=0.02)
    # node by node, where the analytic removal is well on, the charts' borders included: the analytic
    # grid (x along the axis, arc length round it) interpolated at the mesh's nodes
    assert ga.lattice is not None and ga.lattice.along_x
    q = (gm.points[gm.valid] - gm.part[:3, 3]) @ gm.part[:3, :3]
    at = np.stack([q[:, 0], 0.035 * np.arctan2(q[:, 1], q[:, 2])], -1)
    ra = RegularGridInterpolator((ga.a, ga.b), ca.removal, bounds_error=False, fill_value=np.nan)(at)
    rm = cm.removal[gm.valid]
    on = ra > 0.5 * np.nanmax(ra)
    rel = np.abs(rm[on] - ra[on]) / ra[on]
    assert on.sum() > 2000
    assert np.median(rel) < 0.015 and rel.max() < 0.04


def test_charted_contact_equals_the_brute_force_accumulation(wraps):
    """Every sample against every node the charts own (tests/test_contact_speed.py's reference). The
    removal under position control and the contact time are a node's own, wherever its footprint was
    integrated: within 1e-9 of their maxima. The dwell and the tool wear are scaled by each
    footprint's ``∫ δ dA``, which a chart sums over its own nodes and its margin's, the reference
    over the owners' nodes: two quadratures of a footprint about 36 nodes large, up to 7 % apart
    where it crosses a border, so within 8 % of their maxima, and the dwell's median within 0.1 %
    where it is over half its maximum."""
    from test_contact_speed import _brute_force

    cell = wraps[1]
    grid = surface_grid(cell)
    motion = ideal_motion(cell)
    model = ContactModel.from_cell(cell)
    cm = contact_map(motion, grid, cell.tool, model)
    removal, dwell, ctime, wear, force_time, contact_time = _brute_force(motion, grid, cell.tool, model)
    assert np.abs(cm.removal - removal).max() <= 1e-9 * removal.max()
    assert np.abs(cm.contact_time - ctime).max() <= 1e-9 * ctime.max()
    assert np.abs(cm.dwell - dwell).max() <= 0.08 * dwell.max()
    assert np.median(np.abs(cm.dwell - dwell)[dwell > 0.5 * dwell.max()]) <= 1e-3 * dwell.max()
    assert np.abs(cm.tool_wear - wear).max() <= 0.08 * wear.max()
    assert np.sum(cm.tool_wear) == pytest.approx(np.sum(wear), rel=0.01)
    assert cm.metrics["contact_time_s"] == pytest.approx(contact_time, rel=1e-9)


def test_every_chart_scales_a_footprint_by_its_home_charts_integral(wraps, monkeypatch):
    """A sample integrated beyond its home chart is given the ``∫ δ dA`` its home chart found, for
    every chart in any order (none computes its own where the home chart saw the footprint)."""
    import robotpolish.analysis.contact as contact

    cell = wraps[1]
    grid = surface_grid(cell)
    kept, given = {}, []
    inner = contact._fields

    def recorded(sub, samples, tool, model, chunk, home=None, norms=(None, None)):
        out = inner(sub, samples, tool, model, chunk, home, norms)
        if norms[1] is not None:
            kept["norm"] = norms[1][0]
        if norms[0] is not None:
            given.append(np.asarray(norms[0]))
        return out

    monkeypatch.setattr(contact, "_fields", recorded)
    contact_map(ideal_motion(cell), grid, cell.tool, ContactModel.from_cell(cell))
    seen = np.isfinite(kept["norm"])
    assert seen.mean() > 0.99
    others = np.concatenate(given)
    assert len(others) > 100 and np.isfinite(others).mean() > 0.99
