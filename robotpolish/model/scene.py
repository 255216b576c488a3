"""The cell model: robot + tool + workpiece + obstacles as one Pinocchio/coal model.

:func:`build_cell_model` turns a :class:`~robotpolish.cell.spec.Cell` into a :class:`CellModel`:

- ``urdf_text``: the robot URDF (absolute mesh paths) with a root link ``world``, a fixed joint
  ``world_to_base`` to the robot's root link at ``cell.robot.base``, and a link ``tcp`` on a fixed
  joint ``tool_mount`` from the flange at ``cell.tool.mount``. placo loads it with
  ``placo.RobotWrapper("", 0, urdf_text)``; Pinocchio with ``pin.buildModelFromXML``.
- ``model`` (fixed base, nq = 6, joints in ``robot.joints`` order), ``data``, ``visual_model``,
  ``collision_model``, ``collision_data``, ``tcp_frame``.
- Collision geometry: robot links (URDF primitives; meshes replaced by their convex hulls for
  speed), the tool (abrasive, holder, spindle body, and a bracket box from the flange to the
  spindle body when they do not touch), the workpiece as its real surface, every obstacle.
- Pair kinds: ``process`` (abrasive <-> workpiece: allowed contact), ``environment`` (moving
  bodies <-> obstacles and, except the abrasive, <-> workpiece), ``self`` (robot links <-> each
  other and <-> tool bodies, minus adjacent and disabled pairs).

Frames: the tool frame's z axis is the spindle axis, pointing from the free end of the abrasive
into the spindle; its origin (the TCP) is at mid-length of the abrasive.

Part in hand (``tool.pose`` and ``workpiece.mount``: the robot holds the part against a spindle
fixed in the cell): the URDF's ``tcp`` link hangs from ``world`` at ``cell.tool.pose`` (fixed
joint ``tool_mount``) and a link ``part`` from the flange at ``cell.workpiece.mount`` (fixed joint
``part_mount``). The workpiece and a fixture box from the flange to the part ride on the flange
joint; the abrasive, holder and spindle body are world obstacles. The toolpath is in the part
frame, and :meth:`CellModel.tcp_poses` gives the fixed tool's pose *in the moving part's frame*,
so everything that compares FK with the toolpath (the IK's accuracy, the reach check, the
analysis) reads the same relative motion as for a tool on the flange. Pair kinds: ``process``
(abrasive <-> workpiece), ``environment`` (every moving body, the part and fixture included,
<-> obstacles and the fixed tool bodies), ``self`` (robot links <-> each other and <-> the part
and fixture, minus adjacent and disabled pairs).
"""

from __future__ import annotations

import logging
import math
import weakref
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from robotpolish.cell.spec import Cell, ObstacleSpec, Pose, SurfaceSpec
from robotpolish.errors import RobotError
from robotpolish.model.robots import RobotDefinition, flange_reach, load_robot
from robotpolish.model.robots import urdf_text as robot_urdf_text
from robotpolish.model.surfaces import make_surface, read_mesh

log = logging.getLogger(__name__)

TCP_FRAME = "tcp"
PART_FRAME = "part"  # part frame on the flange of a part-in-hand cell
WORLD = "world"
FIXTURE_GAP = 0.001  # [m] the fixture box stops this short of the part's bounding box
PLANE_THICKNESS = 0.01  # [m] slab below a plane surface (the part's body, for collision)
BRACKET_WIDTH = 0.06  # [m] square section of the flange-to-spindle bracket box
BRACKET_MIN_GAP = 0.005  # [m] no bracket when the spindle body is closer than this to the flange
PAIR_KINDS = ("process", "environment", "self")
#: rotation axes of Pinocchio's axis-aligned revolute joints (:meth:`CellModel.joint_frames`)
_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}

_COLOURS = {
    "tool:abrasive": (0.55, 0.35, 0.2, 1.0),
    "tool:holder": (0.7, 0.7, 0.72, 1.0),
    "tool:spindle": (0.2, 0.25, 0.35, 1.0),
    "tool:bracket": (0.45, 0.45, 0.5, 1.0),
    "workpiece": (0.35, 0.6, 0.85, 1.0),
    "workpiece:fixture": (0.45, 0.45, 0.5, 1.0),
    "obstacle": (0.6, 0.6, 0.6, 0.6),
}


