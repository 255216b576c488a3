"""The pipeline: a cell in, a :class:`Plan` out, and everything ``robotpolish plan`` writes.

>>> import robotpolish as rp
>>> p = rp.plan("cells/knee.yaml")
>>> p.ok, p.report["metrics"]["cycle_time_s"]
>>> p.export("out/knee")

:func:`plan` runs the planning stages (toolpath -> IK -> timing, :mod:`robotpolish.planning.motion`) at
once; the :class:`Plan` computes the rest on first use and keeps it: ``verification`` (reach,
limits, collision), ``analysis`` (wear, covering, removal), ``ok`` and ``report``.
:meth:`Plan.export` writes the output folder: the independent work after the timing (checks,
analysis, figures, the CSVs, view.html) runs as a small task graph on the plan's executor
(:mod:`robotpolish.runtime.executors`): serial by default, in forked processes for the command line.
Children return data; this process writes every file.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from robotpolish.analysis import (
    Advice,
    Analysis,
    ToolMotion,
    advise,
    analyse,
    analysis_row,
    compare_table,
    ideal_contact_map,
    with_ideal,
)
from robotpolish.cell.parse import load_cell as _load_cell
from robotpolish.cell.spec import PATTERN_TYPES, Cell
from robotpolish.checks import Tolerances, Verification, verify
from robotpolish.errors import CellError, ExportError
from robotpolish.model.scene import CellModel, build_cell_model, home_check
from robotpolish.outputs.exporters import (
    EXPORTERS,
    ProgramInfo,
    coarse_step_advice,
    export_program,
    export_toolpath,
    loop_time_cap,
)
from robotpolish.outputs.exporters._common import check_language, write_all
from robotpolish.outputs.exporters.joint_csv import csv_text, json_text
from robotpolish.outputs.figures import Figure, analysis_figures, compare_figure, joint_figures, sweep_figure
from robotpolish.outputs.folder import output_dir, toolpath_csv_text
from robotpolish.outputs.report import write_report
from robotpolish.outputs.view import geometry_commands, open_viewer, view_html
from robotpolish.planning.budget import WorkLimits, check_work
from robotpolish.planning.motion import Motion, alternatives, plan_motion, retime, screen_motion, via_points
from robotpolish.runtime.executors import SerialExecutor, Task, one_blas_thread, run_graph

__all__ = ["Plan", "Comparison", "load_cell", "plan", "compare"]


def load_cell(path, overrides: dict | None = None, **keys) -> Cell:
    """Load and check a cell file (:func:`robotpolish.cell.spec.load_cell`).

    Overrides replace keys of the file before it is checked, as ``{"pattern.type": "spade"}``
    or as keywords with ``__`` for the dots: ``load_cell(path, process__loop_time=0.8)``.
    """
    return _load_cell(path, {**(overrides or {}), **{k.replace("__", "."): v for k, v in keys.items()}})


def check_formats(cell: Cell, robot) -> None:
    """Fail fast (exit 2) when a requested program format does not fit the robot's controller."""
    for i, fmt in enumerate(cell.export.formats):
        try:
            check_language(fmt, EXPORTERS[fmt].language, robot)
        except ExportError as exc:
            raise CellError(str(exc), cell.path, f"export.formats[{i}]") from None


def check_pass_fits(cell: Cell, robot, loops: int) -> None:
    """Fail fast (exit 2) when the longest pass, ``loops`` loops at the cell's loop time, lasts
    longer than one piece of a requested program format holds at the export sample time (a pass
    is never split): naming the loop time, sample time and pass length that would fit."""
    lt, st = cell.process.loop_time, cell.export.sample_time
    cap = loop_time_cap(cell.export.formats, robot, st, loops)
    if cap is None or lt <= cap[0] * (1 + 1e-9):
        return
    fmt = cap[1]
    holds = EXPORTERS[fmt].longest_pass
    lasts = loops * lt
    period = robot.controller.sample_time or st
    wider = next((k * period for k in range(1, 100_001) if holds(robot, k * period) >= lasts), None)
    raise CellError(
        f"{fmt}: the longest pass ({loops} loops) lasts {lasts:.1f} s at {lt:g} s per loop; one {fmt} program "
        f"piece holds {holds(robot, st):.1f} s at export.sample_time {st:g} s; a pass is never split. Use a loop time "
        f"of at most {cap[0]:.3f} s, passes of at most {int(holds(robot, st) / lt)} loops"
        + (f", or export.sample_time {wider:g} s or more"
           if wider is not None else ""), cell.path, "process.loop_time", cell.lines.get("process.loop_time"))


def _jsonable(x):
    if hasattr(x, "to_json"):
        return _jsonable(x.to_json())
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _timed(fn, *args):
    t = time.perf_counter()
    value = fn(*args)
    return value, time.perf_counter() - t


def _beside_ik(cell: Cell, cell_model: CellModel) -> dict:
    """What depends on the cell alone, made while the IK runs: the paper's ideal motion's contact
    map, then the scene's geometry (the robot's visual meshes); each ``(value, seconds)``."""
    return {"ideal": _timed(ideal_contact_map, cell), "scene": _timed(geometry_commands, cell_model)}


class _Share:
    """One value of a call that makes several (a dict): :meth:`result` is ``call.result()[name]``."""

    def __init__(self, call, name: str):
        self._call, self._name = call, name

    def result(self):
        return self._call.result()[self._name]

    def cancel(self) -> None:
        self._call.cancel()


