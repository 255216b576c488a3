"""Command line: argparse and printing over the library (:mod:`robotpolish.pipeline`).

Exit status: 0 all checks passed and every output written; 1 a check failed; 2 bad input or usage;
3 an internal error (a bug: one line, and the traceback in a log file); 130/143 interrupted or
terminated (nothing written).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import replace
from pathlib import Path

from robotpolish._version import __version__
from robotpolish.cell.schema import cell_schema
from robotpolish.cell.spec import PATTERN_TYPES
from robotpolish.errors import RobotpolishError, Terminated
from robotpolish.model.robot_file import robot_schema
from robotpolish.model.robots import list_robots, robot_summary
from robotpolish.outputs.folder import STOP_REQUESTED, check_output
from robotpolish.outputs.write import write_toolpath
from robotpolish.pipeline import load_cell, plan, plan_and_write
from robotpolish.planning.budget import WorkLimits
from robotpolish.runtime.executors import ForkingExecutor, make_executor
from robotpolish.runtime.progress import stage_progress
from robotpolish.stages import toolpath_checked
from robotpolish.studies.candidates import parse_region
from robotpolish.studies.compare import compare
from robotpolish.studies.place import place
from robotpolish.studies.sweep import parse_set, sweep


def get_argument_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robotpolish", description="Offline programming of robotic polishing cells.")
    p.add_argument("--version", action="version", version=f"robotpolish {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    limits = WorkLimits()

    def command(name, help, *, cell=True, overrides=True, pattern=True, out=True):
        c = sub.add_parser(name, help=help, description=help)
        if cell:
            c.add_argument("cell", type=Path, help="cell file (YAML)")
        if out:
            c.add_argument("-o", "--output", type=Path, required=out is True, metavar="OUT", help="output folder")
        if overrides and pattern:
            c.add_argument("--pattern", choices=PATTERN_TYPES, help="override pattern.type")
        if overrides:
            c.add_argument("--loop-time", type=_positive(float), metavar="S", help="override process.loop_time [s]")
            c.add_argument("--max-poses", type=_positive(int), default=limits.max_poses, metavar="N",
                           help=f"refuse a cell of more tool poses (default {limits.max_poses:,})")
            c.add_argument("--max-samples", type=_positive(int), default=limits.max_samples, metavar="N",
                           help=f"refuse a program of more samples (default {limits.max_samples:,})")
        return c

    command("toolpath", "make the 5-axis polishing toolpath: toolpath.csv (and program.mpf for sinumerik)")
    pl = command("plan", "plan the cell: toolpath, IK, timing, checks; write the trajectory, report, view and programs")
    pl.add_argument("--force", action="store_true",
                    help="export programs even when a check fails (their headers say UNVERIFIED)")
    command("check", "run the whole pipeline and the checks, export nothing", out=False)
    cm = command("compare", "plan, check and compare the cell with each of the three patterns (same carrier, loop "
                            "time and robot)", pattern=False, out="optional")
    cm.add_argument("--loop-times", metavar="S1,S2,...", type=lambda t: [_positive(float)(x) for x in t.split(",")],
                    help="plan every pattern at each of these loop times [s]: cycle time against uniformity")
    v = command("view", "plan the cell and show it in a live meshcat viewer (prints the URL)", out=False)
    v.add_argument("--seconds", type=_positive(float), metavar="S", help="stop the viewer after S seconds")
    pc = command("place", "search where the part (or the robot) must stand for the whole plan to pass every check",
                 overrides=False)
    pc.add_argument("--move", choices=("part", "robot"), default="part",
                    help="move the workpiece (workpiece.pose; for a part in hand the tool stand, tool.pose) or the "
                         "robot base (robot.base)")
    pc.add_argument("--region", action="append", metavar="KEY=LO:HI:STEP",
                    help="x, y, z (the cell's units) or yaw (deg) as LO:HI:STEP or V1,V2,...; repeatable")
    pc.add_argument("--carry", metavar="NAMES", help="obstacles moved with the part, comma-separated, or 'none'")
    pc.add_argument("--screen", type=_positive(int), default=32, metavar="N", help="candidates screened with IK")
    pc.add_argument("--top", type=_positive(int), default=3, metavar="N", help="full plans per round")
    sw = command("sweep", "plan and check every combination of --set values, one checked plan per variant",
                 overrides=False)
    sw.add_argument("--set", action="append", required=True, metavar="KEY=V1,V2,...", dest="sets",
                    help="a cell key and its values, e.g. pattern.type=trochoid,spade; repeatable")
    for c in (pc, sw):
        c.add_argument("--engine", choices=("auto", "ray", "fork", "serial"), default="auto",
                       help="auto: Ray when installed (pip install -e '.[sweep]'), else serial; fork: one per core")
        c.add_argument("--address", metavar="ADDR", help="join this Ray cluster (default: start a local one)")
    command("robots", "list the robot library", cell=False, overrides=False, out=False)
    sc = command("schema", "print the JSON Schema of the cell file: point an editor's YAML support at it",
                 cell=False, overrides=False, out=False)
    sc.add_argument("--robot", action="store_true", help="the robot definition file's instead")
    return p


def _positive(kind):
    """An argparse type: a finite number > 0 of ``kind``."""
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not 0 < v < float("inf"):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return v
    parse.__name__ = kind.__name__
    return parse


def _load(args):
    over = {"pattern.type": getattr(args, "pattern", None), "process.loop_time": args.loop_time}
    return load_cell(args.cell, {k: v for k, v in over.items() if v is not None})


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _limits(args) -> WorkLimits:
    return replace(WorkLimits(), max_poses=args.max_poses, max_samples=args.max_samples)


def _plan(args, bar):
    """The cell of ``args`` planned and checked, on forked processes (one per core)."""
    return plan(_load(args), executor=ForkingExecutor(), progress=bar, work_limits=_limits(args))


def _stage(bar, label):
    return lambda done, total: bar(label, done, total)


def cmd_toolpath(args, command: str) -> int:
    check_output(args.output)
    cell = _load(args)
    t0 = time.perf_counter()
    toolpath = toolpath_checked(cell, _limits(args))
    _say(f"toolpath: {len(toolpath.passes)} passes, {toolpath.n_poses} poses, "
         f"{sum(p.loops for p in toolpath.passes):.0f} loops ({time.perf_counter() - t0:.2f} s)")
    for fmt, path in write_toolpath(toolpath, cell, args.output, command):
        _say(f"{fmt}: {path.name}")
    _say(f"wrote {args.output}")
    return 0


def cmd_plan(args, command: str) -> int:
    check_output(args.output)  # before the work, not after it
    bar = stage_progress()
    p = plan_and_write(_load(args), args.output, executor=ForkingExecutor(), progress=bar, work_limits=_limits(args),
                       force=args.force, command=command,
                       output_progress=_stage(bar, "checks, analysis and outputs"))
    bar.close()
    print(p.summary())
    if not p.ok:
        print(f"programs {'written UNVERIFIED (--force)' if args.force else 'not written: a check failed'}")
    print(f"wrote     {args.output}")
    return 0 if p.ok else 1


def cmd_check(args, command: str) -> int:
    bar = stage_progress()
    p = _plan(args, bar)
    bar.close()
    problems = p.home_problems()
    for line in problems:
        print(f"home      {line}")
    print(p.summary())
    return 0 if p.ok and not problems else 1


def cmd_view(args, command: str) -> int:
    bar = stage_progress()
    p = _plan(args, bar)
    bar.close()
    print(p.summary())
    p.view().serve(args.seconds)
    return 0 if p.ok else 1


def cmd_compare(args, command: str) -> int:
    if args.output is not None:
        check_output(args.output)
    base = _load(args)
    bar = stage_progress()

    def planned(kind, p) -> None:
        bar.close()
        _say(f"compare: {kind} planned, checked and analysed")

    result = compare(base, executor=ForkingExecutor(), progress=bar, loop_times=args.loop_times, on_plan=planned)
    print(f"cell {base.name}: {base.robot.model}, loop time {base.process.loop_time:g} s, same carrier and robot")
    print(result.table())
    if args.output:
        result.write(args.output)
        print(f"wrote     {args.output}")
    return 0


def _workdir(args, out: Path) -> Path | None:
    """Where a study's cell files wait while planned: beside the output folder on a Ray cluster
    (which every node sees, as the output folder), else the system's temporary folder."""
    return out.parent if args.address else None


