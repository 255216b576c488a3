"""Robot program exporters: one module per format, registered here.

>>> paths = export_program("rapid", trajectory, robot, info, Path("out"))

Each exporter turns a verified :class:`~robotpolish.trajectory.Trajectory` into its
controller's language, keeping the timing (every step takes exactly its sample time, so the
pattern parameter ``u`` stays proportional to time), the controller's joint convention
(``robot.controller``: sign and offset, wrapped into the controller's ranges) and its units.

| format | language needed | files | joints | timing |
|---|---|---|---|---|
| ``csv`` | any | ``joints.csv``, ``trajectory.json`` | model convention [rad] | ``t`` column |
| ``urscript`` | urscript | ``program.script`` | controller [rad] | ``servoj(..., t, ...)`` |
| ``krl`` | krl | ``program.src`` + ``.dat`` | controller [deg] | ``TIME_BLOCK`` |
| ``rapid`` | rapid | ``program.mod`` | controller [deg] | ``MoveAbsJ ... \\T:=dt`` |
| ``fanuc`` | fanuc | ``program.ls`` | controller [deg] | ``J P[i] <ms>msec CNT100`` |
| ``sinumerik`` | any (5-axis machine) | ``program.mpf`` | toolpath, part frame [mm] | feed per ``POLY`` block |

``sinumerik`` is a *toolpath* exporter: it writes the 5-axis toolpath (``source = "toolpath"``,
``write(toolpath, cell, info, out_dir)``), not the robot's trajectory.

Long programs are split into further files (``program_2.*`` ...) at each format's stated
limit (``MAX_SEGMENTS``, ``MAX_STEPS``, ``MAX_LINES`` in its module; each exporter takes the
limit as a keyword argument too). Everything is formatted before anything is written, and
files are written through temporary names, so an ExportError leaves no partial program.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..errors import ExportError
from ..robots import RobotDefinition
from ..trajectory import Trajectory
from . import fanuc, joint_csv, krl, rapid, sinumerik, urscript
from ._common import ProgramInfo, check_language
from .controller import TOLERANCE, ControllerPrediction

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["EXPORTERS", "ControllerPrediction", "Exporter", "ProgramInfo", "export_program", "export_toolpath",
           "predict_program"]


@dataclass(frozen=True)
class Exporter:
    """One program format.

    Attributes:
        name: format name as the cell file's ``export.formats`` spells it.
        language: controller language the robot must have (``robot.controller.language``),
            or None when any robot will do.
        write: ``write(trajectory, robot, info, out_dir, **options) -> list[Path]``; for a
            toolpath exporter ``write(toolpath, cell, info, out_dir) -> list[Path]``.
        description: one line for ``--help`` and error messages.
        source: ``trajectory`` (a robot program) or ``toolpath`` (the 5-axis toolpath).
        samples: ``samples(trajectory, robot)``: the program's samples on the controller's clock.
        predictor: the controller model (:mod:`.controller`), or None.
        longest_pass: ``longest_pass(robot, sample_time) -> seconds``: the longest polishing pass
            one program piece holds (a pass is never split), or None when any pass fits.
    """

    name: str
    language: str | None
    write: Callable[..., list[Path]]
    description: str
    source: str = "trajectory"
    samples: Callable[..., Trajectory] | None = None
    predictor: Callable[..., ControllerPrediction] | None = None
    longest_pass: Callable[[RobotDefinition, float], float] | None = None

    def export(self, trajectory: Trajectory, robot: RobotDefinition, info: ProgramInfo,
               out_dir: Path, **options) -> list[Path]:
        """Check the controller language, then write the program; returns the paths."""
        check_language(self.name, self.language, robot)
        return self.write(trajectory, robot, info, Path(out_dir), **options)

    def sent(self, trajectory: Trajectory, robot: RobotDefinition) -> Trajectory:
        """The samples the program holds, on the controller's clock (resampled where its period
        differs, the end rounded up to a whole step): verify these like the trajectory
        (``robotpolish.checks.verify(cell_model, plan_exporter.sent(...), toolpath, limits=...)``)."""
        return self.samples(trajectory, robot) if self.samples is not None else trajectory

    def predict(self, trajectory: Trajectory, robot: RobotDefinition, tcp_poses,
                tolerance: float = TOLERANCE) -> ControllerPrediction | None:
        """What the controller is predicted to do with this program (:mod:`.controller`): the TCP
        deviation from the planned path while polishing; None for a format without a controller
        model. ``tcp_poses``: :meth:`robotpolish.model.CellModel.tcp_poses`."""
        if self.predictor is None:
            return None
        return self.predictor(trajectory, robot, tcp_poses, tolerance)


EXPORTERS: dict[str, Exporter] = {
    e.name: e
    for e in (
        Exporter("csv", joint_csv.LANGUAGE, joint_csv.export,
                 "joint CSV and ROS JointTrajectory JSON, model convention, any robot"),
        Exporter("urscript", urscript.LANGUAGE, urscript.export,
                 "Universal Robots URScript, one servoj per sample", "trajectory",
                 urscript.samples, urscript.predict),
        Exporter("krl", krl.LANGUAGE, krl.export,
                 "KUKA KRL .src/.dat, PTP_SPLINE of SPTP points timed by TIME_BLOCK", "trajectory",
                 krl.samples, krl.predict),
        Exporter("rapid", rapid.LANGUAGE, rapid.export,
                 "ABB RAPID module, jointtarget arrays and MoveAbsJ \\T", "trajectory",
                 rapid.samples, rapid.predict, rapid.longest_pass),
        Exporter("fanuc", fanuc.LANGUAGE, fanuc.export,
                 "Fanuc TP .ls, timed joint moves J P[i] <ms>msec CNT100", "trajectory",
                 fanuc.samples, fanuc.predict, fanuc.longest_pass),
        Exporter("sinumerik", sinumerik.LANGUAGE, sinumerik.export,
                 "Sinumerik 840D part program, POLY blocks with TRAORI, for a 5-axis machine", "toolpath"),
    )
}


def export_program(fmt: str, trajectory: Trajectory, robot: RobotDefinition,
                   info: ProgramInfo, out_dir: Path, **options) -> list[Path]:
    """Write ``trajectory`` as a ``fmt`` program in ``out_dir``; returns the files written.

    Raises:
        ExportError: unknown format, a robot whose controller language does not match the
            format, or a trajectory the controller cannot take as it is (message says why).
    """
    exporter = EXPORTERS.get(fmt)
    if exporter is None or exporter.source != "trajectory":
        raise ExportError(f"unknown robot program format {fmt!r}; expected one of: "
                          f"{', '.join(n for n, e in EXPORTERS.items() if e.source == 'trajectory')}")
    return exporter.export(trajectory, robot, info, out_dir, **options)


def export_toolpath(fmt: str, toolpath, cell, info: ProgramInfo, out_dir: Path) -> list[Path]:
    """Write the toolpath as a ``fmt`` program (a toolpath exporter) in ``out_dir``."""
    exporter = EXPORTERS.get(fmt)
    if exporter is None or exporter.source != "toolpath":
        raise ExportError(f"unknown toolpath format {fmt!r}; expected one of: "
                          f"{', '.join(n for n, e in EXPORTERS.items() if e.source == 'toolpath')}")
    return exporter.write(toolpath, cell, info, Path(out_dir))


def loop_time_cap(formats, robot: RobotDefinition, sample_time: float, loops: int) -> tuple[float, str] | None:
    """The longest loop time [s] at which a pass of ``loops`` loops (the longest pass) fits one
    piece of each program format of ``formats`` at the export ``sample_time`` [s], and the format
    that sets it; None when no format limits a pass. A pass lasts ``loops * loop_time``."""
    caps = [(e.longest_pass(robot, sample_time) / loops, f) for f in formats
            if (e := EXPORTERS.get(f)) is not None and e.longest_pass is not None and loops > 0]
    return min(caps) if caps else None


def predict_program(fmt: str, trajectory: Trajectory, robot: RobotDefinition, tcp_poses,
                    tolerance: float = TOLERANCE) -> ControllerPrediction | None:
    """:meth:`Exporter.predict` of format ``fmt`` (None for csv and toolpath formats)."""
    e = EXPORTERS.get(fmt)
    return None if e is None or e.source != "trajectory" else e.predict(trajectory, robot, tcp_poses, tolerance)