@dataclass(frozen=True, eq=False)
class CellModel:
    """Robot, tool, workpiece and obstacles of one cell, ready for IK, timing, checks and views.

    Attributes:
        cell: the cell it was built from.
        robot: the robot definition.
        urdf_text: robot URDF + ``world`` root + ``tcp`` link (absolute mesh paths).
        model, data: Pinocchio model (fixed base, nq = 6, joint order = ``robot.joints``) and data.
        visual_model: robot visuals plus tool, workpiece and obstacles; loaded on first use (the
            robot's visual meshes take ~0.35 s to read and only the views need them).
        collision_model, collision_data: collision geometry and its data (process pairs inactive).
        tcp_frame: frame id of ``tcp``; tcp_frame_name: ``"tcp"``.
        pairs: (geometry id, geometry id) per collision pair, index i = ``collisionPairs[i]``.
        pair_kinds: ``process`` | ``environment`` | ``self`` per pair.
        pair_names: (name, name) per pair: link names, ``tool:<body>``, ``workpiece``,
            ``obstacle:<name>``.
        geometry_names: the same naming per geometry object.
        abrasive_geometry, workpiece_geometry: geometry ids of the abrasive and of the workpiece
            in ``collision_model``.
        workpiece_hull: convex hull of a mesh workpiece (coal convex), None otherwise.
        part_frame: frame id of ``part`` (the part frame on the flange) in a part-in-hand cell,
            -1 otherwise (:attr:`in_hand`).
        fixture_geometry: geometry id of the part's fixture (part in hand), -1 otherwise.
    """

    cell: Cell
    robot: RobotDefinition
    urdf_text: str
    model: pin.Model
    data: pin.Data
    collision_model: pin.GeometryModel
    collision_data: pin.GeometryData
    tcp_frame: int
    pairs: list
    pair_kinds: list
    pair_names: list
    geometry_names: list
    tcp_frame_name: str = TCP_FRAME
    _distance_data: pin.GeometryData = field(default=None, repr=False)
    _process_pairs: np.ndarray = field(default=None, repr=False)
    _checked_pairs: np.ndarray = field(default=None, repr=False)
    #: geometry ids of the abrasive and of the workpiece in ``collision_model``
    abrasive_geometry: int = field(default=-1, repr=False)
    workpiece_geometry: int = field(default=-1, repr=False)
    _collision_results: list = field(default=None, repr=False)  # live references into collision_data
    _distance_results: list = field(default=None, repr=False)  # live references into _distance_data
    _visual_extras: tuple = field(default=(), repr=False)  # (name, joint, frame, placement, shape, colour)
    #: convex hull of a mesh workpiece (None otherwise): its distance to a body is a lower bound of
    #: the mesh's (the hull contains the mesh), ~20x cheaper to compute; see :meth:`hull_distance`
    workpiece_hull: object = field(default=None, repr=False)
    _visual: list = field(default_factory=list, repr=False)  # the visual model once loaded
    part_frame: int = -1
    fixture_geometry: int = field(default=-1, repr=False)

    @property
    def in_hand(self) -> bool:
        """True when the robot holds the part against a fixed tool (``workpiece.mount``)."""
        return self.part_frame >= 0

    @property
    def tool_world(self) -> np.ndarray:
        """(4, 4) world pose of a fixed tool (part in hand); raises for a tool on the flange."""
        if not self.in_hand:
            raise ValueError("the tool moves with the flange: no fixed world pose")
        return self.model.frames[self.tcp_frame].placement.homogeneous

    @property
    def toolpath_frame(self) -> tuple[int, np.ndarray]:
        """Where the toolpath's frame is: (joint id, (4, 4) placement in that joint's frame). The
        world (joint 0) at the workpiece pose for a tool on the flange; the flange's joint at the
        part frame for a part in hand (the toolpath moves with the part)."""
        if self.in_hand:
            f = self.model.frames[self.part_frame]
            return int(f.parentJoint), f.placement.homogeneous
        return 0, self.cell.workpiece.pose.matrix

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Robot visuals (the URDF's meshes) plus tool, workpiece and obstacles."""
        if not self._visual:
            try:
                # the view needs the triangles only: the plain OBB hierarchy builds fastest among
                # those coal hands back as a mesh (0.3 s instead of 0.43 s for the UR10's meshes)
                vm = pin.buildGeomFromUrdfString(self.model, self.urdf_text, pin.VISUAL, None, [],
                                                 coal.MeshLoader(coal.BV_OBB))
            except (RuntimeError, ValueError) as exc:
                raise RobotError(f"Pinocchio cannot load the robot's visual meshes: {exc}", self.robot.urdf) from None
            for name, joint, frame, placement, shape, colour in self._visual_extras:
                go = pin.GeometryObject(name, joint, frame, placement, shape)
                go.meshColor = np.array(colour, dtype=float)
                vm.addGeometryObject(go)
            self._visual.append(vm)
        return self._visual[0]

    # ------------------------------------------------------------------ kinematics

    @property
    def home(self) -> np.ndarray:
        """(6,) home configuration [rad]: the cell's, else the robot file's."""
        h = self.cell.robot.home
        return np.array(self.robot.home if h is None else h, dtype=float)

    def tcp_pose(self, q) -> np.ndarray:
        """(4, 4) TCP pose in the toolpath frame at joint angles ``q`` (6,) [rad]: the world (cell)
        frame for a tool on the flange, the moving part's frame for a part in hand (the fixed
        tool seen from the part)."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        if self.in_hand:
            P = pin.updateFramePlacement(self.model, self.data, self.part_frame)
            return (P.inverse() * self.model.frames[self.tcp_frame].placement).homogeneous
        return pin.updateFramePlacement(self.model, self.data, self.tcp_frame).homogeneous

    def tcp_poses(self, Q) -> np.ndarray:
        """(n, 4, 4) TCP poses in the toolpath frame (as :meth:`tcp_pose`) for joint rows ``Q``
        (n, 6) [rad], all rows at once.

        :meth:`joint_frames` and the frame's placement, from 16 rows on; checked against
        Pinocchio on a few rows, which it falls back to row by row for fewer rows, other joint
        types or any disagreement above 1e-12 m / rad. Part in hand: ``part(q)^-1 @ tool``.
        """
        if not self.in_hand:
            return self.frame_poses(self.tcp_frame, Q)
        P = self.frame_poses(self.part_frame, Q)
        out = np.zeros_like(P)
        out[:, :3, 3], out[:, :3, :3] = self._tool_seen_from_part(P[:, :3, :3].transpose(0, 2, 1), P[:, :3, 3])
        out[:, 3, 3] = 1.0
        return out

    def _tool_seen_from_part(self, RpT: np.ndarray, pp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fixed TCP (part in hand) in the part frames of world rotations ``RpT`` (n, 3, 3),
        transposed, and origins ``pp`` (n, 3) [m]: ``(R_p^T (p_tcp - p_p) (n, 3), R_p^T R_tcp (n, 3, 3))``."""
        tool = self.model.frames[self.tcp_frame].placement
        return np.einsum("nij,nj->ni", RpT, tool.translation[None, :] - pp), RpT @ tool.rotation

    def world_tcp_poses(self, Q) -> np.ndarray:
        """(n, 4, 4) TCP poses in the world frame for joint rows ``Q`` (n, 6) [rad] (the fixed
        tool's pose on every row for a part in hand)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if self.in_hand:
            return np.broadcast_to(self.tool_world, (len(Q), 4, 4)).copy()
        return self.frame_poses(self.tcp_frame, Q)

    def frame_poses(self, frame: int, Q) -> np.ndarray:
        """(n, 4, 4) world poses of model frame ``frame`` (id) for joint rows ``Q`` (n, 6) [rad],
        vectorised from 16 rows on (see :meth:`tcp_poses`; only the joints the frame hangs from are
        composed)."""
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        chain = _revolute_chain(self.model) if len(Q) >= 16 else None
        if chain is None:
            return self._frame_poses_pinocchio(frame, Q)
        f = self.model.frames[frame]
        jf = f.parentJoint
        keep = _ancestors(self.model, jf)
        n = len(Q)
        out = np.empty((n, 4, 4))
        out[:, 3] = (0.0, 0.0, 0.0, 1.0)
        FRt, Ft = np.ascontiguousarray(f.placement.rotation.T), np.array(f.placement.translation)
        QT = np.ascontiguousarray(Q.T)
        for a in range(0, n, _FK_CHUNK):
            b = min(n, a + _FK_CHUNK)
            R, p = _compose(chain, QT[:, a:b], keep)
            if R[jf] is None:  # a frame on the world
                out[a:b, :3, :3] = f.placement.rotation
                out[a:b, :3, 3] = Ft
                continue
            _place(FRt, Ft, R[jf], p[jf], out[a:b, :3, :3].transpose(1, 2, 0), out[a:b, :3, 3].T)
        rows = np.unique(np.r_[0, n - 1, np.linspace(0, n - 1, 8).astype(int)])
        if np.abs(self._frame_poses_pinocchio(frame, Q[rows]) - out[rows]).max() > 1e-12:
            log.warning("vectorised forward kinematics disagree with Pinocchio; using Pinocchio row by row")
            return self._frame_poses_pinocchio(frame, Q)
        return out

    def _frame_poses_pinocchio(self, frame: int, Q: np.ndarray) -> np.ndarray:
        """:meth:`frame_poses` by Pinocchio, row by row (``Q`` (n, 6) contiguous floats [rad])."""
        out = np.empty((len(Q), 4, 4))
        m, d = self.model, self.data
        fk, upd = pin.forwardKinematics, pin.updateFramePlacement
        for k in range(len(Q)):
            fk(m, d, Q[k])
            out[k] = upd(m, d, frame).homogeneous
        return out

    def joint_frames(self, Q):
        """World rotations and origins of every joint of the model for joint rows ``Q`` (n, nq)
        [rad], composed for all rows at once (revolute joints: the model's own joint placements
        and axes; see :func:`_compose`): ``(Rs, ps)``, lists over the joints of (n, 3, 3) and
        (n, 3) [m] arrays, index 0 the world; None for other joint types."""
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        chain = _revolute_chain(self.model)
        if chain is None:
            return None
        n, nj = len(Q), self.model.njoints
        Rs = [np.broadcast_to(np.eye(3), (n, 3, 3))] + [np.empty((n, 3, 3)) for _ in range(1, nj)]
        ps = [np.zeros((n, 3))] + [np.empty((n, 3)) for _ in range(1, nj)]
        keep = frozenset(range(1, nj))
        QT = np.ascontiguousarray(Q.T)
        for a in range(0, n, _FK_CHUNK):
            b = min(n, a + _FK_CHUNK)
            R, p = _compose(chain, QT[:, a:b], keep)
            for k in range(1, nj):
                Rs[k][a:b] = R[k].transpose(2, 0, 1)
                ps[k][a:b] = p[k].T
        return Rs, ps

    def tcp_jacobians(self, Q):
        """TCP poses and tool Jacobians of joint rows ``Q`` (n, 6) [rad], all rows at once:
        ``(positions (n, 3) [m], rotations (n, 3, 3), J (n, 6, 6))`` in the toolpath frame (as
        :meth:`tcp_poses`), ``J`` LOCAL_WORLD_ALIGNED there (linear rows [m/rad] at the TCP, then
        angular rows); None for other joint types.

        Tool on the flange: world frame, as Pinocchio's ``getFrameJacobian``: column ``k`` is
        ``(w_k x (p_tcp - p_k), w_k)`` with ``w_k`` the joint's world axis (the frames of
        :func:`_compose`, chunk by chunk). Part in hand: the fixed TCP seen from the moving part
        frame ``(R_p, p_p)``, ``r = R_p^T (p_tcp - p_p)``, ``R = R_p^T R_tcp``; the part's point at
        the TCP moves with ``w_k x (p_tcp - p_k)``, so the TCP moves in the part frame with the
        opposite, column ``k`` being ``-R_p^T (w_k x (p_tcp - p_k), w_k)``."""
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        chain = _revolute_chain(self.model)
        if chain is None:
            return None
        m = self.model
        f = m.frames[self.part_frame if self.in_hand else self.tcp_frame]  # the frame that moves
        jf = int(f.parentJoint)
        keep = _ancestors(m, jf)
        FRt, Ft = np.ascontiguousarray(f.placement.rotation.T), np.array(f.placement.translation)
        n = len(Q)
        P, R = np.empty((3, n)), np.empty((3, 3, n))
        J6 = np.zeros((m.nv, 6, n))  # [column, row, waypoint]
        # the point the columns are taken at: the TCP on the flange, or the fixed TCP in the world
        fixed = np.array(m.frames[self.tcp_frame].placement.translation)[:, None] if self.in_hand else None
        QT = np.ascontiguousarray(Q.T)
        for a in range(0, n, _FK_CHUNK):
            b = min(n, a + _FK_CHUNK)
            Rk, pk = _compose(chain, QT[:, a:b], keep)
            _place(FRt, Ft, Rk[jf], pk[jf], R[:, :, a:b], P[:, a:b])
            pt = P[:, a:b] if fixed is None else fixed
            for k in keep:
                _, iq, ax, skew = chain[k - 1][:4]
                w = Rk[k][:, ax] if ax >= 0 else np.einsum("rkc,k->rc", Rk[k], skew[2])  # the world axis
                r = pt - pk[k]
                col = J6[iq, :, a:b]
                col[0] = w[1] * r[2] - w[2] * r[1]
                col[1] = w[2] * r[0] - w[0] * r[2]
                col[2] = w[0] * r[1] - w[1] * r[0]
                col[3:] = w
        J = J6.transpose(2, 1, 0)
        if fixed is None:
            return P.T, R.transpose(2, 0, 1), J
        RpT = R.transpose(2, 1, 0)  # (n, 3, 3): the part frame's rotations, transposed
        Jr = np.empty_like(J)
        Jr[:, :3] = -(RpT @ J[:, :3])
        Jr[:, 3:] = -(RpT @ J[:, 3:])
        return (*self._tool_seen_from_part(RpT, P.T), Jr)

    def joint_steps(self, Q):
        """How far every joint frame moves between consecutive joint rows ``Q`` (n, nq) [rad]:
        ``(d_origin, d_rot)``, both (njoints, n-1): the distance between the joint's origins [m]
        and the spectral norm of the difference of its world rotations, ``|R_k+1 - R_k|_F / sqrt(2)``
        [-] (the two nonzero singular values of a rotation difference are equal); row 0 (the
        world) zeros. The frames of :meth:`joint_frames`, never stored whole; None for other joint
        types."""
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        chain = _revolute_chain(self.model)
        if chain is None:
            return None
        n, nj = len(Q), self.model.njoints
        d_origin, d_rot = np.zeros((nj, max(n - 1, 0))), np.zeros((nj, max(n - 1, 0)))
        keep = frozenset(range(1, nj))
        QT = np.ascontiguousarray(Q.T)
        for a in range(0, n - 1, _FK_CHUNK):
            b = min(n - 1, a + _FK_CHUNK)  # intervals a .. b-1: rows a .. b
            R, p = _compose(chain, QT[:, a: b + 1], keep)
            for k in range(1, nj):
                dp = np.diff(p[k], axis=1)
                d_origin[k, a:b] = np.sqrt(np.einsum("rc,rc->c", dp, dp))
                dR = np.diff(R[k], axis=2).reshape(9, -1)
                d_rot[k, a:b] = np.sqrt(np.einsum("rc,rc->c", dR, dR)) / math.sqrt(2.0)
        return d_origin, d_rot

    def frame_pose(self, name: str, q) -> np.ndarray:
        """(4, 4) pose of any model frame (e.g. the flange) in the world frame [m]."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.model.getFrameId(name)].homogeneous

    # ------------------------------------------------------------------ collisions

    def collisions(self, q) -> list[int]:
        """Indices of the pairs in collision at ``q`` (6,) [rad], process pairs excluded."""
        m, d, gm, gd = self.model, self.data, self.collision_model, self.collision_data
        q = np.asarray(q, dtype=float)
        reset_gjk_guesses(gd.collisionRequests)
        if not pin.computeCollisions(m, d, gm, gd, q, True):  # fast path: nothing collides
            return []
        pin.computeCollisions(m, d, gm, gd, q, False)
        res = self._collision_results
        return [i for i in self._checked_pairs if res[i].isCollision()]

    def in_collision(self, q) -> bool:
        """True when any non-process pair collides at ``q`` (stops at the first hit)."""
        reset_gjk_guesses(self.collision_data.collisionRequests)
        return bool(pin.computeCollisions(self.model, self.data, self.collision_model, self.collision_data,
                                          np.asarray(q, dtype=float), True))

    def first_collision(self, Q) -> tuple[int, list[int]] | None:
        """First row of ``Q`` (n, 6) [rad] in collision and its pair indices, or None if none is."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        m, d, gm, gd = self.model, self.data, self.collision_model, self.collision_data
        for k in range(len(Q)):
            reset_gjk_guesses(gd.collisionRequests)
            if pin.computeCollisions(m, d, gm, gd, Q[k], True):
                return k, self.collisions(Q[k])
        return None

    def distances(self, q) -> np.ndarray:
        """(n_pairs,) minimum distance per pair [m] at ``q``; <= 0 when penetrating (as coal reports).

        Every pair is computed, process pairs included (their value is the abrasive's distance to
        the workpiece; see :meth:`process_interference` for the interference depth).
        """
        reset_gjk_guesses(self._distance_data.distanceRequests)
        pin.computeDistances(self.model, self.data, self.collision_model, self._distance_data,
                             np.asarray(q, dtype=float))
        return np.fromiter((r.min_distance for r in self._distance_results), float, len(self.pairs))

    def min_distance(self, q, kinds=("environment", "self")) -> tuple[float, int]:
        """(smallest distance [m], pair index) over the pairs of the given kinds at ``q``."""
        d = self.distances(q)
        mask = np.isin(self.pair_kinds, kinds)
        if not mask.any():
            return float("inf"), -1
        i = int(np.flatnonzero(mask)[np.argmin(d[mask])])
        return float(d[i]), i

    def describe_pair(self, i: int) -> str:
        a, b = self.pair_names[i]
        return f"{a} <-> {b} ({self.pair_kinds[i]})"

    # ------------------------------------------------------------------ process

    def process_interference(self, q) -> float:
        """Depth [m] of the abrasive cylinder in the workpiece surface at ``q`` (0 when apart).

        Plane, cylinder and sphere surfaces: exact for the flank contact of a cylinder (depth
        measured along the surface normal at the contact). Mesh surfaces: the largest
        penetration depth of coal's contacts between the abrasive and the mesh triangles.
        """
        T = self.tcp_pose(q)
        W = self.cell.workpiece.pose.matrix
        Wi = np.linalg.inv(W)
        c = Wi[:3, :3] @ T[:3, 3] + Wi[:3, 3]
        a = Wi[:3, :3] @ T[:3, 2]
        tool = self.cell.tool
        return _interference(self.cell.workpiece.surface, c, a, tool.radius, tool.length / 2, self)

    def hull_distance(self, geometry: int, gdata: pin.GeometryData, workpiece=None) -> float:
        """Distance [m] from geometry ``geometry`` to the convex hull of a mesh workpiece: a lower
        bound of its distance to the mesh (the hull contains the mesh; equal on convex parts),
        ~20x cheaper. Placements from ``gdata`` (``pin.updateGeometryPlacements`` first);
        ``workpiece``: the workpiece's placement in them, :meth:`hull_placement` (read from
        ``gdata`` when not given)."""
        go = self.collision_model.geometryObjects[geometry]
        req, res = _HULL_QUERY
        res.clear()
        oMg = gdata.oMg
        if workpiece is None:
            workpiece = _to_coal(oMg[self.workpiece_geometry])
        return float(coal.distance(self.workpiece_hull, workpiece, go.geometry, _to_coal(oMg[geometry]), req, res))

    def hull_placement(self, gdata: pin.GeometryData):
        """The workpiece's placement in ``gdata`` as :meth:`hull_distance` takes it (a coal transform)."""
        return _to_coal(gdata.oMg[self.workpiece_geometry])

    def _mesh_interference(self) -> float:
        gm, gd = self.collision_model, self.collision_data
        ga, gw = gm.geometryObjects[self.abrasive_geometry], gm.geometryObjects[self.workpiece_geometry]
        req = coal.CollisionRequest()
        req.enable_contact = True
        req.num_max_contacts = 64
        res = coal.CollisionResult()
        coal.collide(ga.geometry, _to_coal(gd.oMg[self.abrasive_geometry]), gw.geometry,
                     _to_coal(gd.oMg[self.workpiece_geometry]), req, res)
        if not res.isCollision():
            return 0.0
        return float(max(abs(c.penetration_depth) for c in res.getContacts()))

    # ------------------------------------------------------------------ clearance (planning)

    def clearance(self, Q, kinds=("environment", "self")) -> tuple[np.ndarray, np.ndarray]:
        """Smallest distance over the pairs of the given kinds per configuration row, for planning.

        Args:
            Q: (n, 6) joint rows [rad].
            kinds: pair kinds counted (process pairs are never counted).

        Returns:
            clearance (n,) [m] (<= 0: a pair penetrates), pair (n,) index of the pair that binds
            (-1 where none is counted). Coal distances on a copy of the collision model in which a
            mesh workpiece is replaced by its convex hull (a lower bound of the mesh's distance,
            ~3x cheaper here), so the figure is never above the true clearance. GJK warm starts
            are not reset (not a verdict: the checks decide).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        gm, gd = _clearance_data(self, tuple(kinds))
        m, d = self.model, self.data
        out = np.full(len(Q), np.inf)
        which = np.full(len(Q), -1, dtype=int)
        results = gd.distanceResults
        n_pairs = len(self.pairs)
        for k in range(len(Q)):
            i = pin.computeDistances(m, d, gm, gd, Q[k])
            if i < n_pairs:
                out[k], which[k] = results[i].min_distance, i
        return out, which

    def abrasive_distance(self, Q) -> np.ndarray:
        """(n,) distance [m] of the abrasive to the workpiece per joint row ``Q`` (n, 6) [rad]
        (<= 0 in contact); a mesh workpiece by its convex hull (a lower bound). For planning: where
        it is > 0 the abrasive cannot plunge, elsewhere :meth:`process_interference` says how deep."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = np.full(len(Q), np.inf)
        if not len(self._process_pairs):
            return out
        p = int(self._process_pairs[0])
        gm, gd = _clearance_data(self, ("environment", "self"))
        m, d = self.model, self.data
        for k in range(len(Q)):
            pin.updateGeometryPlacements(m, d, gm, gd, Q[k])
            out[k] = pin.computeDistance(gm, gd, p).min_distance
        return out

    def collides(self, Q) -> np.ndarray:
        """(n,) whether any environment or self pair collides at each joint row ``Q`` (n, 6) [rad]
        (coal, the real workpiece; process pairs excluded), for planning: a GeometryData of its
        own, GJK warm starts not reset (not a verdict: the checks decide). ~8 us a row on hulls."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        per = _CLEARANCE_DATA.setdefault(self, {})
        if "collides" not in per:
            gd = pin.GeometryData(self.collision_model)
            for i in self._process_pairs:
                gd.deactivateCollisionPair(int(i))
            per["collides"] = gd
        gd = per["collides"]
        m, d, gm = self.model, self.data, self.collision_model
        return np.fromiter((pin.computeCollisions(m, d, gm, gd, q, True) for q in Q), bool, len(Q))

_CLEARANCE_DATA: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _clearance_data(cm: CellModel, kinds: tuple) -> tuple[pin.GeometryModel, pin.GeometryData]:
    """The collision model and data of :meth:`CellModel.clearance` (built once per cell model and
    kinds): a copy of ``cm.collision_model`` with a mesh workpiece replaced by its convex hull, and
    its data with only the pairs of ``kinds`` active (never the process pairs)."""
    per = _CLEARANCE_DATA.setdefault(cm, {})
    if kinds not in per:
        gm = cm.collision_model
        if cm.workpiece_hull is not None:
            gm = gm.copy()
            gm.geometryObjects[cm.workpiece_geometry].geometry = cm.workpiece_hull
        gd = pin.GeometryData(gm)  # after the replacement: its distance functors follow the shapes
        for i in range(len(cm.pairs)):
            if cm.pair_kinds[i] not in kinds or cm.pair_kinds[i] == "process":
                gd.deactivateCollisionPair(i)
        per[kinds] = (gm, gd)
    return per[kinds]


#: the request (never changed by a query) and result (cleared before each) of :meth:`CellModel.hull_distance`
_HULL_QUERY = (coal.DistanceRequest(), coal.DistanceResult())

_GJK_GUESS = np.array([1.0, 0.0, 0.0])
_GJK_HINT = np.zeros(2, dtype=np.int32)


def reset_gjk_guesses(requests, pairs=None) -> None:
    """Reset the GJK warm start that coal keeps in each collision/distance request.

    A GeometryData that has answered many queries keeps the last GJK direction in its requests
    even with ``gjk_initial_guess = DefaultGuess``; a near-zero cached direction was seen to make a
    cylinder-box query miss a 15 mm penetration that a fresh GeometryData found. Every query that
    decides a verdict resets the guess of its pairs first (about 1 us a pair).
    """
    for i in (range(len(requests)) if pairs is None else pairs):
        r = requests[i]
        r.cached_gjk_guess = _GJK_GUESS
        r.cached_support_func_guess = _GJK_HINT


def _to_coal(M: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(M.rotation, M.translation)


# --------------------------------------------------------------------------- batched kinematics

#: rows composed at a time by :func:`_compose` (its temporaries stay in the cache)
_FK_CHUNK = 8192
#: the two columns a rotation about x, y or z mixes (the third is unchanged)
_MIXED = ((1, 2), (2, 0), (0, 1))


def _revolute_chain(m: pin.Model):
    """Per joint 1 .. njoints-1 of ``m``: (parent, q index, axis index 0/1/2 or -1 for another
    axis, its skew matrices and the axis ``(K^T, (K^2)^T, a)`` or None, placement rotation transposed (3, 3) or
    None for the identity, placement rotation (3, 3), placement translation (3,) [m], index of
    its only nonzero coordinate or -1); None when a joint is not a one-coordinate revolute joint."""
    out = []
    for k in range(1, m.njoints):
        j = m.joints[k]
        name = j.shortname()
        if j.nq != 1 or (name not in _AXES and name != "JointModelRevoluteUnaligned"):
            return None
        ax, skew = -1, None
        if name in _AXES:
            ax = _AXES[name].index(1.0)
        else:
            a = np.asarray(j.extract().axis, dtype=float)
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            skew = (np.ascontiguousarray(K.T), np.ascontiguousarray((K @ K).T), a)
        J = m.jointPlacements[k]
        JR = np.array(J.rotation)
        t = np.array(J.translation)
        nz = np.flatnonzero(t)
        out.append((int(m.parents[k]), int(j.idx_q), ax, skew,
                    None if np.array_equal(JR, np.eye(3)) else np.ascontiguousarray(JR.T), JR, t,
                    int(nz[0]) if len(nz) == 1 else -1))
    return out


def _ancestors(m: pin.Model, joint: int) -> frozenset:
    """``joint`` and the joints it hangs from (the world, 0, excluded)."""
    out = set()
    while joint > 0:
        out.add(joint)
        joint = m.parents[joint]
    return frozenset(out)


def _cos_sin(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cos x, sin x)`` of angles ``x`` [rad] from ``t = tan(x / 2)``: ``((1 - t^2) / (1 + t^2),
    2 t / (1 + t^2))``, within 2.3e-16 of ``np.cos`` / ``np.sin`` (numpy's float64 ``tan`` is
    vectorised, its ``sin`` and ``cos`` are not: a third of the time). ``t`` stays finite for
    every float ``x / 2`` (no float is an odd multiple of pi/2)."""
    t = np.tan(0.5 * x)
    t2 = t * t
    r = 1.0 / (1.0 + t2)
    return (1.0 - t2) * r, 2.0 * t * r


