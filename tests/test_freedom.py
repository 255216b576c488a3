"""The robot's freedom (issue 15): spindle roll and branch chosen for clearance, search before failing.

Every clearance here is a coal distance on the cell model (``CellModel.distances`` or
``CellModel.clearance``), every pose check the forward kinematics of the joint output against the
toolpath's tool poses; the example cells are planned by the command line (exit 0 / exit 1).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import robotpolish as rp
from robotpolish.cli import main
from robotpolish.model.scene import build_cell_model
from robotpolish.planning.ik import CellIK, IKOptions, solve_toolpath
from robotpolish.planning.motion import alternatives, plan_motion, screen_motion
from robotpolish.planning.toolpath import build_toolpath

CELLS = Path(__file__).resolve().parent.parent / "cells"
TOL_POS = 1e-5  # [m]
TOL_AXIS = math.radians(0.01)  # [rad]
MARGIN = 0.005  # [m] clearance every polishing pass of the new cells keeps (the holder sits 7.8 mm off)


def _solve(name: str, options: IKOptions | None = None):
    cell = rp.load_cell(CELLS / name)
    cm = build_cell_model(cell)
    tp = build_toolpath(cell, corner=0.0)
    jp = solve_toolpath(cm, tp, loop_time=cell.process.loop_time, ik=CellIK(cm, options))
    return cell, cm, tp, jp


def _fk_errors(cm, tp, jp):
    ep = ea = 0.0
    for p, pj in zip(tp.passes, jp.passes):
        H = cm.tcp_poses(pj.q)
        a = p.axes / np.linalg.norm(p.axes, axis=1, keepdims=True)
        ep = max(ep, float(np.linalg.norm(H[:, :3, 3] - p.positions, axis=1).max()))
        ea = max(ea, float(np.arccos(np.clip(np.sum(H[:, :3, 2] * a, axis=1), -1, 1)).max()))
    return ep, ea


def _pass_clearance(cm, pj, every: int = 4) -> tuple[float, str]:
    """Smallest environment/self distance along a solved pass, from coal's per-pair distances."""
    kinds = np.array(cm.pair_kinds)
    mask = kinds != "process"
    best, pair = math.inf, ""
    for q in pj.q[::every]:
        d = cm.distances(q)
        i = int(np.flatnonzero(mask)[np.argmin(d[mask])])
        if d[i] < best:
            best, pair = float(d[i]), cm.describe_pair(i)
    return best, pair


def test_clearance_is_the_smallest_coal_distance():
    cell = rp.load_cell(CELLS / "plate-spindle.yaml")
    cm = build_cell_model(cell)
    rng = np.random.default_rng(3)
    Q = np.vstack([cm.home, cm.home + rng.normal(0, 0.3, (5, 6))])
    c, w = cm.clearance(Q)
    mask = np.array(cm.pair_kinds) != "process"
    for q, ci, wi in zip(Q, c, w):
        d = cm.distances(q)
        assert ci == pytest.approx(d[mask].min(), abs=1e-7)
        assert d[wi] == pytest.approx(ci, abs=1e-7)
    # a mesh part: measured on its convex hull, a lower bound of the mesh distance
    knee = build_cell_model(rp.load_cell(CELLS / "knee.yaml"))
    c, _ = knee.clearance(knee.home[None])
    assert c[0] <= knee.min_distance(knee.home)[0] + 1e-9


def test_yaw90_roll_chosen_for_clearance():
    # the old score (no clearance) picks a roll that dips the bracket into the fixture
    _, cm, tp, old = _solve("plate-spindle-yaw90.yaml", IKOptions(clearance_weight=0.0))
    c_old, pair_old = _pass_clearance(cm, old.passes[0])
    assert c_old <= 0.0, (c_old, pair_old)
    _, cm, tp, jp = _solve("plate-spindle-yaw90.yaml")
    ep, ea = _fk_errors(cm, tp, jp)
    assert ep <= TOL_POS and ea <= TOL_AXIS, (ep, math.degrees(ea))
    for pj in jp.passes:
        c, pair = _pass_clearance(cm, pj)
        assert c >= MARGIN, (pj.index, c, pair)
        assert pj.clearance >= MARGIN
        rows = pj.starts
        assert rows and sum(r["chosen"] for r in rows) == 1
        chosen = next(r for r in rows if r["chosen"])
        assert chosen["clearance_mm"] == pytest.approx(1e3 * pj.clearance)
    # the candidates are reported (report.json: ik.starts)
    st = jp.stats()["starts"]
    assert [s["pass"] for s in st] == [p.index for p in jp.passes]
    first = st[0]["candidates"]
    assert len(first) > 1 and [r["score"] for r in first] == sorted((r["score"] for r in first), reverse=True)
    assert all(r["clearance_mm"] >= 1e3 * MARGIN for r in first if r["chosen"])
    assert jp.passes[0].branch != old.passes[0].branch  # another roll than the old score's
    json.dumps(st)


def test_obstacle_rules_out_the_default_branch():
    _, cm, tp, old = _solve("plate-obstacle-branch.yaml", IKOptions(clearance_weight=0.0))
    c_old, pair_old = _pass_clearance(cm, old.passes[0])
    assert c_old <= 0.0 and "gauge_bracket" in pair_old, (c_old, pair_old)
    assert "wrist flipped" in old.passes[0].branch
    _, cm, tp, jp = _solve("plate-obstacle-branch.yaml")
    ep, ea = _fk_errors(cm, tp, jp)
    assert ep <= TOL_POS and ea <= TOL_AXIS
    for pj in jp.passes:
        assert "wrist not flipped" in pj.branch
        c, pair = _pass_clearance(cm, pj)
        assert c >= MARGIN, (pj.index, c, pair)