def _limits(motion: Motion) -> dict:
    robot, jl = motion.cell_model.robot, motion.limits
    return {"lower": robot.lower, "upper": robot.upper, "velocity": jl.velocity, "acceleration": jl.acceleration}


def _verify(motion: Motion, executor=None) -> Verification:
    return verify(motion.cell_model, motion.trajectory, motion.toolpath, limits=motion.limits,
                  program=motion.program, executor=executor)


def _analyse(motion: Motion, ideal=True) -> Analysis:
    """Wear and coverage of what the robot delivers: forward kinematics of the exported samples,
    in each pass's pattern frame, against the analytic densities and the contact model (with the
    paper's ideal motion's beside it, or not: ``ideal=False``, for :func:`with_ideal` later)."""
    traj = motion.trajectory
    tool = ToolMotion.from_poses(traj.t, motion.cell_model.tcp_poses(traj.q), traj.pass_index)
    return analyse(tool, motion.cell, geometries=motion.toolpath.geometries, label="timed", ideal=ideal)


def _markers(motion: Motion, verification: Verification | None) -> list[tuple[np.ndarray, str]]:
    """Points to mark in the views: unreachable waypoint ranges and the first collision."""
    out = []
    cm = motion.cell_model
    passes = {p.index: p for p in motion.toolpath.passes}
    for r in motion.reach.get("unreachable", []):
        p = passes[r["pass"]]
        for i in sorted({r["first"], r["last"]}):
            # for a part in hand the waypoints are in the moving part's frame: the fixed tool is marked
            where = cm.holding.marker_point(p.positions[i])
            out.append((where, f"unreachable pass {r['pass']} waypoint {i}: {r['reason']}"))
    if verification is not None and not verification["collision"].ok:
        first = verification["collision"].details.get("first") or {}
        t = first.get("time_s")
        if t is not None:
            traj = motion.trajectory
            k = int(np.clip(np.searchsorted(traj.t, t), 0, len(traj) - 1))
            tcp = cm.world_tcp_poses(traj.q[k][None])[0, :3, 3]
            out.append((tcp, f"collision at t = {t:.3f} s: {first.get('pair', first.get('message', ''))}"))
    return out


@dataclass(frozen=True)
class ProgramCheck:
    """What one robot program's controller is predicted to do, and the check of the samples it holds.

    Attributes:
        format: program format.
        prediction: the controller model's predicted TCP deviation from the planned path
            (:class:`~robotpolish.outputs.exporters.controller.ControllerPrediction`).
        resampled: whether the program holds other samples than the trajectory (another clock).
        failures: the checks the held samples fail (reach, limits, collision; empty: none),
            run only where they differ from the trajectory's.
        error: why the program cannot be written (e.g. a pass longer than one program piece
            holds), with ``prediction`` None; None when it can.
    """

    format: str
    prediction: object
    resampled: bool
    failures: tuple[str, ...] = ()
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None and bool(self.prediction.ok) and not self.failures

    def line(self) -> str:
        """The summary's line for this program."""
        if self.error is not None:
            return f"{self.format}: cannot be written: {self.error}"
        return self.prediction.line() + (f"; its samples on the controller's clock fail: {', '.join(self.failures)}"
                                         if self.failures else "")

    def to_json(self) -> dict:
        return {"ok": self.ok, "prediction": None if self.prediction is None else self.prediction.as_dict(),
                "summary": self.line(), "resampled": self.resampled, "failures": list(self.failures),
                "error": self.error}


def _program_checks(motion: Motion) -> dict[str, ProgramCheck]:
    """:class:`ProgramCheck` of every robot program format of the cell that has a controller model."""
    out = {}
    robot, traj = motion.cell_model.robot, motion.trajectory
    for fmt in motion.cell.export.formats:
        e = EXPORTERS[fmt]
        try:
            pred = e.predict(traj, robot, motion.cell_model.tcp_poses, motion.cell.export.controller_tolerance) \
                if e.source == "trajectory" else None
        except ExportError as exc:  # e.g. a pass the timing slowed beyond what one program piece holds
            out[fmt] = ProgramCheck(fmt, None, False, error=str(exc))
            continue
        if pred is None:
            continue
        sent = e.sent(traj, robot)
        same = len(sent.t) == len(traj.t) and np.array_equal(sent.q, traj.q) and np.allclose(sent.t[:-1], traj.t[:-1])
        failures = () if same else tuple(verify(motion.cell_model, sent, motion.toolpath, limits=motion.limits,
                                                tolerances=Tolerances(coverage_slack_s=traj.sample_time)).failures)
        out[fmt] = ProgramCheck(fmt, pred, not same, failures)
    return out


def _joint_figures(motion: Motion) -> list[Figure]:
    """The joint and rate figures of the trajectory."""
    return joint_figures(motion.trajectory, _limits(motion), motion.cell.process.loop_time)


def _csv_texts(motion: Motion) -> tuple[str, str]:
    """The texts of toolpath.csv and joints.csv (written whatever the checks say)."""
    return toolpath_csv_text(motion.toolpath), csv_text(motion.trajectory)