def _compose(chain, QT: np.ndarray, keep: frozenset):
    """World frames of the joints in ``keep`` (with their ancestors) for the columns of ``QT``
    (nq, c) [rad], structure of arrays: ``R[k]`` (3, 3, c) (``R[k][r, col]`` one entry over the
    rows), ``p[k]`` (3, c) [m]; index 0 (the world) and joints not kept are None.

    ``R_k = R_parent M_k Rot(axis_k, q_k)``, ``p_k = p_parent + R_parent t_k`` (``M_k, t_k``: the
    joint's placement); a rotation about x, y or z mixes two columns (``c A_i + s A_j``,
    ``c A_j - s A_i``), another axis by Rodrigues, ``A + s A K + (1 - c) A K^2``. Float64 throughout."""
    c = QT.shape[1]
    cs, sn = _cos_sin(QT)
    R = [None] * (len(chain) + 1)
    p = [None] * (len(chain) + 1)
    for k, (par, iq, ax, skew, JRt, JR, Jt, t1) in enumerate(chain, start=1):
        if k not in keep:
            continue
        Rp = R[par]
        if Rp is None:
            A = np.empty((3, 3, c))
            A[...] = JR[:, :, None]
            pk = np.empty((3, c))
            pk[...] = Jt[:, None]
        else:
            # A[r] = (R_parent M_k)[r] = M_k^T applied to row r's columns (a copy for M_k = I)
            A = Rp.copy() if JRt is None else np.matmul(JRt, Rp)
            pk = p[par] + (Jt[t1] * Rp[:, t1] if t1 >= 0 else np.matmul(Jt, Rp))
        C, S = cs[iq], sn[iq]
        if ax >= 0:
            i, j = _MIXED[ax]
            Ai, Aj = A[:, i], A[:, j]
            Ai0 = Ai.copy()
            tmp = S * Aj
            Ai *= C
            Ai += tmp  # c A_i + s A_j
            np.multiply(S, Ai0, out=tmp)
            Aj *= C
            Aj -= tmp  # c A_j - s A_i
        else:
            Kt, K2t, _ = skew
            A = A + S * np.matmul(Kt, A) + (1.0 - C) * np.matmul(K2t, A)
        R[k], p[k] = A, pk
    return R, p


