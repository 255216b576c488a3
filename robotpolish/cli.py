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
from robotpolish.errors import CellError, RobotpolishError, Terminated
from robotpolish.model.robot_file import robot_schema
from robotpolish.model.robots import list_robots, load_robot, robot_summary
from robotpolish.outputs.exporters import EXPORTERS, ProgramInfo, export_toolpath
from robotpolish.outputs.folder import STOP_REQUESTED, check_output, output_dir, toolpath_csv_text
from robotpolish.pipeline import compare, load_cell, plan
from robotpolish.planning.budget import WorkLimits, check_work
from robotpolish.planning.toolpath import build_toolpath
from robotpolish.runtime.executors import ForkingExecutor
from robotpolish.runtime.progress import stage_progress
from robotpolish.studies.place import parse_region, place
from robotpolish.studies.sweep import parse_set, sweep


def get_argument_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robotpolish", description="Offline programming of robotic polishing cells.")
    p.add_argument("--version", action="version", version=f"robotpolish {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def cell_command(name, help, pattern=True):
        c = sub.add_parser(name, help=help, description=help)
        c.add_argument("cell", type=Path, help="cell file (YAML)")
        if pattern:
            c.add_argument("--pattern", choices=PATTERN_TYPES, help="override pattern.type")
        c.add_argument("--loop-time", type=_positive(float), metavar="S", help="override process.loop_time [s]")
        limits = WorkLimits()
        c.add_argument("--max-poses", type=_positive(int), default=limits.max_poses, metavar="N",
                       help=f"refuse a cell of more tool poses (default {limits.max_poses:,})")
        c.add_argument("--max-samples", type=_positive(int), default=limits.max_samples, metavar="N",
                       help=f"refuse a program of more samples (default {limits.max_samples:,})")
        return c

    t = cell_command("toolpath", "make the 5-axis polishing toolpath: toolpath.csv (and program.mpf for sinumerik)")
    t.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output folder")
    pl = cell_command("plan", "plan the cell: toolpath, IK, timing, checks; write the trajectory, report, view "
                              "and programs")
    pl.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output folder")
    pl.add_argument("--force", action="store_true",
                    help="export programs even when a check fails (their headers say UNVERIFIED)")
    cell_command("check", "run the whole pipeline and the checks, export nothing")
    cm = cell_command("compare", "plan the cell with each of the three patterns (same carrier, loop time and robot), "
                                 "check each, and compare cycle time, time proportionality, wear, coverage, removal",
                      pattern=False)
    cm.add_argument("-o", "--output", type=Path, metavar="OUT",
                    help="also write compare.txt, compare.json, compare.png (and compare-tradeoff.png)")
    cm.add_argument("--loop-times", metavar="S1,S2,...", type=lambda t: [_positive(float)(x) for x in t.split(",")],
                    help="plan every pattern at each of these loop times [s]: cycle time against uniformity")
    v = cell_command("view", "plan the cell and show it in a live meshcat viewer (prints the URL)")
    v.add_argument("--seconds", type=_positive(float), metavar="S",
                   help="stop the viewer after S seconds (default: Ctrl-C)")
    pc = sub.add_parser("place", help="search where the part (or the robot) must stand for the whole plan to pass "
                                      "every check; write placed.yaml, placements.csv and placements.png",
                        description="search the part's (or robot base's) placement: reach screen, IK of a coarse "
                                    "toolpath, then full plans of the best few")
    pc.add_argument("cell", type=Path, help="cell file (YAML)")
    pc.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output folder")
    pc.add_argument("--move", choices=("part", "robot"), default="part",
                    help="move the workpiece (workpiece.pose, default; for a part in hand the fixed tool "
                         "stand, tool.pose) or the robot base (robot.base)")
    pc.add_argument("--region", action="append", metavar="KEY=LO:HI:STEP",
                    help="x, y, z (the cell's units) or yaw (deg) as LO:HI:STEP or V1,V2,...; repeatable "
                         "(default: the plane of the current pose within the robot's reach, yaw +0/+90)")
    pc.add_argument("--carry", metavar="NAMES", help="obstacles moved with the part, comma-separated, or 'none' "
                                                     "(default: those under the part)")
    pc.add_argument("--screen", type=_positive(int), default=32, metavar="N", help="candidates screened with IK "
                                                                                  "(default 32)")
    pc.add_argument("--top", type=_positive(int), default=3, metavar="N", help="full plans per round (default 3)")
    sw = sub.add_parser("sweep", help="plan and check the Cartesian product of cell key values; write sweep.csv, "
                                      "sweep.html and each variant's cell file",
                        description="plan and check every combination of --set values, one checked plan per variant")
    sw.add_argument("cell", type=Path, help="cell file (YAML)")
    sw.add_argument("--set", action="append", required=True, metavar="KEY=V1,V2,...", dest="sets",
                    help="a cell key and its values, e.g. pattern.type=trochoid,spade; repeatable")
    sw.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output folder")
    for c in (pc, sw):
        c.add_argument("--engine", choices=("auto", "ray", "serial"), default="auto",
                       help="auto: Ray when installed (pip install -e '.[sweep]'), else serial")
        c.add_argument("--address", metavar="ADDR", help="join this Ray cluster (default: start a local one)")
    sub.add_parser("robots", help="list the robot library", description="list the robot library")
    sc = sub.add_parser("schema", help="print the JSON Schema of the cell file (for editors)",
                        description="print the JSON Schema of the cell file: point an editor's YAML support at it")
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


def _plan(args, bar):
    """The cell of ``args`` planned, on forked processes (one per core)."""
    if getattr(args, "output", None) is not None:
        check_output(args.output)  # before the work, not after it
    limits = replace(WorkLimits(), max_poses=args.max_poses, max_samples=args.max_samples)
    return plan(_load(args), executor=ForkingExecutor(), progress=bar, work_limits=limits)


def _stage(bar, label):
    return lambda done, total: bar(label, done, total)


def cmd_toolpath(args, command: str) -> int:
    check_output(args.output)
    cell = _load(args)
    t0 = time.perf_counter()
    try:
        limits = replace(WorkLimits(), max_poses=args.max_poses, max_samples=args.max_samples)
        check_work(cell, load_robot(cell.robot.model, cell.path.parent if cell.path else None), limits)
        toolpath = build_toolpath(cell)
    except CellError as exc:
        raise cell.locate(exc) from None
    loops = sum(p.loops for p in toolpath.passes)
    _say(f"toolpath: {len(toolpath.passes)} passes, {toolpath.n_poses} poses, {loops:.0f} loops "
         f"({time.perf_counter() - t0:.2f} s)")
    info = ProgramInfo.for_cell(cell, "", loops * cell.process.loop_time, None, command)  # nothing checked
    with output_dir(args.output) as tmp:
        (tmp / "toolpath.csv").write_text(toolpath_csv_text(toolpath))
        for fmt in cell.export.formats:
            if EXPORTERS[fmt].source == "toolpath":
                for path in export_toolpath(fmt, toolpath, cell, info, tmp):
                    _say(f"{fmt}: {path.name}")
    _say(f"wrote {args.output}")
    return 0


def cmd_plan(args, command: str) -> int:
    bar = stage_progress()
    p = _plan(args, bar)
    p.export(args.output, force=args.force, command=command, progress=_stage(bar, "checks, analysis and outputs"))
    bar.close()
    for line in p.summary():
        print(line)
    if not p.ok:
        print(f"programs {'written UNVERIFIED (--force)' if args.force else 'not written: a check failed'}")
    print(f"wrote     {args.output}")
    return 0 if p.ok else 1


def cmd_check(args, command: str) -> int:
    bar = stage_progress()
    p = _plan(args, bar)
    p.compute("verification", "analysis", progress=_stage(bar, "checks and analysis"))
    bar.close()
    problems = p.home_problems()
    for line in problems:
        print(f"home      {line}")
    for line in p.summary():
        print(line)
    return 0 if p.ok and not problems else 1


def cmd_view(args, command: str) -> int:
    bar = stage_progress()
    p = _plan(args, bar)
    p.compute("verification", "analysis", progress=_stage(bar, "checks and analysis"))
    bar.close()
    for line in p.summary():
        print(line)
    viewer = p.view()
    try:
        if args.seconds is not None:
            time.sleep(args.seconds)
        else:
            print("viewer running; press Ctrl-C to stop", flush=True)
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0 if p.ok else 1


def cmd_compare(args, command: str) -> int:
    if args.output is not None:
        check_output(args.output)
    base = _load(args)
    bar = stage_progress()
    result = compare(base, executor=ForkingExecutor(), progress=bar, loop_times=args.loop_times,
                     on_plan=lambda kind, p: (bar.close(), _say(f"compare: {kind} planned, checked and analysed")))
    print(f"cell {base.name}: {base.robot.model}, loop time {base.process.loop_time:g} s, same carrier and robot")
    print(result.table())
    for row in result.rows:
        print(f"checks    {row['name']}: {row['checks']}")
    if args.output:
        result.write(args.output)
        print(f"wrote     {args.output}")
    return 0


def cmd_place(args, command: str) -> int:
    carry = None if args.carry is None else [n for n in args.carry.split(",") if n.strip() and n != "none"]
    r = place(args.cell, args.output, move=args.move, region=parse_region(args.region), carry=carry,
              screen=args.screen, top=args.top, engine=args.engine, address=args.address, say=_say)
    c = r.counts
    print(f"place     {c['candidates']} candidates, {c['within_reach']} within reach, {c['screened']} screened, "
          f"{c['planned']} planned, {c['passed']} pass every check ({r.engine}; "
          + ", ".join(f"{k} {v:.1f} s" for k, v in r.seconds.items()) + ")")
    for row in r.rows[:5]:
        print(f"  {row['rank']:>3} {row['candidate']} x={row['x']:g} y={row['y']:g} z={row['z']:g} yaw={row['yaw']:g}: "
              f"{row['stage']} {row['why'] or 'ok'}"
              + (f", loop time >= {row['score_loop_time_s']:.3f} s" if row.get("score_loop_time_s") else ""))
    if r.best is None:
        print("placed    none: no candidate passed every check (see placements.csv)")
    else:
        print(f"placed    {r.move} at x={r.best['x']:g} y={r.best['y']:g} z={r.best['z']:g} {r.units}, "
              f"yaw {r.best['yaw']:g} deg: {args.output / 'placed.yaml'}")
    print(f"wrote     {args.output}")
    return 0 if r.ok else 1


def cmd_sweep(args, command: str) -> int:
    r = sweep(args.cell, [parse_set(s) for s in args.sets], args.output, engine=args.engine, address=args.address,
              say=_say)
    print(r.table())
    errors = [row for row in r.rows if row.get("error")]
    for row in errors:
        print(f"error     {row['variant']}: {row['error']}")
    print(f"sweep     {len(r.rows)} variants, {r.ok} pass every check, {len(errors)} could not be planned "
          f"({r.engine}, {r.workers} workers, {r.seconds:.1f} s)")
    print(f"wrote     {args.output}")
    return 0 if r.ok and not errors else 1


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
