"""Where the part (or the robot) must stand: ``robotpolish place``.

:func:`place` searches the workpiece pose (``move="part"``) or the robot base pose
(``move="robot"``) over a region of positions ``x, y, z`` (the cell's length unit) and yaws about
the vertical (degrees) for placements where the whole plan passes every check, cheapest screens
first:

1. **reach** (geometry, no IK): every toolpath point, moved with the candidate, within the
   robot's reach: its distance from the shoulder's circle at most the flange's reach from the
   shoulder plus the tool mount's length, and its distance from the base axis at most the
   flange's radial reach plus the mount (both necessary conditions: a candidate that fails is
   out of reach);
2. **screen** (at most ``screen`` candidates, spread over the region): the cell planned with a
   coarse ``pattern.samples_per_loop`` (IK and timing of a decimated toolpath, no checks): the
   IK's reach, the coal clearance along the passes and link moves
   (:func:`robotpolish.planning.motion.screen_motion`), the smallest feasible loop time and the
   joint-position margin;
3. **plan** (the best ``top`` of the screen, in rounds until one passes, ``rounds`` at most):
   :func:`robotpolish.plan` with every check.

The score, best first: the smallest feasible loop time (``min_feasible_loop_time_s``, rounded to
10 ms), then the clearance (``min_collision_distance_m``, rounded to 0.1 mm), then the joint
limit margin (the smallest distance of a joint from its position limits over the program, in
degrees). Candidates that passed more stages rank first.

Moving the part carries the obstacles that hold it (``carry``: by default every obstacle whose
centre lies under the part: horizontally within the toolpath's extent from the part origin and
not above it), rigidly with the part.

Part in hand (``tool.pose`` + ``workpiece.mount``: the robot holds the part against a fixed
spindle): "moving the part" moves the fixed tool's stand instead, ``tool.pose`` (``move="part"``
or ``"tool"``; :attr:`Placement.move` is then ``tool``), carrying the obstacles under and around
the tool (by default every obstacle whose centre lies horizontally within the tool bodies' length
plus the spindle's radius from the TCP and not above the bodies' top); ``move="robot"`` moves
``robot.base`` as usual. The reach screen tests the one fixed TCP in the world against the
flange's reach plus the part's extent on the flange (the largest distance from the flange to the
part's surface points and to the toolpath's TCP points in the part frame, through
``workpiece.mount``), since the toolpath is in the part frame there.

Outputs: ``placed.yaml`` (the cell with the best placement, when one passes), ``placements.csv``
(every candidate, ranked, with its figures and why it failed), ``placements.png`` (heat maps of
the feasible loop time over the region, infeasible candidates marked by why), ``placement.json``
and ``candidates/c<NNN>.yaml`` (each candidate's cell file: any row replans alone).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin

from robotpolish.cell.spec import rpy_matrix
from robotpolish.errors import CellError, RobotpolishError
from robotpolish.model.holding import holding_type
from robotpolish.model.kinematics import Kinematics
from robotpolish.model.robots import flange_reach, kinematics_only, load_robot
from robotpolish.model.scene import build_cell_model
from robotpolish.outputs.figures import placement_figure
from robotpolish.outputs.folder import check_output, output_dir
from robotpolish.pipeline import check_pass_fits, load_cell
from robotpolish.planning.budget import check_work
from robotpolish.planning.ik import reach_report, solve_toolpath
from robotpolish.planning.motion import plan_motion, screen_motion
from robotpolish.planning.toolpath import build_toolpath
from robotpolish.runtime.executors import one_blas_thread
from robotpolish.studies.sweep import (
    _error_row,
    _text,
    cell_data,
    limit_margin_deg,
    make_engine,
    plan_row,
    variant_yaml,
    write_csv,
)

#: samples per loop of the screen's coarse toolpath (at most the cell's own)
SCREEN_SAMPLES_PER_LOOP = 32
#: a screen whose smallest feasible loop time exceeds the cell's by more than this share fails it
SCREEN_RATE_TOLERANCE = 0.05
#: toolpath points used by the reach screen at most
REACH_POINTS = 2000
#: default grid: this many steps across the robot's reach (each side of the centre)
DEFAULT_STEPS = 6
#: default region: positions closer to the base axis (part) or the part (robot) than this share of
#: the reach are left out (the part would stand on the robot)
INNER_SHARE = 0.25
#: candidates a region may hold at most
MAX_CANDIDATES = 20_000
REGION_KEYS = ("x", "y", "z", "yaw")
MOVES = ("part", "robot", "tool")


# --------------------------------------------------------------------------- the region


def parse_region(texts) -> dict[str, list[float]]:
    """``--region`` arguments (``x=400:1000:100``, ``yaw=0,90``, ``z=200``) as ``{key: [values]}``
    (the cell's length unit; yaw in degrees)."""
    out: dict[str, list[float]] = {}
    for text in texts or ():
        for part in str(text).split(";"):
            key, eq, value = part.strip().partition("=")
            key = key.strip()
            if not part.strip():
                continue
            if not eq or key not in REGION_KEYS:
                raise CellError(f"expected {'|'.join(REGION_KEYS)}=LO:HI:STEP or =V1,V2,..., got {part!r}", None,
                                "--region")
            try:
                if ":" in value:
                    lo, hi, step = (float(v) for v in value.split(":"))
                    if not (step > 0 and hi >= lo):
                        raise ValueError
                    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
                    values = [lo + i * step for i in range(n)]
                else:
                    values = [float(v) for v in value.split(",") if v.strip()]
            except ValueError:
                raise CellError(f"{key}: expected LO:HI:STEP (STEP > 0, HI >= LO) or V1,V2,..., got {value!r}",
                                None, "--region") from None
            if not values or not all(math.isfinite(v) for v in values):
                raise CellError(f"{key}: no finite values in {value!r}", None, "--region")
            out[key] = [round(v, 9) for v in values]
    return out


def _nice(step: float) -> float:
    """``step`` rounded down to 1, 2 or 5 times a power of ten."""
    e = 10 ** math.floor(math.log10(step))
    return max(m * e for m in (1, 2, 5) if m * e <= step)


@dataclass(frozen=True)
class _Robot:
    shoulder_rho: float  # [m] shoulder (joint 2) origin's distance from the base axis
    shoulder_h: float  # [m] its height above the base
    reach_shoulder: float  # [m] the flange's reach from it
    reach_radial: float  # [m] the flange's reach from the base axis
    mount: float  # [m] flange -> TCP (tool on the flange), or the held part's extent (part in hand)


def _robot(cell, points=None) -> _Robot:
    """The robot's reach figures; ``mount``: flange -> TCP for a tool on the flange, the part's
    extent (of the toolpath ``points``, part frame [m]) for a part in hand (the holding's
    ``mount_extent``)."""
    robot = load_robot(cell.robot.model, cell.path.parent if cell.path else None)
    model = pin.buildModelFromXML(kinematics_only(robot.urdf.read_text()))
    s = Kinematics(model).joint_placements(pin.neutral(model))[model.getJointId(robot.joints[1])].translation
    radial, shoulder = flange_reach(robot)
    mount = holding_type(cell).mount_extent(cell, points)
    return _Robot(float(np.hypot(s[0], s[1])), float(s[2]), shoulder, radial, mount)


def _transform(xyz, rpy_deg) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(np.radians(rpy_deg))
    T[:3, 3] = xyz
    return T


# --------------------------------------------------------------------------- tasks (run in workers)


def screen_row(path: str, overrides: dict) -> dict:
    """The screen of one candidate's cell file, here: IK and timing of the coarse toolpath
    (``overrides`` make it coarse), the coal screen; plain data."""
    t = time.perf_counter()
    try:
        with one_blas_thread():
            cell = load_cell(path, overrides)
            cm = build_cell_model(cell)
            check_work(cell, cm.robot)
            tp = build_toolpath(cell)  # sharp corners: one IK solve tells whether it reaches
            reach = reach_report(solve_toolpath(cm, tp, loop_time=cell.process.loop_time))
            if not reach["ok"]:
                worst = max((u["max_position_error_m"] for u in reach.get("unreachable", [])), default=0.0)
                return {"ik_ok": False, "screen_problem": f"IK: {len(reach.get('unreachable', []))} ranges of "
                                                          f"waypoints unreachable (up to {1e3 * worst:.0f} mm)",
                        "seconds": time.perf_counter() - t}
            motion = plan_motion(cell, cell_model=cm)
            s = screen_motion(motion)
            margin = limit_margin_deg(motion.trajectory.q, motion.cell_model.robot)
    except Exception as exc:  # noqa: BLE001 - a candidate that says why
        return {**_error_row(exc), "seconds": time.perf_counter() - t}
    return {"ik_ok": bool(motion.reach["ok"]),
            "screen_min_loop_time_s": motion.program.metrics["min_feasible_loop_time_s"],
            "screen_clearance_mm": s["min_clearance_mm"], "screen_pair": s["pair"], "screen_problem": s["problem"],
            "screen_limit_margin_deg": margin, "seconds": time.perf_counter() - t}


# --------------------------------------------------------------------------- the search


@dataclass
class Placement:
    """:func:`place`'s result.

    Attributes:
        rows: every candidate (dicts: ``candidate``, ``cell``, ``x``, ``y``, ``z``, ``yaw``,
            ``stage`` reached, ``why`` it failed (empty: feasible), the figures), ranked.
        best: the row kept (None when no candidate passed every check).
        move: ``part``, ``tool`` (the fixed tool of a part in hand, ``tool.pose``) or ``robot``;
            carried: the obstacles moved with the part (or the tool).
        counts: candidates per stage; seconds: per stage; engine: its name.
        out: the output folder.
    """

    rows: list
    best: dict | None
    move: str
    carried: list
    counts: dict
    seconds: dict
    engine: str
    out: Path
    units: str = "mm"
    notes: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.best is not None


COLUMNS = ["rank", "candidate", "cell", "x", "y", "z", "yaw", "stage", "why", "score_loop_time_s",
           "reach_margin", "ik_ok", "screen_min_loop_time_s", "screen_clearance_mm", "screen_limit_margin_deg",
           "screen_problem", "ok", "failures", "min_feasible_loop_time_s", "min_collision_distance_m",
           "limit_margin_deg", "cycle_time_s", "coverage_cv", "wear_cv", "seconds", "error"]
_STAGE_ORDER = {"plan": 0, "screen": 1, "reach": 2}


def _score(r: dict):
    """Sort key, best first: deepest stage passed, then loop time, clearance, limit margin."""
    feasible = not r["why"]
    if r["stage"] == "plan":
        loop, clear, margin = (r.get("min_feasible_loop_time_s"), 1e3 * (r.get("min_collision_distance_m") or 0.0),
                               r.get("limit_margin_deg"))
    elif r["stage"] == "screen":
        loop, clear, margin = (r.get("screen_min_loop_time_s"), r.get("screen_clearance_mm"),
                               r.get("screen_limit_margin_deg"))
    else:
        loop, clear, margin = None, None, r.get("reach_margin")
    f = lambda v, nd: round(float(v), nd) if v is not None and np.isfinite(v) else np.inf
    return (not feasible, _STAGE_ORDER[r["stage"]], f(loop, 2), -f(clear or 0.0, 1) if clear is not None else 0.0,
            -f(margin, 3) if margin is not None else 0.0)


def _spread(idx: list[int], coords: np.ndarray, n: int) -> list[int]:
    """``n`` of ``idx`` spread over ``coords`` (farthest-point sampling from the first)."""
    if len(idx) <= n:
        return list(idx)
    P = coords[idx]
    chosen = [0]
    d = np.linalg.norm(P - P[0], axis=1)
    while len(chosen) < n:
        k = int(np.argmax(d))
        chosen.append(k)
        d = np.minimum(d, np.linalg.norm(P - P[k], axis=1))
    return [idx[k] for k in chosen]


def place(cell_path, out, *, move: str = "part", region: dict | None = None, carry: list[str] | None = None,
          screen: int = 32, top: int = 3, rounds: int = 3, engine: str = "auto", address: str | None = None,
          say: Callable[[str], None] | None = None) -> Placement:
    """Search the part's (or the robot base's) placement for ``cell_path`` and write ``out``
    (module docstring).

    Args:
        move: ``part`` (``workpiece.pose``; for a part in hand the fixed tool's ``tool.pose``, its
            stand's obstacles carried with it; ``tool`` says the same for such a cell) or ``robot``
            (``robot.base``).
        region: ``{"x"|"y"|"z"|"yaw": [values]}`` (:func:`parse_region`); missing keys default:
            positions on the plane of the current pose within the robot's reach on a grid of
            ``reach / 6``, yaw the current one and +90° for the part, the current one for the robot.
        carry: names of the obstacles moved with the part, or with the fixed tool for a part in
            hand (default: those under it, or under and around the tool; ``[]``: none).
        screen: candidates screened (IK of the coarse toolpath) at most.
        top: candidates fully planned per round; rounds: rounds at most.
        engine, address: where the screens and plans run (:func:`robotpolish.studies.sweep.make_engine`).
    """
    say = say or (lambda msg: None)
    if move not in MOVES:
        raise RobotpolishError(f"unknown move {move!r}; expected part, robot or tool (a part in hand)")
    out = check_output(out)
    cell_path = Path(cell_path).resolve()
    cell = load_cell(cell_path)
    kind = holding_type(cell)
    moved = kind.moved(move)  # what moves, for the result and its texts (raises for a tool that cannot)
    if move == "tool":
        move = "part"
    holder = kind.stand
    pose_key = kind.stand_pose_key  # what "the part" moves
    base = cell_data(cell_path)
    scale = cell.length_scale  # m per unit of the file
    units = cell.units
    secs: dict[str, float] = {}
    t = time.perf_counter()

    # the toolpath's points, in the part frame (and the world frame as given)
    tp = build_toolpath(cell)
    # a pass longer than one program piece holds fails wherever the part stands: said once, before the search
    check_pass_fits(cell, load_robot(cell.robot.model, cell.path.parent if cell.path else None),
                    int(max((p.loops for p in tp.passes), default=0)))
    P = np.vstack([p.positions for p in tp.passes])
    if len(P) > REACH_POINTS:
        P = P[np.unique(np.linspace(0, len(P) - 1, REACH_POINTS).astype(int))]
    rb = _robot(cell, P)
    T_base = cell.robot.base.matrix
    # the points the reach screen tests (4 x n), in the moved pose's frame and in the world
    T_part, P_part, P_world = kind.screen_points(cell, P)

    wp = _get_pose(base, pose_key)
    rob = base.get("robot", {}).get("base") or {}
    part_xyz = [float(v) for v in (wp.get("xyz") or [0, 0, 0])]
    part_rpy = [float(v) for v in (wp.get("rpy") or [0, 0, 0])]
    base_xyz = [float(v) for v in (rob.get("xyz") or [0, 0, 0])]
    base_rpy = [float(v) for v in (rob.get("rpy") or [0, 0, 0])]
    reach_units = (rb.reach_radial + rb.mount) / scale
    step = _nice(reach_units / DEFAULT_STEPS)
    region = dict(region or {})
    default_xy = "x" not in region and "y" not in region
    cx, cy = (base_xyz[:2] if move == "part" else part_xyz[:2])
    for key, c in (("x", cx), ("y", cy)):
        if key not in region:
            k0 = int(math.floor(reach_units / step))
            region[key] = [round(math.floor(c / step) * step + i * step, 6) for i in range(-k0, k0 + 1)]
    own = part_xyz if move == "part" else base_xyz
    own_rpy = part_rpy if move == "part" else base_rpy
    region.setdefault("z", [own[2]])
    region.setdefault("yaw", [own_rpy[2], own_rpy[2] + 90.0] if move == "part" else [own_rpy[2]])
    n_all = math.prod(len(region[k]) for k in REGION_KEYS)
    if n_all > MAX_CANDIDATES:
        raise CellError(f"the region holds {n_all:,} candidates; at most {MAX_CANDIDATES:,}", None, "--region")

    # the obstacles carried with the part
    obstacles = base.get("obstacles") or []
    carried: list[int] = []
    if move == "part":
        extent, above = kind.carried_extent(cell, P_part, scale)
        names = {str(o.get("name", "")): i for i, o in enumerate(obstacles) if isinstance(o, dict)}
        if carry is None:
            for i, o in enumerate(obstacles):
                oxyz = ((o.get("pose") or {}).get("xyz") or [0, 0, 0]) if isinstance(o, dict) else [0, 0, 0]
                if math.hypot(oxyz[0] - part_xyz[0], oxyz[1] - part_xyz[1]) <= extent and \
                        oxyz[2] <= part_xyz[2] + above:
                    carried.append(i)
        else:
            unknown = [n for n in carry if n not in names]
            if unknown:
                raise CellError(f"no obstacle named {unknown[0]!r}; the cell has: {', '.join(names) or 'none'}",
                                cell_path, "obstacles")
            carried = [names[n] for n in carry]
    carried_names = [str(obstacles[i].get("name", i)) for i in carried]

    def overrides(x, y, z, yaw) -> dict:
        if move == "robot":
            return {"robot.base": {"xyz": [x, y, z], "rpy": [base_rpy[0], base_rpy[1], yaw]}}
        o = {pose_key: {"xyz": [x, y, z], "rpy": [part_rpy[0], part_rpy[1], yaw]}}
        d = math.radians(yaw - part_rpy[2])
        c, s = math.cos(d), math.sin(d)
        for i in carried:
            pose = obstacles[i].get("pose") or {}
            oxyz = [float(v) for v in (pose.get("xyz") or [0, 0, 0])]
            orpy = [float(v) for v in (pose.get("rpy") or [0, 0, 0])]
            rx, ry = oxyz[0] - part_xyz[0], oxyz[1] - part_xyz[1]
            o[f"obstacles.{i}.pose"] = {"xyz": [round(x + c * rx - s * ry, 6), round(y + s * rx + c * ry, 6),
                                                round(oxyz[2] - part_xyz[2] + z, 6)],
                                        "rpy": [orpy[0], orpy[1], round(orpy[2] + yaw - part_rpy[2], 6)]}
        return o

    # 1. reach, by geometry
    rows = []
    for x in region["x"]:
        for y in region["y"]:
            if default_xy:
                dist = math.hypot(x - cx, y - cy)
                if dist < INNER_SHARE * reach_units or dist > reach_units:
                    continue
            for z in region["z"]:
                for yaw in region["yaw"]:
                    if move == "part":
                        T = _transform(np.array([x, y, z]) * scale, [part_rpy[0], part_rpy[1], yaw])
                        Pb = np.linalg.inv(T_base) @ T @ P_part
                    else:
                        T = _transform(np.array([x, y, z]) * scale, [base_rpy[0], base_rpy[1], yaw])
                        Pb = np.linalg.inv(T) @ P_world
                    r = np.hypot(Pb[0], Pb[1])
                    d = np.hypot(r - rb.shoulder_rho, Pb[2] - rb.shoulder_h)
                    margin = min(rb.reach_shoulder + rb.mount - float(d.max()),
                                 rb.reach_radial + rb.mount - float(r.max()))
                    rows.append({"x": x, "y": y, "z": z, "yaw": yaw, "stage": "reach",
                                 "why": "" if margin >= 0 else "reach", "reach_margin": margin / scale})
    if not rows:
        raise CellError("the region holds no candidate", None, "--region")
    secs["reach"] = time.perf_counter() - t
    lt = cell.process.loop_time
    spl = min(cell.pattern.samples_per_loop, SCREEN_SAMPLES_PER_LOOP)
    coarse = {"pattern.samples_per_loop": spl}

    with output_dir(out) as tmp:
        folder = tmp / "candidates"
        folder.mkdir()
        name = str(base.get("name", cell_path.stem))
        for i, r in enumerate(rows):
            r["candidate"] = f"c{i + 1:03d}"
            r["cell"] = f"candidates/{r['candidate']}.yaml"
            o = overrides(r["x"], r["y"], r["z"], r["yaw"])
            r["_overrides"] = o
            label = f"{moved} at x={r['x']:g} y={r['y']:g} z={r['z']:g} {units}, yaw {r['yaw']:g} deg"
            (folder / f"{r['candidate']}.yaml").write_text(variant_yaml(
                base, o, name=f"{name} [{label}]",
                header=f"robotpolish place of {cell_path}: candidate {r['candidate']}\n{label}"))
        reachable = [i for i, r in enumerate(rows) if not r["why"]]
        say(f"place: {len(rows)} candidates ({moved}), {len(reachable)} within reach"
            + (f"; carrying {', '.join(carried_names)} with the {holder}" if carried_names else ""))
        coords = np.array([[r["x"] / step, r["y"] / step, r["z"] / step, r["yaw"] / 90.0] for r in rows])
        reachable.sort(key=lambda i: -rows[i]["reach_margin"])
        # first the candidates whose points are within the flange's own reach (no mount slack)
        slack = rb.mount / scale
        inner = [i for i in reachable if rows[i]["reach_margin"] >= slack]
        chosen = _spread(inner, coords, screen)
        chosen += [i for i in reachable if i not in set(inner)][: max(0, screen - len(chosen))]
        for i in set(reachable) - set(chosen):
            rows[i]["why"] = "not screened"
        engine_name = "serial"
        with make_engine(engine, address, say) as eng:
            engine_name = eng.name
            # 2. the screen
            t = time.perf_counter()
            items = [(str(folder / f"{rows[i]['candidate']}.yaml"), coarse) for i in chosen]
            if items:
                load_cell(items[0][0])  # bad input stops here
            for k, res in eng.map(screen_row, items, label="place: screen"):
                r = rows[chosen[k]]
                r.update(res)
                r["stage"] = "screen"
                if res.get("error"):
                    r["why"] = "error"
                elif not res["ik_ok"]:
                    r["why"] = "ik"
                elif res["screen_clearance_mm"] is not None and res["screen_clearance_mm"] <= 0:
                    r["why"] = "collision"
                elif res["screen_min_loop_time_s"] > lt * (1 + SCREEN_RATE_TOLERANCE):
                    r["why"] = "rate"
            secs["screen"] = time.perf_counter() - t
            # 3. full plans, best first, in rounds
            t = time.perf_counter()
            queue = sorted((i for i in chosen if not rows[i]["why"]), key=lambda i: _score(rows[i]))
            for _ in range(max(1, rounds)):
                batch, queue = queue[:top], queue[top:]
                if not batch:
                    break
                items = [(str(folder / f"{rows[i]['candidate']}.yaml"), None) for i in batch]
                for k, res in eng.map(plan_row, items, label="place: plan"):
                    r = rows[batch[k]]
                    r.update({key: v for key, v in res.items() if key != "seconds"})
                    r["seconds"] = (r.get("seconds") or 0.0) + res.get("seconds", 0.0)
                    r["stage"] = "plan"
                    r["why"] = _why(res)
                if any(not rows[i]["why"] for i in batch):
                    break
            secs["plan"] = time.perf_counter() - t
        rows.sort(key=_score)
        for k, r in enumerate(rows):
            r["rank"] = k + 1
            r["score_loop_time_s"] = r.get("min_feasible_loop_time_s") if r["stage"] == "plan" else \
                r.get("screen_min_loop_time_s")
        best = rows[0] if rows[0]["stage"] == "plan" and not rows[0]["why"] else None
        counts = {"candidates": len(rows), "within_reach": sum(r.get("reach_margin", -1) >= 0 for r in rows),
                  "screened": sum(r["stage"] in ("screen", "plan") for r in rows),
                  "planned": sum(r["stage"] == "plan" for r in rows),
                  "passed": sum(r["stage"] == "plan" and not r["why"] for r in rows)}
        result = Placement(rows, best, moved, carried_names, counts, secs, engine_name, out, units)
        if best is not None:
            text = (folder / f"{best['candidate']}.yaml").read_text()
            (tmp / "placed.yaml").write_text(
                f"# robotpolish place: the best of {len(rows)} candidates (rank 1 of placements.csv)\n" + text)
        write_csv(tmp / "placements.csv", rows, COLUMNS)
        cells = [{"x": r["x"], "y": r["y"], "yaw": r["yaw"], "why": r["why"] or None,
                  "loop_time": None if r["why"] in ("ik", "error") else r.get("score_loop_time_s")}
                 for r in rows if r["z"] == (best or rows[0])["z"]]
        fig = placement_figure(cells, best=best, units=units, moved=holder if move == "part" else "robot base",
                               origin=(cx, cy))
        (tmp / fig.name).write_bytes(fig.png)
        (tmp / "placement.json").write_text(json.dumps({
            "cell": str(cell_path), "move": moved, "carried": carried_names, "region": region, "counts": counts,
            "seconds": secs, "engine": engine_name, "best": None if best is None else _public(best),
            "score": "smallest min_feasible_loop_time_s (10 ms), then min_collision_distance_m (0.1 mm), "
                     "then limit_margin_deg"}, indent=1, default=_text) + "\n")
        for r in rows:
            r.pop("_overrides", None)
    return result


def _get_pose(data: dict, key: str) -> dict:
    """The pose mapping at the dotted ``key`` of the cell file's data (empty when unset)."""
    d = data
    for k in key.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d if isinstance(d, dict) else {}


def _public(r: dict) -> dict:
    return {k: v for k, v in r.items() if not k.startswith("_") and k != "traceback"}


def _why(res: dict) -> str:
    if res.get("error"):
        return "error"
    if res.get("ok"):
        return ""
    f = res.get("failures", "").split()
    if "reach" in f:
        return "ik"
    if "collision" in f:
        return "collision"
    if "limits.rate" in f:
        return "rate"
    return "limits"
