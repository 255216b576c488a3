"""Reach and continuity: pose errors, the figures of a solved pass, :func:`reach_report`.

After the fast loop the accuracy of every waypoint is checked with Pinocchio on the fixed-base
model (:func:`pose_errors`). :func:`pass_figures` turns a solved pass into limit margins,
manipulability, free rotation, continuity events (joint steps beyond the velocity bound, wrist
flips, elbow changes) and the reasons of misses; :func:`reach_report` groups them into
unreachable ranges and events as plain data.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from robotpolish.errors import CellError, ReachScreenFailed
from robotpolish.model.robots import axis_name, flange_reach
from robotpolish.planning.ik.geometry import normalize, project_normal, signed_angle
from robotpolish.planning.ik.solver import CellIK
from robotpolish.planning.toolpath import build_toolpath

if TYPE_CHECKING:
    from robotpolish.planning.ik.passes import JointPath


def fk_errors(P, R, positions, axes):
    """Position [m] and axis [rad] errors of TCP positions ``P`` (n, 3) and rotations ``R`` (n, 3, 3)
    against poses (positions (n, 3) [m], axes (n, 3), normalised here)."""
    pe = np.linalg.norm(P - positions, axis=1)
    z, a = R[:, :, 2], normalize(axes)
    # the angle from its sine and cosine: exact near 0, where arccos of the cosine bottoms out at ~2e-8 rad
    ae = np.arctan2(np.linalg.norm(np.cross(z, a), axis=1), np.sum(z * a, axis=1))
    return pe, ae


def pose_errors(ik: CellIK, Q: np.ndarray, positions: np.ndarray, axes: np.ndarray):
    """Position [m] and axis [rad] errors of configurations (n, 6) against poses, via Pinocchio."""
    P, R = ik.tcp_poses(Q)
    return fk_errors(P, R, positions, axes)



def _ranges(mask: np.ndarray) -> list[tuple[int, int]]:
    """First and last index of each run of True in a 1-D mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    return list(zip(starts.tolist(), ends.tolist()))



def _sample_rows(n: int, every: int, extra: np.ndarray) -> np.ndarray:
    """Sorted unique rows: every ``every``-th, the last one and ``extra``."""
    return np.unique(np.r_[np.arange(0, n, max(every, 1)), n - 1, np.asarray(extra, dtype=int)]).astype(int)


def _continuity(ik: CellIK, Q, q0, dt) -> tuple[np.ndarray, list[dict]]:
    """``(step ratios (n, 6), continuity events)`` of a solved pass (:func:`pass_figures`'): each
    joint's step over its velocity limit times ``dt``, and the jumps (a ratio over the margin),
    wrist flips and elbow changes, in waypoint order."""
    dq = np.diff(np.vstack([q0, Q]), axis=0)
    ratio = np.abs(dq) / (dt * ik.velocity) if dt > 0 else np.zeros_like(dq)
    events = []
    tol = 1e-6
    names = ik.joint_names
    for i, j in zip(*np.nonzero(ratio > ik.options.velocity_margin * (1 + tol) + tol)):
        events.append({"kind": "jump", "index": int(i), "joint": names[j], "value": float(ratio[i, j])})
    el = ik.elbow_signs(Q)
    wr = np.sign(np.sin(Q[:, 4]))  # as in branch_indicators
    for i in np.flatnonzero(wr[1:] * wr[:-1] < 0) + 1:
        events.append({"kind": "wrist flip", "index": int(i), "joint": names[4], "value": float(Q[i, 4])})
    for i in np.flatnonzero(el[1:] * el[:-1] < 0) + 1:
        events.append({"kind": "elbow change", "index": int(i), "joint": names[2], "value": float(Q[i, 2])})
    events.sort(key=lambda e: (e["index"], e["kind"]))
    return ratio, events


def continuity_events(ik: CellIK, Q, q0, dt) -> list[dict]:
    """The continuity events :func:`pass_figures` gives a solved pass (``Q`` (n, 6) [rad] from
    ``q0``, ``dt`` [s] between waypoints), without its other figures."""
    return _continuity(ik, Q, q0, dt)[1]


