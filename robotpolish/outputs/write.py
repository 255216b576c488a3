"""Writing a plan: everything ``robotpolish plan -o OUT`` writes, into a temporary folder beside
``OUT`` that replaces it whole when complete (:func:`~robotpolish.outputs.folder.output_dir`).

The work is a declarative graph of tasks (:func:`~robotpolish.runtime.graph.run_graph`): each
computes a value from the plan (figures, page texts, CSV texts, ...) wherever the executor runs it,
and this process alone writes the files, as each value arrives. The same graph can also compute the
plan's own results (checks, analysis, program checks: ``plan_tasks``), so that the command line
draws the figures while the checks run.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from robotpolish.outputs.exporters import EXPORTERS, ProgramInfo, export_toolpath
from robotpolish.outputs.exporters.joint_csv import csv_text
from robotpolish.outputs.figures import Figure, analysis_figures, joint_figures
from robotpolish.outputs.folder import output_dir, toolpath_csv_text
from robotpolish.outputs.plan_report import PlanResult, clearance_trace, collided_bodies, jsonable, markers
from robotpolish.outputs.programs import program_texts, write_programs
from robotpolish.outputs.report import write_report
from robotpolish.outputs.view import geometry_commands, removal_map, view_html
from robotpolish.outputs.view_clearance import with_clearance
from robotpolish.planning.motion import Motion
from robotpolish.runtime.graph import Task, run_graph

#: the plan's results and the stage_seconds key of each
PLAN_RESULTS = {"verification": "checks", "analysis": "analysis", "programs": "program_checks"}
#: output tasks (and the values made beside the IK) and the stage_seconds key of each
OUTPUT_STAGES = {"figures": "figures", "view": "view", "ideal": "ideal_contact_map", "scene": "scene",
                 "csv": "csv_texts", "contact": "analysis", "realized": "analysis", "reference": "even_wear_map",
                 "texts": "program_texts"}


def stage_key(task: str) -> str:
    """The stage_seconds key of a task's wall time (its name where it has no other)."""
    return PLAN_RESULTS.get(task) or OUTPUT_STAGES.get(task, task)


def timed(fn: Callable, *args) -> tuple[Any, float]:
    """``(fn(*args), wall time [s])``, measured where it runs."""
    t = time.perf_counter()
    value = fn(*args)
    return value, time.perf_counter() - t


def joint_limits(motion: Motion) -> dict:
    """The joint limits the figures draw: position [rad], velocity [rad/s], acceleration [rad/s^2]."""
    robot, jl = motion.cell_model.robot, motion.limits
    return {"lower": robot.lower, "upper": robot.upper, "velocity": jl.velocity, "acceleration": jl.acceleration}


def figures(motion: Motion, analysis) -> tuple[list[Figure], list[Figure]]:
    """The analysis figures and the joint and rate figures, in one process (matplotlib imported once)."""
    return analysis_figures(analysis, motion.toolpath), joint_figures(motion.trajectory, joint_limits(motion),
                                                     motion.cell.process.loop_time)


def csv_texts(motion: Motion) -> tuple[str, str]:
    """The texts of toolpath.csv and joints.csv (written whatever the checks say)."""
    return toolpath_csv_text(motion.toolpath), csv_text(motion.trajectory)


def view_page(motion: Motion, verification, geometry: list[dict] | None = None, analysis=None) -> str:
    """The standalone view.html of the plan, the first collision marked when ``verification`` has
    one, the clearance along the program under the time slider when it has the collision check's
    trace, the part coloured by the removal when ``analysis`` has a contact map."""
    return view_html(motion.cell_model, motion.trajectory, motion.toolpath, geometry=geometry,
                     markers=markers(motion, verification), title=f"robotpolish: {motion.cell.name}",
                     removal=removal_map(analysis), collided=collided_bodies(verification),
                     clearance=clearance_trace(verification))


