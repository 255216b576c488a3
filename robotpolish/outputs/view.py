"""See the program: a meshcat scene of the cell with the planned trajectory as an animation.

Two ways to look at the same scene:

- :func:`open_viewer`: a live meshcat server on the loopback interface (127.0.0.1) and a
  :class:`Viewer` handle with its URL; :meth:`Viewer.close` stops the server.
- :func:`write_view_html`: one standalone HTML page (meshcat's viewer script and the scene
  embedded) that opens from disk with no server running. It is generated without a server: the
  scene is built as meshcat commands, msgpack-encoded and embedded as base64 strings.

The scene (paths under ``/meshcat``):

- ``robot/<joint>``: one node per robot joint, placed at the joint's world pose and animated;
  below it the visual meshes of the links on that joint and, on the last joint, the spindle and
  abrasive tool (all from ``cell_model.visual_model``, with their colours).
- ``cell/<name>``: geometry fixed in the world: robot base, workpiece, obstacles.
- ``toolpath/pass_<i>``: the tool centre point path of each pass as a line, one colour per pass;
  ``toolpath/links``: the TCP path of the link moves (approach, retract, transfers) in grey.
- ``markers/<k>_<label>``: small red spheres at points to look at (unreachable waypoints,
  collisions); the label is the node's name in the viewer's scene tree.

The animation plays at real time and loops; meshcat's "Animations" panel has play, pause,
reset, a time slider [s] and a speed factor. Frames are subsampled from the trajectory: at most
``fps`` frames per second of program and at most ``max_frames`` frames in all (see
:func:`frame_times`).

To keep the orbit camera centred on the cell (meshcat 0.3.2 orbits the world origin and has no
camera-target command), the whole ``/meshcat`` tree is shifted so that the centre of the cell
sits at the origin; the grid and axes are shifted with it.
"""

from __future__ import annotations

import base64
import contextlib
import html
import importlib.util
import io
import logging
import math
import os
import re
import subprocess
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, NamedTuple

import coal
import numpy as np
import umsgpack

from robotpolish.errors import RobotpolishError
from robotpolish.model.kinematics import Kinematics
from robotpolish.runtime.heavy import meshcat

log = logging.getLogger(__name__)

DEFAULT_FPS = 25.0  # [frames/s] animation frame rate cap
DEFAULT_MAX_FRAMES = 3000  # frames in the standalone page (about 0.2 kB each)
MARKER_RADIUS = 0.006  # [m]
MARKER_COLOUR = 0xE0201B
LINK_MOVE_COLOUR = 0x9A9A9A
GRID_COLOUR = 0x5A606C
GRID_STEP = 0.25  # [m] floor grid spacing
BACKGROUND = (44, 48, 56)  # [0-255] RGB of the standalone page (meshcat's own background hidden)
PASS_COLOURS = (0xFFB000, 0x3CD070, 0xFF5CA8, 0x40C8FF, 0xFFE14D, 0xB083FF, 0xFF7F3F, 0x7FFFD4)
CAMERA_FOV = 75.0  # [deg] meshcat's default vertical field of view
CAMERA_DIRECTION = (0.55, -1.0, 0.55)  # world direction from the cell centre to the camera
CAMERA_MARGIN = 1.2  # camera distance / distance at which the bounding sphere just fits



class Marker(NamedTuple):
    """A point to show as a small red sphere.

    Attributes:
        position: (3,) world point [m].
        label: short text, shown as the marker's name in the viewer's scene tree.
    """

    position: np.ndarray
    label: str


# --------------------------------------------------------------------------- commands


class _Command:
    """A lowered meshcat command (a plain dict) that ``ViewerWindow.send`` accepts."""

    __slots__ = ("data",)

    def __init__(self, data: dict):
        self.data = data

    def lower(self) -> dict:
        return self.data


def _uuid() -> str:
    return str(uuid.uuid4())


