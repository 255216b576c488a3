"""Solving a pass again from a nearby solution (the per-corner rounding's later solves): vectorised
tool Jacobians against Pinocchio, Gauss-Newton to the exact poses on placo's roll, and placo's own
step from an exactly solved configuration (its axis tasks are singular there)."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from conftest import CELLS

import robotpolish as rp
from robotpolish.cell.parse import load_cell
from robotpolish.model.scene import build_cell_model
from robotpolish.planning.ik import CellIK, resolve_pass, solve_toolpath
from robotpolish.planning.toolpath import build_toolpath


@pytest.mark.parametrize("name", ["knee.yaml", "plate-irb4600.yaml", "plate-kr16.yaml", "plate-m20ia.yaml"])
def test_tool_jacobians_are_pinocchios(name):
    cm = build_cell_model(load_cell(CELLS / name))
    Q = cm.home + np.random.default_rng(3).uniform(-1.2, 1.2, size=(40, cm.model.nq))
    p, R, J = cm.tcp_jacobians(Q)
    model = pin.buildModelFromXML(cm.urdf_text)  # a fresh model from the cell's URDF, not the cell model's
    data, frame = model.createData(), model.getFrameId(cm.model.frames[cm.tcp_frame].name)
    for k, q in enumerate(Q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        assert np.abs(pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED) - J[k]).max() < 1e-12
        assert np.abs(data.oMf[frame].translation - p[k]).max() < 1e-12
        assert np.abs(data.oMf[frame].rotation - R[k]).max() < 1e-12


def test_part_in_hand_jacobians_are_the_fixed_tool_seen_from_the_moving_part():
    """Part in hand: the TCP in the part frame and its Jacobian there, against Pinocchio's part-frame
    Jacobian (the tool stands still: the TCP moves opposite to the part's point under it)."""
    cm = build_cell_model(load_cell(CELLS / "knee-in-hand.yaml"))
    Q = cm.home + np.random.default_rng(4).uniform(-1.0, 1.0, size=(40, cm.model.nq))
    p, R, J = cm.tcp_jacobians(Q)
    T = cm.tcp_poses(Q)
    assert np.abs(T[:, :3, 3] - p).max() < 1e-12 and np.abs(T[:, :3, :3] - R).max() < 1e-12
    model, tool = cm.model, cm.tool_world
    data = model.createData()
    for k, q in enumerate(Q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        Jp = pin.getFrameJacobian(model, data, cm.holding.part_frame, pin.LOCAL_WORLD_ALIGNED)  # at the part origin
        Mp = data.oMf[cm.holding.part_frame]
        lever = tool[:3, 3] - Mp.translation
        v = Jp[:3] + np.cross(Jp[3:].T, lever).T  # the part's point at the TCP
        want = -np.vstack([Mp.rotation.T @ v, Mp.rotation.T @ Jp[3:]])
        assert np.abs(want - J[k]).max() < 1e-12


@pytest.fixture(scope="module")
def knee_sharp_and_blended():
    cell = load_cell(CELLS / "knee.yaml")
    cm = build_cell_model(cell)
    ik = CellIK(cm)
    sharp = build_toolpath(cell, corner=0.0)
    return cm, ik, sharp, solve_toolpath(cm, sharp, ik=ik), build_toolpath(cell, corner=0.06)


def test_resolve_reaches_the_blended_poses_exactly_on_the_previous_roll(knee_sharp_and_blended):
    cm, ik, sharp, jp, blended = knee_sharp_and_blended
    model = pin.buildModelFromXML(cm.urdf_text)
    data, frame = model.createData(), model.getFrameId(cm.model.frames[cm.tcp_frame].name)
    for old, new in zip(jp.passes, blended.passes):
        moved = np.linalg.norm(new.positions - sharp.passes[old.index].positions, axis=1).max()
        assert moved > 1e-4  # the blends move the samples by a fraction of a millimetre
        pj = resolve_pass(ik, new, old)
        assert pj is not None and pj.index == old.index and pj.branch == old.branch
        for k in range(0, len(pj.q), 97):
            pin.framesForwardKinematics(model, data, pj.q[k])
            M = data.oMf[frame]
            assert np.linalg.norm(M.translation - new.positions[k]) < 1e-10  # [m]; placo's follow: ~5e-6
            assert np.dot(M.rotation[:, 2], new.axes[k] / np.linalg.norm(new.axes[k])) > 1 - 1e-14
            # the spindle roll is the previous solution's: its tcp x axis, projected normal to the new axis
            pin.framesForwardKinematics(model, data, old.q[k])
            x = data.oMf[frame].rotation[:, 0]
            a = M.rotation[:, 2]
            x = (x - x @ a * a) / np.linalg.norm(x - x @ a * a)
            assert np.dot(M.rotation[:, 0], x) > 1 - 1e-12
        assert np.abs(pj.q - old.q).max() < 0.05  # [rad] the same branch, nearby
        assert {e["kind"] for e in pj.events} <= {e["kind"] for e in old.events}
        assert pj.position_error.max() < 1e-10 and np.all(pj.iterations >= 1)


def test_resolve_declines_what_it_cannot_solve_the_same_way(knee_sharp_and_blended):
    _, ik, sharp, jp, blended = knee_sharp_and_blended
    p, old = blended.passes[0], jp.passes[0]
    shorter = replace(p, u=p.u[:-5], positions=p.positions[:-5], axes=p.axes[:-5], normals=p.normals[:-5])
    assert resolve_pass(ik, shorter, old) is None  # other samples: nothing to start from
    far = replace(p, positions=p.positions + np.array([0.0, 0.0, 3.0]))
    assert resolve_pass(ik, far, old) is None  # out of reach: no step converges there


def test_placo_steps_off_an_exactly_solved_configuration():
    """plate-spindle-yaw45's pass 1 starts, solved exactly, with the tool axis on its target and the
    tcp x axis exactly normal to it (the 45 degree spindle): placo's axis tasks are singular there and
    its QP solution is NaN. The approach lift from that start is still solved."""
    p = rp.plan(CELLS / "plate-spindle-yaw45.yaml")
    ik = CellIK(p.cell_model)
    pp, pj = p.toolpath.passes[1], p.joint_path.passes[1]
    assert pj.position_error.max() < 1e-10  # the exact solution
    n, a = pp.normals[0] / np.linalg.norm(pp.normals[0]), pp.axes[0] / np.linalg.norm(pp.axes[0])
    q, pe, ae = ik.solve_pose(pp.positions[0] + 0.01 * n, a, pj.q[0])
    assert pe < 1e-6 and ae < 1e-6
    assert np.abs(q - pj.q[0]).max() < 0.1
    assert p.ok
