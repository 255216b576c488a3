"""Carrier smoothing, surfaces and the composed toolpath (docs/design.md §2–3)."""

import numpy as np
import pytest
from conftest import CELLS

from robotpolish.cell.parse import load_cell
from robotpolish.errors import CellError
from robotpolish.model.surfaces import CarrierPoints
from robotpolish.planning.carrier import read_cldata, read_points_csv, smooth
from robotpolish.planning.toolpath import build_toolpath, pass_geometries


def _wavy_carrier():
    t = np.linspace(0, 1, 9)
    P = np.column_stack([0.1 * t, 0.01 * np.sin(5 * t), 0.004 * t**2])
    V = np.tile([0, 1.0, 0], (len(t), 1))
    return CarrierPoints(P, V), np.tile([0, 0, 1.0], (len(t), 1))


def test_quintic_carrier_passes_through_every_point_and_is_c2():
    raw, normals = _wavy_carrier()
    c = smooth(raw, normals)
    np.testing.assert_allclose(c.spline(c.knots), raw.points, atol=1e-12)
    h = 1e-7
    for w in c.knots[1:-1]:  # continuity of first and second derivative across each knot
        for order, tol in ((1, 1e-5), (2, 1e-3)):
            left, right = c.spline(w - h, order), c.spline(w + h, order)
            scale = np.linalg.norm(c.spline(w, order)) + 1
            assert np.linalg.norm(left - right) / scale < tol
    assert c.spline.k == 5


def test_arc_length_reparametrisation_is_uniform():
    raw, normals = _wavy_carrier()
    c = smooth(raw, normals)
    s = np.linspace(0, c.length, 2001)
    p, _, _, _ = c.evaluate(s)
    # measure the chord of each step on a much finer sampling of the curve
    fine = np.linspace(0, c.length, 200001)
    pf, _, _, _ = c.evaluate(fine)
    seg = np.linalg.norm(np.diff(pf, axis=0), axis=1).reshape(2000, 100).sum(axis=1)
    np.testing.assert_allclose(seg, c.length / 2000, rtol=1e-4)


def test_w_of_s_inverts_the_arc_length():
    raw, normals = _wavy_carrier()
    c = smooth(raw, normals)
    s = np.random.default_rng(1).uniform(0, c.length, 20000)
    w = c.w_of_s(s)
    assert c.hermite_error > 1e-12  # the table's Hermite guess alone is ~5e-8 m off: Newton follows
    assert np.abs(c.arc_length(w) - s).max() < 1e-12
    assert np.all(np.diff(c.w_of_s(np.sort(s))) >= 0)
    # a straight carrier: the guess is exact and is the answer
    g = pass_geometries(load_cell(CELLS / "plate.yaml"))[0].carrier
    assert g.hermite_error <= 1e-12
    s = np.linspace(0, g.length, 5001)
    assert np.abs(g.arc_length(g.w_of_s(s)) - s).max() < 1e-12


def test_flat_plate_tcp_height_and_pitch():
    cell = load_cell(CELLS / "plate.yaml")
    tp = build_toolpath(cell)
    r, d0 = cell.tool.radius, cell.tool.penetration
    z_surface = cell.workpiece.pose.xyz[2]
    spl = cell.pattern.samples_per_loop
    for p in tp.passes:
        np.testing.assert_allclose(p.positions[:, 2] - z_surface, r - d0, atol=1e-12)
        np.testing.assert_allclose(np.abs(p.axes[:, 1]), 1, atol=1e-12)  # tool axis along ±y, tangent
        # one pitch per loop along the carrier (x) at integer u, where U2 = 0 and U1 = a*u
        x = p.positions[::spl, 0]
        np.testing.assert_allclose(np.diff(x), cell.pattern.pitch, atol=1e-9)
        # the pattern stays inside the plate minus the margin
        part = p.positions - cell.workpiece.pose.xyz
        lx, ly = np.array(cell.workpiece.surface.size) / 2 - cell.carrier.margin
        assert np.all(np.abs(part[:, 0]) <= lx + 1e-9) and np.all(np.abs(part[:, 1]) <= ly + 1e-9)
    # the along-tool-axis excursion is U2 (metric, eq. 5)
    p = tp.passes[0]
    np.testing.assert_allclose(p.positions[:, 1] - p.positions[0, 1], p.U2, atol=1e-12)


