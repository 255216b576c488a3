"""The robot programs of a plan: which formats the robot's controller takes, whether the longest
pass fits one program piece, the controller model's check of each program (:class:`ProgramCheck`),
the advice it gives, and the program files themselves."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from robotpolish.analysis import Advice
from robotpolish.cell.spec import Cell
from robotpolish.checks import Tolerances, verify
from robotpolish.errors import CellError, ExportError
from robotpolish.outputs.exporters import (
    EXPORTERS,
    ProgramInfo,
    coarse_step_advice,
    export_toolpath,
    fanuc,
    krl,
    loop_time_cap,
    rapid,
    urscript,
)
from robotpolish.outputs.exporters._common import (
    ProgramSetup,
    check_language,
    controller_joints,
    pass_times,
    write_all,
)
from robotpolish.outputs.exporters.cartesian import build_program, is_supported
from robotpolish.outputs.exporters.cartesian_check import check_program
from robotpolish.outputs.exporters.controller import ControllerPrediction
from robotpolish.outputs.exporters.frames import controller_frames
from robotpolish.outputs.exporters.urscript import setpoint_excess
from robotpolish.planning.motion import Motion

#: the spindle output each controller language takes: (kind, lowest number, highest number or None)
SPINDLE_OUTPUTS: dict[str, tuple[str, int | None, int | None]] = {
    "rapid": ("signal name", None, None), "krl": ("output number", 1, 4096),
    "fanuc": ("output number", 1, 4096), "urscript": ("standard output number", 0, 7)}


def check_formats(cell: Cell, robot) -> None:
    """Fail fast (exit 2) when a requested program format does not fit the robot's controller, or its
    spindle output is not one that controller's language names (RAPID: a signal name; KRL, Fanuc:
    an output number; URScript: a standard output 0..7)."""
    for i, fmt in enumerate(cell.export.formats):
        try:
            check_language(fmt, EXPORTERS[fmt].language, robot)
        except ExportError as exc:
            raise CellError(str(exc), cell.path, f"export.formats[{i}]") from None
        out = cell.export.spindle_output
        if out is None or fmt not in SPINDLE_OUTPUTS:
            continue
        kind, lo, hi = SPINDLE_OUTPUTS[fmt]
        if isinstance(out, str) != (lo is None) or (isinstance(out, int) and not (lo or 0) <= out <= (hi or out)):
            raise cell.error(f"{fmt} switches the spindle by a {kind}" + (f" ({lo}..{hi})" if lo is not None else "")
                             + f", got {out!r}", "export.spindle.output")


#: the formats that write Cartesian programs by default (``export.motion``)
CARTESIAN_FORMATS = ("rapid", "krl", "fanuc")


def cartesian(cell: Cell, fmt: str) -> bool:
    """Whether ``fmt`` is written as a Cartesian program for ``cell``: RAPID, KRL and Fanuc with
    ``export.motion: cartesian`` (the default), URScript with ``export.urscript_motion: cartesian``;
    a tool on the flange."""
    if fmt == "urscript":
        return cell.export.urscript_motion == "cartesian" and cell.program_motion == "cartesian"
    return fmt in CARTESIAN_FORMATS and cell.program_motion == "cartesian"


def joint_formats(cell: Cell) -> tuple[str, ...]:
    """The cell's program formats written as joint programs (their pieces hold a whole pass)."""
    return tuple(f for f in cell.export.formats if not cartesian(cell, f))


def check_pass_fits(cell: Cell, robot, loops: int) -> None:
    """Fail fast (exit 2) when the longest pass, ``loops`` loops at the cell's loop time, lasts
    longer than one piece of a requested program format holds at the export sample time (a pass
    is never split): naming the loop time, sample time and pass length that would fit."""
    lt, st = cell.process.loop_time, cell.export.sample_time
    cap = loop_time_cap(joint_formats(cell), robot, st, loops)
    if cap is None or lt <= cap[0] * (1 + 1e-9):
        return
    fmt = cap[1]
    holds = EXPORTERS[fmt].longest_pass
    assert holds is not None  # loop_time_cap names only formats with a longest pass
    lasts = loops * lt
    period = robot.controller.sample_time or st
    wider = next((k * period for k in range(1, 100_001) if holds(robot, k * period) >= lasts), None)
    raise CellError(
        f"{fmt}: the longest pass ({loops} loops) lasts {lasts:.1f} s at {lt:g} s per loop; one {fmt} program "
        f"piece holds {holds(robot, st):.1f} s at export.sample_time {st:g} s; a pass is never split. Use a loop time "
        f"of at most {cap[0]:.3f} s, passes of at most {int(holds(robot, st) / lt)} loops"
        + (f", or export.sample_time {wider:g} s or more"
           if wider is not None else ""), cell.path, "process.loop_time", cell.lines.get("process.loop_time"))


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
    prediction: ControllerPrediction | None
    resampled: bool
    failures: tuple[str, ...] = ()
    error: str | None = None
    program: object = field(default=None, compare=False, repr=False)  # a Cartesian program as checked

    @property
    def ok(self) -> bool:
        return self.error is None and self.prediction is not None and bool(self.prediction.ok) and not self.failures

    def line(self) -> str:
        """The summary's line for this program."""
        if self.error is not None or self.prediction is None:
            return f"{self.format}: cannot be written: {self.error}"
        held = ("its re-created motion fails" if self.program is not None else
                "its samples on the controller's clock fail")
        return self.prediction.line() + (f"; {held}: {', '.join(self.failures)}" if self.failures else "")

    def to_json(self) -> dict:
        return {"ok": self.ok, "prediction": None if self.prediction is None else self.prediction.as_dict(),
                "summary": self.line(), "resampled": self.resampled, "failures": list(self.failures),
                "error": self.error}