def _views(motion: Motion) -> tuple[list[Figure], str, str]:
    """The joint and rate figures, and the texts of toolpath.csv and joints.csv (written whatever
    the checks say)."""
    return (_joint_figures(motion), *_csv_texts(motion))


def _drawn(motion: Motion, ideal) -> tuple:
    """The analysis (with ``ideal`` beside it), its figures and the joint figures, in one process
    (matplotlib is imported once, 0.3 s): ``((analysis, analysis figures, joint figures), seconds
    of each)``."""
    a, t_a = _timed(_analyse, motion, False)
    a = with_ideal(a, ideal)
    figs, t_f = _timed(analysis_figures, a)
    joints, t_j = _timed(_joint_figures, motion)
    return (a, figs, joints), {"analysis": t_a, "analysis_figures": t_f, "joint_figures": t_j}


def _view_page(motion: Motion, verification: Verification, geometry: list[dict] | None = None) -> str:
    return view_html(motion.cell_model, motion.trajectory, motion.toolpath, geometry=geometry,
                     markers=_markers(motion, verification), title=f"robotpolish: {motion.cell.name}")


#: tasks whose values the plan keeps, and their stage_seconds keys
_STATE_TASKS = {"verification": "checks", "analysis": "analysis", "programs": "program_checks"}
#: what computes each of them from the motion
_STATE_FUNCTIONS = {"verification": _verify, "analysis": _analyse, "programs": _program_checks}
#: export tasks that make files, and their stage_seconds keys
_FILE_TASKS = {"views": "joint_figures", "view": "view", "analysis_figures": "analysis_figures",
               "ideal": "ideal_contact_map", "scene": "scene", "csv": "csv_texts"}


