"""Command line: a thin layer over the pipeline stages.

Exit status: 0 all checks passed and every output written; 1 a check failed; 2 bad input or usage.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .cell import PATTERN_TYPES, load_cell
from .errors import RobotpolishError
from . import parallel


def get_argument_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robotpolish", description="Offline programming of robotic polishing cells.")
    p.add_argument("--version", action="version", version=f"robotpolish {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def cell_command(name, help):
        c = sub.add_parser(name, help=help, description=help)
        c.add_argument("cell", type=Path, help="cell file (YAML)")
        c.add_argument("--pattern", choices=PATTERN_TYPES, help="override pattern.type")
        c.add_argument("--loop-time", type=float, metavar="S", help="override process.loop_time [s]")
        return c

    t = cell_command("toolpath", "make the 5-axis polishing toolpath: toolpath.csv (and program.mpf for sinumerik)")
    t.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output folder")
    pl = cell_command("plan", "plan the cell: toolpath, IK, timing, checks; write the trajectory, report, view "
                              "and programs")
    pl.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="output folder")
    pl.add_argument("--force", action="store_true",
                    help="export programs even when a check fails (their headers say UNVERIFIED)")
    cell_command("check", "run the whole pipeline and the checks, export nothing")
    cm_ = sub.add_parser("compare", help="plan the cell with each pattern and compare wear, coverage and timing",
                         description="plan the cell with each of the three patterns (same carrier, loop time and "
                                     "robot) and compare cycle time, time proportionality, wear, coverage, removal")
    cm_.add_argument("cell", type=Path, help="cell file (YAML)")
    cm_.add_argument("--loop-time", type=float, metavar="S", help="override process.loop_time [s]")
    cm_.add_argument("-o", "--output", type=Path, metavar="OUT", help="also write compare.txt, compare.json, compare.png")
    v = cell_command("view", "plan the cell and show it in a live meshcat viewer (prints the URL)")
    v.add_argument("--seconds", type=float, metavar="S", help="stop the viewer after S seconds (default: Ctrl-C)")
    sub.add_parser("robots", help="list the robot library", description="list the robot library")
    return p


def _load(args):
    overrides = {}
    if args.pattern:
        overrides["pattern.type"] = args.pattern
    if args.loop_time is not None:
        overrides["process.loop_time"] = args.loop_time
    return load_cell(args.cell, overrides)


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def header_lines(cell, robot: str | None, verified: str, command: str, cycle_time: float | None = None) -> list[str]:
    """Header comment lines every program starts with."""
    lines = [f"robotpolish {__version__} - cell: {cell.name}",
             f"robot: {robot or 'none (5-axis machine)'}; pattern: {cell.pattern.type} "
             f"(R {cell.pattern.R * 1e3:g} mm, a {cell.pattern.a * 1e3:g} mm, pitch {cell.pattern.pitch * 1e3:g} mm)",
             f"loop time: {cell.process.loop_time:g} s"
             + (f"; cycle time: {cycle_time:.3f} s" if cycle_time is not None else ""),
             f"verification: {verified}",
             f"made by: {command}"]
    return lines


def cmd_toolpath(args, command: str) -> int:
    from .exporters.sinumerik import write_program
    from .outputs import output_dir, write_toolpath_csv
    from .toolpath import build_toolpath, pass_geometries

    cell = _load(args)
    t0 = time.perf_counter()
    geoms = pass_geometries(cell)
    toolpath = build_toolpath(cell)
    _say(f"toolpath: {len(toolpath.passes)} passes, {toolpath.n_poses} poses, "
         f"{sum(p.loops for p in toolpath.passes):.0f} loops ({time.perf_counter() - t0:.2f} s)")
    with output_dir(args.output) as tmp:
        write_toolpath_csv(tmp / "toolpath.csv", toolpath)
        if "sinumerik" in cell.export.formats:
            info = write_program(tmp / "program.mpf", geoms, cell,
                                 header_lines(cell, None, "toolpath only: no machine model checked", command,
                                              sum(p.loops for p in toolpath.passes) * cell.process.loop_time),
                                 cell.pattern.samples_per_loop)
            _say(f"sinumerik: program.mpf, {info['blocks']} POLY blocks")
    _say(f"wrote {args.output}")
    return 0


def _progress():
    """A ``progress(stage, done, total)`` callback drawing bars on a terminal (quiet otherwise)."""
    try:
        from .progress import stage_progress
    except ImportError:
        return None
    return stage_progress()


def _plan_stages(args):
    """Load the cell, build its model and plan it: (cell, result, t0, progress bar or None)."""
    from .model import build_cell_model
    from .plan import check_formats, plan_cell

    cell = _load(args)
    t0 = time.perf_counter()
    cm = build_cell_model(cell)
    check_formats(cell, cm.robot)
    t_model = time.perf_counter() - t0
    bar = _progress()
    result = plan_cell(cell, cell_model=cm, progress=bar)
    result.stage_seconds["model"] = t_model
    return cell, result, t0, bar


def _verify(result):
    from .checks import verify

    t = time.perf_counter()
    # the analysis runs in a second process meanwhile: no worker processes for the checks
    verification = verify(result.cell_model, result.trajectory, result.toolpath, limits=result.limits,
                          program=result.program, workers=False)
    result.stage_seconds["checks"] = time.perf_counter() - t
    return verification


def _step(bar, stage, done, total, close=False):
    if bar:
        bar(stage, done, total)
        if close:
            bar.close()


def _plan(args):
    """Load, plan, verify and analyse a cell (the analysis in a second process meanwhile):
    (cell, result, verification, report, analysis)."""
    from .plan import analyse_result, build_report

    cell, result, t0, bar = _plan_stages(args)
    t = time.perf_counter()
    _step(bar, "checks and analysis", 0, 2)
    job = parallel.start_call(analyse_result, result)
    verification = _verify(result)
    _step(bar, "checks and analysis", 1, 2)
    analysis = parallel.result(job)
    _step(bar, "checks and analysis", 2, 2, close=True)
    result.stage_seconds["analysis"] = time.perf_counter() - t  # wall time, overlapping the checks
    report = build_report(result, verification, analysis)
    report["stage_seconds"]["total"] = time.perf_counter() - t0
    return cell, result, verification, report, analysis


def _summary(cell, result, report, verification=None) -> list[str]:
    m, c = report["metrics"], report["checks"]
    tp = result.toolpath
    corner = result.corner
    lines = [
        f"cell      {cell.name} ({cell.path.name if cell.path else ''}): {result.cell_model.robot.name}, "
        f"{cell.pattern.type} R {cell.pattern.R * 1e3:g} mm, a {cell.pattern.a * 1e3:g} mm, "
        f"pitch {cell.pattern.pitch * 1e3:g} mm",
        f"toolpath  {len(tp.passes)} passes, {sum(p.loops for p in tp.passes):.0f} loops, {tp.n_poses} poses; "
        f"corner rounding {corner['radius_m'] * 1e3:.2f} mm ({corner['mode']})"
        + (f"; sharp corners would need a loop time of {corner['sharp']['min_feasible_loop_time_s']:.3f} s"
           if corner.get("sharp") else ""),
        f"IK        max error {m['max_position_error_m'] * 1e3:.4f} mm, {np.degrees(m['max_axis_error_rad']):.4f} deg; "
        f"{report['ik']['us_per_waypoint_total']:.0f} us/pose",
        f"timing    cycle {m['cycle_time_s']:.2f} s, polishing {m['polishing_time_s']:.2f} s at loop time "
        f"{cell.process.loop_time:g} s; off the rate {100 * m['time_share_off_rate']:.2f} % of polishing time "
        f"(max error {100 * m['time_proportionality_error']:.2f} %); min feasible loop time "
        f"{m['min_feasible_loop_time_s']:.3f} s",
        f"limits    max velocity {100 * m.get('max_joint_velocity_ratio', float('nan')):.0f} %, "
        f"acceleration {100 * m.get('max_joint_acceleration_ratio', float('nan')):.0f} % of the robot's",
        f"clearance min {1e3 * m.get('min_collision_distance_m', float('nan')):.1f} mm",
    ]
    if "wear_cv" in m:
        lines.append(f"analysis  wear CV {m['wear_cv']:.3f}, coverage CV {m['coverage_cv']:.3f}"
                     + (f", removal CV {m['removal_cv']:.3f}" if m.get("removal_cv") is not None else ""))
    lines.append("checks    " + ", ".join(f"{k} {'ok' if v['ok'] else 'FAILED'}" for k, v in c.items())
                 + ("" if c["limits"]["details"].get("rate", {}).get("ok", True) else "; rate FAILED"))
    for r in result.reach.get("unreachable", [])[:5]:
        lines.append(f"  reach: pass {r['pass']} waypoints {r['first']}-{r['last']}: {r['reason']} "
                     f"(error up to {r['max_position_error_m'] * 1e3:.2f} mm)")
    for e in result.reach.get("approach_retract", []):
        lines.append(f"  reach: the {e['which']} pose of pass {e['pass']} is not reachable "
                     f"({e['position_error_m'] * 1e3:.2f} mm)")
    if verification is not None:
        lines += [f"  {line}" for line in verification.summary().splitlines() if line]
    for w in report["timing"]["warnings"]:
        lines.append(f"  timing: {w}")
    for a in report.get("advice", []):
        lines.append(f"  advice: {a}")
    return lines


def _limits(result) -> dict:
    robot, jl = result.cell_model.robot, result.limits
    return {"lower": robot.lower, "upper": robot.upper, "velocity": jl.velocity, "acceleration": jl.acceleration}


def _analyse_and_draw(result, out):
    """The second process of ``plan``: the analysis and its figures, drawn into ``out``;
    returns (analysis, [(title, path)])."""
    from .analysis import analysis_figures
    from .plan import analyse_result

    analysis = analyse_result(result)
    return analysis, analysis_figures(analysis, out)


def _draw_and_view(result, out, receive):
    """The third process of ``plan``: the joint and rate figures, toolpath.csv and joints.csv
    (written whatever the checks say), then, once the checks have sent their markers,
    ``view.html``; returns the figures [(title, path)]."""
    from .exporters.joint_csv import csv_text
    from .outputs import write_toolpath_csv
    from .report import standard_figures
    from .view import write_view_html

    figures = standard_figures(out, result.trajectory, _limits(result), result.cell.process.loop_time)
    write_toolpath_csv(out / "toolpath.csv", result.toolpath)
    (out / "joints.csv").write_text(csv_text(result.trajectory))
    write_view_html(out / "view.html", result.cell_model, result.trajectory, result.toolpath, markers=receive(),
                    title=f"robotpolish: {result.cell.name}")
    return figures


def _write_programs(tmp, cell, result, ok: bool, command: str) -> list[str]:
    """The programs of the cell's formats (joints.csv is written beside them, see
    :func:`_draw_and_view`: the csv format adds trajectory.json); returns their names."""
    from .exporters import ProgramInfo, export_program
    from .exporters._common import write_all
    from .exporters.joint_csv import json_text
    from .exporters.sinumerik import write_program
    from .toolpath import pass_geometries

    t = time.perf_counter()
    written = []
    info = ProgramInfo(cell.name, result.cell_model.robot.name,
                       f"{cell.pattern.type} R={cell.pattern.R * 1e3:g} mm a={cell.pattern.a * 1e3:g} mm "
                       f"pitch={cell.pattern.pitch * 1e3:g} mm", cell.process.loop_time,
                       result.program.metrics["cycle_time_s"], ok, command)
    for fmt in cell.export.formats:
        if fmt == "sinumerik":
            write_program(tmp / "program.mpf", pass_geometries(cell, result.corner["halfwidth_loops"]), cell,
                          header_lines(cell, None, ("5-axis toolpath, robot checks passed" if ok else
                                                    "UNVERIFIED - forced export; the robot's checks failed "
                                                    "(they do not check a machine tool)"), command,
                                       sum(p.loops for p in result.toolpath.passes) * cell.process.loop_time),
                          cell.pattern.samples_per_loop)
            written.append("program.mpf")
        elif fmt == "csv":
            written += [p.name for p in write_all({tmp / "trajectory.json": json_text(result.trajectory, info)})]
        else:
            written += [p.name for p in export_program(fmt, result.trajectory, result.cell_model.robot, info, tmp)]
    result.stage_seconds["exports"] = time.perf_counter() - t
    return written


def cmd_plan(args, command: str) -> int:
    """Plan, check, analyse and write. After the timing three processes share the work: a second
    one analyses and draws the analysis figures; a third draws the joint and rate figures, writes
    toolpath.csv and joints.csv and then view.html (with the checks' markers); this one checks and
    writes the programs. report.html and report.json come last."""
    import json

    from .outputs import output_dir
    from .plan import build_report, markers, plan_ok
    from .report import write_report

    cell, result, t0, bar = _plan_stages(args)
    secs = result.stage_seconds
    stage = "checks, analysis and outputs"
    with output_dir(args.output) as tmp:
        t = time.perf_counter()
        _step(bar, stage, 0, 3)
        job = parallel.start_call(_analyse_and_draw, result, tmp)
        views = parallel.start_call(_draw_and_view, result, tmp, inbox=True)
        try:
            verification = _verify(result)
            views.send(markers(result, verification))
            _step(bar, stage, 1, 3)
            ok = plan_ok(result, verification)
            export = ok or args.force
            written = _write_programs(tmp, cell, result, ok, command) if export else []
            secs.setdefault("exports", 0.0)
            _step(bar, stage, 2, 3)
            analysis, figures = parallel.result(job)
            secs["analysis"] = time.perf_counter() - t  # wall time, beside the checks and exports
            standard = parallel.result(views)
            t_views = time.perf_counter() - t
            _step(bar, stage, 3, 3, close=True)
        except BaseException:
            job.cancel()
            views.cancel()
            raise
        t_html = time.perf_counter()
        report = build_report(result, verification, analysis)
        report["exported"] = bool(export)
        report["forced"] = bool(args.force and not ok)
        write_report(tmp, cell=cell, report=report, trajectory=result.trajectory, metrics=report["metrics"],
                     limits=_limits(result), figures=figures, standard=standard)
        report["stage_seconds"]["html"] = t_views + time.perf_counter() - t_html  # wall, beside the rest
        report["stage_seconds"]["total"] = time.perf_counter() - t0
        report["outputs"] = sorted(set(["report.json"] + written + [p.name for p in tmp.iterdir()]))
        (tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    for line in _summary(cell, result, report, verification):
        print(line)
    if not ok:
        print(f"programs {'written UNVERIFIED (--force)' if args.force else 'not written: a check failed'}")
    print(f"wrote     {args.output}")
    return 0 if ok else 1


def cmd_check(args, command: str) -> int:
    from .model import home_check

    cell, result, verification, report, _ = _plan(args)
    problems = home_check(result.cell_model)  # the same model the plan used, not a second one
    for p in problems:
        print(f"home      {p}")
    for line in _summary(cell, result, report, verification):
        print(line)
    return 0 if report["ok"] and not problems else 1


def cmd_view(args, command: str) -> int:
    from .plan import markers
    from .view import open_viewer

    cell, result, verification, report, _ = _plan(args)
    for line in _summary(cell, result, report, verification):
        print(line)
    viewer = open_viewer(result.cell_model, result.trajectory, result.toolpath,
                         markers=markers(result, verification))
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
    return 0 if report["ok"] else 1


def cmd_compare(args, command: str) -> int:
    import json

    from .analysis import analysis_row, compare_figure, compare_table
    from .model import build_cell_model
    from .outputs import output_dir
    from .plan import analyse_result, plan_cell

    args.pattern = None
    base = _load(args)
    cm = build_cell_model(base)
    rows, analyses = [], []
    for kind in PATTERN_TYPES:
        cell = base.with_pattern(kind)
        result = plan_cell(cell, cell_model=cm, progress=_progress())
        an = analyse_result(result)
        m = result.program.metrics
        rows.append(analysis_row(an, name=kind, timing={
            "cycle_time_s": m["cycle_time_s"], "time_proportionality_error": m["time_proportionality_error"],
            "min_loop_time_s": m["min_feasible_loop_time_s"]}))
        rows[-1]["corner_radius_m"] = result.corner["radius_m"]
        rows[-1]["time_share_off_rate"] = m["time_share_off_rate"]
        analyses.append(an)
        _say(f"compare: {kind} planned and analysed")
    table = compare_table(rows)
    print(f"cell {base.name}: {base.robot.model}, loop time {base.process.loop_time:g} s, same carrier and robot")
    print(table)
    if args.output:
        with output_dir(args.output) as tmp:
            (tmp / "compare.txt").write_text(table + "\n")
            from .plan import _jsonable

            (tmp / "compare.json").write_text(json.dumps(_jsonable(rows), indent=2) + "\n")
            compare_figure(analyses, tmp / "compare.png")
        print(f"wrote     {args.output}")
    return 0


def cmd_robots(args, command: str) -> int:
    from .robots import list_robots, robot_summary

    rows = [robot_summary(r) for r in list_robots()]
    print(f"{'name':<9} {'axes':>4} {'reach':>9}  {'language':<9} robot")
    for r in rows:
        print(f"{r['name']:<9} {r['axes']:>4} {r['reach_m'] * 1e3:>6.0f} mm  {r['controller']:<9} {r['description']}")
    print("\nsources:")
    for r in rows:
        print(f"  {r['name']}: {' '.join(str(r['source']).split())}")
    return 0


COMMANDS = {"toolpath": cmd_toolpath, "plan": cmd_plan, "check": cmd_check, "view": cmd_view, "compare": cmd_compare,
            "robots": cmd_robots}


def _one_blas_thread():
    """BLAS (OpenBLAS under numpy and scipy) on one thread: the stages already run in processes
    side by side, one per core, and BLAS threads on top of them only compete for the cores (its
    matrices here are small; its idle threads spin)."""
    import contextlib

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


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
    try:
        with _one_blas_thread():
            return COMMANDS[args.command](args, command)
    except RobotpolishError as exc:
        print(f"robotpolish: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("robotpolish: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
