"""Part in hand: the robot holds the part against a spindle fixed in the cell (issue 20).

The toolpath stays in the part frame; forward kinematics of the exported joints, the flange's
``part`` frame by Pinocchio and the fixed tool's pose from the cell file, must put the tool at the
toolpath pose relative to the moving part. Every figure here is measured on the planned outputs.
"""

import json
import re

import numpy as np
import pinocchio as pin
import pytest
from conftest import CELLS
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree
from test_plan import read_joints

from robotpolish.cell.parse import load_cell
from robotpolish.cli import main
from robotpolish.errors import CellError, RobotpolishError
from robotpolish.model.holding import PartInHand, ToolOnFlange, holding_type
from robotpolish.model.kinematics import Kinematics
from robotpolish.model.scene import build_cell_model, home_check
from robotpolish.outputs.folder import read_toolpath_csv
from robotpolish.planning.ik import CellIK

CELL = CELLS / "knee-in-hand.yaml"


@pytest.fixture(scope="module")
def in_hand_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("in_hand") / "knee"
    return main(["plan", str(CELL), "-o", str(out)]), out


@pytest.fixture(scope="module")
def cm():
    return build_cell_model(load_cell(CELL))


def _tool_in_part(cell, model, q):
    """(n, 4, 4) the fixed tool (cell file's tool.pose) in the part frame of the flange, by Pinocchio."""
    data = model.createData()
    f = model.getFrameId("part")
    T_tool = cell.tool.pose.matrix
    out = np.empty((len(q), 4, 4))
    for k, x in enumerate(q):
        pin.framesForwardKinematics(model, data, x)
        out[k] = np.linalg.solve(data.oMf[f].homogeneous, T_tool)
    return out


def _on_path(P, pts, us):
    """u of the nearest point of the spline through ``pts(us)`` to each of ``P`` (following the path)."""
    i = np.empty(len(P), dtype=int)
    i[0] = cKDTree(pts).query(P[0])[1]
    for j in range(1, len(P)):
        lo = max(0, i[j - 1] - 2)
        i[j] = lo + int(np.argmin(np.linalg.norm(pts[lo:i[j - 1] + 8] - P[j], axis=1)))
    c = CubicSpline(us, pts)
    u = us[i]
    for _ in range(8):  # Newton on (c(u) - P) . c'(u) = 0
        r, d1, d2 = c(u) - P, c(u, 1), c(u, 2)
        u = np.clip(u - np.sum(r * d1, 1) / (np.sum(d1 * d1, 1) + np.sum(r * d2, 1)), us[0], us[-1])
    return u, c


def test_cell_keys_and_their_combinations(cell_file):
    cell = load_cell(CELL)
    assert cell.tool.fixed and cell.tool.mount is None and cell.workpiece.in_hand
    assert np.allclose(cell.tool.pose.xyz, [0.7, 0.0, 0.4]) and np.allclose(cell.workpiece.mount.xyz, [0, 0, 0.08])
    assert np.allclose(cell.workpiece.pose.matrix, np.eye(4))  # the toolpath frame is the part frame
    assert not load_cell(CELLS / "plate.yaml").workpiece.in_hand
    bad = [
        ({"tool.pose": {"xyz": [700, 0, 400]}}, "tool.pose", "not both"),  # plate: mount and pose
        ({"tool.mount": None}, "tool.mount", "missing required key"),
        ({"workpiece.mount": {"xyz": [0, 0, 80]}}, "workpiece.mount", "needs a fixed tool"),
        ({"tool.mount": None, "tool.pose": {"xyz": [700, 0, 400]}}, "workpiece.pose", "workpiece.mount"),
        ({"tool.mount": None, "tool.pose": {"xyz": [700, 0, 400]}, "workpiece.pose": None}, "workpiece.mount",
         "missing required key"),
        ({"tool.mount": None, "tool.pose": {"xyz": [700, 0, 400]}, "workpiece.pose": None,
          "workpiece.mount": {"xyz": "far"}}, "workpiece.mount.xyz", ""),
    ]
    for k, (changes, key, words) in enumerate(bad):
        with pytest.raises(CellError) as e:
            load_cell(cell_file(changes, name=f"bad{k}.yaml"))
        assert e.value.key == key and words in str(e.value), (changes, str(e.value))