def _packed(a: np.ndarray, dtype) -> dict:
    """A numpy array as a three.js BufferAttribute with a msgpack typed-array extension."""
    codes = {np.dtype(np.float32): ("Float32Array", 0x17), np.dtype(np.uint16): ("Uint16Array", 0x14),
             np.dtype(np.uint32): ("Uint32Array", 0x16)}
    a = np.ascontiguousarray(a, dtype=dtype)
    name, code = codes[a.dtype]
    return {"itemSize": a.shape[1] if a.ndim == 2 else 1, "type": name,
            "array": umsgpack.Ext(code, a.tobytes()), "normalized": False}


def _typed(a: np.ndarray) -> "object":
    """A 1-D float32 array as a msgpack Float32Array extension (decoded as a typed array)."""
    return umsgpack.Ext(0x17, np.ascontiguousarray(a, dtype=np.float32).tobytes())


def _colour(rgba) -> tuple[int, float]:
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b, float(rgba[3]) if len(rgba) > 3 else 1.0


def _material(colour: int, opacity: float = 1.0, kind: str = "MeshPhongMaterial", **extra) -> dict:
    m = {"uuid": _uuid(), "type": kind, "color": colour, "side": 2, "transparent": opacity < 1.0,
         "opacity": opacity, "vertexColors": 0}
    if kind == "MeshPhongMaterial":
        m.update(reflectivity=0.5, shininess=30)
    m.update(extra)
    return m


def _set_object(path: str, geometry: dict, material: dict, kind: str = "Mesh",
                matrix: np.ndarray | None = None) -> dict:
    M = np.eye(4) if matrix is None else matrix
    return {
        "type": "set_object",
        "path": path,
        "object": {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [geometry],
            "materials": [material],
            "object": {"uuid": _uuid(), "type": kind, "geometry": geometry["uuid"], "material": material["uuid"],
                       "matrix": [float(x) for x in M.T.ravel()]},
        },
    }


def _set_transform(path: str, M: np.ndarray) -> dict:
    return {"type": "set_transform", "path": path, "matrix": [float(x) for x in np.asarray(M).T.ravel()]}


def _set_property(path: str, key: str, value) -> dict:
    return {"type": "set_property", "path": path, "property": key, "value": value}


def _mesh_geometry(V: np.ndarray, F: np.ndarray) -> dict:
    """Indexed triangle mesh: vertices (n, 3) [m] float32, faces (m, 3) uint16 when they fit."""
    index_type = np.uint16 if len(V) < 65536 else np.uint32
    return {"uuid": _uuid(), "type": "BufferGeometry",
            "data": {"attributes": {"position": _packed(V, np.float32)}, "index": _packed(F.ravel(), index_type)}}


def _line_geometry(P: np.ndarray) -> dict:
    return {"uuid": _uuid(), "type": "BufferGeometry",
            "data": {"attributes": {"position": _packed(P, np.float32)}}}


# --------------------------------------------------------------------------- geometry


