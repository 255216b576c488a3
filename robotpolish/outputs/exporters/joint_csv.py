"""Joint CSV and ROS ``trajectory_msgs/JointTrajectory`` JSON, for any robot.

Files:
    ``joints.csv``: header ``t,<joint names...>,pass,u`` (docs/cell-format.md); time [s],
    joint angles [rad] in the *model* convention (the URDF's, not the controller's), ``pass``
    -1 and ``u`` empty during link moves. No comment line: the first line is the header.

    ``trajectory.json``: the same samples shaped like ``trajectory_msgs/msg/JointTrajectory``
    (ROS 2: ``joint_names``, ``points[]`` with ``positions``, ``velocities``,
    ``accelerations`` and ``time_from_start: {sec, nanosec}``; ``builtin_interfaces/Duration``
    splits time into whole seconds and nanoseconds). The program header goes in an extra
    top-level ``robotpolish`` object; ``header.frame_id`` is empty as in the message default.

Reference: ROS 2 ``trajectory_msgs/msg/JointTrajectory`` and ``JointTrajectoryPoint``
message definitions (docs.ros.org, common_interfaces).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from robotpolish.model.robots import RobotDefinition
from robotpolish.outputs.exporters._common import ProgramInfo, write_all
from robotpolish.outputs.exporters.number_text import format_rows
from robotpolish.planning.trajectory import Trajectory

LANGUAGE = None  # any robot
DIGITS_RAD = 9  # 1e-9 rad = 6e-8 deg
DIGITS_T = 6  # 1 us
def fixed_columns_text(columns: np.ndarray, digits) -> str:
    """The rows of ``columns`` (n, k) as CSV text: fields joined by ``,``, each row ended by a newline,
    column j formatted as ``"%.<digits[j]>f"`` (``"%d"`` where ``digits[j]`` is None), byte-identical
    to Python's ``%`` (:func:`~robotpolish.outputs.exporters._common.format_rows`)."""
    return format_rows(",".join("%d" if d is None else f"%.{d}f" for d in digits) + "\n", columns)


def csv_text(trajectory: Trajectory) -> str:
    """The ``joints.csv`` text."""
    q = np.asarray(trajectory.q, dtype=float)
    n = q.shape[1]
    head = ",".join(["t", *trajectory.joint_names, "pass", "u"]) + "\n"
    cols = np.column_stack([trajectory.t, q, trajectory.pass_index, trajectory.u])
    body = fixed_columns_text(cols, [DIGITS_T, *[DIGITS_RAD] * n, None, 9])
    # u is the last column: NaN (link move) becomes an empty field
    return head + body.replace(",nan\n", ",\n")


def json_text(trajectory: Trajectory, info: ProgramInfo) -> str:
    """The ``trajectory.json`` text (JointTrajectory-shaped)."""
    q = np.asarray(trajectory.q, dtype=float)
    n = q.shape[1]
    ns = np.round(np.asarray(trajectory.t, dtype=float) * 1e9).astype(np.int64)
    sec, nanosec = np.divmod(ns, 1_000_000_000)
    vec = ", ".join([f"%.{DIGITS_RAD}f"] * n)
    row = (f'    {{"positions": [{vec}], "velocities": [{vec}], "accelerations": [{vec}], '
           '"time_from_start": {"sec": %d, "nanosec": %d}},\n')
    cols = np.column_stack([q, trajectory.qd, trajectory.qdd, sec, nanosec])
    points = format_rows(row, cols).rstrip(",\n")
    meta = {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(trajectory.joint_names),
    }
    extra = {"robotpolish": {
        "cell": info.cell, "robot": info.robot, "pattern": info.pattern,
        "loop_time_s": info.loop_time, "cycle_time_s": info.cycle_time,
        "verified": info.verified, "command": info.command,
        "sample_time_s": trajectory.sample_time,
        "pass_index": np.asarray(trajectory.pass_index).astype(int).tolist(),
    }}
    head = json.dumps(meta)[:-1]
    tail = json.dumps(extra)[1:]
    return f'{head}, "points": [\n{points}\n  ], {tail}\n'


def program_texts(trajectory: Trajectory, robot: RobotDefinition, info: ProgramInfo) -> dict[str, str]:
    """``{file name: text}`` of the ``csv`` format's program: ``trajectory.json`` (``joints.csv`` is
    written with the plan's views, whatever the checks say)."""
    return {"trajectory.json": json_text(trajectory, info)}


def export(trajectory: Trajectory, robot: RobotDefinition, info: ProgramInfo,
           out_dir: Path) -> list[Path]:
    """Write ``joints.csv`` and ``trajectory.json`` in ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    return write_all({
        out_dir / "joints.csv": csv_text(trajectory),
        out_dir / "trajectory.json": json_text(trajectory, info),
    })
