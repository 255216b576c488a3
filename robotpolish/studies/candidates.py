"""The candidates of ``robotpolish place`` (:mod:`robotpolish.studies.place`): what moves, over
which region, with which obstacles, and the first, geometric screen of their reach.

:func:`search_space` reads the cell: what "the part" is (``workpiece.pose``, or ``tool.pose`` for
a part in hand), the robot's reach figures and the points the reach screen tests. Each candidate
is a position ``x, y, z`` [the cell's length unit] and a yaw about the vertical [deg] of the
moved pose; :func:`candidate_overrides` are its cell keys (the carried obstacles turned with it),
and :func:`reach_rows` screens every candidate of a region by geometry, no IK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from robotpolish.cell.spec import Cell, rpy_matrix
from robotpolish.errors import CellError, RobotpolishError
from robotpolish.model.holding import holding_type
from robotpolish.model.kinematics import Kinematics
from robotpolish.model.robots import flange_reach, kinematics_only, load_robot
from robotpolish.outputs.programs import check_pass_fits
from robotpolish.pipeline import load_cell
from robotpolish.planning.toolpath import build_toolpath
from robotpolish.studies.variants import cell_data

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
class _Reach:
    shoulder_rho: float  # [m] shoulder (joint 2) origin's distance from the base axis
    shoulder_h: float  # [m] its height above the base
    reach_shoulder: float  # [m] the flange's reach from it
    reach_radial: float  # [m] the flange's reach from the base axis
    mount: float  # [m] flange -> TCP (tool on the flange), or the held part's extent (part in hand)


def _robot(cell, points=None) -> _Reach:
    """The robot's reach figures; ``mount``: flange -> TCP for a tool on the flange, the part's
    extent (of the toolpath ``points``, part frame [m]) for a part in hand (the holding's
    ``mount_extent``)."""
    robot = load_robot(cell.robot.model, cell.path.parent if cell.path else None)
    model = pin.buildModelFromXML(kinematics_only(robot.urdf.read_text()))
    s = Kinematics(model).joint_placements(pin.neutral(model))[model.getJointId(robot.joints[1])].translation
    radial, shoulder = flange_reach(robot)
    mount = holding_type(cell).mount_extent(cell, points)
    return _Reach(float(np.hypot(s[0], s[1])), float(s[2]), shoulder, radial, mount)


def _transform(xyz, rpy_deg) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(np.radians(rpy_deg))
    T[:3, 3] = xyz
    return T


# --------------------------------------------------------------------------- the search space


@dataclass(frozen=True)
class SearchSpace:
    """What :func:`~robotpolish.studies.place.place` moves, and how: the cell's figures the
    candidates are made from."""

    cell: Cell
    cell_path: Path
    base: dict  # the cell file's data (variants.cell_data)
    move: str  # "part" (workpiece.pose, or tool.pose for a part in hand) or "robot"
    moved: str  # what moves, for the result and its texts: part, tool or robot
    pose_key: str  # the key "the part" moves: workpiece.pose, or tool.pose
    robot: _Reach
    T_base: np.ndarray  # (4, 4) robot base in the world
    P_part: np.ndarray  # (4, n) the reach screen's points in the moved frame (homogeneous) [m]
    P_world: np.ndarray  # (4, n) the same in the world [m]
    part_xyz: list  # the moved part's (or tool's) pose in the file [unit], [deg]
    part_rpy: list
    base_xyz: list  # the robot base's pose in the file [unit], [deg]
    base_rpy: list

    @property
    def scale(self) -> float:
        """[m] per unit of the cell file."""
        return float(self.cell.length_scale)

    @property
    def holding(self):
        """The cell's holding type (:func:`~robotpolish.model.holding.holding_type`)."""
        return holding_type(self.cell)

    @property
    def reach_units(self) -> float:
        """The robot's radial reach plus the mount, in the file's unit."""
        return (self.robot.reach_radial + self.robot.mount) / self.scale

    @property
    def step(self) -> float:
        """The default grid's step [unit]."""
        return _nice(self.reach_units / DEFAULT_STEPS)

    @property
    def centre(self) -> tuple[float, float]:
        """The default region's centre: the robot base (moving the part) or the part [unit]."""
        xy = self.base_xyz if self.move == "part" else self.part_xyz
        return float(xy[0]), float(xy[1])


