"""The held-back parts of cells/parts plan with every check: one side of the two-sided blade (a
region of the part; the other side a collision body), the whole blade (both sides, split at its
edges), another two-sided blade made here, the 180 deg wrap, the 70 deg mould pocket (waterlines)
and a steep pocket made here. The STEP part: tests/test_cad.py; a 400k-triangle part:
tests/test_big_mesh.py; the waterlines' step-over and fit: tests/test_waterline.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import write_cell
from scipy.spatial import cKDTree
from test_waterline import make_parts, wall_step_overs

import robotpolish as rp
from robotpolish.cell.parse import load_cell
from robotpolish.cli import main
from robotpolish.model.meshes import MeshQueries, read_mesh
from robotpolish.model.surfaces import make_surface
from robotpolish.planning.toolpath import raw_carriers

PARTS = Path(__file__).resolve().parent.parent / "cells" / "parts"


@pytest.mark.parametrize("name, d0, stand_off", [
    ("blade-side", 2e-4, 0.0158),  # r 16 mm, d0 0.2 mm
    ("blade", 2e-4, 0.0158),
    ("wrap", 2e-4, 0.0158),
    ("pocket", 1e-4, 0.0049),  # a 10 mm mounted point, d0 0.1 mm, on the walls (waterlines)
])
def test_held_back_part_plans_with_every_check(tmp_path, name, d0, stand_off):
    cell = write_cell(tmp_path, {"carrier.passes": 2, "pattern.samples_per_loop": 24, "export.formats": ["csv"]},
                      base=f"parts/{name}.yaml")
    out = tmp_path / "out"
    assert main(["plan", str(cell), "-o", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["ok"] and all(report["checks"][c]["ok"] for c in ("reach", "limits", "collision"))
    if name == "blade":  # the straight abrasive on the twisted side: at its ends (16 mm out along the chord)
        # the side has turned by a = 16 mm x 30 deg / 120 mm about the span, so the 16 mm cylinder whose
        # axis is 15.8 mm off the side reaches 0.2 mm + 15.8 mm x a^2 / 2 into it at most (less where the
        # side is convex along the chord)
        a = 16e-3 * np.radians(30.0) / 0.12
        assert 2e-4 - 5e-6 < report["metrics"]["max_process_interference_m"] < 2e-4 + 15.8e-3 * a**2 / 2
    else:
        assert report["metrics"]["max_process_interference_m"] == pytest.approx(d0, abs=5e-6)
    # the TCPs stand (r - d0) off the part (where the pattern crosses its carrier), the part as read
    # (the whole blade: both sides), in the part frame (workpiece.pose)
    parsed = load_cell(cell)
    V, F = read_mesh(parsed.workpiece.surface.file, 1e-3)
    M = parsed.workpiece.pose.matrix
    tcp = (np.loadtxt(out / "toolpath.csv", delimiter=",", skiprows=1, usecols=(2, 3, 4)) - M[:3, 3]) @ M[:3, :3]
    _, dist, _ = MeshQueries(V, F).closest(tcp[:: max(1, len(tcp) // 300)])
    assert dist.min() == pytest.approx(stand_off, abs=2e-5)
    if name == "pocket":  # two heights round four walls, stopped short of the corners
        assert report["cell"]["passes"] == 8
        assert report["checks"]["collision"]["details"]["min_distance_m"] > 1e-3
        # each wall its own steady region (pass groups): the removal figures are taken over them
        assert 0.0 < report["metrics"]["removal_cv"] < 0.3 and report["metrics"]["region_area_m2"] > 1e-4
    if name == "blade":  # both sides, each its own passes, 6 mm apart on the surface; the edges left out
        counts, so = side_step_overs([r for r, _ in raw_carriers(parsed, make_surface(parsed.workpiece.surface))])
        assert counts == [2, 2] and report["cell"]["passes"] == 4
        assert np.abs(so / 6e-3 - 1).max() < 0.05, (so.min(), so.max())
        e = report["edges"]
        assert e["passes_per_side"] == [2, 2] and e["edges"] == 2
        # the ellipse 25 x 4 mm (0.64 mm edge radius): its normal turns past 60 deg within 3 mm over
        # about 3.3 mm of each edge, 6.3 % of its 103.5 mm section
        assert e["share_left_out"] == pytest.approx(0.063, abs=0.004)
        # the analysis sees both sides (its grid in charts): the tool touches through every pass
        polishing = sum(s["duration_s"] for s in report["cycle_time"] if s["kind"] == "pass")
        assert report["metrics"]["contact_time_s"] == pytest.approx(polishing, rel=0.01)


def side_step_overs(passes) -> tuple[list[int], np.ndarray]:
    """Passes per side (by the sign of the normals' part-z: a blade's two sides) and, between
    neighbouring passes of a side, the distance from each point of one (its middle 80 %) to the
    other [m]: a chord, within 0.1 % of the distance on the surface at these curvatures."""
    sides: dict[int, list] = {}
    for p in passes:
        sides.setdefault(int(np.sign(p.normals[:, 2].mean())), []).append(p)
    out = []
    for group in sides.values():
        group.sort(key=lambda p: float(np.median(p.points[:, 1])))  # across the chord (part y)
        for a, b in zip(group, group[1:]):
            t = np.linspace(0, 1, 21)[:-1]
            dense = (b.points[:-1, None] + (b.points[1:] - b.points[:-1])[:, None] * t[None, :, None]).reshape(-1, 3)
            n = len(a.points)
            dist, _ = cKDTree(dense).query(a.points[n // 10: n - n // 10])
            out.append(dist)
    return sorted(len(g) for g in sides.values()), np.concatenate(out) if out else np.zeros(0)


def _plan_blade(tmp_path, cell):
    out = tmp_path / "out"
    assert main(["plan", str(cell), "-o", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["ok"] and all(report["checks"][c]["ok"] for c in ("reach", "limits", "collision"))
    parsed = load_cell(cell)
    counts, so = side_step_overs([r for r, _ in raw_carriers(parsed, make_surface(parsed.workpiece.surface))])
    return report, counts, so


def test_another_two_sided_blade_plans_on_both_sides(tmp_path):
    """A blade not in the repository: 40 deg twist, 56 mm chord, 10 mm thick (0.89 mm edge
    radius), a coarser mesh; the root plate turned with its root (-20 deg)."""
    make_parts.blade(n_span=97, n_around=120, twist_deg=40.0, chord=56.0, thickness=10.0).export(tmp_path / "b2.stl")
    plate = {"name": "root-plate", "type": "box", "size": [70, 40, 4], "pose": {"xyz": [-95, 0, 0], "rpy": [-20, 0, 0]}}
    column = {"name": "column", "type": "box", "size": [220, 30, 30], "pose": {"xyz": [-240, 0, 0]}}
    cell = write_cell(tmp_path, {"workpiece.surface.file": str(tmp_path / "b2.stl"), "carrier.passes": 2,
                                 "workpiece.fixture": [plate, column], "pattern.samples_per_loop": 24,
                                 "export.formats": ["csv"]}, base="parts/blade.yaml")
    report, counts, so = _plan_blade(tmp_path, cell)
    assert counts == [2, 2]
    assert np.abs(so / 6e-3 - 1).max() < 0.05, (so.min(), so.max())
    assert report["edges"]["edges"] == 2 and 0.03 < report["edges"]["share_left_out"] < 0.09


def test_another_steep_pocket_plans_with_every_check(tmp_path):
    """A pocket the example was not made on: 62 deg walls 20 mm deep, a 60 x 44 mm opening, the
    pocket cell's tool and pattern: the waterlines on its walls plan (one height round the four
    walls; robotpolish.plan, no output folder), the surface step-over between its heights within
    5 % (tests/test_waterline.py's measure)."""
    make_parts.pocket(wall_deg=62.0, depth=20.0, opening=(60.0, 44.0), rim=8.0).export(tmp_path / "p62.stl")
    cell = write_cell(tmp_path, {"carrier.passes": 1, "pattern.samples_per_loop": 24, "export.formats": ["csv"],
                                 "workpiece.surface.file": str(tmp_path / "p62.stl")}, base="parts/pocket.yaml")
    plan = rp.plan(cell)
    report = plan.report
    assert plan.ok and all(report["checks"][c]["ok"] for c in ("reach", "limits", "collision"))
    assert report["metrics"]["max_process_interference_m"] == pytest.approx(1e-4, abs=5e-6)
    assert len(plan.toolpath.passes) == 4  # one per wall
    V, F = read_mesh(tmp_path / "p62.stl", 1e-3)  # the TCPs stand r - d0 = 4.9 mm off the part
    tcp = np.vstack([p.positions for p in plan.toolpath.passes]) - [0.65, 0, 0.25]
    _, dist, _ = MeshQueries(V, F).closest(tcp[:: max(1, len(tcp) // 300)])
    assert dist.min() == pytest.approx(0.0049, abs=2e-5)
    so = wall_step_overs(load_cell(write_cell(tmp_path, {"workpiece.surface.file": str(tmp_path / "p62.stl")},
                                              base="parts/pocket.yaml", name="all.yaml")))
    assert len(so) >= 6 and np.abs(so / 2e-3 - 1).max() < 0.05, so