def test_model_carries_the_part_on_the_flange(cm):
    m, gm = cm.model, cm.collision_model
    names = cm.geometry_names
    flange_joint = m.frames[m.getFrameId(cm.robot.flange)].parentJoint
    joint = {n: gm.geometryObjects[i].parentJoint for i, n in enumerate(names)}
    assert joint["workpiece"] == joint["workpiece:fixture"] == flange_joint
    assert joint["tool:abrasive"] == joint["tool:holder"] == joint["tool:spindle"] == 0
    assert "tool:bracket" not in names
    pairs = {frozenset(p): k for p, k in zip(cm.pair_names, cm.pair_kinds)}
    assert pairs[frozenset(("tool:abrasive", "workpiece"))] == "process"
    for fixed in ("tool:holder", "tool:spindle", "obstacle:spindle_stand"):
        assert pairs[frozenset(("workpiece", fixed))] == "environment"
        assert pairs[frozenset(("workpiece:fixture", fixed))] == "environment"
    assert pairs[frozenset(("workpiece:fixture", "tool:abrasive"))] == "environment"
    # the part against every robot link not on the flange's own joint, the base included
    links = {n for n in names if not n.startswith(("tool:", "workpiece", "obstacle:"))}
    assert "base_link" in links
    for link in links:
        if joint[link] != flange_joint:
            assert pairs.get(frozenset((link, "workpiece"))) == "self", link
    # the wrist's links against the fixed tool and the stand
    assert pairs[frozenset(("wrist_3_link", "tool:spindle"))] == "environment"
    assert home_check(cm) == []


def test_tcp_poses_are_the_fixed_tool_in_the_part_frame(cm):
    Q = np.random.default_rng(3).uniform(-2.5, 2.5, (40, 6))
    ref = _tool_in_part(cm.cell, cm.model, Q)
    assert np.abs(cm.tcp_poses(Q) - ref).max() < 1e-12  # batched
    assert np.abs(cm.tcp_poses(Q[:5]) - ref[:5]).max() < 1e-12  # row by row
    assert np.abs(cm.tcp_pose(Q[7]) - ref[7]).max() < 1e-12
    assert np.allclose(cm.world_tcp_poses(Q[:3]), cm.cell.tool.pose.matrix)
    j, M = cm.toolpath_frame
    assert j == cm.model.frames[cm.model.getFrameId(cm.robot.flange)].parentJoint
    assert np.allclose(M, cm.model.frames[cm.holding.part_frame].placement.homogeneous)


def test_ik_figures_are_relative(cm):
    """CellIK's Jacobian is the relative pose's: a small joint step moves the fixed tool in the part
    frame as J dq predicts (finite differences of the FK)."""
    ik = CellIK(cm)
    q = np.array([-0.34, -1.38, 2.29, -3.87, -1.09, 1.49])
    P, R, J, _ = ik.figures(q[None])
    T0 = cm.tcp_pose(q)
    assert np.allclose(P[0], T0[:3, 3]) and np.allclose(R[0], T0[:3, :3])
    h = 1e-6
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        T1 = cm.tcp_pose(q + dq)
        v = (T1[:3, 3] - T0[:3, 3]) / h
        W = (T1[:3, :3] @ T0[:3, :3].T - np.eye(3)) / h
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.allclose(J[0, :3, k], v, atol=1e-5) and np.allclose(J[0, 3:, k], w, atol=1e-5)


