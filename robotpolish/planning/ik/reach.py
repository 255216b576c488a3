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

from robotpolish.planning.ik.geometry import normalize, project_normal, signed_angle
from robotpolish.planning.ik.solver import CellIK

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
    dq = np.diff(np.vstack([q0, Q]), axis=0)
    ratio = np.abs(dq) / (dt * ik.velocity) if dt > 0 else np.zeros_like(dq)
    events = []
    tol = 1e-6
    names = ik.joint_names
    for i, j in zip(*np.nonzero(ratio > o.velocity_margin * (1 + tol) + tol)):
        events.append({"kind": "jump", "index": int(i), "joint": names[j], "value": float(ratio[i, j])})
    el = ik.elbow_signs(Q)
    wr = np.sign(np.sin(Q[:, 4]))  # as in branch_indicators
    for i in np.flatnonzero(wr[1:] * wr[:-1] < 0) + 1:
        events.append({"kind": "wrist flip", "index": int(i), "joint": names[4], "value": float(Q[i, 4])})
    for i in np.flatnonzero(el[1:] * el[:-1] < 0) + 1:
        events.append({"kind": "elbow change", "index": int(i), "joint": names[2], "value": float(Q[i, 2])})
    events.sort(key=lambda e: (e["index"], e["kind"]))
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
