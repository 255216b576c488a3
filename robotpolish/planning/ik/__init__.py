"""5-axis to joints: differential IK with placo along the whole toolpath (docs/design.md §4).

Every tool pose of a :class:`~robotpolish.planning.toolpath.Toolpath` (TCP position and unit tool axis,
world frame, or the part frame when the robot holds the part against a fixed tool) becomes a
joint configuration of the cell's robot. The tool task has 5 degrees of
freedom; the rotation about the spindle axis (tcp z) is the robot's one redundant DOF.

- :mod:`.solver`: :class:`IKOptions` and :class:`CellIK`, the placo problem and its tasks, and
  the Pinocchio check model;
- :mod:`.start`: the start configuration and branch of each pass (:func:`choose_start`);
- :mod:`.passes`: :func:`solve_pass`, :func:`solve_toolpath`, :func:`solve_pose`,
  :func:`approach_configurations` and the values they return;
- :mod:`.reach`: pose errors, the figures of a solved pass and :func:`reach_report`;
- :mod:`.geometry`: vector helpers.
"""

from __future__ import annotations

from robotpolish.planning.ik.passes import (
    LIFT_STEP,
    SPLIT_MIN_WAYPOINTS,
    JointPath,
    PassEnds,
    PassJoints,
    approach_configurations,
    resolve_pass,
    resolved_joints,
    solve_pass,
    solve_pose,
    solve_toolpath,
)
from robotpolish.planning.ik.reach import flange_off_axis, pose_errors, reach_report
from robotpolish.planning.ik.solver import CellIK, IKError, IKOptions
from robotpolish.planning.ik.start import StartHint, choose_start

__all__ = [
    "IKOptions",
    "IKError",
    "PassJoints",
    "JointPath",
    "PassEnds",
    "CellIK",
    "solve_toolpath",
    "solve_pass",
    "resolve_pass",
    "resolved_joints",
    "solve_pose",
    "choose_start",
    "StartHint",
    "approach_configurations",
    "reach_report",
    "pose_errors",
    "flange_off_axis",
    "SPLIT_MIN_WAYPOINTS",
    "LIFT_STEP",
]