@pytest.mark.parametrize("surface", [
    {"type": "cylinder", "radius": 150, "length": 120, "angle": 60},
    {"type": "sphere", "radius": 150, "angle": 25},
])
def test_curved_surfaces_offset_and_tangent_axis(cell_file, surface):
    cell = load_cell(cell_file({"workpiece.surface": surface, "carrier.step_over": 20}))
    tp = build_toolpath(cell)
    assert len(tp.passes) >= 2
    r, d0 = cell.tool.radius, cell.tool.penetration
    for p in tp.passes:
        np.testing.assert_allclose(np.linalg.norm(p.positions - p.contacts - p.U2[:, None] * p.axes, axis=1),
                                   r - d0, atol=1e-9)
        np.testing.assert_allclose(np.sum(p.axes * p.normals, axis=1), 0, atol=1e-9)  # tangent
        centre = cell.workpiece.pose.xyz
        dist = np.linalg.norm(p.contacts - centre if surface["type"] == "sphere"
                              else (p.contacts - centre)[:, 1:], axis=1)
        np.testing.assert_allclose(dist, 0.150, atol=1e-9)  # contacts on the surface


def test_mesh_knee_cell_has_six_passes_on_the_surface():
    cell = load_cell(CELLS / "knee.yaml")
    tp = build_toolpath(cell)
    assert len(tp.passes) == 6
    A, B, C = 0.090, 0.060, 0.030
    for p in tp.passes:
        q = p.contacts - cell.workpiece.pose.xyz
        z = C * np.sqrt(1 - (q[:, 0] / A) ** 2 - (q[:, 1] / B) ** 2) - C
        assert np.abs(q[:, 2] - z).max() < 0.05e-3  # on the faceted ellipsoid within 0.05 mm
        assert p.loops == 25


def test_points_csv_and_apt_import(tmp_path, cell_file):
    csv = tmp_path / "carrier.csv"
    rows = ["x,y,z,i,j,k"] + [f"{x},-10,0,0,1,0" for x in range(-50, 51, 10)] + [""] + \
           [f"{x},10,0,0,1,0" for x in range(-50, 51, 10)]
    csv.write_text("\n".join(rows) + "\n")
    passes = read_points_csv(csv, 1e-3)
    assert len(passes) == 2 and len(passes[0].points) == 11
    cls = tmp_path / "part.cls"
    cls.write_text("PARTNO/KNEE\nUNITS/MM\nMULTAX\nCUTTER/32.0\n$$ PASS 1\n"
                   + "".join(f"GOTO/{x}.0,-10.0,$\n0.0,0.0,1.0,0.0\n" for x in range(-50, 51, 10))
                   + "RAPID\n" + "".join(f"GOTO/{x}.0,10.0,0.0,0.0,1.0,0.0\n" for x in range(-50, 51, 10))
                   + "FINI\n")
    apt = read_cldata(cls, 1e-3)
    assert len(apt) == 2
    np.testing.assert_allclose(apt[0].points, passes[0].points)
    for carrier in ({"type": "points", "file": str(csv)}, {"type": "cldata", "file": str(cls)}):
        tp = build_toolpath(load_cell(cell_file({"carrier": carrier})))
        assert len(tp.passes) == 2
        np.testing.assert_allclose(tp.passes[0].positions[:, 2] - 0.2, 0.0158, atol=1e-12)


def test_a_pass_column_and_pass_comments_split_the_imported_passes(tmp_path):
    csv = tmp_path / "p.csv"
    csv.write_text("pass,x,y,z,i,j,k\n" + "".join(f"{p},{x},0,0,0,0,1\n" for p in (0, 1) for x in (0, 10, 20))
                   + "# a comment\n")
    got = read_points_csv(csv, 1e-3)
    assert [len(c.points) for c in got] == [3, 3]
    np.testing.assert_allclose(got[1].points[:, 0], [0.0, 0.01, 0.02])
    cls = tmp_path / "c.cls"
    cls.write_text("$$ PASS 1\nGOTO/0,0,0,0,0,1\nGOTO/10,0,0,0,0,1\n$$ PASS 2\nGOTO/0,5,0,$\n0,0,1\n"
                   "GOTO/10,5,0,0,0,1\n")
    got = read_cldata(cls, 1e-3)
    assert [len(c.points) for c in got] == [2, 2] and got[1].points[0, 1] == pytest.approx(0.005)
    # an error names the record's first line (a continued record: where it starts)
    cls.write_text("GOTO/0,0,0,0,0,1\nGOTO/1,$\nx,0,0,0,1\n")
    with pytest.raises(CellError, match="malformed GOTO") as err:
        read_cldata(cls, 1e-3)
    assert err.value.line == 2
    csv.write_text("x,y,z,i,j,k\n0,0,0,0,0,1\n0,0,0,0,1\n")
    with pytest.raises(CellError, match="expected 6 values") as err:
        read_points_csv(csv, 1e-3)
    assert err.value.line == 3


def test_pass_geometry_matches_samples():
    cell = load_cell(CELLS / "plate.yaml")
    g = pass_geometries(cell)[0]
    p = g.sample(cell.pattern.samples_per_loop)
    np.testing.assert_allclose(g.evaluate(p.u)["positions"], p.positions)