def output_tasks(motion: Motion) -> dict[str, Task]:
    """The tasks of the files; the longest chain (analysis, then figures) keeps its core, the rest
    share the other one (``background``)."""
    return {
        "figures": Task(lambda a: timed(figures, motion, a[0]), ("realized",)),
        "csv": Task(lambda: timed(csv_texts, motion), background=True),
        "scene": Task(lambda: timed(geometry_commands, motion.cell_model), background=True),
        # drawn beside the checks with the realized analysis's removal map and without a collision
        # to mark; again when they find one
        "view": Task(lambda g, a: timed(view_page, motion, None, g[0], a[0]), ("scene", "realized"), background=True),
    }


@dataclass
class _Writer:
    """The one place that touches the output folder: writes each value as it arrives."""

    tmp: Path
    motion: Motion
    make_plan: Callable[[dict, dict], PlanResult]
    formats: tuple
    force: bool
    command: str
    progress: Callable | None
    total: int
    drawn: bool = False  # the robot programs' texts come from the ``texts`` task
    values: dict = field(default_factory=dict)
    written: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)
    plan: PlanResult | None = None
    view: str | None = None
    view_written: bool = False
    programs_written: bool = False
    n_done: int = 0

    def done(self, name: str, value) -> None:
        value, seconds = value
        self.n_done += 1
        if self.progress:
            self.progress(self.n_done, self.total)
        self.values[name] = value
        self.seconds[stage_key(name)] = seconds
        if name == "csv":
            tp_text, joints_text = value
            (self.tmp / "toolpath.csv").write_text(tp_text)
            (self.tmp / "joints.csv").write_text(joints_text)
        elif name == "view":
            self.view = value
        if self.plan is None and all(k in self.values for k in PLAN_RESULTS):
            self.plan = self.make_plan({k: self.values[k] for k in PLAN_RESULTS}, dict(self.seconds))
        self.programs()
        if (self.view is not None and not self.view_written and "verification" in self.values
                and "analysis" in self.values):
            verification, analysis = self.values["verification"], self.values["analysis"]
            collision = verification["collision"]
            if not collision.ok and collision.details.first:  # a collision to mark: drawn again here
                self.view, self.seconds["view"] = timed(view_page, self.motion, verification, self.values["scene"],
                                                        analysis)
            else:  # the clearance strip added to the page drawn beside the checks
                traj = self.motion.trajectory
                self.view = with_clearance(self.view, clearance_trace(verification), float(traj.t[0]),
                                           float(traj.duration))
            (self.tmp / "view.html").write_text(self.view, encoding="utf-8")
            self.view_written = True

    def programs(self) -> None:
        """The programs, once the plan is known (and, where it has no failures, their texts drawn
        beside the checks); here, while the children draw."""
        if self.plan is None or self.programs_written:
            return
        failures = self.plan.failures
        if self.drawn and not failures and "texts" not in self.values:
            return  # written when the texts arrive
        self.programs_written = True
        self.written += write_programs(self.motion, dict(self.plan.programs), self.tmp, failures=failures,
                                       formats=self.formats, force=self.force, command=self.command,
                                       drawn=self.values.get("texts"))

    def finish(self, t0: float, started: float | None = None) -> list[str]:
        """report.html with its figures, and report.json; returns the names of every file written."""
        assert self.plan is not None
        t = time.perf_counter()
        report = dict(self.plan.report)
        report["exported"] = bool(self.plan.ok or self.force)
        report["forced"] = bool(self.force and not self.plan.ok)
        analysis_figs, joint_figs = self.values["figures"]
        write_report(self.tmp, cell=self.motion.cell, report=report, trajectory=self.motion.trajectory,
                     metrics=report["metrics"], limits=joint_limits(self.motion), figures=analysis_figs,
                     standard=joint_figs)
        secs = {**self.plan.stage_seconds, **self.seconds, "html": time.perf_counter() - t,
                "outputs": time.perf_counter() - t0}
        if started is not None:
            secs["total"] = time.perf_counter() - started
        report["stage_seconds"] = jsonable(secs)
        report["outputs"] = sorted({"report.json", *(p.name for p in self.written),
                                    *(p.name for p in self.tmp.iterdir())})
        (self.tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        return report["outputs"]


def write_outputs(motion: Motion, out, *, make_plan: Callable[[dict, dict], PlanResult], known: dict,
                  plan_tasks: dict[str, Task] | None = None, executor, formats: tuple, force: bool = False,
                  command: str = "", progress=None, started: float | None = None) -> tuple[PlanResult, list[Path]]:
    """Run the output tasks (and ``plan_tasks``, the plan's own results, when they are not ``known``)
    on ``executor`` and write every file into ``out``.

    Args:
        make_plan: builds the plan from its results (``verification``, ``analysis``, ``programs``).
        known: values already computed, each ``(value, seconds)`` (e.g. the plan's results, the
            ideal contact map and the scene made beside the IK).
        progress: optional ``progress(done, total)`` as the tasks end.
        started: when the plan started (``time.perf_counter()``), for ``stage_seconds.total``.

    Returns:
        the plan and the paths written, in ``out``.
    """
    out = Path(out)
    t0 = time.perf_counter()
    tasks = {**(plan_tasks or {}), **output_tasks(motion)}
    if "programs" not in known:  # the joint programs drawn beside the checks, written once they pass
        tasks["texts"] = Task(lambda: timed(program_texts, motion, formats, command), background=True)
    with output_dir(out) as tmp:
        w = _Writer(tmp, motion, make_plan, formats, force, command, progress,
                    total=len([n for n in tasks if n not in known]), drawn="texts" in tasks)
        for name, value in known.items():  # what is known is written as if it had just been made
            w.values[name] = value[0]
        if all(k in known for k in PLAN_RESULTS):
            w.plan = make_plan({k: known[k][0] for k in PLAN_RESULTS}, {})
            w.programs()
        run_graph(tasks, executor, done=known, on_done=w.done)
        names = w.finish(t0, started)
    assert w.plan is not None  # finish() needs it
    return w.plan, [out / n for n in names]


def write_plan(plan: PlanResult, out, *, executor, formats: tuple, force: bool = False, command: str = "",
               progress=None, prepared: dict | None = None) -> list[Path]:
    """Write everything ``robotpolish plan -o out`` writes for a finished plan (see the module
    docstring); ``prepared``: values made before, e.g. the scene's geometry beside the IK."""
    known = {k: (getattr(plan, k), 0.0) for k in PLAN_RESULTS}
    known["realized"] = known["analysis"]  # what the figures are drawn from
    known.update(prepared or {})
    _, paths = write_outputs(plan.motion, out, make_plan=lambda values, seconds: plan, known=known, executor=executor,
                             formats=formats, force=force, command=command, progress=progress)
    return paths


def write_report_page(plan: PlanResult, out) -> Path:
    """Write ``report.html`` and its figures into the folder ``out`` (created if missing)."""
    analysis_figs, joint_figs = figures(plan.motion, plan.analysis)
    return write_report(Path(out), cell=plan.motion.cell, report=plan.report, trajectory=plan.motion.trajectory,
                        metrics=plan.report["metrics"], limits=joint_limits(plan.motion), figures=analysis_figs,
                        standard=joint_figs)


def write_toolpath(toolpath, cell, out, command: str) -> list[tuple[str, Path]]:
    """``robotpolish toolpath``'s files: toolpath.csv and the toolpath programs (program.mpf for
    ``sinumerik``), nothing checked; returns ``(format, path)`` of each program written, in ``out``."""
    loops = sum(p.loops for p in toolpath.passes)
    info = ProgramInfo.for_cell(cell, "", loops * cell.process.loop_time, None, command)  # nothing checked
    out = Path(out)
    with output_dir(out) as tmp:
        (tmp / "toolpath.csv").write_text(toolpath_csv_text(toolpath))
        programs = [(fmt, p) for fmt in cell.export.formats if EXPORTERS[fmt].source == "toolpath"
                    for p in export_toolpath(fmt, toolpath, cell, info, tmp)]
    return [(fmt, out / p.name) for fmt, p in programs]