def _bvh_arrays(g) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3), faces (m, 3)) of a coal BVH model."""
    V = np.asarray(g.vertices(), dtype=float)
    tri = g.tri_indices
    F = np.array([[t[0], t[1], t[2]] for t in (tri(i) for i in range(g.num_tris))], dtype=np.int64)
    return V, F.reshape(-1, 3)


def _z_to_y() -> np.ndarray:
    """meshcat (three.js) cylinders run along y; coal/URDF cylinders along z."""
    R = np.eye(4)
    R[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    return R


def _geometry_object_command(path: str, go) -> dict | None:
    """set_object for one Pinocchio geometry object (its own placement not included)."""
    g = go.geometry
    colour, opacity = _colour(go.meshColor)
    mat = _material(colour, opacity)
    scale = np.asarray(go.meshScale, dtype=float)
    if isinstance(g, coal.Box):
        size = [float(x) for x in 2.0 * np.asarray(g.halfSide)]
        geom = {"uuid": _uuid(), "type": "BoxGeometry", "width": size[0], "height": size[1], "depth": size[2]}
        return _set_object(path, geom, mat)
    if isinstance(g, coal.Cylinder):
        geom = {"uuid": _uuid(), "type": "CylinderGeometry", "radiusTop": float(g.radius),
                "radiusBottom": float(g.radius), "height": float(2 * g.halfLength), "radialSegments": 48}
        return _set_object(path, geom, mat, matrix=_z_to_y())
    if isinstance(g, coal.Sphere):
        geom = {"uuid": _uuid(), "type": "SphereGeometry", "radius": float(g.radius),
                "widthSegments": 32, "heightSegments": 16}
        return _set_object(path, geom, mat)
    if isinstance(g, coal.BVHModelBase):
        V, F = _bvh_arrays(g)
        return _set_object(path, _mesh_geometry(V * scale, F), mat)
    log.warning("view: geometry %s of type %s is not shown", go.name, type(g).__name__)
    return None


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.:+-]+", "_", name).strip("_") or "unnamed"


# --------------------------------------------------------------------------- frames


def frame_times(duration: float, *, fps: float = DEFAULT_FPS, max_frames: int = DEFAULT_MAX_FRAMES) -> np.ndarray:
    """Times of the animation frames [s]: uniform, at most ``fps`` per second and ``max_frames`` in all.

    The frame rate is ``min(fps, (max_frames - 1) / duration)``; the last frame is at ``duration``.
    """
    if max_frames < 2:
        raise ValueError(f"max_frames must be at least 2, got {max_frames}")
    if duration <= 0:
        return np.zeros(1)
    rate = min(float(fps), (max_frames - 1) / duration)
    n = max(2, min(max_frames, int(math.floor(duration * rate + 1e-9)) + 1))
    t = np.arange(n) / rate
    if t[-1] < duration - 1e-9:
        if n < max_frames:
            t = np.append(t, duration)
        else:
            t[-1] = duration
    return t


def _sample_q(trajectory, times: np.ndarray) -> np.ndarray:
    """(k, dof) joint angles at ``times`` [s] (linear between the trajectory samples)."""
    t = np.asarray(trajectory.t, dtype=float)
    q = np.asarray(trajectory.q, dtype=float)
    return np.column_stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])])


def _quaternions(R: np.ndarray) -> np.ndarray:
    """(k, 4) quaternions (x, y, z, w) of rotations (k, 3, 3), signs kept continuous (each one's
    dot product with the one before it >= 0).

    Eigen's ``Quaternion(R)`` (Shepperd: from the trace where it is positive, else from the largest
    diagonal element), all rows at once.
    """
    R = np.asarray(R, float).reshape(-1, 3, 3)
    n = len(R)
    Q = np.empty((n, 4))
    tr = np.trace(R, axis1=1, axis2=2)
    pos = tr > 0
    t = np.sqrt(np.maximum(tr[pos] + 1.0, 0.0))
    Rp = R[pos]
    Q[pos, 3] = 0.5 * t
    Q[pos, 0] = (Rp[:, 2, 1] - Rp[:, 1, 2]) * (0.5 / t)
    Q[pos, 1] = (Rp[:, 0, 2] - Rp[:, 2, 0]) * (0.5 / t)
    Q[pos, 2] = (Rp[:, 1, 0] - Rp[:, 0, 1]) * (0.5 / t)
    d = np.diagonal(R, axis1=1, axis2=2)
    first = np.where(d[:, 1] > d[:, 0], 1, 0)
    first = np.where(d[:, 2] > d[np.arange(n), first], 2, first)
    for i in range(3):  # the largest diagonal element is R[i, i]
        rows = np.flatnonzero(~pos & (first == i))
        j, k = (i + 1) % 3, (i + 2) % 3
        Ri = R[rows]
        t = np.sqrt(np.maximum(Ri[:, i, i] - Ri[:, j, j] - Ri[:, k, k] + 1.0, 0.0))
        Q[rows, i] = 0.5 * t
        h = 0.5 / np.where(t > 0, t, 1.0)
        Q[rows, 3] = (Ri[:, k, j] - Ri[:, j, k]) * h
        Q[rows, j] = (Ri[:, j, i] + Ri[:, i, j]) * h
        Q[rows, k] = (Ri[:, k, i] + Ri[:, i, k]) * h
    flips = np.einsum("ij,ij->i", Q[1:], Q[:-1]) < 0
    sign = np.cumprod(np.concatenate([[1.0], np.where(flips, -1.0, 1.0)]))
    return Q * sign[:, None]


# --------------------------------------------------------------------------- scene


@dataclass
class Scene:
    """The meshcat commands of one scene, in order, and what they show.

    Attributes:
        commands: lowered meshcat commands (dicts), in the order they must be applied.
        frames: number of animation frames; fps: their rate [frames/s]; duration: [s].
        centre: (3,) world point shifted to the viewer's origin [m].
        legend: (label, colour) of each line kind shown.
        markers: the markers shown.
    """

    commands: list = field(default_factory=list)
    frames: int = 0
    fps: float = 0.0
    duration: float = 0.0
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    legend: list = field(default_factory=list)
    markers: list = field(default_factory=list)
    fps_cap: float = DEFAULT_FPS
    max_frames: int = DEFAULT_MAX_FRAMES


def _markers(markers) -> list[Marker]:
    out = []
    for m in markers or ():
        if isinstance(m, Marker):
            out.append(Marker(np.asarray(m.position, float).reshape(3), str(m.label)))
        elif isinstance(m, dict):
            out.append(Marker(np.asarray(m.get("position", m.get("point")), float).reshape(3), str(m.get("label", ""))))
        else:
            p, label = m
            out.append(Marker(np.asarray(p, float).reshape(3), str(label)))
    return out


def _joint_paths(model) -> dict[int, str]:
    """The scene node of each joint of the model (what moves with it hangs there)."""
    return {j: f"/meshcat/robot/{_safe(model.names[j])}" for j in range(1, model.njoints)}


def geometry_commands(cell_model) -> list[dict]:
    """The set_object and set_transform commands of every visual of the cell (robot meshes, tool,
    workpiece, obstacles): world-fixed ones under ``/meshcat/cell``, moving ones under their joint's
    node. Independent of the motion, and the costly part of a scene (the robot's meshes are
    loaded here): ``robotpolish.plan`` makes it on the second core while the IK runs, after the
    ideal contact map (else ``Plan.export`` makes it in a task of its own, beside the checks)."""
    model, vm = cell_model.model, cell_model.visual_model
    joint_path = _joint_paths(model)
    cmds = []
    for go in vm.geometryObjects:
        j = int(go.parentJoint)
        path = f"{'/meshcat/cell' if j == 0 else joint_path[j]}/{_safe(go.name)}"
        cmd = _geometry_object_command(path, go)
        if cmd is not None:
            cmds += [cmd, _set_transform(path, go.placement.homogeneous)]
    return cmds


def build_scene(cell_model, trajectory, toolpath, *, markers=None, fps: float = DEFAULT_FPS,
                max_frames: int = DEFAULT_MAX_FRAMES, geometry: list[dict] | None = None) -> Scene:
    """All the meshcat commands of the scene (see the module docstring).

    Args:
        cell_model: :class:`robotpolish.model.scene.CellModel`.
        trajectory: :class:`robotpolish.planning.trajectory.Trajectory` to animate.
        toolpath: :class:`robotpolish.planning.toolpath.Toolpath` to draw as lines (TCP, world frame).
        markers: points to mark: :class:`Marker`, ``(position, label)`` pairs or dicts with
            ``position`` (or ``point``) [m] and ``label``.
        fps: animation frame rate cap [frames/s]; max_frames: frame count cap.
        geometry: the cell's :func:`geometry_commands`, when already made.
    """
    model, data = cell_model.model, cell_model.model.createData()
    scene = Scene(markers=_markers(markers), fps_cap=float(fps), max_frames=int(max_frames))
    times = frame_times(trajectory.duration, fps=fps, max_frames=max_frames) + float(trajectory.t[0])
    Q = _sample_q(trajectory, times)
    poses = Kinematics(model, data).joint_poses(Q)
    q_sub = np.asarray(trajectory.q)[:: max(1, len(trajectory) // 4000)]
    holding = cell_model.holding
    # the TCP in the world; for a part in hand, where the part's origin goes (the tool stands still)
    tcp_all = cell_model.frame_poses(holding.moving_frame, q_sub)[:, :3, 3]

    # geometry: world-fixed under cell/, moving under robot/<joint>/
    cmds = scene.commands
    joint_path = _joint_paths(model)
    cmds += geometry_commands(cell_model) if geometry is None else geometry
    for j, p in joint_path.items():
        cmds.append(_set_transform(p, poses[0, j]))

    # toolpath lines, one colour per pass, and the link-move TCP trace: in the world, or for a part
    # in hand in the part's frame, riding on the flange with it
    tp_node = "/meshcat/toolpath"
    mount = holding.toolpath_mount()
    if mount is not None:
        j, placement = mount
        tp_node = f"{joint_path[j]}/toolpath"
        cmds.append(_set_transform(tp_node, placement))
    for k, p in enumerate(toolpath.passes):
        colour = PASS_COLOURS[k % len(PASS_COLOURS)]
        geom = _line_geometry(np.asarray(p.positions, float))
        cmds.append(_set_object(f"{tp_node}/pass_{p.index}", geom,
                                _material(colour, kind="LineBasicMaterial", linewidth=1), kind="Line"))
        scene.legend.append((f"pass {p.index}", colour))
    links = ~np.asarray(trajectory.pass_index >= 0)
    if links.any():
        segs = _link_segments(cell_model, trajectory)
        if len(segs):
            cmds.append(_set_object(f"{tp_node}/links", _line_geometry(segs),
                                    _material(LINK_MOVE_COLOUR, kind="LineBasicMaterial"), kind="LineSegments"))
            scene.legend.append(("link moves (TCP)", LINK_MOVE_COLOUR))

    for k, m in enumerate(scene.markers):
        path = f"/meshcat/markers/{k:03d}_{_safe(m.label)}"
        geom = {"uuid": _uuid(), "type": "SphereGeometry", "radius": MARKER_RADIUS, "widthSegments": 16,
                "heightSegments": 8}
        cmds.append(_set_object(path, geom, _material(MARKER_COLOUR)))
        M = np.eye(4)
        M[:3, 3] = m.position
        cmds.append(_set_transform(path, M))

    # camera: shift the cell so that its centre is at the orbit target (the origin)
    pts = [poses[:, 1:, :3, 3].reshape(-1, 3), tcp_all]
    pts += holding.view_points(cell_model.cell, toolpath)
    pts += [m.position[None] for m in scene.markers]
    P = np.concatenate(pts)
    lo, hi = P.min(0), P.max(0)
    centre = (lo + hi) / 2
    centre[2] = max(centre[2], 0.25 * hi[2])
    radius = max(0.3, 0.5 * float(np.linalg.norm(hi - lo)))
    scene.centre = centre
    shift = np.eye(4)
    shift[:3, 3] = -centre
    cmds += [_set_transform("/meshcat", shift), _set_transform("/Axes", shift),
             _set_property("/Grid", "visible", False)]
    cmds.append(_set_object("/meshcat/cell/floor_grid", _line_geometry(_floor_grid(lo, hi)),
                            _material(GRID_COLOUR, kind="LineBasicMaterial"), kind="LineSegments"))
    d = np.asarray(CAMERA_DIRECTION, float)
    d = d / np.linalg.norm(d) * radius / math.sin(math.radians(CAMERA_FOV / 2)) * CAMERA_MARGIN
    # the camera node is rotated +90 deg about x (three.js y up): world (x, y, z) -> local (x, z, -y)
    cmds.append(_set_property("/Cameras/default/rotated/<object>", "position",
                              [float(d[0]), float(d[2]), float(-d[1])]))

    # the animation
    scene.frames, scene.duration = len(times), float(times[-1] - times[0])
    scene.fps = (len(times) - 1) / scene.duration if scene.duration > 0 else 0.0
    cmds.append(_animation_command(joint_path, poses, times - times[0]))
    return scene


def _floor_grid(lo: np.ndarray, hi: np.ndarray, step: float = GRID_STEP) -> np.ndarray:
    """(2k, 3) end points of a square grid on the floor z = 0 around the cell's footprint [m]."""
    a = np.floor((min(lo[0], lo[1], -0.5) - 0.5) / step) * step
    b = np.ceil((max(hi[0], hi[1], 0.5) + 0.5) / step) * step
    ticks = np.arange(a, b + step / 2, step)
    segs = [((t, a, 0.0), (t, b, 0.0)) for t in ticks] + [((a, t, 0.0), (b, t, 0.0)) for t in ticks]
    return np.array(segs, dtype=float).reshape(-1, 3)