def cmd_place(args, command: str) -> int:
    region = parse_region(args.region)
    out = check_output(args.output)  # before the work, not after it
    carry = None if args.carry is None else [n for n in args.carry.split(",") if n.strip() and n != "none"]
    with make_executor(args.engine, args.address, _say) as executor:
        r = place(args.cell, move=args.move, region=region, carry=carry, screen=args.screen,
                  top=args.top, executor=executor, workdir=_workdir(args, out), say=_say)
    r.write(out)
    print(r.summary(out))
    print(f"wrote     {args.output}")
    return 0 if r.ok else 1


def cmd_sweep(args, command: str) -> int:
    sets = [parse_set(s) for s in args.sets]
    out = check_output(args.output)  # before the work, not after it
    with make_executor(args.engine, args.address, _say) as executor:
        r = sweep(args.cell, sets, executor=executor, workdir=_workdir(args, out), say=_say)
    r.write(out)
    print(r.summary(out))
    print(f"wrote     {args.output}")
    return 0 if r.ok and not r.failed_variants else 1


def cmd_robots(args, command: str) -> int:
    rows = [robot_summary(r) for r in list_robots()]
    print(f"{'name':<9} {'axes':>4} {'reach':>9}  {'language':<9} robot")
    for r in rows:
        print(f"{r['name']:<9} {r['axes']:>4} {r['reach_m'] * 1e3:>6.0f} mm  {r['controller']:<9} {r['description']}")
    print("\nsources:")
    for r in rows:
        print(f"  {r['name']}: {' '.join(str(r['source']).split())}")
    return 0