def test_plan_exits_0_and_fk_of_joints_csv_follows_toolpath_csv(in_hand_plan, cm):
    """The done-when of issue 20: at every polishing sample of joints.csv the fixed tool's pose in
    the moving part's frame lies on toolpath.csv within 0.01 mm and 0.01 deg, at du/dt = 1/T."""
    status, out = in_hand_plan
    assert status == 0
    report = json.loads((out / "report.json").read_text())
    assert report["ok"] is True
    for check in ("reach", "limits", "collision"):
        assert report["checks"][check]["ok"] is True, check
    cell = cm.cell
    _, t, q, p, _ = read_joints(out / "joints.csv")
    tp = read_toolpath_csv(out / "toolpath.csv")
    T = cell.process.loop_time
    worst_mm, worst_deg, on_rate, total = 0.0, 0.0, 0, 0
    for k in np.unique(p[p >= 0]):
        idx = np.flatnonzero(p == k)
        H = _tool_in_part(cell, cm.model, q[idx])
        sel = tp["pass"] == k
        u, c = _on_path(H[:, :3, 3], tp["positions"][sel], tp["u"][sel])
        a = CubicSpline(tp["u"][sel], tp["axes"][sel])(u)
        a /= np.linalg.norm(a, axis=1)[:, None]
        worst_mm = max(worst_mm, 1e3 * np.linalg.norm(c(u) - H[:, :3, 3], axis=1).max())
        worst_deg = max(worst_deg, np.degrees(np.arccos(np.clip(np.sum(a * H[:, :3, 2], 1), -1, 1))).max())
        rate = (u[4:] - u[:-4]) / (t[idx][4:] - t[idx][:-4])
        on_rate += np.sum(np.abs(rate * T - 1) <= 0.01)
        total += len(rate)
    assert worst_mm < 0.01 and worst_deg < 0.01, (worst_mm, worst_deg)
    assert on_rate / total >= 0.99
    # the toolpath is in the part frame: on the condyle's surface (|x| <= 40, |y| <= 30 mm, the
    # tool centre r - d0 = 15.8 mm above it), nowhere near the world's tool at (700, 0, 400) mm
    P = tp["positions"]
    assert np.abs(P[:, 0]).max() < 0.045 and np.abs(P[:, 2]).max() < 0.02


def test_u_proportional_to_time_and_limits(in_hand_plan, cm):
    _, out = in_hand_plan
    cell = cm.cell
    _, t, q, p, u = read_joints(out / "joints.csv")
    rates = np.concatenate([np.diff(u[p == k]) / np.diff(t[p == k]) for k in np.unique(p[p >= 0])])
    assert np.mean(np.abs(rates * cell.process.loop_time - 1) <= 0.01) >= 0.99
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]
    a = np.diff(v, axis=0) / dt[1:, None]
    assert np.all(np.abs(v) <= cm.robot.velocity * 1.01)
    assert np.all(np.abs(a) <= cm.robot.acceleration * 1.03)
    assert np.all((q >= cm.robot.lower) & (q <= cm.robot.upper))


def test_exported_joints_are_clear_and_in_contact(in_hand_plan, cm):
    """Coal on the cell model at the exported samples: nothing collides (the part against the fixed
    tool's holder and spindle, the stand and the robot) and the abrasive presses into the moving
    part by the nominal penetration while polishing."""
    _, out = in_hand_plan
    _, _, q, p, _ = read_joints(out / "joints.csv")
    assert cm.first_collision(q[::10]) is None
    pol = np.flatnonzero(p >= 0)[::97]
    depth = np.array([cm.process_interference(x) for x in q[pol]])
    assert np.all(np.abs(depth - cm.cell.tool.penetration) < 0.02e-3), (depth.min(), depth.max())


def test_the_part_against_the_robot_is_checked(cm):
    """Folded configurations that put the held part into the robot's own links are found."""
    rng = np.random.default_rng(0)
    found = set()
    for q in rng.uniform(-np.pi, np.pi, (3000, 6)):
        for i in cm.collisions(q):
            a, b = cm.pair_names[i]
            if "workpiece" in (a, b) or "workpiece:fixture" in (a, b):
                found.add((cm.pair_kinds[i], a if b.startswith("workpiece") else b))
        if any(k == "self" for k, _ in found):
            break
    assert any(k == "self" for k, _ in found), found


def test_failing_cell_part_swept_into_the_stand(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(CELLS / "failing" / "part_hits_stand.yaml"), "-o", str(out)]) == 1
    assert "workpiece <-> obstacle:stand_face" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["ok"] is False and report["checks"]["collision"]["ok"] is False
    assert report["checks"]["reach"]["ok"] is True
    assert not list(out.glob("program.*"))