def pass_figures(ik: CellIK, Q, targets, A, q0, dt, pe, ae, R) -> dict:
    """Reach and continuity figures of a solved pass.

    Exact at every waypoint (vectorised from ``Q`` and the Pinocchio FK rotations ``R``): limit
    margins, step ratios, roll, wrist and elbow signs (the elbow in closed form,
    :meth:`CellIK.elbow_signs`), so the continuity events are found at every waypoint.
    The Jacobian figures (manipulability, task manipulability) cost a Jacobian each: they are
    computed every ``options.figures_every``-th waypoint, at the last one, at every waypoint that
    misses the accuracy, and at every waypoint of a stretch whose sampled task manipulability
    comes within twice ``singular_threshold``; in between they are interpolated linearly.

    Args:
        Q: (n, 6) solved configurations [rad]; q0: (6,) the pass's start configuration [rad].
        targets: (n, 3) TCP positions [m]; A: (n, 3) unit tool axes.
        dt: time between waypoints [s]; pe, ae: (n,) position [m] and axis [rad] errors.
        R: (n, 3, 3) TCP rotations of ``Q`` (Pinocchio FK).

    Returns:
        the :class:`~robotpolish.planning.ik.PassJoints` fields ``limit_margin``, ``manipulability``,
        ``task_manipulability``, ``roll``, ``step_ratio``, ``events`` and ``reason``.
    """
    o = ik.options
    n = len(Q)
    bad = (pe > o.tol_position) | (ae > o.tol_axis)
    margin = np.minimum(Q - ik.lower, ik.upper - Q)
    rows = _sample_rows(n, o.figures_every, np.flatnonzero(bad))
    _, _, J, S = ik.figures(Q[rows])
    tman_r = ik.task_manipulability(J, A[rows])
    low = tman_r < 2.0 * o.singular_threshold
    if low.any() and len(rows) < n:
        near = np.flatnonzero(low[:-1] | low[1:])  # sample intervals touching a low value
        dense = np.concatenate([np.arange(rows[k], rows[k + 1] + 1) for k in near] + [rows[low]])
        more = np.setdiff1d(dense, rows)
        if more.size:
            _, _, Jm, Sm = ik.figures(Q[more])
            rows = np.r_[rows, more]
            order = np.argsort(rows, kind="stable")
            rows, J, S = rows[order], np.concatenate([J, Jm])[order], np.concatenate([S, Sm])[order]
            tman_r = ik.task_manipulability(J, A[rows])
    at = np.arange(n)
    man = np.interp(at, rows, np.abs(np.linalg.det(J)))
    tman = np.interp(at, rows, tman_r)
    x = R[:, :, 0]
    x0 = project_normal(np.broadcast_to(x[0], x.shape), A)
    roll = np.unwrap(signed_angle(x0, x, A))
    ratio, events = _continuity(ik, Q, q0, dt)
    reason = np.full(len(Q), "", dtype=object)
    if bad.any():  # every missed waypoint is a sampled row: its figures are exact
        ib = np.flatnonzero(bad)
        kb = np.searchsorted(rows, ib)
        at_limit = margin[ib].min(axis=1) < o.limit_threshold
        singular = tman_r[kb] < o.singular_threshold
        dmin, dmax = ik.reach_distances()
        dist = np.linalg.norm(targets[ib] - S[kb, 0], axis=1)
        beyond = (dist > 0.995 * dmax) | (dist < 1.005 * dmin)
        rb = np.full(len(ib), "out of reach", dtype=object)
        rb[singular] = "singular"
        rb[at_limit] = "joint limit"
        rb[beyond] = "out of reach"
        reason[ib] = rb
    return {
        "limit_margin": margin,
        "manipulability": man,
        "task_manipulability": tman,
        "roll": roll,
        "step_ratio": ratio,
        "events": tuple(events),
        "reason": reason,
    }