def program_checks(motion: Motion) -> dict[str, ProgramCheck]:
    """:class:`ProgramCheck` of every robot program format of the cell that has a controller model."""
    out = {}
    robot, traj = motion.cell_model.robot, motion.trajectory
    ex = motion.cell.export
    setup = program_setup(motion)
    for fmt in ex.formats:
        e = EXPORTERS[fmt]
        if cartesian(motion.cell, fmt):
            out[fmt] = cartesian_check(motion, fmt, setup)
            continue
        opts = {"feedforward": ex.ur_precompensation} if fmt == "urscript" else {}
        try:
            pred = e.predict(traj, robot, motion.cell_model.tcp_poses, ex.controller_tolerance, **opts) \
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
        if fmt == "urscript" and ex.ur_precompensation:
            lim = motion.cell.limits
            failures += tuple(setpoint_excess(traj, robot, velocity_scale=lim.velocity_scale,
                                              acceleration_scale=lim.acceleration_scale))
        out[fmt] = ProgramCheck(fmt, pred, not same, failures)
    return out


def cartesian_check(motion: Motion, fmt: str, setup: ProgramSetup) -> ProgramCheck:
    """:class:`ProgramCheck` of the Cartesian ``fmt`` program: built, its motion re-created from the
    written numbers and checked (:func:`~robotpolish.outputs.exporters.cartesian.check_program`)."""
    if not is_supported(motion.cell_model.robot):
        return ProgramCheck(fmt, None, False, error=(
            f"robot {motion.cell_model.robot.name}'s file states no controller.base and controller.flange (the "
            "controller's frames); export.motion: joints writes a joint program"))
    try:
        prog = build_program(fmt, motion.trajectory, motion.cell_model, setup)
        pred, failures = check_program(prog, motion.trajectory, motion.cell_model, motion.toolpath, motion.limits,
                                       setup.path_tolerance)
    except ExportError as exc:
        return ProgramCheck(fmt, None, False, error=str(exc))
    return ProgramCheck(fmt, pred, False, failures, program=prog)


def program_setup(motion: Motion) -> ProgramSetup:
    """What the plan's robot programs set: the tool (TCP from tool.mount, payload from tool.mass and
    tool.cog) and the frame in the controller's own flange and base frames (:mod:`.frames`), the
    spindle output and the passes' times. A part in hand (a fixed tool) keeps the flange as the tool
    and the world as the frame: its programs are joint programs."""
    cell, robot = motion.cell, motion.cell_model.robot
    base, flange, known = controller_frames(robot)
    notes = [] if known else [f"controller base and flange frames taken as the robot description's root and "
                              f"{robot.flange} (robot {robot.name}'s file states no controller.base and "
                              "controller.flange)"]
    ex = cell.export
    tcp, frame, note = motion.cell_model.holding.program_tool(cell, base, flange)
    notes += [note] if note else []
    cog = None
    if cell.tool.mass is not None:
        cog = np.linalg.inv(flange)[:3, :3] @ cell.tool.cog + np.linalg.inv(flange)[:3, 3]
    return ProgramSetup(tcp, cell.tool.mass, cog, frame, "world" if frame is None else "workpiece",
                        ex.spindle_output, ex.spin_up_s, pass_times(motion.trajectory), ex.ur_precompensation,
                        cell.program_motion, ex.path_tolerance, tuple(notes))


def program_info(motion: Motion, command: str, verified: bool | None) -> ProgramInfo:
    """The header facts of the plan's programs (cell, robot, cycle time, checked or not, command, setup)."""
    info = ProgramInfo.for_cell(motion.cell, motion.cell_model.robot.name, motion.program.metrics["cycle_time_s"],
                                verified, command)
    return replace(info, setup=program_setup(motion))