def test_the_view_carries_the_toolpath_with_the_part(in_hand_plan, cm):
    """view.html draws the toolpath under the flange's node (it moves with the part), placed at
    the part frame, and the scene is centred on the robot and the fixed tool, not the world origin."""
    import base64

    import umsgpack

    status, out = in_hand_plan
    text = (out / "view.html").read_text()
    cmds = [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'^"([A-Za-z0-9+/=]{16,})",?$', text, re.M)]
    paths = {c["path"] for c in cmds if c.get("type") == "set_object"}
    j, placement = cm.toolpath_frame
    node = f"/meshcat/robot/{cm.model.names[j]}/toolpath"
    assert any(p.startswith(node + "/pass_") for p in paths), sorted(p for p in paths if "toolpath" in p)
    placed = [c for c in cmds if c.get("type") == "set_transform" and c["path"] == node]
    np.testing.assert_allclose(np.array(placed[-1]["matrix"], float).reshape(4, 4).T, placement, atol=1e-6)
    shift = [c for c in cmds if c.get("type") == "set_transform" and c["path"] == "/meshcat"][-1]
    centre = -np.array(shift["matrix"], float).reshape(4, 4).T[:3, 3]
    assert np.linalg.norm(centre - cm.tool_world[:3, 3]) < 1.0  # the cell, not the part frame's origin


@pytest.mark.parametrize("name", ["knee-in-hand.yaml", "knee.yaml"])
def test_holding_row_figures_equal_the_batched_ones(name):
    """The holding's two ways to the TCP in the toolpath frame agree: the IK's Pinocchio rows
    (tcp_rows, figures) and the cell model's batched FK and Jacobians (tcp_poses, tcp_jacobians)."""
    cm = build_cell_model(load_cell(CELLS / name))
    kin = Kinematics(cm.model)
    Q = cm.home + np.random.default_rng(5).uniform(-1.0, 1.0, size=(24, cm.model.nq))
    P, R = cm.holding.tcp_rows(kin, Q)
    T = cm.tcp_poses(Q)
    assert np.abs(P - T[:, :3, 3]).max() < 1e-12 and np.abs(R - T[:, :3, :3]).max() < 1e-12
    f = cm.holding.figures(kin, Q, (2, 3, 4))
    p, Rb, J = cm.tcp_jacobians(Q)
    assert np.abs(f.P - p).max() < 1e-12 and np.abs(f.R - Rb).max() < 1e-12
    assert np.abs(f.J - J).max() < 1e-12
    # the arm points, in the toolpath frame: the joints' origins seen from it
    Rs, ps = cm.joint_frames(Q)
    T0 = cm.frame_poses(cm.holding.moving_frame, Q) if isinstance(cm.holding, PartInHand) else None
    for c, j in enumerate((2, 3, 4)):
        want = ps[j] if T0 is None else np.einsum("nji,nj->ni", T0[:, :3, :3], ps[j] - T0[:, :3, 3])
        assert np.abs(f.S[:, c] - want).max() < 1e-12


def test_holding_of_the_placement_study():
    """What the placement study asks the holding: what moves, what stands, the points it screens."""
    held, flange = load_cell(CELLS / "knee-in-hand.yaml"), load_cell(CELLS / "knee.yaml")
    assert holding_type(held) is PartInHand and holding_type(flange) is ToolOnFlange
    assert PartInHand.moved("part") == "tool" and PartInHand.moved("tool") == "tool"
    assert PartInHand.moved("robot") == "robot" and ToolOnFlange.moved("part") == "part"
    with pytest.raises(RobotpolishError, match="move tool"):
        ToolOnFlange.moved("tool")
    assert (PartInHand.stand, PartInHand.stand_pose_key) == ("tool stand", "tool.pose")
    assert (ToolOnFlange.stand, ToolOnFlange.stand_pose_key) == ("part", "workpiece.pose")
    P = np.array([[0.01, 0.02, 0.03], [0.1, -0.05, 0.0]])
    T, P_stand, P_world = PartInHand.screen_points(held, P)
    assert np.allclose(P_stand[:, 0], [0, 0, 0, 1]) and np.allclose(P_world[:3, 0], held.tool.pose.xyz)
    T, P_stand, P_world = ToolOnFlange.screen_points(flange, P)
    assert np.allclose(T @ P_stand, P_world) and np.allclose(P_world[:3].T, P)
    # the held part's extent: at least the farthest given point from the flange
    M = held.workpiece.mount.matrix
    far = float(np.linalg.norm(P @ M[:3, :3].T + M[:3, 3], axis=1).max())
    assert PartInHand.mount_extent(held, P) >= far - 1e-12
    assert ToolOnFlange.mount_extent(flange) == pytest.approx(float(np.linalg.norm(flange.tool.mount.xyz)), abs=0)