class Plan:
    """A planned cell: the stage values, and what is computed from them on first use.

    Attributes:
        cell, cell_model, toolpath, joint_path, program, trajectory: the stage values
            (:class:`~robotpolish.cell.spec.Cell`, :class:`~robotpolish.model.scene.CellModel`,
            :class:`~robotpolish.planning.toolpath.Toolpath`, :class:`~robotpolish.planning.ik.JointPath`,
            :class:`~robotpolish.planning.timing.TimedProgram`, :class:`~robotpolish.planning.trajectory.Trajectory`).
        motion: all of them, with the corner rounding and the IK's reach report
            (:class:`~robotpolish.planning.motion.Motion`).
        stage_seconds: wall time per stage [s], growing as stages run.
    """

    def __init__(self, motion: Motion, executor=None, early: dict | None = None):
        self.motion = motion
        self.executor = executor if executor is not None else SerialExecutor()
        # calls started with the plan, beside the IK, each of (value, seconds): "ideal" (the ideal
        # motion's contact map) and "scene" (the view's geometry), when the executor has a second core
        self._early = dict(early or {})
        self.stage_seconds = motion.stage_seconds
        self._figures: dict[str, list[Figure]] = {}
        self._t0 = time.perf_counter() - sum(motion.stage_seconds.values())

    cell = property(lambda self: self.motion.cell)
    cell_model: CellModel = property(lambda self: self.motion.cell_model)
    toolpath = property(lambda self: self.motion.toolpath)
    joint_path = property(lambda self: self.motion.joint_path)
    program = property(lambda self: self.motion.program)
    trajectory = property(lambda self: self.motion.trajectory)

    def __repr__(self) -> str:
        state = ("ok" if self.ok else "FAILED " + ", ".join(self.failures)) if "verification" in self.__dict__ \
            else "not checked yet"
        return (f"<Plan {self.cell.name!r}: {len(self.toolpath.passes)} passes, {self.toolpath.n_poses} poses, "
                f"{self.trajectory.duration:.2f} s; {state}>")

    # ------------------------------------------------------------------ computed on first use

    @cached_property
    def verification(self) -> Verification:
        """Reach, limits (and the rate) and collision of the exported trajectory."""
        v, self.stage_seconds[_STATE_TASKS["verification"]] = _timed(_verify, self.motion, self.executor)
        return v

    @cached_property
    def analysis(self) -> Analysis:
        """Wear, covering and removal of what the robot delivers (:mod:`robotpolish.analysis`)."""
        early = self._early.get("ideal")
        a, self.stage_seconds[_STATE_TASKS["analysis"]] = _timed(_analyse, self.motion, early is None)
        if early is not None:  # the ideal map computed beside the IK
            ideal, self.stage_seconds[_FILE_TASKS["ideal"]] = early.result()
            a = with_ideal(a, ideal)
        return a

    @cached_property
    def programs(self) -> dict[str, ProgramCheck]:
        """Per robot program format: the controller's predicted path and the check of the samples
        the program holds (:class:`ProgramCheck`)."""
        c, self.stage_seconds[_STATE_TASKS["programs"]] = _timed(_program_checks, self.motion)
        return c

    @property
    def failures(self) -> list[str]:
        """What failed: ``reach`` (the IK's too), ``limits``, ``limits.rate``, ``collision``, and
        ``program.<format>`` for a program whose controller would leave the path (or whose samples
        on the controller's clock fail a check)."""
        out = list(self.verification.failures)
        if not self.motion.reach["ok"] and "reach" not in out:
            out.insert(0, "reach")
        return out + [f"program.{f}" for f, c in self.programs.items() if not c.ok]

    @property
    def ok(self) -> bool:
        """Whether the plan may be exported: the IK reached every pose and approach, and every
        check passed, the rate included."""
        return not self.failures

    @cached_property
    def report(self) -> dict:
        """``report.json``'s content (JSON types only): ``ok``, ``checks``, ``metrics``, ``advice``,
        the corner rounding, IK and timing figures, stage times."""
        return _jsonable(self._report())

    def _report(self) -> dict:
        m, v = self.motion, self.verification
        st = m.joint_path.stats()
        checks = {k: dict(c) for k, c in v.checks.items()}
        reach_ik = {k: x for k, x in m.reach.items() if k != "ok"}
        checks["reach"] = {"ok": bool(checks["reach"]["ok"] and m.reach["ok"]),
                           "details": {"ik": reach_ik, "trajectory": checks["reach"]["details"]}}
        if self.programs:  # the controllers' predicted paths and the samples the programs hold
            checks["programs"] = {"ok": all(c.ok for c in self.programs.values()),
                                  "details": {f: c.to_json() for f, c in self.programs.items()}}
        metrics = {**v.metrics, **m.program.metrics, **self.analysis.metrics, **m.corner.metrics()}
        metrics.setdefault("max_position_error_m", st["max_position_error_m"])
        metrics.setdefault("max_axis_error_rad", st["max_axis_error_rad"])
        tp = m.toolpath
        timing = {"passes": [{"pass": p.index, "at_rate": bool(p.at_rate),
                              "toppra_windows": [list(w) for w in p.toppra_windows],
                              "slowed": [s.__dict__ for s in p.slowed]} for p in m.program.passes],
                  "warnings": [w.message for w in m.program.warnings]}
        return {
            "ok": self.ok,
            "cell": {"name": m.cell.name, "file": str(m.cell.path) if m.cell.path else None,
                     "robot": m.cell_model.robot.name, "pattern": m.cell.pattern.type,
                     "loop_time_s": m.cell.process.loop_time, "passes": len(tp.passes), "poses": tp.n_poses,
                     "loops": sum(p.loops for p in tp.passes)},
            "checks": checks,
            "metrics": metrics,
            "advice": [a.text for a in self.advise()],
            "corner_rounding": m.corner,
            "search": list(m.search),
            "programs": self.programs,
            "ik": st,
            "timing": timing,
            "stage_seconds": self.stage_seconds,
        }

    def advise(self) -> list[Advice]:
        """The advice of the plan's figures (:func:`~robotpolish.analysis.advise`), each with the
        cell change that fixes it; a longer loop time only as far as the passes still fit the
        program formats' pieces; and, for a program whose controller would stray from the path
        because a long pass made it coarsen its step, the pass length that keeps the step (no
        single cell key: the passes' length)."""
        m = self.motion
        cap = loop_time_cap(m.cell.export.formats, m.cell_model.robot, m.cell.export.sample_time,
                            max((p.loops for p in m.toolpath.passes), default=0))
        out = advise(self.analysis, m.cell, timing=m.program.metrics, corner=m.corner, loop_time_cap=cap)
        for fmt, pc in self.programs.items():
            if pc.prediction is None:
                continue
            text = coarse_step_advice(fmt, pc.prediction, m.cell_model.robot, m.trajectory, m.cell.process.loop_time)
            if text is not None:
                out.append(Advice(text, f"programs.{fmt}.max_path_deviation_m"))
        return out

    def compute(self, *names: str, progress=None) -> None:
        """Compute ``verification``, ``analysis`` and/or ``programs`` now, side by side on the executor."""
        todo = {n: Task(lambda f=_STATE_FUNCTIONS[n]: _timed(f, self.motion))
                for n in names or _STATE_FUNCTIONS if n not in self.__dict__}

        def done(name, value):
            self.__dict__[name], self.stage_seconds[_STATE_TASKS[name]] = value
            if progress:
                progress(len([n for n in todo if n in self.__dict__]), len(todo))

        run_graph(todo, self.executor, on_done=done)

    # ------------------------------------------------------------------ outputs

    def summary(self) -> list[str]:
        """The lines ``robotpolish plan`` prints: cell, toolpath, IK, timing, limits, checks, advice."""
        m, r = self.motion, self.report
        met, c, cell, tp, corner = r["metrics"], r["checks"], self.cell, self.toolpath, m.corner
        pat = cell.pattern

        def f(key, fmt, scale=1.0, d=met):  # a figure, or n/a where the plan has none (e.g. nothing reached)
            v = d.get(key)
            return "n/a" if v is None else format(v * scale, fmt)

        lines = [
            f"cell      {cell.name} ({cell.path.name if cell.path else ''}): {m.cell_model.robot.name}, "
            f"{pat.type} R {pat.R * 1e3:g} mm, a {pat.a * 1e3:g} mm, pitch {pat.pitch * 1e3:g} mm",
            f"toolpath  {len(tp.passes)} passes, {sum(p.loops for p in tp.passes):.0f} loops, {tp.n_poses} poses; "
            "corner rounding " + (f"{corner.radius_min_m * 1e3:.2f}–{corner.radius_m * 1e3:.2f} mm per corner"
                                  if corner.radius_min_m is not None and corner.radius_min_m < corner.radius_m
                                  else f"{corner.radius_m * 1e3:.2f} mm") + f" ({corner.mode})"
            + (f"; sharp corners would need a loop time of {corner.sharp.min_feasible_loop_time_s:.3f} s"
               if corner.sharp else ""),
            f"IK        waypoints within {f('max_position_error_m', '.2g', 1e3, d=r['ik'])} mm, "
            f"{f('max_axis_error_rad', '.2g', 180 / np.pi, d=r['ik'])} deg; exported samples within "
            f"{f('max_position_error_m', '.4f', 1e3)} mm, {f('max_axis_error_rad', '.4f', 180 / np.pi)} deg; "
            f"{f('us_per_waypoint_total', '.0f', d=r['ik'])} us/pose",
            f"timing    cycle {f('cycle_time_s', '.2f')} s, polishing {f('polishing_time_s', '.2f')} s at loop time "
            f"{cell.process.loop_time:g} s; off the rate {f('time_share_off_rate', '.2f', 100)} % of polishing time "
            f"(max error {f('time_proportionality_error', '.2f', 100)} %); min feasible loop time "
            f"{f('min_feasible_loop_time_s', '.3f')} s",
            f"limits    max velocity {f('max_joint_velocity_ratio', '.0f', 100)} %, "
            f"acceleration {f('max_joint_acceleration_ratio', '.0f', 100)} % of the robot's",
            f"clearance min {f('min_collision_distance_m', '.1f', 1e3)} mm",
        ]
        if met.get("wear_cv") is not None:
            lines.append(f"analysis  wear CV {f('wear_cv', '.3f')}, coverage CV {f('coverage_cv', '.3f')}"
                         + (f", removal CV {f('removal_cv', '.3f')}" if met.get("removal_cv") is not None else ""))
        lines.append("checks    " + ", ".join(f"{k} {'ok' if v['ok'] else 'FAILED'}" for k, v in c.items())
                     + ("" if c["limits"]["details"].get("rate", {}).get("ok", True) else "; rate FAILED"))
        for u in m.reach.get("unreachable", [])[:5]:
            lines.append(f"  reach: pass {u['pass']} waypoints {u['first']}-{u['last']}: {u['reason']} "
                         f"(error up to {u['max_position_error_m'] * 1e3:.2f} mm)")
        for e in m.reach.get("approach_retract", []):
            lines.append(f"  reach: the {e['which']} pose of pass {e['pass']} is not reachable "
                         f"({e['position_error_m'] * 1e3:.2f} mm)")
        lines += [f"  {line}" for line in self.verification.summary().splitlines() if line]
        tried = [t for t in m.search if not t.get("kept")]
        if tried:
            lines.append("  search: tried " + "; ".join(
                t["alternative"] if t.get("skipped") else
                f"{t['alternative']} (clearance {t.get('min_clearance_mm', float('nan')):.1f} mm)" for t in tried[:4]))
        for fmt, pc in self.programs.items():
            lines.append(f"  program {fmt}: {pc.line()}")
        lines += [f"  timing: {w}" for w in r["timing"]["warnings"]]
        lines += [f"  advice: {a}" for a in r.get("advice", [])]
        return lines

    def home_problems(self) -> list[str]:
        """Problems of the cell at the home pose (:func:`robotpolish.model.scene.home_check`)."""
        return home_check(self.cell_model)

    def program_info(self, command: str, verified: bool | None) -> ProgramInfo:
        return ProgramInfo.for_cell(self.cell, self.cell_model.robot.name, self.program.metrics["cycle_time_s"],
                                    verified, command)

    def write_programs(self, out, *, formats=None, force: bool = False, command: str = "") -> list[Path]:
        """Write the programs of ``formats`` (default: the cell's ``export.formats``) into ``out``;
        only when the plan is ``ok`` or ``force`` (then marked UNVERIFIED). Returns the paths."""
        ok = self.ok
        if not (ok or force):
            return []
        t = time.perf_counter()
        out = Path(out)
        written: list[Path] = []
        info = self.program_info(command, ok)
        for fmt in formats or self.cell.export.formats:
            e = EXPORTERS[fmt]
            if fmt in self.programs and self.programs[fmt].error is not None:
                continue  # cannot be written, forced or not (the summary and report.json say why)
            if e.source == "toolpath":
                loops = sum(p.loops for p in self.toolpath.passes)
                written += export_toolpath(fmt, self.toolpath, self.cell,
                                           replace(info, cycle_time=loops * self.cell.process.loop_time), out)
            elif fmt == "csv":  # joints.csv is written with the views, whatever the checks say
                written += write_all({out / "trajectory.json": json_text(self.trajectory, info)})
            else:
                written += export_program(fmt, self.trajectory, self.cell_model.robot, info, out)
        self.stage_seconds["exports"] = time.perf_counter() - t
        return written

    def export(self, out, *, formats=None, force: bool = False, command: str | None = None,
               progress=None) -> list[Path]:
        """Write everything ``robotpolish plan -o out`` writes, into a temporary folder beside
        ``out`` that replaces it whole when complete (nothing is left half-written on failure).

        Programs only when :attr:`ok`, or with ``force`` (their headers say UNVERIFIED).

        Args:
            formats: program formats (default: the cell's ``export.formats``).
            command: the command line quoted in the programs' headers (default: this call).
            progress: optional ``progress(done, total)`` callback as the outputs complete.

        Returns:
            the paths of the files written, in ``out``.
        """
        formats = tuple(formats or self.cell.export.formats)
        unknown = [f for f in formats if f not in EXPORTERS]
        if unknown:
            raise ExportError(f"unknown format {unknown[0]!r}; expected one of: {', '.join(EXPORTERS)}")
        check_formats(replace(self.cell, export=replace(self.cell.export, formats=formats)), self.cell_model.robot)
        command = command or f"robotpolish.plan({str(self.cell.path or self.cell.name)!r}).export(...)"
        out = Path(out)
        m, secs = self.motion, self.stage_seconds
        t0 = time.perf_counter()
        with output_dir(out) as tmp:
            known = {k: (self.__dict__[k], None) for k in ("verification", "analysis", "programs")
                     if k in self.__dict__}
            if "analysis" in known:
                known["ideal"] = (self.analysis.ideal, None)
            for name, call in self._early.items():  # computed beside the IK: long done
                if name not in known:
                    known[name] = call.result()
                    secs[_FILE_TASKS[name]] = known[name][1]
            # the ideal motion's contact map depends on the cell alone: beside the realized one
            tasks = {
                "verification": Task(lambda: _timed(_verify, m)),
                "programs": Task(lambda: _timed(_program_checks, m)),
                "analysis": Task(lambda: _timed(_analyse, m, False)),
                "ideal": Task(lambda: _timed(ideal_contact_map, m.cell)),
                "analysis_figures": Task(lambda a, i: _timed(analysis_figures, with_ideal(a[0], i[0])),
                                         ("analysis", "ideal")),
                "views": Task(lambda: _timed(_views, m)),
                "scene": Task(lambda: _timed(geometry_commands, m.cell_model)),
                # the view marks a collision the checks find: drawn without one, again when there is one
                "view": Task(lambda g: _timed(_view_page, m, None, g[0]), ("scene",)),
            }
            if "ideal" in known and "analysis" not in known:  # the analysis and every figure in one child
                ideal = known["ideal"][0]
                for k in ("analysis", "analysis_figures", "views"):
                    del tasks[k]
                tasks["drawn"] = Task(lambda: _drawn(m, ideal))
                tasks["csv"] = Task(lambda: _timed(_csv_texts, m))
                # the longest chain keeps its core; the rest share the other one
                for k in ("verification", "programs", "csv", "view"):
                    tasks[k] = replace(tasks[k], background=True)
            written: list[Path] = []
            parts: dict = {"scene": known["scene"][0]} if "scene" in known else {}
            n_done = [0]

            def done(name, value):
                value, seconds = value
                n_done[0] += 1
                if progress:
                    progress(n_done[0], len(tasks))
                if name in _STATE_TASKS:
                    self.__dict__[name] = value
                    secs[_STATE_TASKS[name]] = seconds
                if name in ("analysis", "ideal", "scene"):
                    parts[name] = value
                    if name != "scene" and "analysis" in parts and "ideal" in parts:
                        # the realized analysis with the ideal's figures beside it
                        self.__dict__["analysis"] = with_ideal(parts["analysis"], parts["ideal"])
                elif name == "drawn":
                    self.__dict__["analysis"], self._figures["analysis"], self._figures["joints"] = value
                    secs.update(seconds)
                elif name in ("views", "csv"):
                    if name == "views":
                        self._figures["joints"], *value = value
                    tp_text, joints_text = value
                    (tmp / "toolpath.csv").write_text(tp_text)
                    (tmp / "joints.csv").write_text(joints_text)
                elif name == "view":
                    parts["view"] = value
                elif name == "analysis_figures":
                    self._figures["analysis"] = value
                if name in _FILE_TASKS:
                    secs[_FILE_TASKS[name]] = seconds
                if name in ("verification", "view") and "view" in parts and "verification" in self.__dict__:
                    collision = self.verification["collision"]
                    if not collision.ok and collision.details.get("first"):  # a collision to mark
                        parts["view"], secs["view"] = _timed(_view_page, m, self.verification, parts["scene"])
                    (tmp / "view.html").write_text(parts.pop("view"), encoding="utf-8")
                if name in ("verification", "programs") and all(k in self.__dict__ for k in ("verification",
                                                                                                "programs")):
                    # the programs here, while the children draw
                    written.extend(self.write_programs(tmp, formats=formats, force=force, command=command))

            if "verification" in known and "programs" in known:
                written.extend(self.write_programs(tmp, formats=formats, force=force, command=command))
            run_graph(tasks, self.executor, done=known, on_done=done)
            t = time.perf_counter()
            report = dict(self.report)
            report["exported"] = bool(self.ok or force)
            report["forced"] = bool(force and not self.ok)
            write_report(tmp, cell=self.cell, report=report, trajectory=self.trajectory, metrics=report["metrics"],
                         limits=_limits(m), figures=self._figures.get("analysis", []),
                         standard=self._figures.get("joints", []))
            secs["html"] = time.perf_counter() - t
            secs["outputs"] = time.perf_counter() - t0
            secs["total"] = time.perf_counter() - self._t0
            report["stage_seconds"] = _jsonable(secs)
            report["outputs"] = sorted({"report.json", *(p.name for p in written), *(p.name for p in tmp.iterdir())})
            (tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
            names = report["outputs"]
        self.__dict__.pop("report", None)  # stage_seconds grew
        return [out / n for n in names]

    def write_report(self, out) -> Path:
        """Write ``report.html`` and its figures into the folder ``out`` (created if missing)."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if "joints" not in self._figures:
            self._figures["joints"] = _joint_figures(self.motion)
        if "analysis" not in self._figures:
            self._figures["analysis"] = analysis_figures(self.analysis)
        return write_report(out, cell=self.cell, report=self.report, trajectory=self.trajectory,
                            metrics=self.report["metrics"], limits=_limits(self.motion),
                            figures=self._figures["analysis"], standard=self._figures["joints"])

    def write_view(self, path) -> Path:
        """Write the standalone animated view (``view.html``) to ``path``."""
        path = Path(path)
        tmp = path.with_name(path.name + ".part")
        tmp.write_text(_view_page(self.motion, self.verification), encoding="utf-8")
        tmp.replace(path)
        return path

    def view(self, **options):
        """Open a live meshcat viewer of the plan (:func:`robotpolish.outputs.view.open_viewer`); close it
        with ``.close()``."""
        return open_viewer(self.cell_model, self.trajectory, self.toolpath,
                           markers=_markers(self.motion, self.verification), **options)


#: link moves given a via point at most, one after the other, before the other alternatives
MAX_VIAS = 3


def _search_before_failing(motion: Motion, progress=None, executor=None) -> Motion:
    """Search before failing: when ``motion`` fails :func:`~robotpolish.planning.motion.screen_motion`,
    plan the :func:`~robotpolish.planning.motion.alternatives` in their order and keep the first that
    screens clean, else the motion as planned (the checks then report its failure); every attempt,
    with the clearance it reached, is recorded in order in the kept motion's ``search``."""
    screen = screen_motion(motion)
    motion.stage_seconds["search"] = screen["seconds"]
    if screen["ok"]:
        return motion
    tried = [{"alternative": "as planned", **screen}]
    candidates = [(screen, motion, tried[0])]
    # a rest-to-rest link move that hits something: around it, through a via point (timing only)
    fixed, s = motion, screen
    for _ in range(MAX_VIAS):
        where = str(s.get("where_problem") or "")
        if s["ok"] or s.get("problem") != "clearance" or where.startswith("pass ") or "pass" in where:
            break
        t = time.perf_counter()
        vias, clear, n = via_points(fixed, where)
        if vias is None:
            tried.append({"alternative": f"link move {where}: no via point clear among {n} candidates",
                          "skipped": True, "ok": False, "seconds": time.perf_counter() - t})
            break
        fixed = retime(fixed, {**fixed.vias, where: vias})
        s = screen_motion(fixed)
        tried.append({"alternative": f"link move {where} through {len(vias)} via point{'s' if len(vias) > 1 else ''} "
                                     f"({1e3 * clear:.0f} mm clear on its joint path)", **s,
                      "seconds": time.perf_counter() - t})
        candidates.append((s, fixed, tried[-1]))
    if candidates[-1][0]["ok"]:
        alternatives_left = ()
    else:
        alternatives_left = alternatives(motion, screen)
    for label, cell, options in alternatives_left:
        if cell is None:  # skipped, and why
            tried.append({"alternative": label, "skipped": True, "ok": False, "seconds": 0.0})
            continue
        t = time.perf_counter()
        alt = plan_motion(cell, cell_model=motion.cell_model, progress=progress, executor=executor,
                          ik_options=options)
        s = screen_motion(alt)
        tried.append({"alternative": label, **s, "seconds": time.perf_counter() - t})
        candidates.append((s, alt, tried[-1]))
        if s["ok"]:
            break

    # the first alternative that screens clean; none: the motion as planned (it fails, and says why)
    best = next((c for c in candidates if c[0]["ok"]), candidates[0])
    for row in tried:
        row["kept"] = row is best[2]
    kept = best[1]
    kept.stage_seconds["search"] = sum(r["seconds"] for r in tried)
    return replace(kept, search=tuple(tried))


def plan(cell_or_path, *, pattern: str | None = None, loop_time: float | None = None, executor=None,
         progress=None, cell_model: CellModel | None = None, work_limits: WorkLimits = WorkLimits()) -> Plan:
    """Plan a cell: toolpath -> IK -> timing now; checks and analysis on first use.

    Args:
        cell_or_path: a :class:`~robotpolish.cell.spec.Cell` or the path of a cell file.
        pattern: override ``pattern.type`` (trochoid, spade, triangular).
        loop_time: override ``process.loop_time`` [s].
        executor: where independent work runs (:mod:`robotpolish.runtime.executors`); default serial.
        progress: optional ``progress(stage, done, total)`` callback for the long stages.
        cell_model: a prebuilt cell model of the same cell to reuse.
        work_limits: the most passes, poses, samples and grid nodes the cell may ask for
            (:mod:`robotpolish.planning.budget`): checked before the toolpath is sampled.

    Raises:
        CellError: bad input (exit status 2 in the command line). A plan that fails a check is
            returned, with ``ok`` False.
    """
    if isinstance(cell_or_path, Cell):
        cell = cell_or_path
        if pattern is not None:
            cell = cell.with_pattern(pattern)
        if loop_time is not None:
            if not (isinstance(loop_time, (int, float)) and np.isfinite(loop_time) and loop_time > 0):
                raise CellError(f"expected a positive number of seconds, got {loop_time!r}", cell.path,
                                "process.loop_time")
            cell = replace(cell, process=replace(cell.process, loop_time=float(loop_time)))
    else:
        over = {k: v for k, v in (("pattern.type", pattern), ("process.loop_time", loop_time)) if v is not None}
        cell = load_cell(cell_or_path, over)
    t = time.perf_counter()
    early = {}
    try:
        if cell_model is None:
            cell_model = build_cell_model(cell)
        check_formats(cell, cell_model.robot)
        work = check_work(cell, cell_model.robot, work_limits)
        check_pass_fits(cell, cell_model.robot, work["longest_pass_loops"])
        t_model = time.perf_counter() - t
        if executor is not None and executor.workers > 1:
            # the paper's ideal motion's contact map and the scene's geometry depend on the cell
            # alone: on the second core while this one builds the toolpath and its half of the IK
            call = executor.submit(_beside_ik, cell, cell_model)
            early = {name: _Share(call, name) for name in ("ideal", "scene")}
        with one_blas_thread():  # as in every executor's calls: the same arithmetic, serial or forked
            motion = plan_motion(cell, cell_model=cell_model, progress=progress, executor=executor)
            motion = _search_before_failing(motion, progress, executor)
    except BaseException as exc:
        for call in early.values():
            call.cancel()
        if isinstance(exc, CellError):  # name the file and line where a stage named only the key
            raise cell.locate(exc) from None
        raise
    motion.stage_seconds["model"] = t_model
    return Plan(motion, executor, early)


@dataclass(frozen=True)
class Comparison:
    """:func:`compare`'s result: one checked plan per pattern, and the table of their figures.

    Attributes:
        plans: pattern type -> :class:`Plan`.
        rows: one dict per pattern (cycle time, time proportionality, wear, coverage, removal,
            checks), in the order of ``plans``.
    """

    plans: dict
    rows: list

    def table(self) -> str:
        """The rows as a fixed-width text table."""
        return compare_table(self.rows)

    def figure(self) -> Figure:
        """Wear and covering of every pattern, one figure (``compare.png``; the first loop time
        of each pattern when there are several)."""
        seen, analyses = set(), []
        for p in self.plans.values():
            if p.cell.pattern.type not in seen:
                seen.add(p.cell.pattern.type)
                analyses.append(p.analysis)
        return compare_figure(analyses)

    def tradeoff_figure(self) -> Figure:
        """Cycle time against uniformity (covering CV; removal or wear CV), one point per plan, the
        Pareto front of the plans that pass every check (``compare-tradeoff.png``)."""
        rows = [{**r, "variant": r["name"]} for r in self.rows]
        fig = sweep_figure(rows, ["pattern", "loop time"])
        return Figure("compare-tradeoff.png", "cycle time against uniformity, per pattern and loop time", fig.png)

    def write(self, out) -> list[Path]:
        """``compare.txt``, ``compare.json`` and ``compare.png`` into ``out`` (moved into place whole)."""
        out = Path(out)
        with output_dir(out) as tmp:
            (tmp / "compare.txt").write_text(self.table() + "\n")
            (tmp / "compare.json").write_text(json.dumps(_jsonable(self.rows), indent=2) + "\n")
            figs = [self.figure()] + ([self.tradeoff_figure()] if len(self.rows) > len(
                {r["pattern"] for r in self.rows}) else [])
            for fig in figs:
                (tmp / fig.name).write_bytes(fig.png)
            names = sorted(p.name for p in tmp.iterdir())
        return [out / n for n in names]


def compare(cell_or_path, *, patterns=PATTERN_TYPES, loop_time: float | None = None, loop_times=None,
            executor=None, progress=None, on_plan=None) -> Comparison:
    """Plan the cell with each pattern (same carrier and robot), check and analyse each plan, and
    tabulate cycle time, time proportionality, wear, coverage and removal.

    Args:
        loop_time: one loop time for every pattern [s] (default: the cell's).
        loop_times: several loop times [s]: one plan per pattern and loop time (the trade-off
            between cycle time and uniformity, :meth:`Comparison.tradeoff_figure`).
        on_plan: optional ``on_plan(name, plan)`` called as each plan is checked.
    """
    base = cell_or_path if isinstance(cell_or_path, Cell) else load_cell(cell_or_path)
    times = list(loop_times) if loop_times else [loop_time]
    plans, rows, cm = {}, [], None
    for kind in patterns:
        for T in times:
            name = kind if len(times) == 1 else f"{kind} {T:g} s"
            p = plan(base, pattern=kind, loop_time=T, executor=executor, progress=progress, cell_model=cm)
            cm = p.cell_model
            p.compute("verification", "analysis")
            m = p.program.metrics
            row = analysis_row(p.analysis, name=name, timing={
                "cycle_time_s": m["cycle_time_s"], "time_proportionality_error": m["time_proportionality_error"],
                "min_loop_time_s": m["min_feasible_loop_time_s"]})
            row.update(pattern=kind, loop_time_s=p.cell.process.loop_time, corner_radius_m=p.motion.corner.radius_m,
                       time_share_off_rate=m["time_share_off_rate"], ok=p.ok,
                       checks="ok" if p.ok else "FAILED " + ", ".join(p.failures))
            plans[name] = p
            rows.append(row)
            if on_plan is not None:
                on_plan(name, p)
    return Comparison(plans, rows)