def _place(FRt: np.ndarray, Ft: np.ndarray, Rj: np.ndarray, pj: np.ndarray, R_out: np.ndarray,
           p_out: np.ndarray) -> None:
    """A frame's world rotations ``R_out`` (3, 3, c) and origins ``p_out`` (3, c) [m] from its joint's
    (``Rj``, ``pj``, structure of arrays as :func:`_compose` gives them) and its placement on that
    joint (rotation transposed ``FRt``, translation ``Ft``): ``R = Rj M``, ``p = pj + Rj t``."""
    np.matmul(FRt, Rj, out=R_out)
    np.add(pj, np.matmul(Ft, Rj), out=p_out)


def _interference(s: SurfaceSpec, c, a, r, h, cm: CellModel) -> float:
    """Depth of a cylinder (centre c, unit axis a, radius r, half-length h; part frame) in a surface."""
    if s.type == "plane":
        az = a[2]
        perp = np.array([0.0, 0.0, 1.0]) - az * a
        n = np.linalg.norm(perp)
        p = c - h * np.sign(az) * a - (r * perp / n if n > 1e-12 else 0.0)
        slack = h * np.hypot(a[0], a[1])
        if abs(p[0]) > s.size[0] / 2 + slack or abs(p[1]) > s.size[1] / 2 + slack:
            return 0.0
        return float(max(0.0, -p[2]))
    if s.type == "cylinder":
        ayz, cyz = a[1:], c[1:]
        den = ayz @ ayz
        t = 0.0 if den < 1e-12 else float(np.clip(-(cyz @ ayz) / den, -h, h))
        p = c + t * a
        d = np.hypot(p[1], p[2])
        depth = s.radius + r - d
        if depth <= 0:
            return 0.0
        phi = np.arctan2(p[1], p[2])
        if s.angle < 2 * np.pi - 1e-9 and abs(phi) > s.angle / 2 + r / s.radius:
            return 0.0
        if abs(p[0]) > s.length / 2 + h * abs(a[0]) + r:
            return 0.0
        return float(depth)
    if s.type == "sphere":
        t = float(np.clip(-(c @ a), -h, h))
        p = c + t * a
        d = np.linalg.norm(p)
        depth = s.radius + r - d
        if depth <= 0 or np.arccos(np.clip(p[2] / max(d, 1e-12), -1, 1)) > s.angle + r / s.radius:
            return 0.0
        return float(depth)
    # mesh: coal contacts (placements already updated by tcp_pose? no: update geometry placements)
    pin.updateGeometryPlacements(cm.model, cm.data, cm.collision_model, cm.collision_data)
    return cm._mesh_interference()