def _link_segments(cell_model, trajectory) -> np.ndarray:
    """(2k, 3) segment end points of the TCP path during link moves [m] (at most ~2000 samples)."""
    links = np.asarray(trajectory.pass_index) < 0
    idx = np.flatnonzero(links)
    step = max(1, len(idx) // 2000)
    keep = idx[::step]
    P = cell_model.tcp_poses(np.asarray(trajectory.q)[keep])[:, :3, 3]
    # join consecutive kept samples that belong to the same link move
    same = np.diff(keep) <= step
    a, b = P[:-1][same], P[1:][same]
    return np.stack([a, b], axis=1).reshape(-1, 3)


def _animation_command(joint_path: dict, poses: np.ndarray, times: np.ndarray) -> dict:
    """set_animation: position and quaternion tracks per joint node, times in seconds (fps = 1)."""
    tt = _typed(times)
    animations = []
    for j, path in joint_path.items():
        pos = poses[:, j, :3, 3]
        quat = _quaternions(poses[:, j, :3, :3])
        tracks = [
            {"name": ".position", "type": "vector3", "times": tt, "values": _typed(pos.ravel())},
            {"name": ".quaternion", "type": "quaternion", "times": tt, "values": _typed(quat.ravel())},
        ]
        animations.append({"path": path, "clip": {"fps": 1, "name": "default", "tracks": tracks}})
    return {"type": "set_animation", "path": "", "animations": animations,
            "options": {"play": True, "repetitions": float("inf")}}


# --------------------------------------------------------------------------- standalone page


def _main_min_js() -> str:
    """meshcat's viewer bundle, found without importing meshcat (its import pulls in IPython,
    tornado and zmq: ~0.15 s)."""
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise RobotpolishError("meshcat is not installed: pip install meshcat")
    root = Path(list(spec.submodule_search_locations)[0])
    return (root / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


def encode_commands(commands: Iterable[dict]) -> list[str]:
    """Each command msgpack-encoded (as meshcat's server does) and base64-encoded."""
    return [base64.b64encode(umsgpack.packb(c)).decode("ascii") for c in commands]


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; background: rgb({bg}); }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#info {{ position: absolute; left: 8px; top: 8px; max-width: 28em; padding: 6px 10px; font: 12px/1.4 sans-serif;
        color: #e8e8e8; background: rgba(0, 0, 0, 0.45); border-radius: 4px; }}
#info h1 {{ font-size: 14px; margin: 0 0 4px 0; }}
#info .sw {{ display: inline-block; width: 10px; height: 10px; margin-right: 4px; vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="info">
<h1>{title}</h1>
<div>{summary}</div>
<div>{legend}</div>
<div>{markers}</div>
<div style="opacity: 0.8">Drag to orbit, scroll to zoom. Open Controls (top right) &rarr; Animations for
play / pause / time. {frames_note}</div>
</div>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [
{commands}
];
for (var i = 0; i < commands.length; i++) {{
  var s = atob(commands[i]);
  var bytes = new Uint8Array(s.length);
  for (var k = 0; k < s.length; k++) bytes[k] = s.charCodeAt(k);
  viewer.handle_command_bytearray(bytes);
}}
commands = null;
</script>
</body>
</html>
"""


def render_html(scene: Scene, title: str) -> str:
    """The standalone page of a scene (meshcat's viewer script and the commands embedded)."""
    esc = html.escape
    legend = " ".join(f'<span class="sw" style="background:#{c:06x}"></span>{esc(n)}' for n, c in scene.legend)
    marks = ""
    if scene.markers:
        items = "; ".join(esc(m.label) for m in scene.markers[:20])
        more = f" and {len(scene.markers) - 20} more" if len(scene.markers) > 20 else ""
        marks = (f'<span class="sw" style="background:#{MARKER_COLOUR:06x}"></span>'
                 f'{len(scene.markers)} marked: {items}{more}')
    summary = f"program {scene.duration:.1f} s"
    note = (f"Animation: {scene.frames} frames at {scene.fps:.3g} frames/s of program time "
            f"(the trajectory subsampled to at most {scene.fps_cap:g} frames/s and {scene.max_frames} frames), "
            "real-time playback, looped.")
    commands = list(scene.commands) + [_set_property("/Background", "visible", False)]
    return _PAGE.format(title=esc(title), bg=",".join(map(str, BACKGROUND)), summary=esc(summary), legend=legend,
                        markers=marks, frames_note=esc(note), mainminjs=_main_min_js(),
                        commands=",\n".join(f'"{s}"' for s in encode_commands(commands)))


def write_view_html(path, cell_model, trajectory, toolpath, *, markers=None, max_frames: int = DEFAULT_MAX_FRAMES,
                    fps: float = DEFAULT_FPS, title: str | None = None) -> Path:
    """Write the scene and the animated trajectory as one standalone HTML page (no server needed).

    The page embeds meshcat's viewer script (``meshcat/viewer/dist/main.min.js``, ~0.85 MB), the
    robot meshes (float32 vertices, 16-bit indices; ~1.4 MB for a UR10) and the animation:
    6 joint poses per frame as float32 (~0.2 kB per frame, base64 adds a third). Frames are taken
    every ``1 / min(fps, (max_frames - 1) / duration)`` seconds of the program, so a long
    program gets fewer frames per second instead of a larger page; between frames the viewer
    interpolates the joint poses. The page says how it was subsampled.

    Args:
        path: output file (``.html``).
        cell_model, trajectory, toolpath, markers: see :func:`build_scene`.
        max_frames: frame count cap; fps: frame rate cap [frames/s].
        title: page title (default: the cell's name).

    Returns:
        the path written.
    """
    text = view_html(cell_model, trajectory, toolpath, markers=markers, max_frames=max_frames, fps=fps, title=title)
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    log.info("view: %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path


def view_html(cell_model, trajectory, toolpath, *, markers=None, max_frames: int = DEFAULT_MAX_FRAMES,
              fps: float = DEFAULT_FPS, title: str | None = None, geometry: list[dict] | None = None) -> str:
    """The text of :func:`write_view_html`'s page (``geometry``: see :func:`build_scene`)."""
    scene = build_scene(cell_model, trajectory, toolpath, markers=markers, fps=fps, max_frames=max_frames,
                        geometry=geometry)
    log.info("view: %d frames at %.3g fps", scene.frames, scene.fps)
    return render_html(scene, title or f"robotpolish — {cell_model.cell.name}")


# --------------------------------------------------------------------------- live viewer


class Viewer:
    """A live meshcat viewer of one scene.

    Attributes:
        url: the page to open in a browser (``http://127.0.0.1:<port>/static/``).
        zmq_url: the server's command socket (``tcp://127.0.0.1:<port>``).
        vis: the ``meshcat.Visualizer`` connected to it, to add to the scene.
        process: the meshcat-server subprocess this viewer started (None when it connected to
            an existing server).
        scene: the :class:`Scene` sent.
    """

    def __init__(self, vis, url: str, zmq_url: str, process, scene: Scene):
        self.vis, self.url, self.zmq_url, self.process, self.scene = vis, url, zmq_url, process, scene

    def close(self, timeout: float = 5.0) -> None:
        """Close the connection and stop the server this viewer started (kill, then wait)."""
        window = getattr(self.vis, "window", None)
        sock = getattr(window, "zmq_socket", None)
        if sock is not None:
            sock.close(linger=0)
        p = self.process
        if p is not None and p.poll() is None:
            p.kill()
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:  # pragma: no cover - kill is not ignorable
                log.warning("meshcat-server (pid %d) did not exit", p.pid)
        if p is not None and p.stdout is not None:
            p.stdout.close()

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<Viewer {self.url}>"


# meshcat 0.3.2's server binds its ZMQ socket to 127.0.0.1 but its web server to every interface
# (``Application.listen(port)`` without an address): this launcher pins the web server to loopback.
_SERVER = """
import tornado.web
from meshcat.servers import zmqserver
_listen = tornado.web.Application.listen
def listen(self, port, address=None, **kwargs):
    return _listen(self, port, address="127.0.0.1", **kwargs)
tornado.web.Application.listen = listen
bridge = zmqserver.ZMQWebSocketBridge(host="127.0.0.1")
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


def _start_server() -> tuple[subprocess.Popen, str, str]:
    """Start a meshcat server bound to 127.0.0.1 only: (process, zmq url, web url)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(meshcat().__file__).resolve().parent.parent),
                                                      env.get("PYTHONPATH")]))
    p = subprocess.Popen([sys.executable, "-u", "-c", _SERVER], stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, env=env, start_new_session=True)
    zmq_url = web_url = None
    while zmq_url is None or web_url is None:
        line = p.stdout.readline().decode("utf-8", "replace").strip()
        if not line and p.poll() is not None:
            raise RuntimeError(f"meshcat-server exited with status {p.returncode} before it was ready")
        if line.startswith("zmq_url="):
            zmq_url = line.split("=", 1)[1]
        elif line.startswith("web_url="):
            web_url = line.split("=", 1)[1]
    return p, zmq_url, web_url


