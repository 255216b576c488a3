"""Safety checks before export (robotpolish.checks): real cells, real models, no mocks.

Each cell is planned once per module (``robotpolish.planning.motion.plan_motion``) and verified once.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.interpolate import CubicSpline

from robotpolish.cell.parse import load_cell
from robotpolish.checks import (
    CHECKS,
    Check,
    CheckResult,
    CollisionDetails,
    LimitsDetails,
    ProcessContact,
    RateDetails,
    ReachDetails,
    Tolerances,
    Verification,
    collision_configurations,
    interval_motion_bounds,
    lever_arms,
    verify,
)
from robotpolish.checks.limits import (
    _check_limits,
    _cubic_derivative_peaks,
    _cubic_value_range,
    _dense,
    _exact_pass_peaks,
    _program_segments,
)
from robotpolish.checks.reach import REFERENCE_CONTINUOUS, REFERENCE_SPLINE, _sample_count
from robotpolish.planning.motion import plan_motion
from robotpolish.planning.timing import JointLimits
from robotpolish.planning.toolpath import pass_geometries
from robotpolish.runtime.executors import ForkingExecutor, SerialExecutor

CELLS = Path(__file__).resolve().parent.parent / "cells"
_PLANS: dict = {}


def _planned(name: str):
    if name not in _PLANS:
        r = plan_motion(load_cell(CELLS / name))
        v = verify(r.cell_model, r.trajectory, r.toolpath, limits=r.limits, program=r.program)
        _PLANS[name] = (r, v)
    return _PLANS[name]


@pytest.fixture(scope="module")
def plate():
    return _planned("plate.yaml")


@pytest.fixture(scope="module")
def knee():
    return _planned("knee.yaml")


# --------------------------------------------------------------------------- good cells


@pytest.mark.parametrize("name", ["plate.yaml", "knee.yaml"])
def test_good_cells_pass_every_check(name):
    r, v = _planned(name)
    assert v.ok, v.summary()
    assert v.checks["limits"]["details"]["rate"]["ok"]
    m = v.metrics
    assert m["max_position_error_m"] < 1e-5 and m["max_axis_error_rad"] < np.radians(0.01)
    assert m["max_joint_velocity_ratio"] <= 1 + 1e-6 and m["max_joint_acceleration_ratio"] <= 1.002
    assert m["min_collision_distance_m"] > 0
    # the abrasive holds its nominal penetration while polishing
    d0 = r.cell.tool.penetration
    assert abs(m["min_polishing_interference_m"] - d0) < 0.01e-3
    assert m["max_process_excess_m"] < 0.01e-3
    # the passes (at a constant rate) were checked by their splines' exact extremes, the link moves
    # re-evaluated at >= 1 kHz, and the waypoints were checked
    dense = v.checks["limits"]["details"]["dense"]
    assert dense["exact_passes"] == len(r.program.passes) and dense["rate_hz"] >= 1000
    assert v.checks["reach"]["details"]["waypoints"]["checked"]


def test_collision_spacing_bounds_every_body(plate):
    r, v = plate
    d = v.checks["collision"]["details"]
    assert d["max_motion_between_checks_m"] <= Tolerances().collision_spacing_m + 1e-12
    assert d["configurations_checked"] > len(r.trajectory)
    # the motion bounds hold: the path length of points of every geometry (its origin and the
    # corners of its box), measured along each interval, <= the bound; the bound <= the lever arms'
    cm = r.cell_model
    R = lever_arms(cm)
    gos = cm.collision_model.geometryObjects
    corners = []
    for go in gos:
        go.geometry.computeLocalAABB()
        lo, hi = np.asarray(go.geometry.aabb_local.min_), np.asarray(go.geometry.aabb_local.max_)
        corners.append(np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
                                + [np.zeros(3)]))
    gd = pin.GeometryData(cm.collision_model)
    pol = int(np.argmax(r.trajectory.pass_index >= 0))
    for a, b in ((0, 300), (pol - 100, pol + 200)):  # a link move from home, the start of a pass
        q = r.trajectory.q[a:b]
        G = interval_motion_bounds(cm, q, R)
        assert np.all(G <= np.abs(np.diff(q, axis=0)) @ R + 1e-15)
        for i in range(len(q) - 1):
            pts = []
            for s in np.linspace(0.0, 1.0, 9):
                pin.updateGeometryPlacements(cm.model, cm.data, cm.collision_model, gd, q[i] + s * (q[i + 1] - q[i]))
                pts.append([c @ gd.oMg[g].rotation.T + gd.oMg[g].translation for g, c in enumerate(corners)])
            pts = np.array(pts)  # (9, n_geometries, 9 points, 3)
            length = np.linalg.norm(np.diff(pts, axis=0), axis=-1).sum(axis=0).max(axis=1)
            assert np.all(length <= G[i] + 1e-12), (i, np.flatnonzero(length > G[i] + 1e-12))
    # and the tighter bound matters: the tool's is about its real path, a fraction of the lever arms'
    q = r.trajectory.q[pol:pol + 2000]
    tool = [g for g, name in enumerate(cm.geometry_names) if name == "tool:holder"][0]
    assert interval_motion_bounds(cm, q, R)[:, tool].sum() < 0.5 * (np.abs(np.diff(q, axis=0)) @ R)[:, tool].sum()


def test_collision_check_agrees_with_pinocchio(plate):
    """Our per-pair verdicts = pin.computeCollisions(..., False) on a fresh GeometryData."""
    r, _ = _planned("failing/spindle_hits_part.yaml")
    for res in (plate[0], r):
        cm = res.cell_model
        Q, _, _, _, _ = collision_configurations(res.trajectory.q, res.trajectory.t, lever_arms(cm), 2e-3)
        Q = Q[:: max(len(Q) // 1500, 1)]
        kinds = np.array(cm.pair_kinds)
        checked = np.flatnonzero(kinds != "process")
        n_hit = 0
        for q in Q:
            ours = set(cm.collisions(q))
            # a new GeometryData per configuration: a reused one was seen to miss a 15 mm penetration
            fresh = pin.GeometryData(cm.collision_model)  # all pairs active, default requests
            pin.computeCollisions(cm.model, cm.data, cm.collision_model, fresh, q, False)
            theirs = {int(p) for p in checked if fresh.collisionResults[int(p)].isCollision()}
            # exact: the model resets coal's cached GJK direction before each query (without the
            # reset a warm GeometryData missed a 15 mm spindle-plate penetration on this cell)
            assert ours == theirs, (ours, theirs, cm.distances(q)[list(ours ^ theirs)])
            n_hit += bool(theirs)
        if res is r:
            assert n_hit > 0  # the comparison covered configurations in collision too


# --------------------------------------------------------------------------- failing cells


def test_obstacle_across_the_arm_fails_collision_and_names_the_pair():
    r, v = _planned("failing/obstacle.yaml")
    assert v.failures == ["collision"], v.summary()
    f = v.checks["collision"]["details"]["first"]
    assert "obstacle:cable_tray" in f["names"]
    assert f["names"][0] in ("forearm_link", "upper_arm_link", "wrist_1_link")
    assert f["pass"] == -1 and f["segment"].startswith("home->") and f["time_s"] > 0  # the first transit


def test_spindle_hitting_the_part_fails_collision_on_the_spindle_pair():
    r, v = _planned("failing/spindle_hits_part.yaml")
    assert v.failures == ["collision"], v.summary()
    names = {tuple(c["names"]) for c in v.checks["collision"]["details"]["collisions"]}
    assert ("tool:spindle", "workpiece") in names
    assert v.checks["collision"]["details"]["first"]["names"] == ["tool:spindle", "workpiece"]
    # the abrasive's own contact is process contact, not a collision
    assert not any("tool:abrasive" in n for n in names)


def test_part_out_of_reach_fails_reach_naming_pass_and_waypoint():
    r, v = _planned("failing/out_of_reach.yaml")
    assert not v.checks["reach"]["ok"]
    f = v.checks["reach"]["details"]["first"]
    assert f["pass"] == 0 and isinstance(f["waypoint"], int) and f["waypoint"] > 0
    assert v.checks["reach"]["details"]["max_position_error_m"] > 1e-3
    assert v.checks["reach"]["details"]["waypoints"]["first"] is not None


def test_loop_time_that_cannot_be_held_fails_the_rate_not_the_limits():
    r, v = _planned("failing/loop_time.yaml")
    assert v.failures == ["limits.rate"], v.summary()
    rate = v.checks["limits"]["details"]["rate"]
    assert rate["time_share_off_rate"] > 0.5
    assert rate["first"]["pass"] == 0
    assert v.checks["limits"]["ok"] and v.checks["reach"]["ok"] and v.checks["collision"]["ok"]
    assert not v.ok


# --------------------------------------------------------------------------- corrupted after timing


def _reverify(r, **changes):
    tr = dataclasses.replace(r.trajectory, **{k: v for k, v in changes.items() if k != "limits"})
    return verify(r.cell_model, tr, r.toolpath, limits=changes.get("limits", r.limits))


def test_a_moved_sample_is_caught(plate):
    r, _ = plate
    tr = r.trajectory
    q = tr.q.copy()
    k = int(np.flatnonzero(tr.pass_index == 1)[200])
    q[k, 2] += 0.01  # 10 mrad on the elbow: ~1 cm at the tool
    v = _reverify(r, q=q)
    assert not v.checks["reach"]["ok"]
    assert v.checks["reach"]["details"]["first"]["sample"] == k
    assert v.checks["reach"]["details"]["first"]["pass"] == 1
    lim = v.checks["limits"]["details"]
    assert not v.checks["limits"]["ok"]
    # 10 mrad is within one sample's velocity bound (not a jump) but not within the acceleration limit
    fd = [x for x in lim["violations"] if x["source"] == "finite_difference" and x["kind"] == "acceleration"]
    assert fd and fd[0]["joint"] == "elbow_joint" and abs(fd[0]["sample"] - k) <= 1
    q[k, 2] += 0.05  # now beyond the velocity bound: a jump
    lim = _reverify(r, q=q).checks["limits"]["details"]
    assert lim["jumps"]["first"]["joint"] == "elbow_joint" and lim["jumps"]["first"]["sample"] == k


def test_a_small_jump_in_a_link_move_is_caught(plate):
    r, _ = plate
    tr = r.trajectory
    q = tr.q.copy()
    k = int(np.flatnonzero(tr.pass_index < 0)[60])
    q[k:, 0] += 0.002  # a 2 mrad step on the base from sample k on (then the program is shifted)
    v = _reverify(r, q=q)
    first = v.checks["limits"]["details"]["first"]
    assert first["joint"] == "shoulder_pan_joint" and first["pass"] == -1
    assert abs(first["time_s"] - tr.t[k]) <= 2 * tr.sample_time


def test_a_lowered_limit_is_caught(plate):
    r, _ = plate
    lim = JointLimits(r.limits.velocity * np.r_[1, 1, 1, 1, 1, 0.8], r.limits.acceleration, r.limits.jerk)
    v = _reverify(r, limits=lim)
    assert not v.checks["limits"]["ok"], v.checks["limits"]["details"]["max_ratio"]
    first = v.checks["limits"]["details"]["first"]
    assert first["joint"] == "wrist_3_joint" and first["kind"] in ("velocity", "jump")  # the fastest joint
    lim = JointLimits(r.limits.velocity, r.limits.acceleration * 0.7, r.limits.jerk)
    v = _reverify(r, limits=lim)
    assert any(x["kind"] == "acceleration" for x in v.checks["limits"]["details"]["violations"])


def test_a_sample_moved_into_an_obstacle_is_caught(plate):
    r, _ = plate
    cm = r.cell_model
    tr = r.trajectory
    # lower the shoulder at one link sample until the arm reaches down into the fixture
    k = int(np.flatnonzero(tr.pass_index < 0)[-40])
    q = tr.q.copy()
    for step in np.linspace(0, 1.5, 61):
        qq = tr.q[k] + np.r_[0, step, 0, 0, 0, 0]
        if cm.collisions(qq):
            break
    q[k] = qq
    v = _reverify(r, q=q)
    assert not v.checks["collision"]["ok"]
    assert abs(v.checks["collision"]["details"]["first"]["time_s"] - tr.t[k]) < tr.sample_time


def test_position_limit_is_caught(plate):
    r, _ = plate
    cm = dataclasses.replace(r.cell_model, robot=dataclasses.replace(
        r.cell_model.robot, upper=np.r_[r.cell_model.robot.upper[:5], 0.05]))
    v = verify(cm, r.trajectory, r.toolpath, limits=r.limits)
    if float(r.trajectory.q[:, 5].max()) > 0.05:
        first = v.checks["limits"]["details"]["first"]
        assert first["joint"] == "wrist_3_joint" and first["kind"] == "position"


# --------------------------------------------------------------------------- timing


def test_verification_of_the_knee_is_a_few_seconds(knee):
    _, v = knee
    assert sum(v.seconds.values()) < 20.0


# --------------------------------------------------------------------------- fast paths


def test_cleared_pairs_give_the_verdict_of_computecollisions_at_every_configuration():
    """configurations_in_collision = pin.computeCollisions at every configuration (fresh data)."""
    for name in ("failing/spindle_hits_part.yaml", "failing/obstacle.yaml"):
        r, v = _planned(name)
        cm = r.cell_model
        R = lever_arms(cm)
        Q, _, _, _, _ = collision_configurations(r.trajectory.q, r.trajectory.t, R, 2e-3,
                                                 interval_motion_bounds(cm, r.trajectory.q, R))
        gd = pin.GeometryData(cm.collision_model)
        for p in np.flatnonzero(np.array(cm.pair_kinds) == "process"):
            gd.deactivateCollisionPair(int(p))
        n = sum(bool(pin.computeCollisions(cm.model, cm.data, cm.collision_model, gd, q, True)) for q in Q)
        assert n > 0 and v.checks["collision"]["details"]["configurations_in_collision"] == n


def _without_seconds(v: Verification) -> dict:
    out = {}
    for r in v.results:
        details = {k: x for k, x in r.details.items() if k != "seconds"}
        out[r.name] = (r.ok, r.first_failure, details)
    return out


@pytest.mark.parametrize("executor", [SerialExecutor, ForkingExecutor], ids=["serial", "forking"])
def test_an_executor_gives_the_same_report(plate, executor):
    """The collision check in an executor (a forked child or not), reach and limits here: the same results."""
    r, v = plate
    w = verify(r.cell_model, r.trajectory, r.toolpath, limits=r.limits, program=r.program, executor=executor())
    assert _without_seconds(w) == _without_seconds(v)
    assert w.metrics == v.metrics and w.ok == v.ok and w.summary() == v.summary()
    assert list(w.seconds) == ["reach", "limits", "collision"]


def test_typed_results(plate):
    r, v = plate
    assert [x.name for x in v.results] == ["reach", "limits", "collision"]
    assert all(isinstance(c, Check) for c in CHECKS) and [c.name for c in CHECKS] == [x.name for x in v.results]
    for x in v.results:
        assert isinstance(x, CheckResult) and x is v[x.name]
        assert x.to_json() == {"ok": x.ok, "details": x.details} == v.checks[x.name]
        assert x.ok and x.first_failure is None
    with pytest.raises(KeyError):
        v["rate"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.results[0].ok = False
    # a failure's first line is the one of its details (and of the summary)
    _, bad = _planned("failing/obstacle.yaml")
    col = bad["collision"]
    assert not col.ok and col.first_failure == col.details["first"]["message"]
    assert bad.summary() == f"collision: {col.first_failure}"
    # a rate that does not hold: the limits pass, their first failure is the rate's line
    _, slow = _planned("failing/loop_time.yaml")
    lim = slow["limits"]
    assert lim.ok and lim.first_failure is not None and lim.first_failure.startswith("rate: ")
    assert slow.summary() == lim.first_failure


def test_reach_reference_is_the_toolpath_geometry_or_splines(plate):
    r, v = plate
    assert r.toolpath.geometries and v.checks["reach"]["details"]["reference"] == REFERENCE_CONTINUOUS
    # a toolpath given only as samples: cubic splines through them, within the same tolerances
    samples_only = dataclasses.replace(r.toolpath, geometries=())
    w = verify(r.cell_model, r.trajectory, samples_only, limits=r.limits, program=r.program)
    d = w.checks["reach"]["details"]
    assert d["reference"] == REFERENCE_SPLINE and w.checks["reach"]["ok"], w.summary()
    assert d["max_normal_error_m"] < 1e-5


def test_vectorised_helpers_match_their_references(plate):
    r, _ = plate
    cm = r.cell_model
    q = r.trajectory.q[::7]
    assert np.abs(cm.tcp_poses(q) - np.array([cm.tcp_pose(x) for x in q])).max() < 1e-12
    for g in pass_geometries(r.cell, corner=0.0):
        assert _sample_count(g, 16) == len(g.sample(16))


def test_cubic_spline_peaks_are_exact():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.004, 0.012, 400))
    q = np.cumsum(rng.normal(size=(400, 3)), axis=0) * 1e-3
    cs = CubicSpline(t, q)
    vpk, apk = _cubic_derivative_peaks(cs)
    tt = np.union1d(np.linspace(t[0], t[-1], 2_000_001), t)  # the acceleration peaks at knots
    vd, ad = np.abs(cs(tt, 1)).max(axis=0), np.abs(cs(tt, 2)).max(axis=0)
    assert np.all(vpk >= vd) and np.allclose(vpk, vd, rtol=1e-6)
    np.testing.assert_allclose(apk, ad, rtol=1e-9)


def test_dense_program_finds_the_first_violation_and_counts_them(plate):
    r, _ = plate
    lim = dataclasses.replace(r.limits, velocity=r.limits.velocity * 0.3, acceleration=r.limits.acceleration * 0.5)
    d = _check_limits(r.cell_model, r.trajectory, r.toolpath, r.program, lim, Tolerances()).details
    dense = {v["kind"]: v for v in d["violations"] if v["source"] == "dense_program"}
    assert set(dense) == {"velocity", "acceleration"}
    for kind, scale in (("velocity", 0.3), ("acceleration", 0.5)):
        assert d["max_ratio"][kind]["dense_program"] == pytest.approx(1 / scale, rel=2e-3)
        # the first sample beyond the scaled limit, at 1 kHz, and how many there are
        td = np.concatenate([s[0] for s in _segments(r.program)])
        x = np.concatenate([s[1 if kind == "velocity" else 2] for s in _segments(r.program)])
        bad = (np.abs(x) / getattr(lim, kind) > 1 + Tolerances().limit_rtol).any(axis=1)
        assert dense[kind]["time_s"] == pytest.approx(td[np.argmax(bad)], abs=1e-9)
        assert dense[kind]["count"] == int(bad.sum())


def _segments(program):
    return [(t, qd, qdd) for t, _, qd, qdd in (_dense(s, obj, 1000.0) for s, obj in _program_segments(program))]


def test_exact_pass_extremes_bound_and_match_the_dense_program(plate):
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.004, 0.012, 300))
    cs = CubicSpline(t, np.cumsum(rng.normal(size=(300, 2)), axis=0))
    lo, hi = _cubic_value_range(cs)
    dense = cs(np.union1d(np.linspace(t[0], t[-1], 2_000_001), t))
    assert np.all(lo <= dense.min(axis=0)) and np.all(hi >= dense.max(axis=0))
    np.testing.assert_allclose([lo, hi], [dense.min(axis=0), dense.max(axis=0)], rtol=1e-9, atol=1e-12)
    r, _ = plate
    seen = 0
    for seg, obj in _program_segments(r.program):
        ex = _exact_pass_peaks(obj) if seg.kind == "pass" else None
        if ex is None:
            continue
        seen += 1
        _, q, qd, qdd = _dense(seg, obj, 20_000.0)
        assert np.all(ex[0] <= q.min(axis=0) + 1e-12) and np.all(ex[1] >= q.max(axis=0) - 1e-12)
        for exact, sampled in ((ex[0], q.min(axis=0)), (ex[1], q.max(axis=0)), (ex[2], np.abs(qd).max(axis=0)),
                               (ex[3], np.abs(qdd).max(axis=0))):
            if exact is ex[2] or exact is ex[3]:
                assert np.all(exact >= sampled - 1e-12)
            np.testing.assert_allclose(exact, sampled, rtol=2e-4, atol=2e-3 * np.abs(exact).max())
    assert seen == len(r.program.passes)


def test_check_details_are_typed_and_their_json_keeps_the_report_order(plate):
    r, v = plate
    reach, lim, col = (v[n].details for n in ("reach", "limits", "collision"))
    assert isinstance(reach, ReachDetails) and isinstance(lim, LimitsDetails) and isinstance(col, CollisionDetails)
    assert isinstance(lim.rate, RateDetails) and isinstance(col.process, ProcessContact)
    assert col.process.max_interference_m == v.metrics["max_process_interference_m"] > 0
    assert col.min_distance_m == v.metrics["min_collision_distance_m"] > 0
    assert reach.max_position_error_m == v.metrics["max_position_error_m"] < 1e-5
    assert lim.rate.time_share_off_rate == v.metrics["time_share_off_rate_samples"]
    assert list(reach.to_json()) == [
        "reference", "samples_checked", "failing_samples", "tolerance_position_m", "tolerance_normal_m",
        "tolerance_axis_rad", "tangential_chord_fraction", "max_position_error_m", "max_normal_error_m",
        "max_tangential_error_m", "max_axis_error_rad", "waypoints", "passes", "problems", "first"]
    assert list(lim.to_json()) == [
        "first", "violations", "max_ratio", "min_position_margin_rad", "min_position_margin_joint", "jumps", "jerk",
        "controller_range", "dense", "interpolated_samples", "tolerance", "rate"]
    assert list(col.to_json())[:3] == ["first", "collisions", "configurations_in_collision"]
    assert list(col.to_json()["process"])[-1] == "excess_allowed_m"
    # the rate leaves out what it does not have: no message when it holds, no program without one
    assert list(lim.to_json()["rate"])[-3:] == ["first", "program", "slowed"] and lim.rate.message is None
    bare = verify(r.cell_model, r.trajectory, r.toolpath, limits=r.limits)["limits"].details.to_json()["rate"]
    assert list(bare)[-1] == "first" and "program" not in bare
    # read as the JSON too (callers written against report.json)
    assert col.get("first") is None and col["process"]["max_excess_m"] == col.process.max_excess_m
    assert dict(lim) == lim.to_json() and len(reach) == 15
