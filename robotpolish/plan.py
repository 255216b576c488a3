"""The whole pipeline of ``robotpolish plan``: toolpath -> IK -> timing (-> checks).

:func:`plan_cell` runs the stages and returns a :class:`PlanResult`; it raises only for bad
input. Whether the result may be exported is for the checks to say.

Corner rounding (Spade and Triangular): their reversals need unbounded acceleration at constant
``du/dt``. With ``pattern.corner_radius`` unset, the plan picks the smallest rounding that lets
every pass run at the rate: it tries blend half-widths of 0 (sharp), 1/100 ... 12/100 loop,
solving the IK each time (cheap) and checking the exact largest uniform rate of the joint
path; the report states the radius chosen and the rate with sharp corners, both ways.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .cell import Cell
from .patterns import corner_halfwidth

log = logging.getLogger(__name__)

#: corner blend half-widths tried by the automatic rounding [loops]
AUTO_CORNERS = (0.0, 0.01, 0.02, 0.04, 0.07, 0.1, 0.12)


@dataclass(frozen=True)
class PlanResult:
    """Everything the stages produced for one cell.

    Attributes:
        cell, cell_model, toolpath, joint_path: the stage values.
        ends: approach/retract configurations per pass (:class:`robotpolish.ik.PassEnds`).
        program: the timed program (:class:`robotpolish.timing.TimedProgram`).
        trajectory: ``program.trajectory``, what is exported.
        reach: :func:`robotpolish.ik.reach_report` of the joint path (plus the approach poses).
        corner: the corner rounding chosen: ``{mode, radius_m, halfwidth_loops, sharp: {...}}``.
        stage_seconds: wall time per stage [s].
    """

    cell: Cell
    cell_model: object
    toolpath: object
    joint_path: object
    ends: tuple
    program: object
    trajectory: object
    reach: dict
    corner: dict
    limits: object
    stage_seconds: dict = field(default_factory=dict)


def _rate_summary(joint_path, limits, loop_time) -> dict:
    """Exact largest uniform rate of every pass of a joint path (no TOPP-RA)."""
    from .timing import max_uniform_rate, pass_spline

    worst = None
    for pj in joint_path.passes:
        r = max_uniform_rate(pass_spline(pj.u, pj.q), limits)
        if worst is None or r.min_feasible_loop_time_s > worst[1].min_feasible_loop_time_s:
            worst = (pj.index, r)
    i, r = worst
    return {"min_feasible_loop_time_s": float(r.min_feasible_loop_time_s), "holds": bool(r.allows(loop_time)),
            "pass": i, "joint": joint_path.joint_names[r.joint], "u": float(r.u), "kind": r.kind}


def plan_cell(cell: Cell, *, progress=None, cell_model=None) -> PlanResult:
    """Run toolpath -> IK -> timing for a cell.

    Args:
        progress: optional ``progress(stage, done, total)`` callback for long stages.
        cell_model: a prebuilt :class:`robotpolish.model.CellModel` to reuse.
    """
    from .ik import CellIK, approach_configurations, reach_report, solve_toolpath
    from .model import build_cell_model
    from .timing import JointLimits, time_program
    from .toolpath import build_toolpath

    secs = {}
    t0 = time.perf_counter()
    cm = cell_model or build_cell_model(cell)
    secs["model"] = time.perf_counter() - t0
    limits = JointLimits.from_robot(cm.robot, cell.limits.velocity_scale, cell.limits.acceleration_scale)
    ik = CellIK(cm)
    loop_time = cell.process.loop_time
    cb = (lambda d, n: progress("IK", d, n)) if progress else None

    def solve(corner):
        t = time.perf_counter()
        tp = build_toolpath(cell, corner=corner)
        secs["toolpath"] = secs.get("toolpath", 0.0) + time.perf_counter() - t
        t = time.perf_counter()
        jp = solve_toolpath(cm, tp, loop_time=loop_time, progress=cb, ik=ik)
        secs["ik"] = secs.get("ik", 0.0) + time.perf_counter() - t
        return tp, jp

    R = cell.pattern.R
    if cell.pattern.type == "trochoid":
        tp, jp = solve(0.0)
        corner = {"mode": "none (the trochoid has no corners)", "radius_m": 0.0, "halfwidth_loops": 0.0}
    elif cell.pattern.corner_radius is not None:
        d = corner_halfwidth(cell.pattern.corner_radius, R)
        tp, jp = solve(d)
        corner = {"mode": "from the cell", "radius_m": 4 * R * d, "halfwidth_loops": d,
                  "rate": _rate_summary(jp, limits, loop_time)}
    else:
        tp, jp = solve(0.0)
        d = 0.0
        rate = sharp = _rate_summary(jp, limits, loop_time)
        if not sharp["holds"]:
            # acceleration at a blend of half-width δ scales as 1/δ, and a sharp corner sampled at
            # n samples per loop behaves like δ ≈ 1/(2n): first guess, then step up until it holds
            guess = (sharp["min_feasible_loop_time_s"] / loop_time) ** 2 / (2 * cell.pattern.samples_per_loop)
            for d in [c for c in AUTO_CORNERS[1:] if c >= 0.6 * guess] or AUTO_CORNERS[-1:]:
                tp, jp = solve(d)
                rate = _rate_summary(jp, limits, loop_time)
                if rate["holds"]:
                    break
        corner = {"mode": "automatic" if rate["holds"] else "automatic: largest rounding, the rate still does not hold",
                  "radius_m": 4 * R * d, "halfwidth_loops": d, "rate": rate, "sharp": sharp}
        log.info("corner rounding %.2f mm (blend %.3f loop)", 4 * R * d * 1e3, d)

    t = time.perf_counter()
    ends = approach_configurations(cm, tp, jp, cell.process.approach, ik=ik)
    high = None
    if cell.process.clearance > 0:  # transit points above the approach points, same branch
        high = approach_configurations(cm, tp, jp, cell.process.approach + cell.process.clearance, ik=ik)
    secs["ik"] += time.perf_counter() - t
    reach = reach_report(jp)
    bad_ends = [{"pass": e.index, "which": w, "position_error_m": float(e.position_error[k]),
                 "axis_error_deg": float(np.degrees(e.axis_error[k]))}
                for e in ends + (high or ()) for k, w in enumerate(("approach", "retract"))
                if e.position_error[k] > 1e-5 or e.axis_error[k] > np.radians(0.01)]
    reach["approach_retract"] = bad_ends
    if bad_ends:
        reach["ok"] = False

    t = time.perf_counter()
    program = time_program(jp, np.array([e.approach for e in ends]), np.array([e.retract for e in ends]),
                           cm.home, limits, loop_time, cell.export.sample_time,
                           clearance_start=None if high is None else np.array([e.approach for e in high]),
                           clearance_end=None if high is None else np.array([e.retract for e in high]))
    secs["timing"] = time.perf_counter() - t
    return PlanResult(cell, cm, tp, jp, ends, program, program.trajectory, reach, corner, limits, secs)


# --------------------------------------------------------------------------- outputs


def check_formats(cell: Cell, robot) -> None:
    """Fail fast (exit 2) when a requested program format does not fit the robot's controller."""
    from .errors import CellError
    from .exporters import EXPORTERS
    from .exporters._common import check_language
    from .errors import ExportError

    for i, fmt in enumerate(cell.export.formats):
        if fmt == "sinumerik":
            continue
        try:
            check_language(fmt, EXPORTERS[fmt].language, robot)
        except ExportError as exc:
            raise CellError(str(exc), cell.path, f"export.formats[{i}]") from None


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def plan_ok(result: PlanResult, verification=None) -> bool:
    """Whether the plan may be exported: the IK reached every pose and approach, and every check
    of ``verification`` passed, the rate included (a loop time the robot cannot hold fails it).
    False when nothing was verified."""
    return verification is not None and bool(verification.ok) and bool(result.reach["ok"])