def _what_moves(cell, move: str) -> tuple[str, str, str]:
    """``(move, moved, pose_key)`` of :class:`SearchSpace` for ``move`` (part, robot or tool)."""
    if move not in MOVES:
        raise RobotpolishError(f"unknown move {move!r}; expected part, robot or tool (a part in hand)")
    kind = holding_type(cell)
    moved = kind.moved(move)  # what moves, for the result and its texts (raises for a tool that cannot)
    return ("part" if move == "tool" else move), moved, kind.stand_pose_key


def _reach_points(cell) -> np.ndarray:
    """The toolpath's points (at most :data:`REACH_POINTS`, (n, 3) [m], the part frame as given),
    after refusing a pass no program piece holds (it fails wherever the part stands)."""
    tp = build_toolpath(cell)
    check_pass_fits(cell, load_robot(cell.robot.model, cell.path.parent if cell.path else None),
                    int(max((p.loops for p in tp.passes), default=0)))
    P = np.vstack([p.positions for p in tp.passes])
    if len(P) > REACH_POINTS:
        P = P[np.unique(np.linspace(0, len(P) - 1, REACH_POINTS).astype(int))]
    return P


def _xyz_rpy(pose: dict | None) -> tuple[list, list]:
    pose = pose or {}
    return ([float(v) for v in (pose.get("xyz") or [0, 0, 0])], [float(v) for v in (pose.get("rpy") or [0, 0, 0])])


def search_space(cell_path: Path, move: str) -> SearchSpace:
    """What moves for ``move`` (``part``, ``robot`` or ``tool``) in the cell file ``cell_path``."""
    cell = load_cell(cell_path)
    move, moved, pose_key = _what_moves(cell, move)
    base = cell_data(cell_path)
    P = _reach_points(cell)
    rb = _robot(cell, P)
    # the points the reach screen tests (4 x n), in the moved pose's frame and in the world
    _, P_part, P_world = holding_type(cell).screen_points(cell, P)
    part_xyz, part_rpy = _xyz_rpy(_get_pose(base, pose_key))
    base_xyz, base_rpy = _xyz_rpy(_get_pose(base, "robot.base"))
    return SearchSpace(cell, cell_path, base, move, moved, pose_key, rb, cell.robot.base.matrix, P_part, P_world,
                       part_xyz, part_rpy, base_xyz, base_rpy)


def default_region(s: SearchSpace, region: dict | None) -> dict[str, list[float]]:
    """``region`` with its missing keys defaulted (:func:`~robotpolish.studies.place.place`), or a
    CellError when it holds too many candidates."""
    region = dict(region or {})
    step, reach = s.step, s.reach_units
    for key, c in zip(("x", "y"), s.centre):
        if key not in region:
            k0 = int(math.floor(reach / step))
            region[key] = [round(math.floor(c / step) * step + i * step, 6) for i in range(-k0, k0 + 1)]
    own, own_rpy = (s.part_xyz, s.part_rpy) if s.move == "part" else (s.base_xyz, s.base_rpy)
    region.setdefault("z", [own[2]])
    region.setdefault("yaw", [own_rpy[2], own_rpy[2] + 90.0] if s.move == "part" else [own_rpy[2]])
    n_all = math.prod(len(region[k]) for k in REGION_KEYS)
    if n_all > MAX_CANDIDATES:
        raise CellError(f"the region holds {n_all:,} candidates; at most {MAX_CANDIDATES:,}", None, "--region")
    return region


def carried_obstacles(s: SearchSpace, carry: list[str] | None) -> list[int]:
    """The indices of the obstacles moved with the part (or the fixed tool): ``carry`` by name,
    or by default those under it (under and around the tool's bodies for a part in hand)."""
    if s.move != "part":
        return []
    obstacles = s.base.get("obstacles") or []
    if carry is not None:
        names = {str(o.get("name", "")): i for i, o in enumerate(obstacles) if isinstance(o, dict)}
        unknown = [n for n in carry if n not in names]
        if unknown:
            raise CellError(f"no obstacle named {unknown[0]!r}; the cell has: {', '.join(names) or 'none'}",
                            s.cell_path, "obstacles")
        return [names[n] for n in carry]
    extent, above = s.holding.carried_extent(s.cell, s.P_part, s.scale)
    x0, y0, z0 = s.part_xyz
    out = []
    for i, o in enumerate(obstacles):
        oxyz = ((o.get("pose") or {}).get("xyz") or [0, 0, 0]) if isinstance(o, dict) else [0, 0, 0]
        if math.hypot(oxyz[0] - x0, oxyz[1] - y0) <= extent and oxyz[2] <= z0 + above:
            out.append(i)
    return out


