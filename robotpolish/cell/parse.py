"""A cell file read into a :class:`~robotpolish.cell.spec.Cell`: every key checked, lengths in metres,
angles in radians."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robotpolish.cell.loader import Node, Reader, kind_of, read_yaml
from robotpolish.cell.spec import (
    CARRIER_TYPES,
    EXPORT_FORMATS,
    OBSTACLE_TYPES,
    PATTERN_TYPES,
    SURFACE_TYPES,
    UNITS,
    CarrierSpec,
    Cell,
    ExportSpec,
    LimitsSpec,
    ObstacleSpec,
    PatternSpec,
    Pose,
    ProcessSpec,
    RobotSpec,
    SurfaceSpec,
    ToolSpec,
    WorkpieceSpec,
)
from robotpolish.errors import CellError


def load_cell(path, overrides: dict | None = None) -> Cell:
    """Load and validate a cell file. Raises :class:`CellError` on any problem.

    ``overrides`` maps key paths to values applied before validation, e.g.
    ``{"pattern.type": "spade"}`` for a command-line override.
    """
    path = Path(path)
    data, lines = read_yaml(path)
    if data is None:
        raise CellError("the cell file is empty", path)
    overrides = dict(overrides or {})
    if isinstance(data, dict):
        for key, value in overrides.items():
            d = data
            *head, last = key.split(".")
            for h in head:
                d = d.setdefault(h, {}) if isinstance(d, dict) else d
            if isinstance(d, dict):
                d[last] = value
                lines[key] = 0  # not from the file: no line to blame
    root = Node(data, "", 1, path, lines)
    try:
        return parse_cell(root)
    except CellError as exc:
        if exc.key in overrides:  # an override's value, not the file's
            raise CellError(f"{exc.reason} (given as an override of {path.name})", None, exc.key) from None
        raise


def parse_cell(root: Node) -> Cell:
    top = Reader(root, 1.0)
    units = top.str("units", required=False, choices=tuple(UNITS), default="mm")
    top.scale = UNITS[units]
    name = top.str("name")

    # robot
    r = top.sub("robot")
    robot = RobotSpec(r.str("model"), r.pose("base", required=False),
                      r.vector("home", 6, required=False, angle=True))
    r.done()

    # tool
    t = top.sub("tool")
    radius = t.number("radius", length=True, positive=True)
    tool_len = t.number("length", length=True, positive=True)
    pen = t.number("penetration", length=True, positive=True)
    if pen >= radius:
        raise t.node.error("penetration must be smaller than the tool radius", "penetration")
    h = t.sub("holder", required=False)
    hr = h.number("radius", length=True, positive=True) if h else radius / 2
    hl = h.number("length", length=True, nonneg=True) if h else 0.1
    if h:
        h.done()
    s = t.sub("spindle", required=False)
    sr = s.number("radius", length=True, positive=True) if s else 0.04
    sl = s.number("length", length=True, positive=True) if s else 0.15
    if s:
        s.done()
    # exactly one of tool.mount (flange -> tool: the robot holds the tool) and tool.pose (tool in
    # the world: a fixed spindle, the robot holds the part by workpiece.mount)
    if t.has("mount") and t.has("pose"):
        raise t.node.error("give either mount (flange -> tool: the robot holds the tool) or pose (the tool "
                           "fixed in the cell: the robot holds the part by workpiece.mount), not both", "pose")
    if not t.has("mount") and not t.has("pose"):
        raise t.node.error("missing required key: mount (flange -> tool: the robot holds the tool) or pose "
                           "(the tool fixed in the cell, with workpiece.mount: the robot holds the part)", "mount")
    fixed = t.has("pose")
    t.used.update(("mount", "pose"))
    tmount = None if fixed else t.pose("mount")
    tpose = t.pose("pose") if fixed else None
    tool = ToolSpec(tmount, radius, tool_len, pen,
                    t.number("spindle_rpm", positive=True), hr, hl, sr, sl,
                    _per_volume(t.number("stiffness", required=False, positive=True), top.scale),
                    t.number("g_ratio", required=False, positive=True), tpose)
    t.done()

    # workpiece: pose (part fixed in the cell) with tool.mount, mount (part in hand) with tool.pose
    w = top.sub("workpiece")
    w.used.update(("mount", "pose"))
    if fixed:
        if w.has("pose"):
            raise w.node.error("the tool is fixed in the cell (tool.pose): the robot holds the part, so give "
                               "workpiece.mount (flange -> part frame), not workpiece.pose", "pose")
        if not w.has("mount"):
            raise w.node.error("missing required key: the tool is fixed in the cell (tool.pose), so the robot "
                               "holds the part: give workpiece.mount (flange -> part frame)", "mount")
        wmount = w.pose("mount")
        wpose = Pose()  # the toolpath frame is the part frame
    else:
        if w.has("mount"):
            raise w.node.error("workpiece.mount (the part in hand) needs a fixed tool: tool.pose instead of "
                               "tool.mount (a tool on the flange works on a part fixed by workpiece.pose)", "mount")
        wmount = None
        wpose = w.pose("pose", required=False)
    sf = w.sub("surface")
    stype = sf.str("type", choices=SURFACE_TYPES)
    if stype == "plane":
        surface = SurfaceSpec("plane", size=tuple(sf.vector("size", 2, length=True, positive=True)))
    elif stype == "cylinder":
        surface = SurfaceSpec("cylinder", radius=sf.number("radius", length=True, positive=True),
                              length=sf.number("length", length=True, positive=True),
                              angle=sf.number("angle", angle=True, positive=True, maximum=360))
    elif stype == "sphere":
        surface = SurfaceSpec("sphere", radius=sf.number("radius", length=True, positive=True),
                              angle=sf.number("angle", angle=True, positive=True, maximum=180))
    else:
        surface = SurfaceSpec("mesh", file=sf.file("file", suffixes=(".stl", ".obj")))
    sf.done()
    w.done()
    workpiece = WorkpieceSpec(wpose, surface, wmount)

    # carrier
    c = top.sub("carrier")
    ctype = c.str("type", choices=CARRIER_TYPES)
    if ctype == "raster":
        direction = _direction(c, "direction")
        passes = c.number("passes", required=False, integer=True, positive=True)
        carrier = CarrierSpec("raster", direction=direction,
                              step_over=c.number("step_over", length=True, positive=True),
                              passes=passes, margin=c.number("margin", required=False, default=0.0,
                                                             length=True, nonneg=True))
    else:
        suffixes = (".csv", ".txt") if ctype == "points" else None
        carrier = CarrierSpec(ctype, file=c.file("file", suffixes=suffixes),
                              margin=c.number("margin", required=False, default=0.0, length=True, nonneg=True))
    c.done()

    # pattern
    p = top.sub("pattern")
    pattern = PatternSpec(
        p.str("type", choices=PATTERN_TYPES),
        p.number("R", length=True, positive=True),
        p.number("a", length=True, positive=True),
        p.number("pitch", length=True, positive=True),
        p.number("samples_per_loop", required=False, default=64, integer=True, positive=True),
        _corner_radius(p),
    )
    if pattern.samples_per_loop < 8:
        raise p.node.error("must be at least 8", "samples_per_loop")
    # the largest rounding: blends of half-width 0.12 loop (wider ones would overlap), v^2/A = 4 R d / (1 - 2 d)
    largest = 4 * pattern.R * 0.12 / (1 - 2 * 0.12)
    if pattern.corner_radius is not None and pattern.corner_radius > largest * (1 + 1e-9):
        raise p.node.error(f"{pattern.corner_radius / top.scale:g} {units} is more than the largest rounding of "
                           f"this pattern ({largest / top.scale:.4g} {units} at R = {pattern.R / top.scale:g} {units})",
                           "corner_radius")
    p.done()

    pr = top.sub("process")
    process = ProcessSpec(pr.number("loop_time", positive=True),
                          pr.number("approach", required=False, default=0.02,
                                    length=True, positive=True),
                          pr.number("clearance", required=False, default=0.1,
                                    length=True, nonneg=True),
                          # Preston coefficient in (cell length unit)^2/N, e.g. mm^2/N
                          None if (kp := pr.number("preston", required=False, positive=True)) is None
                          else kp * top.scale ** 2,
                          pr.number("force", required=False, positive=True))
    pr.done()

    lim = top.sub("limits", required=False)
    if lim:
        limits = LimitsSpec(lim.number("velocity_scale", required=False, default=1.0, positive=True, maximum=1.0),
                            lim.number("acceleration_scale", required=False, default=1.0, positive=True,
                                       maximum=1.0))
        lim.done()
    else:
        limits = LimitsSpec()

    obstacles = []
    top.used.add("obstacles")
    if top.has("obstacles"):
        on = top.node.child("obstacles")
        if not isinstance(on.value, list):
            raise on.error(f"expected a list of obstacles, got {kind_of(on.value)}")
        names = set()
        for i in range(len(on.value)):
            o = Reader(on.child(i), top.scale)
            otype = o.str("type", choices=OBSTACLE_TYPES)
            oname = o.str("name", required=False, default=f"obstacle{i}")
            if oname in names:
                raise o.node.error(f"duplicate obstacle name {oname!r}", "name")
            names.add(oname)
            pose = o.pose("pose", required=False)
            if otype == "box":
                ob = ObstacleSpec(oname, otype, pose, size=o.vector("size", 3, length=True, positive=True))
            elif otype == "cylinder":
                ob = ObstacleSpec(oname, otype, pose, radius=o.number("radius", length=True, positive=True),
                                  length=o.number("length", length=True, positive=True))
            elif otype == "sphere":
                ob = ObstacleSpec(oname, otype, pose, radius=o.number("radius", length=True, positive=True))
            else:
                ob = ObstacleSpec(oname, otype, pose, file=o.file("file", suffixes=(".stl", ".obj")))
            o.done()
            obstacles.append(ob)

    ex = top.sub("export", required=False)
    if ex:
        fn = ex._get("formats", False)
        formats = ("csv",)
        if fn is not None:
            if not isinstance(fn.value, list) or not fn.value:
                raise fn.error(f"expected a list of formats, got {kind_of(fn.value)}")
            for i, f in enumerate(fn.value):
                if f not in EXPORT_FORMATS:
                    raise fn.error(f"unknown format {f!r}; expected one of {', '.join(EXPORT_FORMATS)}", i)
            formats = tuple(dict.fromkeys(fn.value))
        export = ExportSpec(formats, ex.number("sample_time", required=False, default=0.008, positive=True,
                                               maximum=1.0),
                            ex.number("controller_tolerance", required=False, default=1e-4, length=True,
                                      positive=True))
        ex.done()
    else:
        export = ExportSpec()
    top.done()

    return Cell(name, root.file, units, robot, tool, workpiece, carrier, pattern, process, limits,
                tuple(obstacles), export, top.scale, dict(root._lines))


def _per_volume(v: float | None, scale: float) -> float | None:
    """A modulus given per (cell length unit)^3, e.g. N/mm^3, in SI [N/m^3]."""
    return None if v is None else v / scale ** 3


def _corner_radius(p: Reader) -> float | None:
    """``pattern.corner_radius``: a length, or ``sharp`` (0: sharp corners forced); None when unset."""
    if p.has("corner_radius") and p.node.value["corner_radius"] == "sharp":
        p.used.add("corner_radius")
        return 0.0
    return p.number("corner_radius", required=False, length=True, nonneg=True)


def _direction(r: Reader, key: str) -> np.ndarray:
    n = r._get(key, True)
    v = n.value
    if isinstance(v, str):
        axes = {"x": [1, 0, 0], "y": [0, 1, 0], "-x": [-1, 0, 0], "-y": [0, -1, 0]}
        if v not in axes:
            raise n.error(f"unknown direction {v!r}; expected x, y, -x, -y or a vector [x, y, z]")
        return np.array(axes[v], dtype=float)
    d = r.vector(key, 3)
    norm = np.linalg.norm(d)
    if norm < 1e-12:
        raise n.error("the direction vector must not be zero")
    return d / norm