def build_report(result: PlanResult, verification=None, analysis=None) -> dict:
    """``report.json`` content: ``ok``, ``checks`` (reach, limits, collision), ``metrics`` and
    the figures behind them (IK, timing, corner rounding, stage times)."""
    cell, prog, jp = result.cell, result.program, result.joint_path
    st = jp.stats()
    if verification is not None:
        checks = dict(verification.checks)
        metrics = dict(verification.metrics)
    else:
        checks, metrics = {}, {}
    reach_details = {k: v for k, v in result.reach.items() if k != "ok"}
    if "reach" in checks:
        checks["reach"] = {"ok": bool(checks["reach"]["ok"] and result.reach["ok"]),
                           "details": {"ik": reach_details, "trajectory": checks["reach"]["details"]}}
    else:
        checks["reach"] = {"ok": bool(result.reach["ok"]), "details": {"ik": reach_details}}
    for name in ("limits", "collision"):
        checks.setdefault(name, {"ok": False, "details": {"reason": "not checked"}})
    metrics.update(prog.metrics)
    advice = []
    if analysis is not None:
        from .analysis import advice as make_advice

        metrics.update(analysis.metrics)
        advice = make_advice(analysis, cell, timing=prog.metrics)
    metrics.setdefault("max_position_error_m", st["max_position_error_m"])
    metrics.setdefault("max_axis_error_rad", st["max_axis_error_rad"])
    timing = {
        "passes": [{"pass": tp.index, "at_rate": bool(tp.at_rate), "toppra_windows": [list(w) for w in tp.toppra_windows],
                    "slowed": [s.__dict__ for s in tp.slowed]} for tp in prog.passes],
        "warnings": [w.message for w in prog.warnings],
    }
    report = {
        "ok": plan_ok(result, verification),
        "cell": {"name": cell.name, "file": str(cell.path) if cell.path else None, "robot": result.cell_model.robot.name,
                 "pattern": cell.pattern.type, "loop_time_s": cell.process.loop_time,
                 "passes": len(result.toolpath.passes), "poses": result.toolpath.n_poses,
                 "loops": sum(p.loops for p in result.toolpath.passes)},
        "checks": checks,
        "metrics": metrics,
        "advice": advice,
        "corner_rounding": result.corner,
        "ik": st,
        "timing": timing,
        "stage_seconds": result.stage_seconds,
    }
    return _jsonable(report)