def program_texts(motion: Motion, formats, command: str = "") -> dict:
    """The files of the joint programs of ``formats`` (not the Cartesian ones, made from their
    checks, nor the toolpath ones) that a plan without failures writes, ``{format: {file name:
    text}}``: drawn while the checks run, written by :func:`write_programs` once they pass. A
    format whose texts raise is left out: :func:`write_programs` meets it again and says so."""
    info = program_info(motion, command, True)
    out = {}
    for fmt in formats:
        if EXPORTERS[fmt].source == "toolpath" or cartesian(motion.cell, fmt):
            continue
        try:
            out[fmt] = _program_files(fmt, None, motion, info)
        except ExportError:
            continue
    return out


def _program_files(fmt: str, pc: ProgramCheck | None, motion: Motion, info: ProgramInfo) -> dict[str, str]:
    """The files of one robot program: the Cartesian program its check made, else the joint samples."""
    if pc is not None and pc.program is not None:
        return cartesian_texts(fmt, pc.program, motion, info)
    return EXPORTERS[fmt].texts(motion.trajectory, motion.cell_model.robot, info)


def write_programs(motion: Motion, programs: dict[str, ProgramCheck], out, *, failures, formats=None,
                   force: bool = False, command: str = "", drawn: dict | None = None) -> list[Path]:
    """Write the programs of ``formats`` (default: the cell's ``export.formats``) into ``out``:
    those :func:`left_out` does not leave out (a plan with ``failures`` writes only when forced,
    marked UNVERIFIED). ``drawn``: :func:`program_texts` of the same plan, taken for the programs it
    holds when there are no failures. Returns the paths."""
    out = Path(out)
    formats = formats or motion.cell.export.formats
    skipped = left_out(programs, formats, failures=failures, force=force)
    written: list[Path] = []
    info = program_info(motion, command, not failures)
    cell, toolpath = motion.cell, motion.toolpath
    for fmt in formats:
        e = EXPORTERS[fmt]
        if fmt in skipped:
            continue  # the summary and report.json say why
        if e.source == "toolpath":
            loops = sum(p.loops for p in toolpath.passes)
            written += export_toolpath(fmt, toolpath, cell, replace(info, cycle_time=loops * cell.process.loop_time),
                                       out)
            continue
        given = (drawn or {}).get(fmt) if not failures else None
        files = given if given is not None else _program_files(fmt, programs.get(fmt), motion, info)
        written += write_all({out / name: text for name, text in files.items()})
    return written


def cartesian_texts(fmt: str, prog, motion: Motion, info: ProgramInfo) -> dict[str, str]:
    """The files of the Cartesian ``fmt`` program ``prog`` (its start: the planned joints, controller
    convention [deg])."""
    robot = motion.cell_model.robot
    check_language(fmt, EXPORTERS[fmt].language, robot)
    start = np.degrees(controller_joints(motion.trajectory, robot)[0])
    return {"rapid": rapid, "krl": krl, "fanuc": fanuc, "urscript": urscript}[fmt].cartesian_texts(
        prog, robot, info, start)


def program_advice(motion: Motion, programs: dict[str, ProgramCheck]) -> list[Advice]:
    """For a program whose controller would stray from the path because a long pass made it
    coarsen its step: the pass length that keeps the step (no single cell key: the passes' length)."""
    out = []
    for fmt, pc in programs.items():
        if pc.prediction is None:
            continue
        text = coarse_step_advice(fmt, pc.prediction, motion.cell_model.robot, motion.trajectory,
                                  motion.cell.process.loop_time)
        if text is not None:
            out.append(Advice(text, f"programs.{fmt}.max_path_deviation_m"))
    return out


def formats_loop_time_cap(motion: Motion) -> tuple[float, str] | None:
    """The longest loop time at which the longest pass still fits one piece of every program format."""
    m = motion
    return loop_time_cap(joint_formats(m.cell), m.cell_model.robot, m.cell.export.sample_time,
                         int(max((p.loops for p in m.toolpath.passes), default=0)))


class Written(list):
    """The paths an export wrote (a list), and ``left_out``: per program format not written, why."""

    left_out: dict[str, str]

    def __init__(self, paths, left_out: dict[str, str]):
        super().__init__(paths)
        self.left_out = dict(left_out)


def left_out(programs, formats, *, failures, force: bool) -> dict[str, str]:
    """Per program format of ``formats`` that an export leaves out, why: one that cannot be written
    (its program check's error), or every program of a plan with ``failures`` (the checks that
    failed), not forced."""
    out = {}
    for fmt in formats:
        pc = programs.get(fmt)
        if pc is not None and pc.error is not None:
            out[fmt] = f"cannot be written: {pc.error}"
        elif failures and not force:
            out[fmt] = (f"not written: a check failed ({', '.join(failures)}); force=True writes it, "
                        "marked UNVERIFIED")
    return out
