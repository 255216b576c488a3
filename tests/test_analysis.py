"""Analysis: realized wear, covering and removal (docs/design.md §5). Real computation on the example cells."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import CELLS

from robotpolish.analysis import (
    IDEAL_TOLERANCE,
    ContactModel,
    ToolMotion,
    advice,
    analyse,
    analysis_row,
    compare_table,
    contact_map,
    kinematic_densities,
    pattern_coordinates,
    surface_grid,
)
from robotpolish.analysis.region import stripe_ratio
from robotpolish.analysis.summary import even_wear_map, with_form
from robotpolish.cell.parse import load_cell
from robotpolish.cell.spec import SurfaceSpec
from robotpolish.outputs.figures import analysis_figures, compare_figure
from robotpolish.planning.patterns import covering_density, periodic_covering
from robotpolish.planning.toolpath import build_toolpath, pass_geometries

PATTERNS = ("trochoid", "spade", "triangular")


def _cell(name, pattern):
    return load_cell(CELLS / name).with_pattern(pattern)


def _ideal(cell):
    geoms = pass_geometries(cell)
    motion = ToolMotion.from_toolpath(build_toolpath(cell))
    return motion, geoms


def _bin_average(f, edges, n=400):
    """Bin averages of a bounded density ``f`` (midpoint rule on n points per bin)."""
    x = edges[:-1, None] + (np.arange(n)[None, :] + 0.5) / n * np.diff(edges)[:, None]
    return f(x).mean(axis=1)


def _tv(p, q, edges):
    return 0.5 * np.sum(np.abs(p - q) * np.diff(edges))


# ------------------------------------------------------------------ pattern coordinates and densities


def test_pattern_coordinates_recover_the_ideal_toolpath():
    cell = _cell("knee.yaml", "trochoid")
    tp = build_toolpath(cell)
    co = pattern_coordinates(ToolMotion.from_toolpath(tp), pass_geometries(cell))
    U1 = np.concatenate([p.U1 for p in tp.passes])
    U2 = np.concatenate([p.U2 for p in tp.passes])
    assert np.abs(co.U1 - U1).max() < 1e-6  # [m]
    assert np.abs(co.U2 - U2).max() < 1e-6
    assert np.abs(co.normal_offset).max() < 1e-6
    assert co.axis_error.max() < 1e-5


@pytest.mark.parametrize("pattern", PATTERNS)
def test_ideal_densities_match_analytic(pattern):
    """Wear: arcsine (trochoid) / uniform (Spade, Triangular); covering: eq. 13/14 and the periodic sum;
    total-variation distance below IDEAL_TOLERANCE (1 %) for wear and first-half covering, 2 % periodic."""
    cell = _cell("plate.yaml", pattern)
    motion, geoms = _ideal(cell)
    R, a = cell.pattern.R, cell.pattern.a
    kin = kinematic_densities(pattern_coordinates(motion, geoms), geoms, cell.process.loop_time)
    e = kin.wear_edges
    c = np.clip(e / R, -1, 1)
    F = 0.5 + np.arcsin(c) / np.pi if pattern == "trochoid" else 0.5 * (c + 1)  # closed-form CDFs
    wear_analytic = np.diff(F) / np.diff(e)
    assert _tv(kin.wear, wear_analytic, e) < IDEAL_TOLERANCE
    assert kin.metrics["wear_error"] < IDEAL_TOLERANCE
    he = kin.half_edges
    half_analytic = _bin_average(lambda v: covering_density(pattern, v, R, a), he)
    assert _tv(kin.half, half_analytic, he) < IDEAL_TOLERANCE
    pe = kin.periodic_edges
    per_analytic = _bin_average(lambda v: periodic_covering(pattern, v, R, a), pe, n=20)
    assert _tv(kin.periodic, per_analytic, pe) < 2 * IDEAL_TOLERANCE
    if pattern == "trochoid":
        assert kin.metrics["wear_cv"] > 0.2  # arcsine law: over-wear at the ends of the stroke
    else:
        assert kin.metrics["wear_cv"] < 0.01


def _slowed_motion(cell, geoms, eps=0.6, sample_time=0.004):
    """The ideal path under a non-uniform time law: dt/du = T (1 + eps cos 4π(u - 1/4)), i.e. slower
    at the reversals of U2 (u = 1/4, 3/4) and faster at mid-stroke; each loop still lasts T."""
    T = cell.process.loop_time
    t_all, u_all, p_all = [], [], []
    t0 = 0.0
    for g in geoms:
        uu = np.linspace(0, g.loops, g.loops * 2000 + 1)
        tt = T * (uu + eps * (np.sin(4 * np.pi * (uu - 0.25)) - np.sin(-np.pi)) / (4 * np.pi))
        t = np.arange(0, tt[-1] + 1e-12, sample_time)
        t_all.append(t0 + t), u_all.append(np.interp(t, tt, uu)), p_all.append(np.full(len(t), g.index))
        t0 += t[-1] + 1.0
    return ToolMotion.from_geometries(geoms, np.concatenate(p_all), np.concatenate(u_all), np.concatenate(t_all))


def test_non_uniform_time_law_is_measured_and_reported():
    cell = _cell("plate.yaml", "spade")
    geoms = pass_geometries(cell)
    ideal = analyse(ToolMotion.from_toolpath(build_toolpath(cell)), cell, geoms, contact=False)
    slowed = analyse(_slowed_motion(cell, geoms), cell, geoms, contact=False, label="slowed")
    assert ideal.metrics["wear_error"] < IDEAL_TOLERANCE
    assert slowed.metrics["wear_error"] > 5 * max(ideal.metrics["wear_error"], IDEAL_TOLERANCE)
    assert slowed.metrics["wear_cv"] > 0.1 > ideal.metrics["wear_cv"]
    # more time at the ends of the stroke
    k = slowed.kinematic
    centres = 0.5 * (k.wear_edges[1:] + k.wear_edges[:-1])
    ends, middle = np.abs(centres) > 0.8 * cell.pattern.R, np.abs(centres) < 0.2 * cell.pattern.R
    ends &= np.abs(centres) < cell.pattern.R
    assert k.wear[ends].mean() > 1.5 * k.wear[middle].mean()
    lines = advice(slowed, cell)
    assert any("departs from the ideal pattern" in s for s in lines)


def test_from_poses_matches_from_toolpath():
    """FK-style input: 4x4 tool poses with the axis in column 2, link samples (-1) in between."""
    cell = _cell("plate.yaml", "trochoid")
    geoms = pass_geometries(cell)
    tp = build_toolpath(cell)
    ref = analyse(ToolMotion.from_toolpath(tp), cell, geoms, contact=False)
    T = cell.process.loop_time
    t, poses, idx = [], [], []
    t0 = 0.0
    for p in tp.passes:
        z = p.axes
        x = np.cross(z, p.normals)
        y = np.cross(z, x)
        M = np.tile(np.eye(4), (len(p), 1, 1))
        M[:, :3, 0], M[:, :3, 1], M[:, :3, 2], M[:, :3, 3] = x, y, z, p.positions
        t.append(t0 + p.u * T), poses.append(M), idx.append(np.full(len(p), p.index))
        t.append(t0 + p.u[-1] * T + np.array([0.3, 0.6])), idx.append([-1, -1])  # a link move
        poses.append(np.tile(np.eye(4), (2, 1, 1)))
        t0 = t[-1][-1] + 0.3
    motion = ToolMotion.from_poses(np.concatenate(t), np.concatenate(poses), np.concatenate(idx))
    an = analyse(motion, cell, geoms, contact=False)
    for key in ("wear_cv", "coverage_cv", "periodic_cv"):
        assert an.metrics[key] == pytest.approx(ref.metrics[key], abs=1e-6)
    assert motion.dt.sum() == pytest.approx(motion.t[-1] - motion.t[0])


# ------------------------------------------------------------------ contact model


def _one_pose(tcp, axis):
    return ToolMotion(np.zeros(1), np.asarray([tcp], float), np.asarray([axis], float), np.zeros(1, int), np.ones(1))


def test_flat_plate_line_contact_width_and_uniform_pressure():
    cell = load_cell(CELLS / "plate.yaml")
    tool = cell.tool
    r, d, L = tool.radius, tool.penetration, tool.length
    h = 2e-5
    grid = surface_grid(cell, spacing=h, bounds=(-4e-3, 4e-3, -20e-3, 20e-3))
    T = cell.workpiece.pose.matrix
    tcp = T[:3, :3] @ [0.0, 0.0, r - d] + T[:3, 3]
    cm = contact_map(_one_pose(tcp, T[:3, 1]), grid, tool)  # tool axis along part y, across the carrier
    rem = cm.removal
    touched = rem.max(axis=1) > 0  # along the carrier (a)
    width = touched.sum() * h
    assert width == pytest.approx(2 * np.sqrt(2 * r * d - d * d), abs=2 * h)
    assert width == pytest.approx(2 * np.sqrt(2 * r * d), rel=0.01)  # the brief's 2 sqrt(2 r d)
    # uniform along the line (inside the tool's end ramps), and p = k d at the centre line
    ia = int(np.argmin(np.abs(grid.a)))
    inner = np.abs(grid.b) < L / 2 - h
    line = rem[ia, inner]
    assert line.std() / line.mean() < 1e-9
    # no Preston coefficient nor pressure scale: the removal is ∫ (δ / d0) dt, relative (1 s here)
    assert not ContactModel().physical
    assert line.mean() == pytest.approx(1.0, rel=1e-3)
    # extent along the tool axis: the abrasive length
    assert (rem[ia] > 0).sum() * h == pytest.approx(L, abs=2 * h)


def test_sphere_gives_a_bounded_patch():
    cell = load_cell(CELLS / "plate.yaml")
    Rs = 0.05
    cell = replace(cell, workpiece=replace(cell.workpiece, surface=SurfaceSpec("sphere", radius=Rs,
                                                                               angle=np.radians(60))))
    tool = cell.tool
    r, d, L = tool.radius, tool.penetration, tool.length
    h = 5e-5
    grid = surface_grid(cell, spacing=h, bounds=(-10e-3, 10e-3, -10e-3, 10e-3))
    T = cell.workpiece.pose.matrix
    zT = Rs + r - d
    cm = contact_map(_one_pose(T[:3, :3] @ [0, 0, zT] + T[:3, 3], T[:3, 1]), grid, tool)
    hit = cm.removal > 0
    len_b = (np.flatnonzero(hit.any(axis=0))[[0, -1]] @ [-1, 1] + 1) * h  # along the tool axis (part y)
    len_a = (np.flatnonzero(hit.any(axis=1))[[0, -1]] @ [-1, 1] + 1) * h  # across it (part x)
    # exact extents in part xy: along y, cos φ > 1 - d/Rs; along x, ρ < r with ρ² = Rs² + zT² - 2 Rs zT cos ψ
    exp_b = 2 * Rs * np.sin(np.arccos(1 - d / Rs))
    exp_a = 2 * Rs * np.sin(np.arccos((Rs ** 2 + zT ** 2 - r ** 2) / (2 * Rs * zT)))
    assert len_b == pytest.approx(exp_b, abs=3 * h)
    assert len_a == pytest.approx(exp_a, abs=3 * h)
    assert len_b < 0.5 * L and len_a < len_b  # a small patch, bounded both ways


def test_removal_is_linear_in_time():
    cell = _cell("plate.yaml", "triangular")
    geoms = pass_geometries(cell)
    tp = build_toolpath(cell)
    grid = surface_grid(cell)
    base = contact_map(ToolMotion.from_toolpath(tp), grid, cell.tool)
    slow = contact_map(ToolMotion.from_toolpath(tp, loop_time=2 * tp.loop_time), grid, cell.tool)
    m = ToolMotion.from_toolpath(tp)
    twice = ToolMotion(np.concatenate([m.t, m.t + m.t[-1] + 1]), np.concatenate([m.positions] * 2),
                       np.concatenate([m.axes] * 2), np.concatenate([m.pass_index] * 2), np.concatenate([m.dt] * 2))
    again = contact_map(twice, grid, cell.tool)
    assert base.removal.max() > 0
    # twice the time at half the feed: twice the removal but for the feed's share of the sliding
    # speed (|v_s (V × n) + dP/dt|, 5.03 m/s and a feed of at most 0.1 m/s here)
    on = base.removal > 1e-3 * base.removal.max()
    ratio = slow.removal[on] / base.removal[on]
    assert np.all(np.abs(ratio / 2 - 1) < 0.01) and np.abs(ratio / 2 - 1).max() > 1e-5
    np.testing.assert_allclose(again.removal, 2 * base.removal, rtol=1e-12, atol=1e-15)
    assert geoms  # the cell has passes


# ------------------------------------------------------------------ ranking, comparison, figures


@pytest.fixture(scope="module")
def knee_analyses():
    out = {}
    for pattern in PATTERNS:
        cell = _cell("knee.yaml", pattern)
        motion, geoms = _ideal(cell)
        out[pattern] = (cell, analyse(motion, cell, geoms, label="ideal"))
    return out


def test_knee_wear_ranking(knee_analyses):
    cv = {p: a.metrics["wear_cv"] for p, (_, a) in knee_analyses.items()}
    assert cv["trochoid"] > 0.2
    assert cv["spade"] < 0.02 and cv["triangular"] < 0.02
    # the contact model agrees: the trochoid tool wears unevenly along its axis
    tw = {p: a.metrics["tool_wear_cv"] for p, (_, a) in knee_analyses.items()}
    assert tw["trochoid"] > tw["spade"] and tw["trochoid"] > tw["triangular"]
    # the headline: the worn form over the whole used length (the stroke, ±R), against an even
    # stroke of the same footprint; the trochoid's over-wear near |z| = 9 mm is inside it
    form = {p: a.metrics["tool_form_cv"] for p, (_, a) in knee_analyses.items()}
    assert form["trochoid"] > 0.2 and form["spade"] < 0.01 and form["triangular"] < 0.01
    for _, a in knee_analyses.values():
        assert a.metrics["tool_used_length_mm"] == pytest.approx(2e3 * a.R, abs=2.0)
        assert a.metrics["tool_form_ptv_relative"] >= 0 and "tool_form_ptv_um" not in a.metrics
        # a footprint about R long: the point-contact density overstates the pattern's effect
        assert a.metrics["footprint_length_mm"] == pytest.approx(12.2, abs=1.0)
        assert "overstates" in a.notes[0]
    z = knee_analyses["trochoid"][1].form
    peak = abs(z.z[np.argmax(z.profile)])
    assert 7e-3 < peak < 11e-3 and z.used[np.argmax(z.profile)]
    # covering: Triangular more uniform along the carrier than trochoid and Spade (same U1)
    cov = {p: a.metrics["coverage_cv"] for p, (_, a) in knee_analyses.items()}
    assert cov["triangular"] < cov["spade"] and cov["spade"] == pytest.approx(cov["trochoid"], rel=1e-6)
    for _, a in knee_analyses.values():
        assert a.contact.metrics["truncated_share"] == 0
        assert 0 < a.metrics["removal_cv"] < 0.5


def test_compare_table_advice_and_figures(knee_analyses):
    rows = [analysis_row(a, timing={"cycle_time_s": 120.0, "time_proportionality_error": 0.0,
                                    "min_loop_time_s": 0.41}) for _, a in knee_analyses.values()]
    rows.append({"name": "partial"})
    table = compare_table(rows)
    lines = table.splitlines()
    assert len(lines) == 2 + len(rows)
    assert lines[0].split()[1:4] == ["tool", "form", "CV"] and "wear CV (point)" in lines[0]
    assert "trochoid ideal" in table and lines[-1].split()[-1] == "-"
    cell, troc = knee_analyses["trochoid"]
    adv = advice(troc, cell, {"time_proportionality_error": 0.05, "time_share_off_rate": 0.2, "min_loop_time_s": 0.8})
    assert any("breaks u ∝ t" in s and "5.0 %" in s for s in adv)
    # covering and wear are judged with the footprint (contact model): the knee's removal along the
    # carrier is uniform to 2 % whatever the pattern, so no covering alarm there
    assert troc.metrics["removal_along_cv"] < 0.05
    assert not any("is not uniform: CV" in s and "along the carrier" in s for s in adv)
    # without the contact model the kinematic densities judge: over-wear and covering
    motion, geoms = _ideal(cell)
    kin = analyse(motion, cell, geoms, contact=False)
    adv_k = advice(kin, cell)
    assert any("tool wear is not uniform" in s and "CV 0.2" in s and "Spade" in s for s in adv_k)
    assert any("covering along the carrier" in s and "Triangular" in s for s in adv_k)
    cell_s, spade = knee_analyses["spade"]
    assert not any("tool wear is not uniform" in s for s in advice(spade, cell_s))
    figs = analysis_figures(troc)
    keys = ("pattern", "wear", "covering", "covering2d", "removal", "dwell", "toolwear")
    assert [f.name for f in figs] == [f"trochoid-ideal-{k}.png" for k in keys]
    assert all(f.png.startswith(b"\x89PNG\r\n\x1a\n") and len(f.png) > 5000 and f.title for f in figs)
    cmp = compare_figure([a for _, a in knee_analyses.values()])
    assert cmp.name == "compare.png" and cmp.png.startswith(b"\x89PNG") and len(cmp.png) > 5000


def test_flat_plate_line_contact_patterns_barely_differ_in_tool_form():
    """Line contact over the whole tool: every point of the flank touches at every instant, so the
    tool's worn form hardly depends on the pattern, whatever the point-contact density says."""
    out = {}
    for pattern in PATTERNS:
        cell = _cell("plate.yaml", pattern)
        motion, geoms = _ideal(cell)
        out[pattern] = analyse(motion, cell, geoms, ideal=False)
    for a in out.values():
        assert a.metrics["tool_form_cv"] < 0.03
        assert a.metrics["footprint_length_mm"] > 2e3 * a.R and "line contact" in a.notes[0]
    assert out["trochoid"].metrics["wear_cv"] > 0.2  # the point-contact model would say otherwise


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("pattern", ["trochoid", "spade"])
def test_the_tool_form_joined_later_is_the_one_analyse_gives(pattern):
    """The plan makes the realized contact map and a trochoid's even-wear reference in tasks of
    their own (``analyse(reference=False)``, then ``with_form``): the same metrics, in the same
    order, and the same form as :func:`analyse` in one go."""
    cell = load_cell(CELLS / "plate.yaml", {"carrier.passes": 2, "pattern.samples_per_loop": 32}).with_pattern(pattern)
    motion, geoms = _ideal(cell)
    whole = analyse(motion, cell, geoms)
    part = analyse(motion, cell, geoms, reference=False)
    assert part.form is None and part.ideal is not None
    assert "tool_form_cv" not in part.metrics and "tool_form_cv_ideal" not in part.metrics
    joined = with_form(part, even_wear_map(cell) if pattern == "trochoid" else None)
    keys = [k for k in whole.metrics if k != "analysis_time_s"]
    assert [k for k in joined.metrics if k != "analysis_time_s"] == keys
    assert [k for k in keys if not _same(joined.metrics[k], whole.metrics[k])] == []
    assert np.array_equal(joined.form.reference, whole.form.reference)
    assert np.array_equal(joined.form.used, whole.form.used)


