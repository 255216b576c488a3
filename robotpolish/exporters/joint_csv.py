"""Joint CSV and ROS ``trajectory_msgs/JointTrajectory`` JSON, for any robot.

Files:
    ``joints.csv``: header ``t,<joint names...>,pass,u`` (the cell-format contract); time [s],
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

from ..robots import RobotDefinition
from ..trajectory import Trajectory
from ._common import ProgramInfo, format_rows, write_all

LANGUAGE = None  # any robot
DIGITS_RAD = 9  # 1e-9 rad = 6e-8 deg
DIGITS_T = 6  # 1 us
#: a table with a value this large (in magnitude) is formatted by Python (:func:`format_rows`): its
#: text could run to hundreds of digits; below it, :func:`fixed_columns_text` formats each value by
#: integer arithmetic where ``|value| * 10^digits`` is an exact float64 integer (below ~2e15) away
#: from a rounding tie, and by Python otherwise
_EXACT_LIMIT = 2.0 ** 52
_POW10 = 10 ** np.arange(19, dtype=np.int64)
#: the four ASCII digits of 0 ... 9999
_DIGITS4 = np.frombuffer("".join(f"{i:04d}" for i in range(10000)).encode("ascii"), np.uint32)


def _digits(v: np.ndarray, count: int) -> np.ndarray:
    """(count, N) ASCII digits of the integers ``v`` (N,) >= 0 (below 10^16), leading zeros, the last
    ``count`` digits, one row per digit position: four at a time from a table, indexed by the
    remainders of divisions by scalars (which numpy does without a division instruction)."""
    groups = -(-count // 4)
    words = np.empty((groups, len(v)), np.uint32)
    for g in range(min(groups, 4)):
        q = v // 10000
        words[groups - 1 - g] = np.take(_DIGITS4, v - q * 10000)
        v = q
    words[: max(groups - 4, 0)] = _DIGITS4[0]
    rows = words.view(np.uint8).reshape(groups, len(v), 4).transpose(0, 2, 1).reshape(4 * groups, len(v))
    return rows[4 * groups - count:]


def _fields(x: np.ndarray, digits: int | None, separator: int) -> tuple[np.ndarray, np.ndarray]:
    """The values ``x`` (N,) formatted alike, each followed by the character ``separator``:
    ``(chars, keep)`` (w, N) uint8 and bool, one row per character position, the fields
    right-aligned and ``keep`` True on their characters. Each field equals Python's
    ``"%.<digits>f" % value`` (``"%d" % value`` for ``digits`` None).

    Integer arithmetic on ``round(|x| * 10^digits)``; where the float product is within its rounding
    error of a half (the exact decimal rounding could go either way) and where ``x`` is not finite,
    the value is formatted by Python instead. Every operation runs along all N values at once.
    """
    d = 0 if digits is None else int(digits)
    frac = d + 1 if d else 0  # point and fraction
    finite = np.isfinite(x)
    xf = np.where(finite, x, 0.0)
    if digits is None:  # %d truncates towards zero; no sign on a zero
        y = np.abs(np.trunc(xf))
        neg = np.trunc(xf) < 0
        exact = finite
    else:
        y = np.abs(xf) * float(10 ** d)  # 10^d exact for d <= 22
        neg = np.signbit(x) & ~np.isnan(x)
        # |y - the exact product| <= half a unit in the last place <= 2^-53 y
        exact = finite & (np.abs(y - np.floor(y) - 0.5) > 2.3e-16 * y)
    a = np.rint(np.where(exact, y, 0.0)).astype(np.int64)
    ip = a // 10 ** d
    nd = np.ones(ip.shape, np.int64)  # integer digits
    for p in _POW10[1: int(np.searchsorted(_POW10, ip.max(), side="right"))]:
        nd += ip >= p
    other = np.flatnonzero(~exact)
    texts = [("%d" if digits is None else f"%.{d}f") % v for v in x[other].tolist()]
    w = max([1 + int(nd.max()) + frac, *(len(t) for t in texts)])  # sign, integer digits, fraction
    w_int = w - 1 - frac
    chars = np.empty((w + 1, len(x)), np.uint8)
    chars[0] = 48
    chars[1: 1 + w_int] = _digits(ip, w_int)
    if d:
        chars[1 + w_int] = 46  # "."
        chars[2 + w_int: w] = _digits(a - ip * 10 ** d, d)
    chars[w] = separator
    start = w - (neg + nd + frac)
    i = np.flatnonzero(neg & exact)
    chars[start[i], i] = 45  # "-"
    if texts:
        chars[:w, other] = np.frombuffer("".join(t.rjust(w) for t in texts).encode("ascii"), np.uint8).reshape(-1, w).T
        start[other] = w - np.array([len(t) for t in texts])
    keep = np.ones((w + 1, len(x)), bool)
    first = int(start.max())  # every field has its characters from there on
    np.greater_equal(np.arange(first)[:, None], start[None, :], out=keep[:first])
    return chars, keep


def fixed_columns_text(columns: np.ndarray, digits) -> str:
    """The rows of ``columns`` (n, k) as CSV text: fields joined by ``,``, each row ended by a newline,
    column j formatted as ``"%.<digits[j]>f"`` (``"%d"`` where ``digits[j]`` is None).

    Byte-identical to ``format_rows(",".join(formats) + "\\n", columns)`` (Python's ``%``
    formatting, correctly rounded), in a few array operations over each run of alike columns
    instead of one formatting call per value: the fields are drawn right-aligned, one row per
    character position, transposed into one character matrix and their characters picked out
    in row order.
    """
    columns = np.asarray(columns, dtype=float)
    if columns.ndim == 1:
        columns = columns[:, None]
    n, k = columns.shape
    if n == 0:
        return ""
    if np.abs(columns[np.isfinite(columns)]).max(initial=0.0) >= _EXACT_LIMIT:  # hundreds of digits: Python's
        return format_rows(",".join("%d" if d is None else f"%.{d}f" for d in digits) + "\n", columns)
    chars, keep, j = [], [], 0
    while j < k:  # runs of consecutive columns with the same format, the values of a run in row order
        e = j + 1
        while e < k and digits[e] == digits[j]:
            e += 1
        c, kp = _fields(columns[:, j:e].ravel(), digits[j], 10 if e == k else 44)  # newline or comma
        if e == k and e - j > 1:  # the last run: commas between its own columns
            c.reshape(c.shape[0], n, e - j)[-1, :, :-1] = 44
        chars.append(c.T.reshape(n, -1))  # (positions, n m) -> (n, m positions)
        keep.append(kp.T.reshape(n, -1))
        j = e
    return np.hstack(chars)[np.hstack(keep)].tobytes().decode("ascii")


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


def export(trajectory: Trajectory, robot: RobotDefinition, info: ProgramInfo,
           out_dir: Path) -> list[Path]:
    """Write ``joints.csv`` and ``trajectory.json`` in ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    return write_all({
        out_dir / "joints.csv": csv_text(trajectory),
        out_dir / "trajectory.json": json_text(trajectory, info),
    })