def reach_report(joint_path: JointPath, tol_pos: float = 1e-5, tol_axis: float = math.radians(0.01)) -> dict:
    """Reach and continuity summary of a joint path (plain JSON-able data).

    Args:
        tol_pos: position accuracy [m]; tol_axis: axis accuracy [rad].

    Returns:
        ``{ok, reach_ok, continuity_ok, tol_position_m, tol_axis_deg, waypoints, max_position_error_m,
        max_axis_error_deg, min_limit_margin_rad, min_task_manipulability, unreachable: [...],
        events: [...], passes: [...]}``. ``unreachable`` holds ranges
        ``{pass, first, last, count, reason, max_position_error_m, max_axis_error_deg,
        min_limit_margin_rad, joint_at_limit, min_task_manipulability}``; ``events`` holds
        ``{pass, kind, index, joint, value}``. ``ok`` is the reach check: every waypoint within
        the accuracy; ``continuity_ok`` is False on any jump, wrist flip or elbow change.
        Errors, limit margins and events are per waypoint; ``min_task_manipulability`` is the
        minimum over the waypoints where it was computed (every ``IKOptions.figures_every``-th,
        every missed waypoint and every waypoint of a near-singular stretch, see
        :func:`pass_figures`), so within an unreachable range it is exact.
    """
    unreachable = []
    events = []
    passes = []
    names = joint_path.joint_names
    for pj in joint_path.passes:
        bad = (pj.position_error > tol_pos) | (pj.axis_error > tol_axis)
        reason = pj.reason if len(pj.reason) == len(pj.u) else np.full(len(pj.u), "", dtype=object)
        for first, last in _ranges(bad):
            sl = slice(first, last + 1)
            rs = [r or "out of reach" for r in reason[sl]]
            main = max(set(rs), key=rs.count)
            lm = pj.limit_margin[sl]
            jmin = int(np.argmin(lm.min(axis=0)))
            entry = {
                "pass": pj.index,
                "first": first,
                "last": last,
                "count": last - first + 1,
                "reason": main,
                "max_position_error_m": float(pj.position_error[sl].max()),
                "max_axis_error_deg": math.degrees(float(pj.axis_error[sl].max())),
                "min_limit_margin_rad": float(lm.min()),
                "joint_at_limit": names[jmin] if main == "joint limit" else None,
            }
            if len(pj.task_manipulability):
                entry["min_task_manipulability"] = float(pj.task_manipulability[sl].min())
            unreachable.append(entry)
        for e in pj.events:
            events.append({"pass": pj.index, **e})
        passes.append(
            {
                "pass": pj.index,
                "waypoints": len(pj.u),
                "branch": pj.branch,
                "max_position_error_m": float(pj.position_error.max()) if len(pj.u) else 0.0,
                "max_axis_error_deg": math.degrees(float(pj.axis_error.max())) if len(pj.u) else 0.0,
                "min_limit_margin_rad": float(pj.limit_margin.min()) if len(pj.u) else 0.0,
                "roll_band_deg": math.degrees(float(np.ptp(pj.roll))) if len(pj.roll) else 0.0,
                "max_step_ratio": float(pj.step_ratio.max()) if pj.step_ratio.size else 0.0,
                "unreachable_waypoints": int(bad.sum()),
                "events": len(pj.events),
            }
        )
    allpe = [pj.position_error for pj in joint_path.passes if len(pj.u)]
    allae = [pj.axis_error for pj in joint_path.passes if len(pj.u)]
    allm = [pj.limit_margin for pj in joint_path.passes if len(pj.u)]
    tm = [pj.task_manipulability for pj in joint_path.passes if len(pj.task_manipulability)]
    reach_ok = not unreachable
    return {
        "ok": reach_ok,
        "reach_ok": reach_ok,
        "continuity_ok": not events,
        "tol_position_m": tol_pos,
        "tol_axis_deg": math.degrees(tol_axis),
        "waypoints": joint_path.n_poses,
        "max_position_error_m": float(max((x.max() for x in allpe), default=0.0)),
        "max_axis_error_deg": math.degrees(float(max((x.max() for x in allae), default=0.0))),
        "min_limit_margin_rad": float(min((x.min() for x in allm), default=0.0)),
        "min_task_manipulability": float(min((x.min() for x in tm), default=0.0)),
        "unreachable": unreachable,
        "events": events,
        "passes": passes,
    }


# --------------------------------------------------------------------------- the screen before the IK

#: the screen calls a pose unreachable beyond the flange's reach times this plus SCREEN_SLACK_M,
#: so that a numerically found maximum reach never rejects a pose the arm can reach
SCREEN_MARGIN = 1.01
SCREEN_SLACK_M = 2e-3