def open_viewer(cell_model, trajectory, toolpath, *, markers=None, zmq_url: str | None = None,
                fps: float = DEFAULT_FPS, max_frames: int = 20000, quiet: bool = False) -> Viewer:
    """Show the cell and the animated trajectory in a live meshcat viewer.

    Starts a meshcat server on 127.0.0.1 (or connects to ``zmq_url``), sends the scene of
    :func:`build_scene` and prints the URL to open (unless ``quiet``). No display is needed:
    the scene is rendered by the browser that opens the URL. Close with :meth:`Viewer.close`
    (or use the viewer as a context manager).

    Args:
        cell_model, trajectory, toolpath, markers: see :func:`build_scene`.
        zmq_url: an existing meshcat server's ZMQ URL; None starts a new server.
        fps, max_frames: animation subsampling, as in :func:`write_view_html`.
        quiet: do not print the URL.
    """
    scene = build_scene(cell_model, trajectory, toolpath, markers=markers, fps=fps, max_frames=max_frames)
    process = None
    if zmq_url is None:
        process, zmq_url, _ = _start_server()
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL itself
            vis = meshcat().Visualizer(zmq_url=zmq_url)
        viewer = Viewer(vis, vis.url(), zmq_url, process, scene)
        for c in scene.commands:
            vis.window.send(_Command(c))
    except BaseException:
        if process is not None:
            process.kill()
            process.wait()
        raise
    if not quiet:
        print(f"meshcat viewer: {viewer.url}", flush=True)
    log.info("view: live viewer at %s (%d frames)", viewer.url, scene.frames)
    return viewer