def analyse_result(result: PlanResult, contact: bool = True):
    """Wear and coverage of what the robot delivers: forward kinematics of the exported samples,
    in each pass's pattern frame, against the analytic densities (and the contact model)."""
    from .analysis import ToolMotion, analyse
    from .toolpath import pass_geometries

    traj = result.trajectory
    poses = result.cell_model.tcp_poses(traj.q)
    motion = ToolMotion.from_poses(traj.t, poses, traj.pass_index)
    geoms = pass_geometries(result.cell, result.corner["halfwidth_loops"])
    return analyse(motion, result.cell, geometries=geoms, contact=contact, label="timed")


def markers(result: PlanResult, verification=None) -> list[tuple[np.ndarray, str]]:
    """Points to mark in the views: unreachable waypoint ranges and the first collision."""
    out = []
    passes = {p.index: p for p in result.toolpath.passes}
    for r in result.reach.get("unreachable", []):
        p = passes[r["pass"]]
        for i in sorted({r["first"], r["last"]}):
            out.append((p.positions[i], f"unreachable pass {r['pass']} waypoint {i}: {r['reason']}"))
    if verification is not None and not verification.checks["collision"]["ok"]:
        first = verification.checks["collision"]["details"].get("first") or {}
        t = first.get("time_s")
        if t is not None:
            k = int(np.clip(np.searchsorted(result.trajectory.t, t), 0, len(result.trajectory) - 1))
            tcp = result.cell_model.tcp_pose(result.trajectory.q[k])[:3, 3]
            out.append((tcp, f"collision at t = {t:.3f} s: {first.get('pair', first.get('message', ''))}"))
    return out
