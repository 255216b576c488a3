"""The pipeline: a cell in, a :class:`Plan` out.

>>> import robotpolish as rp
>>> p = rp.plan("cells/knee.yaml")
>>> p.ok, p.report["metrics"]["cycle_time_s"]
>>> p.export("out/knee")

:func:`plan` runs the planning stages (toolpath -> IK -> timing, :mod:`robotpolish.planning.motion`),
the search before failing (:mod:`robotpolish.planning.search`), then the checks, the analysis and
the programs' controller checks side by side on the executor, and returns the finished
:class:`Plan`, a frozen value. Writing it is :func:`robotpolish.outputs.write.write_plan`
(:meth:`Plan.export`); :func:`plan_and_write` does both in one task graph, drawing the figures
while the checks run (the command line's ``plan -o``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from robotpolish.advice_checks import checked_advice, wall_advice
from robotpolish.analysis import Advice, Analysis
from robotpolish.cell.parse import load_cell as _load_cell
from robotpolish.cell.spec import Cell
from robotpolish.checks import Verification
from robotpolish.model.scene import CellModel, home_check
from robotpolish.outputs.folder import write_text
from robotpolish.outputs.live_view import open_viewer
from robotpolish.outputs.plan_report import markers, report_json, summary_lines
from robotpolish.outputs.programs import (
    ProgramCheck,
    Written,
    left_out,
)
from robotpolish.outputs.write import view_page, write_outputs, write_plan, write_report_page
from robotpolish.planning.budget import WorkLimits
from robotpolish.planning.motion import Motion, shortest_loop_time
from robotpolish.runtime.executors import ForkingExecutor, SerialExecutor, can_fork
from robotpolish.runtime.graph import run_graph
from robotpolish.stages import plan_motion_checked, plan_tasks, program_formats, task_seconds

log = logging.getLogger(__name__)

__all__ = ["Plan", "load_cell", "plan", "plan_and_write"]


def default_executor():
    """The command line's executor: forked processes, one per core, where this machine forks and
    has a second core (which puts this process's BLAS on one thread); else this process alone."""
    return ForkingExecutor() if can_fork() else SerialExecutor()


def load_cell(path, overrides: dict | None = None, **keys) -> Cell:
    """Load and check a cell file (:func:`robotpolish.cell.parse.load_cell`).

    Overrides replace keys of the file before it is checked, as ``{"pattern.type": "spade"}``
    or as keywords with ``__`` for the dots: ``load_cell(path, process__loop_time=0.8)``.
    """
    return _load_cell(path, {**(overrides or {}), **{k.replace("__", "."): v for k, v in keys.items()}})


@dataclass(frozen=True)
class Plan:
    """A planned and checked cell.

    Attributes:
        motion: the planning stages' values (:class:`~robotpolish.planning.motion.Motion`: cell,
            cell model, toolpath, joint path, timed program, trajectory, corner rounding, reach).
        verification: reach, limits (and the rate) and collision of the exported trajectory
            (:class:`~robotpolish.checks.Verification`).
        analysis: wear, covering and removal of what the robot delivers
            (:class:`~robotpolish.analysis.Analysis`).
        programs: per robot program format, the controller model's check (:class:`ProgramCheck`).
        stage_seconds: wall time per stage [s].
        executor: where :meth:`export` runs its work (default: :func:`default_executor`).
    """

    motion: Motion
    verification: Verification
    analysis: Analysis
    programs: Mapping[str, ProgramCheck]
    stage_seconds: Mapping[str, float]
    executor: Any = field(default=None, repr=False, compare=False)
    #: values made beside the IK for the outputs (the scene's geometry), each (value, seconds)
    prepared: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    cell = property(lambda self: self.motion.cell)
    cell_model = property(lambda self: self.motion.cell_model)
    toolpath = property(lambda self: self.motion.toolpath)
    joint_path = property(lambda self: self.motion.joint_path)
    program = property(lambda self: self.motion.program)
    trajectory = property(lambda self: self.motion.trajectory)

    @classmethod
    def from_motion(cls, motion: Motion, executor=None) -> Plan:
        """The plan of a motion (:func:`~robotpolish.planning.motion.plan_motion`'s): its checks,
        analysis and program checks computed on ``executor`` (default: :func:`default_executor`)."""
        executor = executor if executor is not None else default_executor()
        values = run_graph(plan_tasks(motion), executor)
        return _make_plan(motion, {k: v[0] for k, v in values.items()}, task_seconds(values), executor, {})

    def __repr__(self) -> str:
        state = "ok" if self.ok else "FAILED " + ", ".join(self.failures)
        return (f"<Plan {self.cell.name!r}: {len(self.toolpath.passes)} passes, {self.toolpath.n_poses} poses, "
                f"{self.trajectory.duration:.2f} s; {state}>")

    @property
    def failures(self) -> list[str]:
        """What failed: ``reach`` (the IK's too), ``limits``, ``limits.rate``, ``collision``,
        ``process.stripes`` (the removal dips between passes below ``process.stripe_limit``), and
        ``program.<format>`` for a program whose controller would leave the path (or whose samples
        on the controller's clock fail a check)."""
        out = list(self.verification.failures)
        if not self.motion.reach["ok"] and "reach" not in out:
            out.insert(0, "reach")
        limit, stripe = self.cell.process.stripe_limit, self.analysis.metrics.get("stripe_ratio")
        if limit is not None and stripe is not None and stripe < limit:  # NaN (no contact map): not judged
            out.append("process.stripes")
        return out + [f"program.{f}" for f, c in self.programs.items() if not c.ok]

    @property
    def ok(self) -> bool:
        """Whether the plan may be exported: the IK reached every pose and approach, and every
        check passed, the rate included."""
        return not self.failures

    @cached_property
    def report(self) -> dict:
        """``report.json``'s content (:func:`robotpolish.outputs.plan_report.report_json`)."""
        return report_json(self)

    @cached_property
    def shortest_loop_time(self) -> float:
        """The shortest loop time [s] at which the robot holds the rate on this cell's passes
        (:func:`shortest_loop_time`): with automatic corner rounding, computed on the passes with
        every corner at the widest blend; else at the plan's own rounding. The plan's analysis
        stage computes it beside the checks."""
        known = self.analysis.metrics.get("shortest_loop_time_s")
        return float(known) if known is not None else shortest_loop_time(self.motion)

    def advise(self) -> list[Advice]:
        """The advice of the plan's figures, each change checked against what this run knows
        (:func:`~robotpolish.advice_checks.checked_advice`)."""
        return (checked_advice(self.motion, self.analysis, dict(self.programs), self.shortest_loop_time)
                + wall_advice(self.motion, self.verification))

    def summary(self) -> str:
        """The text ``robotpolish plan`` prints: cell, toolpath, IK, timing, limits, checks, advice."""
        return "\n".join(summary_lines(self))

    def home_problems(self) -> list[str]:
        """Problems of the cell at the home pose (:func:`robotpolish.model.scene.home_check`)."""
        return home_check(self.cell_model)

    def export(self, out, *, formats=None, force: bool = False, command: str | None = None,
               progress=None) -> Written:
        """Write everything ``robotpolish plan -o out`` writes (:func:`~robotpolish.outputs.write.write_plan`):
        programs only when :attr:`ok`, or with ``force`` (their headers say UNVERIFIED). Returns the
        paths, with ``left_out``: each program format not written, and why."""
        formats = program_formats(self.cell, self.cell_model, formats)
        command = command or f"robotpolish.plan({str(self.cell.path or self.cell.name)!r}).export(...)"
        paths = write_plan(self, out, executor=self.executor or default_executor(), formats=formats, force=force,
                           command=command, progress=progress, prepared=dict(self.prepared))
        return Written(paths, left_out(self.programs, formats, failures=self.failures, force=force))

    def write_report(self, out) -> Path:
        """Write ``report.html`` and its figures into the folder ``out`` (created if missing)."""
        return write_report_page(self, out)

    def write_view(self, path) -> Path:
        """Write the standalone animated view (``view.html``) to the file ``path`` (an
        :class:`~robotpolish.errors.OutputError` onto a folder)."""
        return write_text(Path(path), view_page(self.motion, self.verification))

    def view(self, **options):
        """Open a live meshcat viewer of the plan (:func:`robotpolish.outputs.live_view.open_viewer`); close it
        with ``.close()``."""
        return open_viewer(self.cell_model, self.trajectory, self.toolpath,
                           markers=markers(self.motion, self.verification), **options)


def _make_plan(motion: Motion, values: dict, seconds: Mapping[str, float], executor, prepared) -> Plan:
    secs = {**motion.stage_seconds, **seconds}
    return Plan(motion, values["verification"], values["analysis"], MappingProxyType(dict(values["programs"])),
                MappingProxyType(secs), executor, MappingProxyType(dict(prepared)))


def plan(cell_or_path, *, pattern: str | None = None, loop_time: float | None = None, executor=None,
         progress=None, cell_model: CellModel | None = None, work_limits: WorkLimits = WorkLimits()) -> Plan:
    """Plan and check a cell: toolpath -> IK -> timing, then the checks, the analysis and the
    program checks.

    Args:
        cell_or_path: a :class:`~robotpolish.cell.spec.Cell` or the path of a cell file.
        pattern: override ``pattern.type`` (trochoid, spade, triangular).
        loop_time: override ``process.loop_time`` [s].
        executor: where independent work runs (:mod:`robotpolish.runtime.executors`); default
            :func:`default_executor`, as the command line (``SerialExecutor()``: all in this process).
        progress: optional ``progress(stage, done, total)`` callback for the long stages.
        cell_model: a prebuilt cell model of the same cell to reuse.
        work_limits: the most passes, poses, samples and grid nodes the cell may ask for
            (:mod:`robotpolish.planning.budget`): checked before the toolpath is sampled.

    Raises:
        CellError: bad input (exit status 2 in the command line). A plan that fails a check is
            returned, with ``ok`` False.
    """
    executor = executor if executor is not None else default_executor()
    motion, prepared = plan_motion_checked(cell_or_path, pattern=pattern, loop_time=loop_time, executor=executor,
                                           progress=progress, cell_model=cell_model, work_limits=work_limits)
    known = {k: prepared.pop(k) for k in ("ideal",) if k in prepared}
    values = run_graph(plan_tasks(motion), executor, done=known)
    return _make_plan(motion, {k: v[0] for k, v in values.items()}, task_seconds(values), executor, prepared)


def plan_and_write(cell_or_path, out, *, pattern=None, loop_time=None, executor=None, progress=None,
                   work_limits: WorkLimits = WorkLimits(), force: bool = False, command: str = "",
                   output_progress=None) -> Plan:
    """:func:`plan` and :meth:`Plan.export` in one task graph: the figures are drawn while the
    checks run. Returns the plan; the files are in ``out``."""
    started = time.perf_counter()
    executor = executor if executor is not None else default_executor()
    motion, prepared = plan_motion_checked(cell_or_path, pattern=pattern, loop_time=loop_time, executor=executor,
                                           progress=progress, work_limits=work_limits)
    formats = program_formats(motion.cell, motion.cell_model, None)
    made: list[Plan] = []

    def make(values: dict, seconds: dict) -> Plan:
        made.append(_make_plan(motion, values, seconds, executor, {}))
        return made[-1]

    write_outputs(motion, out, make_plan=make, known=dict(prepared), plan_tasks=plan_tasks(motion), executor=executor,
                  formats=formats, force=force, command=command, progress=output_progress, started=started)
    return made[-1]