def test_triangular_covering_condition_is_named_with_the_nearest_feed(knee_analyses):
    """Uniform Triangular covering needs a = 2R/(k - 1/2): R 12, a 6 gives k = 4.5 and an ideal CV of
    0.127 (40 bins per feed); the nearest feeds 24/4.5 = 5.333 mm and 24/3.5 = 6.857 mm give 0."""
    _, tri_ = knee_analyses["triangular"]
    m = tri_.metrics
    assert m["covering_k"] == pytest.approx(4.5)
    assert m["covering_uniform_feed_mm"] == pytest.approx(24 / 4.5) and m["covering_uniform_k"] == 5
    assert "0.127" in tri_.notes[1] and "5.333 mm (k = 5)" in tri_.notes[1] and "6.857 mm (k = 4)" in tri_.notes[1]
    assert m["coverage_ideal_cv"] == pytest.approx(0.127, abs=0.001)
    assert "covering_k" not in knee_analyses["spade"][1].metrics
    from robotpolish.analysis.densities import periodic_cv
    assert periodic_cv("triangular", 0.012, 0.024 / 4.5) < 1e-6


def test_stripe_ratio_sees_dips_not_band_edges():
    x = np.linspace(-1, 1, 201)
    band = 1 - 0.3 * x**2  # many close passes: falls towards the edges, no stripe
    assert stripe_ratio(band) == 1.0
    stripes = 1 - 0.3 * (np.cos(3 * np.pi * x) > 0.9)  # dips between passes
    assert stripe_ratio(stripes) == pytest.approx(0.7)