# --------------------------------------------------------------------------- surfaces


def _surface_triangles(spec: SurfaceSpec, length_scale: float = 1e-3):
    """Triangle mesh of a workpiece surface in the part frame: (vertices (n, 3) [m], faces (m, 3))."""
    return make_surface(spec, length_scale).triangles()


def _bvh(V: np.ndarray, F: np.ndarray) -> coal.BVHModelOBBRSS:
    b = coal.BVHModelOBBRSS()
    b.beginModel(len(F), len(V))
    b.addVertices(np.ascontiguousarray(V, dtype=float))
    b.addTriangles(np.ascontiguousarray(F, dtype=np.int64))
    b.endModel()
    return b


def _convex_hull(bvh) -> coal.Convex | None:
    """The convex hull of a mesh as a coal convex, or None when the mesh is flat (qhull through
    scipy: a degenerate input raises there, where coal's own hull would crash)."""
    V = np.asarray(bvh.vertices(), dtype=float)
    try:
        h = ConvexHull(V)
    except (QhullError, ValueError):
        return None
    keep = np.unique(h.simplices)
    index = np.full(len(V), -1)
    index[keep] = np.arange(len(keep))
    tris = coal.StdVec_Triangle()
    for a, b, c in index[h.simplices]:
        tris.append(coal.Triangle(int(a), int(b), int(c)))
    pts = coal.StdVec_Vec3s()
    for v in V[keep]:
        pts.append(v)
    return coal.Convex(pts, tris)