def cmd_schema(args, command: str) -> int:
    print(json.dumps(robot_schema() if args.robot else cell_schema(), indent=2))
    return 0


COMMANDS = {"toolpath": cmd_toolpath, "plan": cmd_plan, "check": cmd_check, "view": cmd_view, "compare": cmd_compare,
            "place": cmd_place, "sweep": cmd_sweep, "robots": cmd_robots,
            "schema": cmd_schema}


def main(argv=None) -> int:
    parser = get_argument_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors exit 2, --help exits 0
        return int(exc.code or 0)
    if not args.command:
        parser.print_help(sys.stderr)
        return 2
    command = "robotpolish " + " ".join(shlex.quote(a) for a in argv)
    STOP_REQUESTED.clear()
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        status = COMMANDS[args.command](args, command)
        if STOP_REQUESTED.is_set():  # the signal's exception was swallowed where it arrived
            raise Terminated()
        return status
    except RobotpolishError as exc:
        print(f"robotpolish: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("robotpolish: interrupted; nothing was written", file=sys.stderr)
        return 130
    except Terminated:
        print("robotpolish: terminated; nothing was written", file=sys.stderr)
        return 143
    except Exception as exc:  # a bug: one line, the traceback in a log file, exit 3
        return _internal_error(exc, command)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _terminated(signum, frame):
    STOP_REQUESTED.set()
    raise Terminated()


def _internal_error(exc: Exception, command: str) -> int:
    log = Path(tempfile.gettempdir()) / f"robotpolish-error-{os.getpid()}.log"
    try:
        log.write_text(f"{command}\nrobotpolish {__version__}, Python {sys.version.split()[0]}\n\n"
                       + "".join(traceback.format_exception(exc)))
        where = f"the traceback is in {log}"
    except OSError:
        where = "the traceback follows:\n" + "".join(traceback.format_exception(exc))
    print(f"robotpolish: internal error ({type(exc).__name__}: {exc}); this is a bug in robotpolish, "
          f"please report it; {where}", file=sys.stderr)
    return 3


if __name__ == "__main__":
    sys.exit(main())