def _circle(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre (3,), unit normal (3,) and radius [m] of the circle through three points at 120 deg."""
    c = points.mean(axis=0)
    n = np.cross(points[1] - points[0], points[2] - points[0])
    rho = float(np.linalg.norm(points[0] - c))
    nn = np.linalg.norm(n)
    return c, (n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0])), (rho if nn > 1e-12 else 0.0)


def _shoulder_circle(cm):
    """The circle the shoulder (joint 2 origin) runs on as joint 1 turns, in the world [m]."""
    kin = cm.kinematics
    pts = []
    for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3):
        q = np.zeros(cm.model.nq)
        q[0] = a
        pts.append(np.array(kin.joint_placements(q)[2].translation))
    return _circle(np.array(pts))


def flange_off_axis(cm) -> float | None:
    """The flange origin's distance from the tool axis [m] (the radius of the circle it runs on as
    the spindle roll turns), or None for a part in hand."""
    return cm.holding.flange_off_axis(cm.kinematics, np.asarray(cm.home, dtype=float),
                                      cm.model.getFrameId(cm.robot.flange))


def reach_screen(cm, toolpath) -> dict:
    """Whether each pass of ``toolpath`` can be reached, from the arm's kinematics alone, before the IK.

    The flange origin's largest distance from the shoulder (joint 2 origin) within the joint
    ranges (:func:`~robotpolish.model.robots.flange_reach`) against, for each tool pose, a lower
    bound of the distance from the shoulder's circle (joint 1 turning) to the flange origin: for
    a tool on the flange the flange runs on a circle about the tool axis (the spindle roll is
    free); for a part in hand it lies on a sphere about the fixed TCP whose radius is the pose's
    distance from the flange. A pose is unreachable when that bound exceeds the reach by 1 % and
    2 mm: the screen never rejects a pose the arm can reach; passing it does not mean reachable.

    Returns:
        ``{ok, reach_m, tool_offset_m, passes: [{pass, poses, unreachable, max_distance_m}],
        stand_pose_key, unreachable_passes, max_distance_m, shift_m}``: distances [m] of the flange from the
        shoulder; ``shift_m`` (3,) the shortest move of the part (or of the fixed tool) towards
        the shoulder after which the screen passes, None if none does (or nothing failed).
    """
    robot = cm.robot
    reach = flange_reach(robot)[1]
    limit = SCREEN_MARGIN * reach + SCREEN_SLACK_M
    circle = _shoulder_circle(cm)
    holding = cm.holding
    bounds, offset, anchor = holding.reach_bounds(cm.kinematics, np.asarray(cm.home, dtype=float),
                                                  cm.model.getFrameId(robot.flange), circle, limit)
    passes = []
    for p in toolpath.passes:
        P = np.asarray(p.positions, dtype=float)
        low = bounds(P, np.zeros(3), np.asarray(p.axes, dtype=float))
        passes.append({"pass": p.index, "poses": len(P), "unreachable": int((low > limit).sum()),
                       "max_distance_m": float(low.max()) if len(low) else 0.0})
    bad = [e["pass"] for e in passes if e["unreachable"]]
    out = {"ok": not bad, "reach_m": reach, "limit_m": limit, "tool_offset_m": offset, "passes": passes,
           "stand_pose_key": holding.stand_pose_key,
           "unreachable_passes": bad, "max_distance_m": max((e["max_distance_m"] for e in passes), default=0.0),
           "shift_m": None}
    if bad:
        if anchor is None:
            anchor = np.concatenate([np.asarray(p.positions) for p in toolpath.passes]).mean(0)
        out["shift_m"] = _nearest_shift(toolpath, bounds, anchor, circle, limit)
    return out


def _nearest_shift(toolpath, bounds, x: np.ndarray, circle, limit: float):
    """The shortest move (3,) [m] of the part (tool on flange) or of the fixed tool (part in hand)
    along the line from ``x`` (the poses' centre, or the fixed TCP) to the nearest point of the
    shoulder's circle after which every pose's bound is
    within 0.98 of ``limit`` (400 poses at most); None if no move along that line does (bisection
    to 1 mm)."""
    step = max(1, sum(len(p) for p in toolpath.passes) // 400)
    P = np.concatenate([np.asarray(p.positions)[::step] for p in toolpath.passes])
    A = np.concatenate([np.asarray(p.axes)[::step] for p in toolpath.passes])

    def worst(shift):
        return float(bounds(P, shift, A).max())

    c, n, rho = circle
    v = x - c
    radial = v - (v @ n) * n
    r = np.linalg.norm(radial)
    target = c + (radial / r * rho if r > 1e-9 else 0.0)
    d = target - x
    length = float(np.linalg.norm(d))
    if length < 1e-9 or worst(d) > 0.98 * limit:
        return None
    lo, hi = 0.0, 1.0
    while (hi - lo) * length > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if worst(mid * d) <= 0.98 * limit else (mid, hi)
    return hi * d


def _runs(ix: list[int]) -> str:
    """``[0, 1, 2, 5]`` as ``0-2, 5``."""
    out, i = [], 0
    while i < len(ix):
        j = i
        while j + 1 < len(ix) and ix[j + 1] == ix[j] + 1:
            j += 1
        out.append(str(ix[i]) if i == j else f"{ix[i]}-{ix[j]}")
        i = j + 1
    return ", ".join(out)


def _xyz(v, scale: float) -> str:
    """A point [m] in the cell's units (1 mm or 1 mm in metres), as the cell file writes it."""
    digits = max(0, round(-math.log10(1e-3 / scale)))
    return "[" + ", ".join(f"{x / scale + 0.0:.{digits}f}".replace("-0.000", "0.000").replace("-0", "0")
                           if round(x / scale, digits) == 0 else f"{x / scale:.{digits}f}" for x in v) + "]"


def reach_screen_message(cell, screen: dict) -> str:
    """One line for a failed :func:`reach_screen`: the passes, the distances, the nearest placement
    the screen passes (in the cell's units, with the keys to change)."""
    u, s = cell.units, cell.length_scale
    bad = screen["unreachable_passes"]
    n_bad = sum(e["unreachable"] for e in screen["passes"])
    n = sum(e["poses"] for e in screen["passes"])
    worst = max(e["max_distance_m"] for e in screen["passes"])
    tool = (f" (the TCP {screen['tool_offset_m'] / s:.0f} {u} from the flange)"
            if screen["tool_offset_m"] is not None else "")
    head = (f"reach screen failed before the IK: pass{'es' if len(bad) > 1 else ''} {_runs(bad)} of "
            f"{len(screen['passes'])} ({n_bad} of {n} poses) would put the flange at least {worst / s:.0f} {u} from "
            f"{cell.robot.model}'s shoulder, which reaches at most {screen['reach_m'] / s:.0f} {u}{tool}")
    shift = screen["shift_m"]
    key = screen["stand_pose_key"]
    pose = cell.tool.pose if key == "tool.pose" else cell.workpiece.pose
    if shift is None:
        where = (f"; no move of {key} towards the robot brings every pass within reach: "
                 "split the part or use a larger robot")
    else:
        base = np.asarray(cell.robot.base.xyz) - shift
        where = (f"; the nearest placement the screen passes: {key}.xyz {_xyz(np.asarray(pose.xyz) + shift, s)} {u} "
                 f"({np.linalg.norm(shift) / s:.0f} {u} towards the robot), or robot.base.xyz {_xyz(base, s)} {u}")
    return head + where + "; nothing was planned"


def check_home_range(cell, robot) -> None:
    """The cell's ``robot.home`` within the robot's joint ranges: a CellError naming the joint."""
    if cell.robot.home is None:
        return
    home = np.asarray(cell.robot.home, dtype=float)
    for i in range(len(robot.joints)):
        if not robot.lower[i] <= home[i] <= robot.upper[i]:
            raise CellError(f"{axis_name(robot, i)} at {math.degrees(home[i]):.3f} deg is outside "
                            f"{robot.name}'s range [{math.degrees(robot.lower[i]):.3f}, "
                            f"{math.degrees(robot.upper[i]):.3f}] deg", cell.path, "robot.home",
                            cell.lines.get("robot.home"))


def check_reach_screen(cell, cm) -> dict:
    """The checks before the IK: the cell's home within the joint ranges (:func:`check_home_range`),
    and :func:`reach_screen` of the cell's toolpath (sharp corners); raises
    :class:`~robotpolish.errors.ReachScreenFailed` when a pose is beyond the arm's reach."""
    check_home_range(cell, cm.robot)
    screen = reach_screen(cm, build_toolpath(cell))
    if not screen["ok"]:
        raise ReachScreenFailed(reach_screen_message(cell, screen), report=screen)
    return screen