def candidate_overrides(s: SearchSpace, carried: list[int], x: float, y: float, z: float, yaw: float) -> dict:
    """The cell keys of the candidate at ``x, y, z`` [unit], ``yaw`` [deg]: the moved pose and
    the carried obstacles', turned with it about the vertical through the part (or tool) origin."""
    if s.move == "robot":
        return {"robot.base": {"xyz": [x, y, z], "rpy": [s.base_rpy[0], s.base_rpy[1], yaw]}}
    part_xyz, part_rpy = s.part_xyz, s.part_rpy
    o = {s.pose_key: {"xyz": [x, y, z], "rpy": [part_rpy[0], part_rpy[1], yaw]}}
    d = math.radians(yaw - part_rpy[2])
    c, sn = math.cos(d), math.sin(d)
    for i in carried:
        oxyz, orpy = _xyz_rpy(s.base["obstacles"][i].get("pose"))
        rx, ry = oxyz[0] - part_xyz[0], oxyz[1] - part_xyz[1]
        o[f"obstacles.{i}.pose"] = {"xyz": [round(x + c * rx - sn * ry, 6), round(y + sn * rx + c * ry, 6),
                                            round(oxyz[2] - part_xyz[2] + z, 6)],
                                    "rpy": [orpy[0], orpy[1], round(orpy[2] + yaw - part_rpy[2], 6)]}
    return o


def _reach_margin(s: SearchSpace, x: float, y: float, z: float, yaw: float) -> float:
    """[m] How far inside the robot's reach the candidate's points all are (< 0: out of reach)."""
    rb = s.robot
    if s.move == "part":
        T = _transform(np.array([x, y, z]) * s.scale, [s.part_rpy[0], s.part_rpy[1], yaw])
        Pb = np.linalg.inv(s.T_base) @ T @ s.P_part
    else:
        T = _transform(np.array([x, y, z]) * s.scale, [s.base_rpy[0], s.base_rpy[1], yaw])
        Pb = np.linalg.inv(T) @ s.P_world
    r = np.hypot(Pb[0], Pb[1])
    d = np.hypot(r - rb.shoulder_rho, Pb[2] - rb.shoulder_h)
    return min(rb.reach_shoulder + rb.mount - float(d.max()), rb.reach_radial + rb.mount - float(r.max()))


def reach_rows(s: SearchSpace, region: dict[str, list[float]], default_xy: bool) -> list[dict]:
    """1. the reach screen: a row per candidate of ``region`` (by default only those at
    :data:`INNER_SHARE` to one reach from the centre)."""
    cx, cy = s.centre
    rows = []
    for x in region["x"]:
        for y in region["y"]:
            dist = math.hypot(x - cx, y - cy)
            if default_xy and (dist < INNER_SHARE * s.reach_units or dist > s.reach_units):
                continue
            for z in region["z"]:
                for yaw in region["yaw"]:
                    margin = _reach_margin(s, x, y, z, yaw)
                    rows.append({"x": x, "y": y, "z": z, "yaw": yaw, "stage": "reach",
                                 "why": "" if margin >= 0 else "reach", "reach_margin": margin / s.scale})
    if not rows:
        raise CellError("the region holds no candidate", None, "--region")
    for i, r in enumerate(rows):
        r["candidate"] = f"c{i + 1:03d}"
        r["cell"] = f"candidates/{r['candidate']}.yaml"
    return rows


def _get_pose(data: dict, key: str) -> dict:
    """The pose mapping at the dotted ``key`` of the cell file's data (empty when unset)."""
    d: object = data
    for k in key.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d if isinstance(d, dict) else {}