def test_run_in_and_run_out_of_the_passes(knee_analyses):
    """The carrier length before and after the steady range (docs/design.md §2: loop k covers
    [a k, a (k + 1) + 2R] in U1): run-in a ceil((2R + 2a) / a) pitch / a, run-out (a + 2R) pitch / a."""
    for _, an in knee_analyses.values():
        R, a, pitch = an.R, an.a, an.pitch
        assert an.metrics["run_in_mm"] == pytest.approx(1e3 * a * math.ceil((2 * R + 2 * a) / a - 1e-9) * pitch / a)
        assert an.metrics["run_out_mm"] == pytest.approx(1e3 * (a + 2 * R) * pitch / a)


def test_estimated_rounding_rows_read_the_ideal_coordinates():
    """The rounding table's estimated rows take the ideal motion's pattern coordinates as the pattern
    defines them: the same two figures as the full analysis of that motion's poses (which recovers
    them from the world positions, through the carrier table: 1.5e-7 relative on this mesh part), on
    a Spade knee cell with per-corner blends (some wide, some narrow)."""
    from robotpolish.analysis.densities import outer_share_and_coverage
    from robotpolish.analysis.rounding import ideal_coordinates
    from robotpolish.analysis.summary import ideal_motion

    cell = _cell("knee.yaml", "spade")
    base = pass_geometries(cell)
    widths = [np.where(np.arange(4 * g.loops + 1) % 3 == 0, 0.1, 0.02) for g in base]
    geoms = pass_geometries(cell, corner=widths)
    T, n = cell.process.loop_time, cell.pattern.samples_per_loop
    full = analyse(ideal_motion(cell, geoms), cell, geoms, contact=False).metrics
    co = ideal_coordinates(geoms, n, T)
    fast = outer_share_and_coverage(co, geoms, T)
    assert len(co.t) == sum(g.loops * n + 1 for g in geoms)
    for k in ("wear_outer_share", "coverage_cv"):
        assert 0.05 < fast[k] < 1.0
        assert fast[k] == pytest.approx(full[k], rel=1e-6), k
    # the fast path's figures are kinematic_densities' own arithmetic on the same coordinates
    kin = kinematic_densities(co, geoms, T).metrics
    assert fast == {k: kin[k] for k in fast}
