"""IK stage (robotpolish.planning.ik) on real robot models: accuracy, free rotation, continuity, reach.

Toolpaths are built here from :class:`robotpolish.planning.toolpath.Pass` values (trochoids on a flat
plate and on a sphere), and from ``build_toolpath`` on the example cells. Every check of the
solved configurations uses a fresh Pinocchio model built from the URDF text, never the solver.

Until ``robotpolish.model.scene.build_cell_model`` exists, the cell model (robot URDF + ``world`` and
``tcp`` links) is built by the private fixture below with the same contract.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import yaml

from robotpolish.cell.parse import load_cell
from robotpolish.model.holding import ToolOnFlange
from robotpolish.model.robots import Controller, RobotDefinition
from robotpolish.planning import ik
from robotpolish.planning.ik.geometry import normalize
from robotpolish.planning.toolpath import Pass, Toolpath
from robotpolish.runtime import executors
from robotpolish.runtime.executors import ForkingExecutor, SerialExecutor

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ROOT / "robots"
TOL_POS = 1e-5  # [m] 0.01 mm
TOL_AXIS = math.radians(0.01)  # [rad]
ROLL_BAND = math.radians(0.5)  # [rad] free rotation band over a pass with a fixed tool axis
MOUNT_XYZ = (0.0, 0.0, 0.15)  # [m] right-angle spindle 150 mm out of the flange
MOUNT_RPY = (0.0, math.pi / 2, 0.0)


# --------------------------------------------------------------------------- cell model fixture


def _model_module():
    try:
        return importlib.import_module("robotpolish.model.scene")
    except ImportError:
        return None


def _erd_share() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    f = next(f for f in dist.files if str(f).endswith("robots/ur_description/urdf/ur10_robot.urdf"))
    return Path(f.locate()).parents[4]  # .../cmeel.prefix/share


def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _private_cell_model(name: str, base_xyz=(0, 0, 0), base_rpy=(0, 0, 0)):
    """The CellModel contract built from ``robots/<name>.yaml`` (stand-in for model.py)."""
    file = ROBOTS / f"{name}.yaml"
    if not file.exists():
        pytest.skip(f"robot definition robots/{name}.yaml does not exist yet")
    spec = yaml.safe_load(file.read_text())
    if spec["urdf"].startswith("example-robot-data:"):
        share = _erd_share()
        urdf = share / "example-robot-data" / "robots" / spec["urdf"].split(":", 1)[1]
    else:
        share = ROBOTS
        urdf = ROBOTS / spec["urdf"]
    text = urdf.read_text().replace("package://", str(share) + "/")
    text = re.sub(r"<\?xml[^>]*\?>", "", text)
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
    text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
    # the cell's own world root (the UR URDFs bring their own "world" link)
    text = re.sub(r'<link name="world"\s*/>', "", text)
    text = re.sub(r'<joint name="world_joint".*?</joint>', "", text, flags=re.S)
    base = pin.buildModelFromXML(text)
    root = next(f.name for f in base.frames
                if f.type == pin.FrameType.BODY and f.parentJoint == 0 and f.name != "universe")
    text = text.replace(
        "</robot>",
        f'<link name="world"/><joint name="world_to_base" type="fixed"><parent link="world"/>'
        f'<child link="{root}"/><origin xyz="{_fmt(base_xyz)}" rpy="{_fmt(base_rpy)}"/></joint>'
        f'<link name="tcp"/><joint name="tool_mount" type="fixed"><parent link="{spec["flange"]}"/>'
        f'<child link="tcp"/><origin xyz="{_fmt(MOUNT_XYZ)}" rpy="{_fmt(MOUNT_RPY)}"/></joint></robot>',
    )
    model = pin.buildModelFromXML(text)
    joints = tuple(spec["joints"])
    assert tuple(model.names[i] for i in range(1, model.njoints)) == joints
    lim = spec.get("limits", {})
    vel = np.radians(lim["velocity"]) if "velocity" in lim else model.velocityLimit.copy()
    robot = RobotDefinition(
        name=name, file=file, urdf=urdf, package_dirs=(share,), flange=spec["flange"], joints=joints,
        home=np.radians(spec["home"]), lower=model.lowerPositionLimit.copy(),
        upper=model.upperPositionLimit.copy(), velocity=vel, acceleration=2 * vel, jerk=20 * vel,
        controller=Controller("urscript", np.ones(6), np.zeros(6)), disabled_pairs=(),
        description=str(spec.get("reach", "")),
    )
    return SimpleNamespace(
        urdf_text=text, model=model, data=model.createData(), tcp_frame=model.getFrameId("tcp"),
        tcp_frame_name="tcp", robot=robot, cell=None, reach=float(spec.get("reach", 1.3)),
        holding=ToolOnFlange(model.getFrameId("tcp"), np.eye(4)),
    )


_CACHE: dict = {}


def _reach(name: str) -> float:
    file = ROBOTS / f"{name}.yaml"
    if not file.exists():
        pytest.skip(f"robot definition robots/{name}.yaml does not exist yet")
    return float(yaml.safe_load(file.read_text()).get("reach", 1.3))


def cell_model(name: str = "ur10"):
    """The cell model of ``name`` at the origin, with the 150 mm right-angle spindle.

    From ``robotpolish.model.scene.build_cell_model`` (the plate cell with its robot replaced) once it
    exists, else from the private fixture above.
    """
    if name not in _CACHE:
        mm = _model_module()
        robots = importlib.import_module("robotpolish.model.robots")
        if mm is not None and hasattr(mm, "build_cell_model") and hasattr(robots, "load_robot"):
            if not (ROBOTS / f"{name}.yaml").exists():
                pytest.skip(f"robot definition robots/{name}.yaml does not exist yet")
            cell = load_cell(ROOT / "cells" / "plate.yaml")
            cm = mm.build_cell_model(cell, robot=robots.load_robot(name))
            _CACHE[name] = cm
        else:
            _CACHE[name] = _private_cell_model(name)
    return _CACHE[name]


# --------------------------------------------------------------------------- toolpaths


def trochoid(loops: int, spl: int = 64, R=0.012, a=0.006, pitch=0.0025):
    """u, U1 along the carrier (scaled to the pitch) [m], U2 along the tool axis [m]."""
    u = np.arange(loops * spl + 1) / spl
    U1 = R * (1 - np.cos(2 * np.pi * u)) + a * u
    U2 = -R * np.sin(2 * np.pi * u)
    return u, U1, U2, U1 * pitch / a


def plate_pass(index, start, carrier=(0, 1, 0), normal=(0, 0, 1), loops=30, pitch=0.0025, r=0.016, d0=0.0002,
               spl=64):
    """Flank-polishing trochoid on a flat plate; tool axis = normal x carrier (tangent, across)."""
    t = np.asarray(carrier, float) / np.linalg.norm(carrier)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    axis = np.cross(n, t)
    u, U1, U2, s = trochoid(loops, spl=spl, pitch=pitch)
    C = np.asarray(start, float) + s[:, None] * t
    P = C + (r - d0) * n + U2[:, None] * axis
    k = len(u)
    return Pass(index=index, u=u, positions=P, axes=np.tile(axis, (k, 1)), normals=np.tile(n, (k, 1)),
                contacts=C, carrier_s=s, U1=U1, U2=U2)


def sphere_pass(index, centre, rho=0.15, polar=math.radians(45), phi0=math.pi, loops=30, r=0.016, d0=0.0002):
    """Trochoid along a latitude circle of a sphere; the tangent tool axis turns with the carrier."""
    u, U1, U2, s = trochoid(loops)
    rl = rho * math.sin(polar)
    phi = phi0 - s / rl
    sp, cp = np.sin(phi), np.cos(phi)
    n = np.stack([math.sin(polar) * cp, math.sin(polar) * sp, np.full_like(phi, math.cos(polar))], axis=1)
    t = np.stack([sp, -cp, np.zeros_like(phi)], axis=1)  # d/ds of the contact point, unit
    axis = np.cross(n, t)
    C = np.asarray(centre, float) + rho * n
    P = C + (r - d0) * n + U2[:, None] * axis
    return Pass(index=index, u=u, positions=P, axes=axis, normals=n, contacts=C, carrier_s=s, U1=U1, U2=U2)


def toolpath(passes, loop_time=0.5, spl=64):
    return Toolpath(passes=tuple(passes), pattern="trochoid", loop_time=loop_time, samples_per_loop=spl)


def plate_toolpath(x=0.75, z=0.3, n_passes=3, loops=30):
    return toolpath([plate_pass(k, (x + 0.03 * k, -0.04, z), loops=loops) for k in range(n_passes)])


# --------------------------------------------------------------------------- checks


def fk_check(cm, jp, tp):
    """FK of every configuration on a fresh fixed-base model -> max position [m], axis [rad] errors."""
    model = pin.buildModelFromXML(cm.urdf_text)
    data = model.createData()
    f = model.getFrameId("tcp")
    worst_p = worst_a = 0.0
    for p, pj in zip(tp.passes, jp.passes):
        assert pj.q.shape == (len(p), 6)
        P = np.empty((len(p), 3))
        Z = np.empty((len(p), 3))
        for i, q in enumerate(pj.q):
            pin.framesForwardKinematics(model, data, q)
            P[i] = data.oMf[f].translation
            Z[i] = data.oMf[f].rotation[:, 2]
        ep = np.linalg.norm(P - p.positions, axis=1)
        ea = np.arccos(np.clip(np.sum(Z * p.axes, axis=1) / np.linalg.norm(p.axes, axis=1), -1, 1))
        np.testing.assert_allclose(ep, pj.position_error, atol=1e-9)
        worst_p, worst_a = max(worst_p, ep.max()), max(worst_a, ea.max())
    return worst_p, worst_a


def free_rotation(cm, pj, p):
    """Angle of the tcp x axis about the tool axis relative to the first waypoint [rad], by FK."""
    model = pin.buildModelFromXML(cm.urdf_text)
    data = model.createData()
    f = model.getFrameId("tcp")
    X = np.empty((len(pj.q), 3))
    for i, q in enumerate(pj.q):
        pin.framesForwardKinematics(model, data, q)
        X[i] = data.oMf[f].rotation[:, 0]
    A = p.axes / np.linalg.norm(p.axes, axis=1, keepdims=True)
    x0 = X[0] - np.sum(X[0] * A, axis=1, keepdims=True) * A
    x0 /= np.linalg.norm(x0, axis=1, keepdims=True)
    return np.unwrap(np.arctan2(np.sum(np.cross(x0, X) * A, axis=1), np.sum(x0 * X, axis=1)))


def max_step_ratio(jp, tp, cm):
    dt = jp.loop_time / tp.samples_per_loop
    v = np.asarray(cm.robot.velocity)
    return max(float(np.max(np.abs(np.diff(pj.q, axis=0)) / (dt * v))) for pj in jp.passes)


# --------------------------------------------------------------------------- tests


@pytest.fixture(scope="module")
def plate_solution():
    cm = cell_model("ur10")
    tp = plate_toolpath()
    seen = []
    jp = ik.solve_toolpath(cm, tp, loop_time=0.5, progress=lambda d, t: seen.append((d, t)))
    return cm, tp, jp, seen


def test_plate_fk_matches_every_pose(plate_solution):
    cm, tp, jp, seen = plate_solution
    ep, ea = fk_check(cm, jp, tp)
    assert ep <= TOL_POS and ea <= TOL_AXIS, (ep, math.degrees(ea))
    rep = ik.reach_report(jp)
    assert rep["ok"] and rep["continuity_ok"], rep
    assert seen[-1] == (tp.n_poses, tp.n_poses)
    st = jp.stats()
    # placo on every 4th waypoint, then two Gauss-Newton steps reach every pose exactly: no re-solves
    assert st["iterations_per_waypoint"] <= 2.5 and st["max_iterations"] <= ik.exact.NEWTON_STEPS
    assert st["max_position_error_m"] < 1e-10
    for pj in jp.passes:
        assert "elbow" in pj.branch and "spindle roll" in pj.branch
        assert pj.manipulability.shape == (len(pj.u),) and np.all(pj.manipulability > 0)
        assert pj.limit_margin.shape == (len(pj.u), 6) and np.all(pj.limit_margin > 0)


def test_placo_follows_about_16_waypoints_a_loop_on_long_loops(caplog):
    """From 128 samples per loop placo follows every 8th waypoint (4 below 80): the passes are as
    exact as when it follows every 4th, on the same branch, with the spindle roll within a fraction
    of a degree of it (the roll is free: placo's, splined, on other knots)."""
    o = ik.IKOptions()
    assert [ik.solver.follow_stride(o, s) for s in (16, 64, 79, 80, 127, 128, 1000)] == [4, 4, 4, 5, 7, 8, 8]
    assert ik.solver.follow_stride(ik.IKOptions(follow_stride=1), 500) == 1
    cm = cell_model("ur10")
    tp = toolpath([plate_pass(k, (0.75 + 0.03 * k, -0.04, 0.3), loops=8, spl=128) for k in range(2)], spl=128)
    with caplog.at_level("INFO", logger="robotpolish.planning.ik.passes"):
        wide = ik.solve_toolpath(cm, tp, loop_time=0.5)
    assert caplog.text.count("placo every 8th waypoint, exact in between") == 2, caplog.text
    close = ik.solve_toolpath(cm, tp, loop_time=0.5, options=ik.IKOptions(follow_stride=4))
    for jp in (wide, close):
        ep, ea = fk_check(cm, jp, tp)
        assert ep <= TOL_POS and ea <= TOL_AXIS, (ep, math.degrees(ea))
        assert ik.reach_report(jp)["continuity_ok"]
        assert jp.stats()["max_position_error_m"] < 1e-10
    for a, b in zip(wide.passes, close.passes):
        assert a.branch == b.branch
        assert np.abs(a.q - b.q).max() < math.radians(0.5), math.degrees(np.abs(a.q - b.q).max())


def test_plate_free_rotation_and_joint_steps(plate_solution):
    cm, tp, jp, _ = plate_solution
    for p, pj in zip(tp.passes, jp.passes):
        roll = free_rotation(cm, pj, p)
        assert np.ptp(roll) <= ROLL_BAND, math.degrees(np.ptp(roll))
        np.testing.assert_allclose(roll, pj.roll, atol=1e-6)
    assert max_step_ratio(jp, tp, cm) <= jp.velocity_margin
    # passes start where the previous one ended, on the same branch: a short link move
    for a, b in zip(jp.passes, jp.passes[1:]):
        assert np.max(np.abs(b.q[0] - a.q[-1])) < 1.0
        assert a.branch.split(", spindle")[0] == b.branch.split(", spindle")[0]


def test_approach_configurations_lie_on_the_pass_branch(plate_solution):
    cm, tp, jp, _ = plate_solution
    ends = ik.approach_configurations(cm, tp, jp, 0.02)
    model = pin.buildModelFromXML(cm.urdf_text)
    data = model.createData()
    f = model.getFrameId("tcp")
    for e, p, pj in zip(ends, tp.passes, jp.passes):
        assert e.ok
        for q, k, pose in ((e.approach, 0, e.approach_pose), (e.retract, -1, e.retract_pose)):
            pin.framesForwardKinematics(model, data, q)
            want = p.positions[k] + 0.02 * p.normals[k]
            np.testing.assert_allclose(pose, [want, p.axes[k] / np.linalg.norm(p.axes[k])], atol=1e-12)
            assert np.linalg.norm(data.oMf[f].translation - want) <= TOL_POS
            assert np.degrees(np.arccos(min(1, data.oMf[f].rotation[:, 2] @ p.axes[k]))) <= 0.01
            assert np.max(np.abs(q - pj.q[k])) < 0.2  # same branch, a small move


def test_sphere_pass_turning_axis():
    cm = cell_model("ur10")
    tp = toolpath([sphere_pass(0, (0.75, 0.0, 0.15)), sphere_pass(1, (0.75, 0.0, 0.15), polar=math.radians(35))])
    jp = ik.solve_toolpath(cm, tp, loop_time=0.5)
    ep, ea = fk_check(cm, jp, tp)
    assert ep <= TOL_POS and ea <= TOL_AXIS
    rep = ik.reach_report(jp)
    assert rep["ok"] and rep["continuity_ok"], rep["events"][:5]
    assert max_step_ratio(jp, tp, cm) <= jp.velocity_margin
    for p, pj in zip(tp.passes, jp.passes):
        # the tool axis turns by ~40 deg along the pass; the free rotation follows it smoothly
        roll = free_rotation(cm, pj, p)
        assert np.max(np.abs(np.diff(roll))) < math.radians(0.5)


def test_out_of_reach_names_the_waypoint_ranges():
    cm = cell_model("ur10")
    # carrier runs away from the robot along x, from inside the reach to well beyond it
    far = plate_pass(0, (1.05, 0.0, 0.3), carrier=(1, 0, 0), normal=(0, 0, 1), loops=30, pitch=0.015)
    near = plate_pass(1, (0.75, -0.04, 0.3), loops=5)
    jp = ik.solve_toolpath(cm, toolpath([far, near]), loop_time=0.5)
    rep = ik.reach_report(jp)
    assert not rep["ok"]
    ranges = rep["unreachable"]
    assert ranges and all(r["pass"] == 0 for r in ranges)
    r = ranges[-1]
    assert 0 < ranges[0]["first"] and r["last"] == len(far) - 1
    assert r["reason"] in ("out of reach", "singular", "joint limit")
    assert r["max_position_error_m"] > 1e-3
    # the reachable part and the next pass are still solved to the accuracy
    pj = jp.passes[0]
    assert np.all(pj.position_error[: ranges[0]["first"]] <= TOL_POS)
    assert jp.passes[1].position_error.max() <= TOL_POS


def test_too_fast_loop_time_reports_jumps():
    cm = cell_model("ur10")
    tp = toolpath([plate_pass(0, (0.75, -0.04, 0.3), loops=4)])
    jp = ik.solve_toolpath(cm, tp, loop_time=0.01)
    rep = ik.reach_report(jp)
    assert rep["ok"]  # accuracy first: every pose is still met
    assert not rep["continuity_ok"]
    e = rep["events"][0]
    assert e["kind"] == "jump" and e["joint"] in cm.robot.joints and e["index"] >= 0


ROBOT_NAMES = ["ur10", "ur5", "irb4600", "kr16", "m20ia"]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_each_robot_within_its_reach(name):
    cm = cell_model(name)
    reach = _reach(name)
    x, z = 0.55 * reach, 0.3 * reach
    tp = toolpath([plate_pass(0, (x, -0.04, z), loops=20), plate_pass(1, (x + 0.03, -0.04, z), loops=20)])
    jp = ik.solve_toolpath(cm, tp, loop_time=0.5)
    ep, ea = fk_check(cm, jp, tp)
    rep = ik.reach_report(jp)
    assert ep <= TOL_POS and ea <= TOL_AXIS, (name, ep, math.degrees(ea), rep["unreachable"][:3])
    assert rep["continuity_ok"], rep["events"][:5]
    assert max_step_ratio(jp, tp, cm) <= jp.velocity_margin
    for p, pj in zip(tp.passes, jp.passes):
        assert np.ptp(free_rotation(cm, pj, p)) <= ROLL_BAND


def test_example_cells_if_the_toolpath_stage_exists():
    tpmod = importlib.import_module("robotpolish.planning.toolpath")
    if not hasattr(tpmod, "build_toolpath"):
        pytest.skip("robotpolish.planning.toolpath.build_toolpath does not exist yet")
    cell = load_cell(ROOT / "cells" / "plate.yaml")
    tp = tpmod.build_toolpath(cell)
    mm = _model_module()
    if mm is not None and hasattr(mm, "build_cell_model"):
        cm = mm.build_cell_model(cell)
    else:
        base = cell.robot.base
        cm = _private_cell_model("ur10", base.xyz, base.rpy)
    jp = ik.solve_toolpath(cm, tp, loop_time=cell.process.loop_time)
    ep, ea = fk_check(cm, jp, tp)
    assert ep <= TOL_POS and ea <= TOL_AXIS
    rep = ik.reach_report(jp)
    assert rep["ok"], rep["unreachable"][:3]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_elbow_sign_closed_form_matches_the_jacobians(name):
    cm = cell_model(name)
    c = ik.CellIK(cm)
    rng = np.random.default_rng(7)
    Q = rng.uniform(np.maximum(c.lower, -math.pi), np.minimum(c.upper, math.pi), (300, 6))
    _, _, J, S = c.figures(Q)
    _, el, _ = c.branch_indicators(Q, J, S)
    np.testing.assert_array_equal(c.elbow_signs(Q), el)


def test_fast_loop_configurations_are_the_solver_state_and_figures_are_exact_where_sampled():
    cm = cell_model("ur10")
    tp = toolpath([plate_pass(0, (0.75, -0.04, 0.3), loops=6)])
    c = ik.CellIK(cm)
    jp = ik.solve_toolpath(cm, tp, loop_time=0.5, ik=c)
    pj = jp.passes[0]
    p = tp.passes[0]
    # the running sum of the solver's steps is its own state, bit for bit
    q0, x_ref, _ = ik.choose_start(c, p, c.home, dt=0.5 / 64, samples_per_loop=64)
    Q, _ = c.follow(p.positions, normalize(p.axes), x_ref, q0, 0.5 / 64)
    np.testing.assert_array_equal(Q[-1], c.get_q())
    # Jacobian figures: exact on the sampled rows, between their neighbours elsewhere
    _, _, J, _ = c.figures(pj.q)
    man = np.abs(np.linalg.det(J))
    tman = c.task_manipulability(J, normalize(p.axes))
    k = c.options.figures_every
    rows = np.r_[np.arange(0, len(pj.q), k), len(pj.q) - 1]
    np.testing.assert_allclose(pj.manipulability[rows], man[rows], rtol=1e-12)
    np.testing.assert_allclose(pj.task_manipulability[rows], tman[rows], rtol=1e-12)
    np.testing.assert_allclose(pj.manipulability, man, rtol=5e-3)  # interpolated: ~0.1 % here
    np.testing.assert_allclose(pj.task_manipulability, tman, rtol=5e-3)


def test_start_reuse_keeps_the_searched_branch_and_roll():
    cm = cell_model("ur10")
    tp = plate_toolpath(n_passes=3, loops=10)
    searched = ik.solve_toolpath(cm, tp, loop_time=0.5, options=ik.IKOptions(start_reuse_slack=-1.0))
    reused = ik.solve_toolpath(cm, tp, loop_time=0.5)
    assert [p.branch for p in reused.passes] == [p.branch for p in searched.passes]
    for a, b in zip(searched.passes, reused.passes):
        assert np.max(np.abs(a.q[0] - b.q[0])) < 1e-3
    ep, ea = fk_check(cm, reused, tp)
    assert ep <= TOL_POS and ea <= TOL_AXIS
    rep = ik.reach_report(reused)
    assert rep["ok"] and rep["continuity_ok"]


def test_two_halves_solve_every_pose_on_the_same_branch(plate_solution):
    cm, tp, jp, _ = plate_solution
    halves = ik.solve_toolpath(cm, tp, loop_time=0.5, split=True)
    assert len(tp.passes) >= 2 and len(halves.passes) == len(tp.passes)
    ep, ea = fk_check(cm, halves, tp)
    assert ep <= TOL_POS and ea <= TOL_AXIS
    rep = ik.reach_report(halves)
    assert rep["ok"] and rep["continuity_ok"], rep
    m = (len(tp.passes) + 1) // 2
    # the first half is the sequential solve; the second starts on its branch and roll
    for a, b in zip(jp.passes[:m], halves.passes[:m]):
        np.testing.assert_array_equal(a.q, b.q)
    for a, b in zip(jp.passes[m:], halves.passes[m:]):
        assert a.branch.split(", spindle")[0] == b.branch.split(", spindle")[0]
        assert np.max(np.abs(a.q[0] - b.q[0])) < 0.05
    defaults = ik.solve_toolpath.__kwdefaults__
    assert defaults["split"] is None and defaults["executor"] is None and ik.SPLIT_MIN_WAYPOINTS > tp.n_poses


class CountingForkingExecutor(ForkingExecutor):
    """A :class:`ForkingExecutor` that counts the calls submitted to it."""

    def __init__(self):
        super().__init__()
        self.submitted = 0

    def submit(self, fn, *args):
        self.submitted += 1
        return super().submit(fn, *args)


@pytest.mark.skipif(not executors.can_fork(), reason="no fork or one core: ForkingExecutor would run its calls here")
def test_two_halves_are_the_same_serial_and_forked():
    """The second half in a forked child gives the same joints as solved here, bit for bit."""
    cm = cell_model("ur10")
    tp = plate_toolpath(n_passes=5, loops=10)
    forking = CountingForkingExecutor()
    forked = ik.solve_toolpath(cm, tp, loop_time=0.5, split=True, executor=forking)
    assert forking.submitted == 1
    serial = ik.solve_toolpath(cm, tp, loop_time=0.5, split=True, executor=SerialExecutor())
    here = ik.solve_toolpath(cm, tp, loop_time=0.5, split=True)
    assert len(forked.passes) == len(serial.passes) == len(here.passes) == len(tp.passes)
    for a, b, c in zip(forked.passes, serial.passes, here.passes):
        for x in (b, c):
            np.testing.assert_array_equal(a.q, x.q)
            np.testing.assert_array_equal(a.position_error, x.position_error)
            np.testing.assert_array_equal(a.roll, x.roll)
            assert a.branch == x.branch and a.events == x.events