def _workpiece_shape(spec: SurfaceSpec, length_scale: float) -> tuple[coal.CollisionGeometry, pin.SE3]:
    """Collision shape of the workpiece surface and its placement in the part frame."""
    if spec.type == "plane":
        lx, ly = spec.size
        return coal.Box(lx, ly, PLANE_THICKNESS), pin.SE3(np.eye(3), np.array([0, 0, -PLANE_THICKNESS / 2]))
    if spec.type == "cylinder" and spec.angle >= 2 * np.pi - 1e-9:
        return coal.Cylinder(spec.radius, spec.length), pin.SE3(pin.utils.rotate("y", np.pi / 2), np.zeros(3))
    if spec.type == "sphere" and spec.angle >= np.pi - 1e-9:
        return coal.Sphere(spec.radius), pin.SE3.Identity()
    V, F = _surface_triangles(spec, length_scale)
    return _bvh(V, F), pin.SE3.Identity()


def _obstacle_shape(o: ObstacleSpec, length_scale: float) -> coal.CollisionGeometry:
    if o.type == "box":
        return coal.Box(*map(float, o.size))
    if o.type == "cylinder":
        return coal.Cylinder(o.radius, o.length)
    if o.type == "sphere":
        return coal.Sphere(o.radius)
    V, F = read_mesh(o.file, length_scale)
    return _bvh(V, F)


# --------------------------------------------------------------------------- URDF


def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _se3(pose: Pose) -> pin.SE3:
    return pin.SE3(pose.rotation, np.asarray(pose.xyz, dtype=float))


