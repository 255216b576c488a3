"""The stages of a plan as functions and tasks: the motion after the input checks (with the work
made beside the IK), and the tasks of the plan's results (checks, analysis, program checks) that
:func:`robotpolish.pipeline.plan` runs side by side on its executor."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from robotpolish.analysis import Analysis, ToolMotion, analyse, ideal_contact_map
from robotpolish.analysis.rounding import estimated_rows, rounding_table
from robotpolish.analysis.summary import even_wear_map, with_form
from robotpolish.cell.parse import load_cell
from robotpolish.cell.spec import Cell
from robotpolish.checks import Verification, verify
from robotpolish.errors import CellError, ExportError
from robotpolish.model.robots import load_robot
from robotpolish.model.scene import CellModel, build_cell_model
from robotpolish.outputs.exporters import EXPORTERS
from robotpolish.outputs.programs import check_formats, check_pass_fits, program_checks
from robotpolish.outputs.view import geometry_commands
from robotpolish.outputs.write import stage_key, timed
from robotpolish.planning.budget import WorkLimits, check_work
from robotpolish.planning.ik.reach import check_reach_screen
from robotpolish.planning.motion import Motion, plan_motion, shortest_loop_time
from robotpolish.planning.search import search_before_failing
from robotpolish.planning.toolpath import build_toolpath
from robotpolish.runtime import heavy
from robotpolish.runtime.executors import one_blas_thread
from robotpolish.runtime.graph import Task


def program_formats(cell: Cell, cell_model: CellModel, formats) -> tuple:
    """The program formats to write (default: the cell's), each known and taken by the robot's controller."""
    formats = tuple(formats or cell.export.formats)
    unknown = [f for f in formats if f not in EXPORTERS]
    if unknown:
        raise ExportError(f"unknown format {unknown[0]!r}; expected one of: {', '.join(EXPORTERS)}")
    check_formats(replace(cell, export=replace(cell.export, formats=formats)), cell_model.robot)
    return formats


def _realized(motion: Motion, ideal) -> Analysis:
    """Wear and coverage of what the robot delivers: forward kinematics of the exported samples,
    in each pass's pattern frame, against the analytic densities and the contact model, with the
    paper's ideal motion's contact map ``ideal`` kept beside it; without the tool form, which
    :func:`_formed` adds once the even-wear reference is made (nor the rounding table and the
    shortest loop time: :func:`_joined`)."""
    traj = motion.trajectory
    tool = ToolMotion.from_poses(traj.t, motion.cell_model.tcp_poses(traj.q), traj.pass_index)
    return analyse(tool, motion.cell, geometries=motion.toolpath.geometries, label="timed", ideal=ideal,
                   reference=False)


def _formed(contact: tuple, reference: tuple) -> tuple[Analysis, float]:
    """The realized analysis (``(analysis, seconds)``, made without the tool form) with the form
    against the even-wear reference (``(map or None, seconds)``: :func:`even_wear_reference`); its
    seconds are the analysis's."""
    return with_form(contact[0], reference[0]), contact[1]


def even_wear_reference(cell: Cell):
    """The tool form's even-wear reference (:func:`~robotpolish.analysis.summary.even_wear_map`) of a
    trochoid cell, or None: a Spade or Triangular cell's is its ideal map, made anyway. It depends
    on the cell alone, so it is made in a task of its own, beside the realized analysis."""
    return even_wear_map(cell) if cell.pattern.type == "trochoid" else None


def _rate_price(motion: Motion) -> tuple[list[dict], float]:
    """The rounding table's estimated rows and the shortest loop time [s]: one task (one child)."""
    rows = estimated_rows(motion.cell, motion.toolpath.geometries, motion.corner.sharp_loop_time_s)
    return rows, shortest_loop_time(motion)


def _joined(motion: Motion, realized: tuple, price: tuple) -> tuple[Analysis, float]:
    """The plan's analysis: the realized one (``(analysis, seconds)``) with the rounding table and
    the shortest loop time (the timing figure the advice is bounded by), made in a task of their
    own beside the checks (``((rows, shortest), seconds)``); its seconds are the realized analysis's."""
    an = realized[0]
    rows, shortest = price[0]
    table = rounding_table(an, motion.cell, motion.toolpath.geometries, motion.corner.sharp_loop_time_s, rows)
    return replace(an, rounding=tuple(table), metrics={**an.metrics, "shortest_loop_time_s": shortest}), realized[1]


def _verify(motion: Motion) -> Verification:
    return verify(motion.cell_model, motion.trajectory, motion.toolpath, limits=motion.limits,
                  program=motion.program)


def plan_tasks(motion: Motion) -> dict[str, Task]:
    """The tasks of the plan's results: the checks and the program checks beside the analysis
    (``contact``: it needs the ideal motion's contact map, made beside the IK when there is a
    second core; beside it a trochoid's even-wear reference, ``reference``, joined to it here as
    the tool form: ``realized``); the analysis's rounding table and shortest loop time in a task of
    their own (``rounding``), joined to the realized analysis here (``analysis``)."""
    return {
        "verification": Task(lambda: timed(_verify, motion), background=True),
        "programs": Task(lambda: timed(program_checks, motion), background=True),
        "ideal": Task(lambda: timed(ideal_contact_map, motion.cell)),
        "contact": Task(lambda i: timed(_realized, motion, i[0]), ("ideal",)),
        "reference": Task(lambda: timed(even_wear_reference, motion.cell), here=motion.cell.pattern.type != "trochoid"),
        "realized": Task(_formed, ("contact", "reference"), here=True),
        "rounding": Task(lambda: timed(_rate_price, motion)),
        "analysis": Task(lambda a, r: _joined(motion, a, r), ("realized", "rounding"), here=True),
    }


def _beside_ik(cell: Cell, cell_model: CellModel) -> dict:
    """What depends on the cell alone, made while the IK runs: the paper's ideal motion's contact
    map, then the scene's geometry (the robot's visual meshes); each ``(value, seconds)``."""
    return {"ideal": timed(ideal_contact_map, cell), "scene": timed(geometry_commands, cell_model)}


def overridden_cell(cell_or_path, pattern: str | None, loop_time: float | None) -> Cell:
    """The cell (or the cell file's), with ``pattern.type`` and ``process.loop_time`` [s] overridden."""
    if not isinstance(cell_or_path, Cell):
        over = {k: v for k, v in (("pattern.type", pattern), ("process.loop_time", loop_time)) if v is not None}
        return load_cell(cell_or_path, over)
    cell = cell_or_path if pattern is None else cell_or_path.with_pattern(pattern)
    if loop_time is None:
        return cell
    if not (isinstance(loop_time, (int, float)) and np.isfinite(loop_time) and loop_time > 0):
        raise CellError(f"expected a positive number of seconds, got {loop_time!r}", cell.path, "process.loop_time")
    return replace(cell, process=replace(cell.process, loop_time=float(loop_time)))


def plan_motion_checked(cell_or_path, *, pattern=None, loop_time=None, executor=None, progress=None,
                        cell_model: CellModel | None = None,
                        work_limits: WorkLimits = WorkLimits()) -> tuple[Motion, dict]:
    """The cell's motion (toolpath -> IK -> timing, then the search before failing), after the
    input checks (program formats, work budget, pass length); and the values made beside the IK,
    each ``(value, seconds)`` (the ideal contact map, the scene's geometry)."""
    cell = overridden_cell(cell_or_path, pattern, loop_time)
    t = time.perf_counter()
    early = None
    try:
        if cell_model is None:
            cell_model = build_cell_model(cell)
        check_formats(cell, cell_model.robot)
        work = check_work(cell, cell_model.robot, work_limits)
        check_pass_fits(cell, cell_model.robot, work["longest_pass_loops"])
        if executor is not None and executor.workers > 1:
            # imported here once (0.2 s) for the two children that draw with it: the scene's, forked
            # now, and the view's, forked from this process after the motion
            heavy.meshcat()
            # on the second core while this one screens the reach, builds the toolpath and solves
            # its half of the IK (a screen that fails ends the child)
            early = executor.submit(_beside_ik, cell, cell_model)
        check_reach_screen(cell, cell_model)  # a pose beyond the arm's reach: exit 1 before the IK
        t_model = time.perf_counter() - t
        with one_blas_thread():  # as in every executor's calls: the same arithmetic, serial or forked
            motion = plan_motion(cell, cell_model=cell_model, progress=progress, executor=executor)
            motion = search_before_failing(motion, progress, executor)
        prepared = early.result() if early is not None else {}
    except BaseException as exc:
        if early is not None:
            early.cancel()
        if isinstance(exc, CellError):  # name the file and line where a stage named only the key
            raise cell.locate(exc) from None
        raise
    return replace(motion, stage_seconds={**motion.stage_seconds, "model": t_model}), prepared


def task_seconds(values: dict) -> dict:
    """The stage_seconds of the plan's task values, each ``(value, seconds)``."""
    return {stage_key(k): v[1] for k, v in values.items()}


def toolpath_checked(cell: Cell, work_limits: WorkLimits = WorkLimits()):
    """The cell's 5-axis toolpath (:func:`~robotpolish.planning.toolpath.build_toolpath`) after the
    work budget's check; nothing about the robot's motion is planned or checked."""
    try:
        check_work(cell, load_robot(cell.robot.model, cell.path.parent if cell.path else None), work_limits)
        return build_toolpath(cell)
    except CellError as exc:
        raise cell.locate(exc) from None