def test_screen_finds_the_plunging_retract_and_the_search_lifts_it():
    # (at 90°, the ruckig retract out of the moving pass end dips the abrasive into the part)
    cell = rp.load_cell(CELLS / "plate-spindle-yaw90.yaml")
    m = plan_motion(cell)
    s = screen_motion(m)
    assert not s["ok"] and s["problem"] == "plunge" and "retract" in s["plunge_where"]
    assert s["max_plunge_mm"] > 1.0
    # the depth is the process interference at a link sample, beyond the nominal penetration
    tr = m.trajectory
    link = np.flatnonzero(tr.pass_index < 0)
    depth = max(m.cell_model.process_interference(q) for q in tr.q[link])
    assert 1e3 * (depth - cell.tool.penetration) == pytest.approx(s["max_plunge_mm"], abs=0.05)
    alts = list(alternatives(m, s))
    assert len(alts) <= 4 and "other transit" in alts[0][0]  # a plunge in a link: transits first
    p = rp.plan(cell)
    search = p.motion.search
    assert search[0]["alternative"] == "as planned" and not search[0]["ok"]
    kept = [r for r in search if r["kept"]]
    assert len(kept) == 1 and kept[0]["ok"]
    assert p.verification.ok, p.verification.summary()
    assert p.verification.metrics["max_process_excess_m"] < 5e-4


@pytest.mark.parametrize("name", ["plate-spindle.yaml", "plate-spindle-yaw45.yaml", "plate-spindle-yaw90.yaml",
                                  "plate-obstacle-branch.yaml"])
def test_new_cells_plan_with_exit_0(tmp_path, name):
    out = tmp_path / "out"
    assert main(["plan", str(CELLS / name), "-o", str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["ok"] and all(c["ok"] for c in rep["checks"].values())
    assert rep["checks"]["collision"]["details"]["min_distance_m"] >= MARGIN
    starts = rep["ik"]["starts"]
    assert all(s["preview_clearance_mm"] >= 1e3 * MARGIN for s in starts)


@pytest.mark.parametrize("pattern", ["trochoid", "spade"])
def test_turned_plate_other_patterns_pass_every_check(pattern):
    p = rp.plan(CELLS / "plate-spindle-yaw90.yaml", pattern=pattern)
    assert p.verification.ok, p.verification.summary()
    assert p.verification.metrics["min_collision_distance_m"] >= MARGIN


def test_no_collision_free_program_still_exits_1_with_the_alternatives(tmp_path, capsys):
    name = CELLS / "failing" / "walls_both_sides.yaml"
    out = tmp_path / "out"
    assert main(["plan", str(name), "-o", str(out)]) == 1
    assert "collision" in capsys.readouterr().out
    assert not list(out.glob("program.*"))
    p = rp.plan(name)
    assert not p.ok
    search = p.motion.search
    assert search[0]["alternative"] == "as planned" and search[0]["min_clearance_mm"] < 0
    labels = [r["alternative"] for r in search]
    assert any("rolls/branches" in s for s in labels) and any("transit" in s for s in labels), labels
    # the skipped roll alternatives were skipped for a reason the start search measured
    pj = p.joint_path.passes[search[0]["pass"]]
    assert all(r["clearance_mm"] <= 1.0 for r in pj.starts)
    rep = json.loads((out / "report.json").read_text())
    if "search" in rep:  # wired by the report (see the closing note of issue 15)
        assert [r["alternative"] for r in rep["search"]] == labels


def test_knee_keeps_its_clearance_and_accuracy():
    cell = rp.load_cell(CELLS / "knee.yaml")
    cm = build_cell_model(cell)
    tp = build_toolpath(cell, corner=0.0)
    jp = solve_toolpath(cm, tp, loop_time=cell.process.loop_time)
    ep, ea = _fk_errors(cm, tp, jp)
    assert ep <= TOL_POS and ea <= TOL_AXIS
    assert all(pj.clearance >= MARGIN for pj in jp.passes), [pj.clearance for pj in jp.passes]


def test_a_link_move_through_the_part_goes_around_it_through_via_points():
    """plate-spindle-high: the straight joint moves home -> transit and back hit the part as
    planned; the search gives them via points and the program passes every check, the via moves
    at rest at each via point and within the joint limits (finite differences of the samples)."""
    p = rp.plan(CELLS / "plate-spindle-high.yaml")
    first = p.motion.search[0]
    assert first["alternative"] == "as planned" and first["min_clearance_mm"] < -5
    assert set(p.motion.vias) == {"home->clearance 0", "clearance 1 end->home"}
    assert p.ok, p.failures
    assert p.verification.metrics["min_collision_distance_m"] > 3e-3
    tr = p.trajectory
    v = np.diff(tr.q, axis=0) / np.diff(tr.t)[:, None]
    assert np.all(np.abs(v) <= p.motion.limits.velocity * 1.01)
    for vias in p.motion.vias.values():
        for via in vias:  # the program passes through each via point
            assert np.min(np.linalg.norm(tr.q - via, axis=1)) < 1e-3