def cell_urdf(robot: RobotDefinition, base: Pose, mount: Pose | None, *, tool_pose: Pose | None = None,
              part_mount: Pose | None = None) -> str:
    """The robot URDF with the ``world`` root at ``base`` and the ``tcp`` link at ``mount`` on the
    flange; for a part in hand (``mount`` None, ``tool_pose`` and ``part_mount`` given) the ``tcp``
    link on ``world`` at ``tool_pose`` and a ``part`` link on the flange at ``part_mount``."""
    if (mount is None) == (tool_pose is None) or (tool_pose is None) != (part_mount is None):
        raise ValueError("cell_urdf: give mount, or tool_pose and part_mount")
    root = ET.fromstring(robot_urdf_text(robot))
    links = {l.get("name"): l for l in root.findall("link")}
    joints = root.findall("joint")
    for name in (TCP_FRAME, PART_FRAME):
        if name in links:
            raise RobotError(f"the URDF already has a link named {name!r}", robot.urdf)
    for j in joints:
        if j.get("name") in ("world_to_base", "tool_mount", "part_mount"):
            raise RobotError(f"the URDF already has a joint named {j.get('name')!r}", robot.urdf)
    children = {j.find("child").get("link") for j in joints}
    roots = [n for n in links if n not in children]
    base_M = _se3(base)
    robot_root = roots[0]
    if robot_root == WORLD:
        # e.g. example-robot-data's UR URDFs: drop their world link, fold its fixed joint into the base
        out = [j for j in joints if j.find("parent").get("link") == WORLD]
        if len(out) != 1 or out[0].get("type") != "fixed":
            raise RobotError("the URDF's 'world' link must have exactly one fixed child joint", robot.urdf)
        o = out[0].find("origin")
        xyz = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
        rpy = np.array([float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
        base_M = base_M * pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
        robot_root = out[0].find("child").get("link")
        root.remove(out[0])
        root.remove(links[WORLD])
    ET.SubElement(root, "link", name=WORLD)
    j = ET.SubElement(root, "joint", name="world_to_base", type="fixed")
    ET.SubElement(j, "parent", link=WORLD)
    ET.SubElement(j, "child", link=robot_root)
    ET.SubElement(j, "origin", xyz=_fmt(base_M.translation), rpy=_fmt(pin.rpy.matrixToRpy(base_M.rotation)))
    ET.SubElement(root, "link", name=TCP_FRAME)
    j = ET.SubElement(root, "joint", name="tool_mount", type="fixed")
    ET.SubElement(j, "parent", link=robot.flange if tool_pose is None else WORLD)
    ET.SubElement(j, "child", link=TCP_FRAME)
    at = mount if tool_pose is None else tool_pose
    ET.SubElement(j, "origin", xyz=_fmt(at.xyz), rpy=_fmt(at.rpy))
    if part_mount is not None:
        ET.SubElement(root, "link", name=PART_FRAME)
        j = ET.SubElement(root, "joint", name="part_mount", type="fixed")
        ET.SubElement(j, "parent", link=robot.flange)
        ET.SubElement(j, "child", link=PART_FRAME)
        ET.SubElement(j, "origin", xyz=_fmt(part_mount.xyz), rpy=_fmt(part_mount.rpy))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


# --------------------------------------------------------------------------- build


def build_cell_model(cell: Cell, robot: RobotDefinition | None = None) -> CellModel:
    """Build the cell's kinematic and collision model (see the module docstring).

    Args:
        cell: a loaded cell.
        robot: the robot definition; default ``load_robot(cell.robot.model)`` relative to the cell.

    Raises:
        RobotError: the URDF cannot be loaded or does not match the definition.
        CellError: a mesh file of the workpiece or an obstacle cannot be read.
    """
    if robot is None:
        robot = load_robot(cell.robot.model, cell.path.parent if cell.path else None)
    in_hand = cell.workpiece.in_hand
    text = cell_urdf(robot, cell.robot.base, cell.tool.mount, tool_pose=cell.tool.pose,
                     part_mount=cell.workpiece.mount)
    try:
        model = pin.buildModelFromXML(text)
        collision_model = pin.buildGeomFromUrdfString(model, text, pin.COLLISION)
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"Pinocchio cannot load the URDF: {exc}", robot.urdf) from None
    names = tuple(model.names[1:])
    if model.nq != 6 or names != robot.joints:
        raise RobotError(f"the model's joints {names} (nq = {model.nq}) are not {robot.joints}", robot.file, "joints")
    data = model.createData()
    tcp = model.getFrameId(TCP_FRAME)
    tcp_frame = model.frames[tcp]
    tj = tcp_frame.parentJoint
    world_frame = model.getFrameId(WORLD)

    # Robot link geometry: convex hulls instead of meshes (coal distances ~50 us instead of ~11 ms).
    for go in collision_model.geometryObjects:
        g = go.geometry
        if isinstance(g, coal.BVHModelBase):
            g.buildConvexHull(True, "Qt")
            go.geometry = g.convex
    geo_names = [model.frames[go.parentFrame].name for go in collision_model.geometryObjects]
    n_robot = len(geo_names)

    visual_extras = []

    def add(name, joint, frame, placement, shape, colour):
        go = pin.GeometryObject(name, joint, frame, placement, shape)
        go.meshColor = np.array(colour, dtype=float)
        gid = collision_model.addGeometryObject(go)
        geo_names.append(name)
        visual_extras.append((name, joint, frame, placement, shape, colour))
        return gid

    # Tool: abrasive centred on the TCP along tool z, holder, spindle body, bracket.
    tool = cell.tool
    P = tcp_frame.placement  # tcp in its parent joint's frame

    def at(z, R=np.eye(3)):
        return P * pin.SE3(R, np.array([0.0, 0.0, z]))

    L, hl = tool.length, tool.holder_length
    abrasive = add("tool:abrasive", tj, tcp, at(0.0), coal.Cylinder(tool.radius, L), _COLOURS["tool:abrasive"])
    tool_ids = [abrasive]
    if hl > 0:
        tool_ids.append(add("tool:holder", tj, tcp, at(L / 2 + hl / 2), coal.Cylinder(tool.holder_radius, hl),
                            _COLOURS["tool:holder"]))
    z0, z1 = L / 2 + hl, L / 2 + hl + tool.spindle_length
    tool_ids.append(add("tool:spindle", tj, tcp, at((z0 + z1) / 2),
                        coal.Cylinder(tool.spindle_radius, tool.spindle_length), _COLOURS["tool:spindle"]))
    bracket = None if in_hand else _bracket(tool.mount, z0, z1, tool.spindle_radius)
    if bracket is not None:
        M, length = bracket
        tool_ids.append(add("tool:bracket", tj, tcp, P * M, coal.Box(BRACKET_WIDTH, BRACKET_WIDTH, length),
                            _COLOURS["tool:bracket"]))

    # Workpiece as its surface: in the world at its pose, or on the flange at its mount (part in
    # hand, with a fixture box from the flange to the part).
    shape, local = _workpiece_shape(cell.workpiece.surface, cell.length_scale)
    hull = _convex_hull(shape) if isinstance(shape, coal.BVHModelBase) else None
    part = model.getFrameId(PART_FRAME) if in_hand else -1
    fixture = -1
    if in_hand:
        pf = model.frames[part]
        pj, Mp = pf.parentJoint, pf.placement  # part frame in the flange joint's frame
        workpiece = add("workpiece", pj, part, Mp * local, shape, _COLOURS["workpiece"])
        fx = _fixture(cell.workpiece.mount, shape, local)
        if fx is not None:
            M, length = fx
            fixture = add("workpiece:fixture", pj, part, Mp * M, coal.Box(BRACKET_WIDTH, BRACKET_WIDTH, length),
                          _COLOURS["workpiece:fixture"])
    else:
        workpiece = add("workpiece", 0, world_frame, _se3(cell.workpiece.pose) * local, shape, _COLOURS["workpiece"])
    obstacle_ids = [add(f"obstacle:{o.name}", 0, world_frame, _se3(o.pose), _obstacle_shape(o, cell.length_scale),
                        _COLOURS["obstacle"]) for o in cell.obstacles]

    # Pairs.
    gos = collision_model.geometryObjects
    joint_of = [gos[i].parentJoint for i in range(len(gos))]
    parents = list(model.parents)
    disabled = {frozenset(p) for p in robot.disabled_pairs}
    flange_joint = joint_of[workpiece] if in_hand else tj
    flange_parent_joint = parents[flange_joint]

    def adjacent(i, k):
        a, b = joint_of[i], joint_of[k]
        return a == b or parents[a] == b or parents[b] == a

    pairs, kinds = [], []

    def pair(i, k, kind):
        collision_model.addCollisionPair(pin.CollisionPair(i, k))
        pairs.append((i, k))
        kinds.append(kind)

    pair(abrasive, workpiece, "process")
    robot_movers = [i for i in range(n_robot) if joint_of[i] != 0]

    def robot_self_pairs():
        for i in range(n_robot):
            for k in range(i + 1, n_robot):
                if adjacent(i, k) or frozenset((geo_names[i], geo_names[k])) in disabled:
                    continue
                pair(i, k, "self")

    if not in_hand:
        for i in robot_movers + tool_ids:
            for o in obstacle_ids:
                pair(i, o, "environment")
            if i != abrasive:
                pair(i, workpiece, "environment")
        robot_self_pairs()
        for t in tool_ids:
            for i in range(n_robot):
                if joint_of[i] == tj or (geo_names[t] == "tool:bracket" and joint_of[i] == flange_parent_joint):
                    continue
                pair(i, t, "self")
    else:
        # the part and its fixture ride on the flange: checked against the fixed tool bodies and
        # the obstacles (environment) and the robot's links (self); the fixed tool's bodies are
        # world obstacles for every moving body
        part_ids = [workpiece] + ([fixture] if fixture >= 0 else [])
        for i in robot_movers + part_ids:
            for o in obstacle_ids + tool_ids:
                if not (i == workpiece and o == abrasive):
                    pair(i, o, "environment")
        robot_self_pairs()
        for t in part_ids:
            for i in range(n_robot):
                if joint_of[i] == flange_joint or (t == fixture and joint_of[i] == flange_parent_joint):
                    continue
                pair(i, t, "self")

    collision_data = pin.GeometryData(collision_model)
    distance_data = pin.GeometryData(collision_model)
    kinds_a = np.array(kinds)
    process = np.flatnonzero(kinds_a == "process")
    for i in process:
        collision_data.deactivateCollisionPair(int(i))
    checked = [int(i) for i in np.flatnonzero(kinds_a != "process")]
    pair_names = [(geo_names[i], geo_names[k]) for i, k in pairs]
    log.debug("cell model: %d geometries, %d pairs", len(gos), len(pairs))
    return CellModel(cell, robot, text, model, data, collision_model, collision_data, tcp,
                     pairs, kinds, pair_names, geo_names, TCP_FRAME, distance_data, process, checked,
                     abrasive, workpiece, list(collision_data.collisionResults),
                     list(distance_data.distanceResults), tuple(visual_extras), hull,
                     part_frame=part, fixture_geometry=fixture)


def _fixture(mount: Pose, shape, local: pin.SE3):
    """Fixture box of a part in hand, in the part frame: (placement, length), from the flange
    origin along the line to the centre of the part's bounding box, ending ``FIXTURE_GAP`` before
    that box (so it holds the part from behind without touching its surface); None when the
    flange is inside the box or closer to it than the gap."""
    shape.computeLocalAABB()
    lo = local.act(np.asarray(shape.aabb_local.min_, dtype=float))
    hi = local.act(np.asarray(shape.aabb_local.max_, dtype=float))
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    pf = _se3(mount).inverse().translation  # flange origin in the part frame
    c = (lo + hi) / 2
    d = c - pf
    # entry of the segment pf -> c into the box [lo, hi] (slab method)
    t_in = 0.0
    for k in range(3):
        if abs(d[k]) > 1e-12:
            t0, t1 = (lo[k] - pf[k]) / d[k], (hi[k] - pf[k]) / d[k]
            t_in = max(t_in, min(t0, t1))
        elif not lo[k] <= pf[k] <= hi[k]:
            return None
    length = float(t_in * np.linalg.norm(d)) - FIXTURE_GAP
    if length <= 0:
        return None
    z = d / np.linalg.norm(d)
    x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return pin.SE3(R, pf + z * length / 2), length


def _bracket(mount: Pose, z0: float, z1: float, spindle_radius: float):
    """Box from the flange origin to the spindle body axis, in the tcp frame: (placement, length).

    None when the spindle body already reaches the flange (closer than ``BRACKET_MIN_GAP``).
    """
    M = _se3(mount).inverse()  # flange in the tcp frame
    pf = M.translation
    c = np.array([0.0, 0.0, np.clip(pf[2], z0, z1)])
    radial = np.hypot(pf[0], pf[1])
    gap = (radial - spindle_radius) if z0 <= pf[2] <= z1 else np.linalg.norm(pf - c) - (
        spindle_radius if radial > spindle_radius else 0.0)
    if gap < BRACKET_MIN_GAP:
        return None
    d = c - pf
    length = float(np.linalg.norm(d))
    z = d / length
    x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return pin.SE3(R, (pf + c) / 2), length


# --------------------------------------------------------------------------- checks


def home_check(cm: CellModel) -> list[str]:
    """Problems of the cell at the home pose, one line each (empty list: all good).

    - home outside the joint position limits;
    - home in collision (environment or self pairs);
    - workpiece surface points farther from the shoulder than the robot can put the TCP (upper
      bound: the flange's maximum distance from the shoulder plus the flange-to-TCP offset).
    """
    problems = []
    robot, q = cm.robot, cm.home
    for i, j in enumerate(robot.joints):
        if not robot.lower[i] <= q[i] <= robot.upper[i]:
            problems.append(f"home: {j} = {np.degrees(q[i]):.2f} deg is outside "
                            f"[{np.degrees(robot.lower[i]):.2f}, {np.degrees(robot.upper[i]):.2f}] deg")
    hits = cm.collisions(q)
    if hits:
        problems.append("home pose in collision: " + "; ".join(cm.describe_pair(i) for i in hits))

    V, _ = _surface_triangles(cm.cell.workpiece.surface, cm.cell.length_scale)
    Vh = np.column_stack([V, np.ones(len(V))])
    # shoulder (joint 2 origin) in the robot base frame with joint 1 at zero; joint 1 turns it about z
    m, d = cm.model, cm.data
    pin.framesForwardKinematics(m, d, np.zeros(m.nq))
    base_w = d.oMf[m.getFrameId("world_to_base")]  # robot root link in the world
    s = (base_w.inverse() * d.oMi[m.getJointId(robot.joints[1])]).translation
    if cm.in_hand:
        # the fixed tool against the flange's reach plus the farthest surface point from the flange
        pts = (np.linalg.inv(base_w.homogeneous) @ cm.tool_world[:, 3])[None, :3]
        part = np.linalg.norm((cm.cell.workpiece.mount.matrix @ Vh.T)[:3], axis=0).max()
        reach = flange_reach(robot)[1] + float(part)
        what = "fixed tool out of reach: the tool centre point is"
    else:
        pts = (np.linalg.inv(base_w.homogeneous) @ cm.cell.workpiece.pose.matrix @ Vh.T).T[:, :3]
        reach = flange_reach(robot)[1] + float(np.linalg.norm(cm.cell.tool.mount.xyz))
        what = None
    rho_s, rho_p = np.hypot(s[0], s[1]), np.hypot(pts[:, 0], pts[:, 1])
    dist = np.hypot(rho_p - rho_s, pts[:, 2] - s[2])
    far = dist > reach
    if far.any() and what is None:
        problems.append(f"workpiece out of reach: {int(far.sum())} of {len(dist)} surface points are farther "
                        f"than {reach:.3f} m from the shoulder (farthest {dist.max():.3f} m)")
    elif far.any():
        problems.append(f"{what} {dist.max():.3f} m from the shoulder, farther than the flange's reach plus "
                        f"the part ({reach:.3f} m)")
    return problems
