"""5-axis to joints: differential IK with placo along the whole toolpath (DESIGN §4).

Every tool pose of a :class:`~robotpolish.toolpath.Toolpath` (TCP position and unit tool axis,
world frame) becomes a joint configuration of the cell's robot. The tool task has 5 degrees of
freedom; the rotation about the spindle axis (tcp z) is the robot's one redundant DOF.

Per waypoint, placo solves a QP with

- hard: TCP position task and tool-axis (tcp z) align task on the ``tcp`` frame,
- hard: joint position limits, and joint velocity limits with ``solver.dt`` = the waypoint's
  time step (``|dq| <= dt * v_max * velocity_margin``),
- soft: the tcp x axis aligned with a reference direction projected onto the plane normal to the
  tool axis (this holds the free rotation steady; without it the roll drifts), and a very weak
  posture task toward the middle of the joint ranges.

Each pass is warm-started from a configuration chosen on purpose (:func:`choose_start`): seeds
from home or the previous pass's end and their elbow / wrist variants, times a set of candidate
spindle rolls, scored by joint-limit margin, manipulability and distance from the previous
configuration, with a coarse preview of the whole pass. After the fast loop the accuracy of every
waypoint is checked with Pinocchio on the fixed-base model; waypoints that miss are re-solved
with more iterations. Continuity events (joint steps beyond the velocity bound, wrist flips,
elbow changes) and unreachable ranges are returned as data; :func:`reach_report` groups them.

placo facts used here (``shared/NOTES.md``): its ``RobotWrapper`` always adds a floating base
(masked; arm joints are ``q[7:]``); ``solve(True)`` applies the step but does not update the
kinematics, so ``update_kinematics()`` follows every solve.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from . import parallel
from .errors import RobotpolishError
from .robots import kinematics_only

log = logging.getLogger(__name__)

__all__ = [
    "IKOptions",
    "PassJoints",
    "JointPath",
    "PassEnds",
    "CellIK",
    "solve_toolpath",
    "solve_pass",
    "solve_pose",
    "choose_start",
    "StartHint",
    "approach_configurations",
    "reach_report",
    "pose_errors",
]

Progress = Callable[[int, int], None]


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class IKOptions:
    """Settings of the IK stage (SI units).

    Attributes:
        tol_position: accuracy a waypoint must reach [m].
        tol_axis: tool-axis accuracy a waypoint must reach [rad].
        solves_per_waypoint: placo solves in the fast loop, per waypoint (warm-started).
        max_iterations: cap of solves when a waypoint that missed is re-solved.
        velocity_margin: share of each joint's velocity limit the IK may use per step.
        roll_weight: weight of the soft align task of the tcp x axis (holds the free rotation).
        posture_weight: weight of the soft joints task toward mid-range (keeps off the limits).
        n_rolls: candidate spindle rolls tried at the start of a pass.
        preview_per_loop: waypoints per loop of the coarse pass preview scoring a start.
        preview_candidates: how many best start candidates get a pass preview.
        start_reuse_slack: a pass starts on the previous pass's branch and roll without a search
            when that start's preview misses nothing and scores at least the previous score minus
            this [-]; negative: always search.
        figures_every: the Jacobian figures (manipulability, task manipulability) are computed
            every this many waypoints (and at misses and near-singular stretches), interpolated
            in between; 1 = every waypoint. Accuracy, limit margins and events are per waypoint.
        singular_threshold: scaled 5-DOF inverse condition number below which a waypoint is
            called singular.
        limit_threshold: joint-limit margin below which a waypoint is called at a limit [rad].
        length_scale: length dividing the linear rows of the Jacobian for the scaled figures [m].
        fallback_step: largest joint step of a softened (unreachable) solve [rad].
    """

    tol_position: float = 1e-5
    tol_axis: float = math.radians(0.01)
    solves_per_waypoint: int = 1
    max_iterations: int = 30
    velocity_margin: float = 0.95
    roll_weight: float = 1e-3
    posture_weight: float = 1e-6
    n_rolls: int = 12
    preview_per_loop: int = 4
    preview_candidates: int = 6
    figures_every: int = 8
    start_reuse_slack: float = 0.1
    singular_threshold: float = 0.02
    limit_threshold: float = 1e-3
    length_scale: float = 1.0
    fallback_step: float = 0.05


@dataclass(frozen=True)
class PassJoints:
    """Joint configurations of one pass, one per toolpath sample.

    Attributes:
        index: pass number.
        u: (n,) pattern parameter [loops], as in the toolpath.
        q: (n, 6) joint angles [rad], robot joint order.
        position_error: (n,) TCP position error [m].
        axis_error: (n,) tool-axis angle error [rad].
        limit_margin: (n, 6) distance to the nearest joint position limit [rad].
        manipulability: (n,) Yoshikawa manipulability of the 6x6 tool Jacobian
            (LOCAL_WORLD_ALIGNED, linear rows [m], angular rows [rad]); computed every
            ``IKOptions.figures_every``-th waypoint (and at misses and near-singular stretches),
            linearly interpolated in between (as ``task_manipulability``).
        branch: configuration branch chosen at the start of the pass (text).
        task_manipulability: (n,) scaled inverse condition number of the 5-DOF task Jacobian
            (linear rows / ``length_scale``, angular rows normal to the tool axis) [-], 0 = singular.
        roll: (n,) free rotation: angle of the tcp x axis about the tool axis relative to the
            first waypoint (transported to each axis), unwrapped [rad].
        step_ratio: (n, 6) ``|q[i] - q[i-1]| / (dt * v_max)`` per joint (row 0 from the pass's
            start configuration) [-]; above ``velocity_margin`` is a jump.
        iterations: (n,) placo solves spent on each waypoint.
        events: continuity events, dicts ``{kind, index, joint, value}``, kind in
            ``jump`` (step beyond the velocity bound), ``wrist flip``, ``elbow change``.
        reason: (n,) why a waypoint misses the accuracy: "" (it does not), ``out of reach``,
            ``joint limit`` or ``singular``.
        dt: time step between waypoints [s].
        solve_time: wall time of the pass's solve (fast loop + re-solves) [s].
        check_time: wall time of the Pinocchio check and figures [s].
        start_time: wall time of the start-configuration search [s].
    """

    index: int
    u: np.ndarray
    q: np.ndarray
    position_error: np.ndarray
    axis_error: np.ndarray
    limit_margin: np.ndarray
    manipulability: np.ndarray
    branch: str
    task_manipulability: np.ndarray = field(default_factory=lambda: np.zeros(0))
    roll: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_ratio: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    events: tuple = ()
    reason: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    dt: float = 0.0
    solve_time: float = 0.0
    check_time: float = 0.0
    start_time: float = 0.0

    def __len__(self) -> int:
        return len(self.u)


@dataclass(frozen=True)
class JointPath:
    """Joint configurations of the whole toolpath, pass by pass.

    Attributes:
        joint_names: robot joint order of every ``q`` column.
        passes: one :class:`PassJoints` per toolpath pass.
        loop_time: time per loop the velocity bounds were checked at [s].
        velocity_margin: share of the velocity limits allowed per step [-].
        velocity: (6,) joint velocity limits used [rad/s].
        lower, upper: (6,) joint position limits used [rad].
    """

    joint_names: tuple[str, ...]
    passes: tuple[PassJoints, ...]
    loop_time: float = 0.0
    velocity_margin: float = 1.0
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lower: np.ndarray = field(default_factory=lambda: np.zeros(0))
    upper: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_poses(self) -> int:
        return sum(len(p) for p in self.passes)

    def stats(self) -> dict:
        """Timing and accuracy figures over all passes (µs per waypoint, iterations ...)."""
        n = max(self.n_poses, 1)
        solve = sum(p.solve_time for p in self.passes)
        check = sum(p.check_time for p in self.passes)
        start = sum(p.start_time for p in self.passes)
        it = np.concatenate([p.iterations for p in self.passes]) if self.passes else np.zeros(1)
        pe = np.concatenate([p.position_error for p in self.passes]) if self.passes else np.zeros(1)
        ae = np.concatenate([p.axis_error for p in self.passes]) if self.passes else np.zeros(1)
        return {
            "waypoints": self.n_poses,
            "us_per_waypoint_solve": 1e6 * solve / n,
            "us_per_waypoint_check": 1e6 * check / n,
            "us_per_waypoint_total": 1e6 * (solve + check + start) / n,
            "start_search_s": start,
            "iterations_per_waypoint": float(np.mean(it)),
            "max_iterations": int(np.max(it)),
            "max_position_error_m": float(np.max(pe)),
            "max_axis_error_rad": float(np.max(ae)),
        }


@dataclass(frozen=True)
class PassEnds:
    """Approach and retract configurations above the ends of one pass.

    Attributes:
        index: pass number.
        approach: (6,) configuration above the first pose, lifted along the surface normal [rad].
        retract: (6,) configuration above the last pose [rad].
        approach_pose, retract_pose: (2, 3) TCP position [m] and unit tool axis of each.
        position_error: (2,) [m]; axis_error: (2,) [rad] (approach, retract).
        distance: lift along the normal [m].
    """

    index: int
    approach: np.ndarray
    retract: np.ndarray
    approach_pose: np.ndarray
    retract_pose: np.ndarray
    position_error: np.ndarray
    axis_error: np.ndarray
    distance: float

    @property
    def ok(self) -> bool:
        return bool(np.all(self.position_error <= 1e-5) and np.all(self.axis_error <= math.radians(0.01)))


class IKError(RobotpolishError):
    """The IK could not be set up (model without a ``tcp`` frame, joints not found ...)."""


# --------------------------------------------------------------------------- helpers


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _project_normal(x: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Project direction(s) ``x`` onto the planes normal to ``axes`` (n, 3) and normalise."""
    p = x - np.sum(x * axes, axis=-1, keepdims=True) * axes
    return _normalize(p)


def _reference_x(axis: np.ndarray) -> np.ndarray:
    """Roll-zero direction normal to a tool axis: world -z projected, else world x [-]."""
    for ref in (np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])):
        p = ref - ref.dot(axis) * axis
        if np.linalg.norm(p) > 0.2:
            return p / np.linalg.norm(p)
    raise AssertionError("unreachable")


def _rotate_about(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of ``v`` about the unit ``axis`` by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * axis.dot(v) * (1 - c)


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle from ``a`` to ``b`` about ``axis`` (rows) [rad]."""
    return np.arctan2(np.sum(np.cross(a, b) * axis, axis=-1), np.sum(a * b, axis=-1))


def _ranges(mask: np.ndarray) -> list[tuple[int, int]]:
    """First and last index of each run of True in a 1-D mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    return list(zip(starts.tolist(), ends.tolist()))


# --------------------------------------------------------------------------- the solver


class CellIK:
    """The placo problem for one cell, built once and reused for every pass.

    Args:
        cell_model: a :class:`robotpolish.model.CellModel` (or anything with its attributes:
            ``urdf_text``, ``model`` (fixed-base, nq = 6), ``tcp_frame_name``, ``robot``).
        options: :class:`IKOptions`.
    """

    def __init__(self, cell_model, options: IKOptions | None = None):
        import placo  # heavy import, only when the IK runs

        self.options = options = options or IKOptions()
        self.cell_model = cell_model
        robot_def = cell_model.robot
        self.joint_names = tuple(robot_def.joints)
        self.lower = np.asarray(robot_def.lower, dtype=float)
        self.upper = np.asarray(robot_def.upper, dtype=float)
        self.velocity = np.asarray(robot_def.velocity, dtype=float)
        self.home = np.clip(np.asarray(robot_def.home, dtype=float), self.lower, self.upper)
        self.tcp_name = getattr(cell_model, "tcp_frame_name", "tcp")

        # placo robot, kinematics only
        self.robot = robot = placo.RobotWrapper(
            "", placo.Flags.ignore_collisions, kinematics_only(cell_model.urdf_text)
        )
        try:
            self.qidx = np.array([robot.get_joint_offset(j) for j in self.joint_names])
        except Exception as exc:  # placo raises a plain RuntimeError on unknown names
            raise IKError(f"joints {self.joint_names} not all in the cell URDF: {exc}") from exc
        if self.tcp_name not in robot.frame_names():
            raise IKError(f"the cell URDF has no frame {self.tcp_name!r}")
        self._contiguous = bool(np.all(self.qidx == np.arange(7, 7 + len(self.qidx))))
        self.vidx = np.array([robot.get_joint_v_offset(j) for j in self.joint_names])
        for j, lo, hi, v in zip(self.joint_names, self.lower, self.upper, self.velocity):
            robot.set_joint_limits(j, float(lo), float(hi))
            robot.set_velocity_limit(j, float(v * options.velocity_margin))
        self.mid = 0.5 * (self.lower + self.upper)

        self.solver = solver = placo.KinematicsSolver(robot)
        solver.mask_fbase(True)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(False)
        solver.dt = 0.0
        self.pos_task = solver.add_position_task(self.tcp_name, np.zeros(3))
        self.pos_task.configure("tcp_position", "hard", 1.0)
        self.axis_task = solver.add_axisalign_task(
            self.tcp_name, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0])
        )
        self.axis_task.configure("tool_axis", "hard", 1.0)
        self.roll_task = solver.add_axisalign_task(
            self.tcp_name, np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
        )
        self.roll_task.configure("spindle_roll", "soft", options.roll_weight)
        self.posture_task = solver.add_joints_task()
        self.posture_task.set_joints({j: float(m) for j, m in zip(self.joint_names, self.mid)})
        self.posture_task.configure("posture", "soft", options.posture_weight)
        self._hard = True
        self._velocity_limits = False

        # Pinocchio check model (fixed base), own data
        self.pmodel = cell_model.model
        self.pdata = self.pmodel.createData()
        self.tcp_id = self.pmodel.getFrameId(self.tcp_name)
        names = [self.pmodel.names[i] for i in range(1, self.pmodel.njoints)]
        if tuple(names[:6]) != self.joint_names:
            raise IKError(f"Pinocchio model joints {names} differ from robot joints {self.joint_names}")
        # joint ids (1-based) of shoulder-lift, elbow and wrist-1: points of the arm plane
        self._arm_points = (2, 3, 4)
        fb = self.pmodel.getFrameId("world_to_base") if self.pmodel.existFrame("world_to_base") else 0
        self._base_z = self.pmodel.frames[fb].placement.rotation[:, 2].copy() if fb else np.array([0.0, 0, 1])
        self._reach: tuple[float, float] | None = None

    # ---------------------------------------------------------------- state
    def set_q(self, q: np.ndarray) -> None:
        """Set the arm configuration [rad] (floating base at identity) and update kinematics."""
        state_q = self.robot.state.q
        state_q[:7] = (0, 0, 0, 0, 0, 0, 1)
        state_q[self.qidx] = q
        self.robot.state.q = state_q
        self.robot.update_kinematics()

    def get_q(self) -> np.ndarray:
        """Arm configuration [rad], robot joint order."""
        q = self.robot.state.q
        return q[7:13].copy() if self._contiguous else q[self.qidx]

    def _set_mode(self, *, hard: bool, velocity_limits: bool, dt: float = 0.0) -> None:
        if hard != self._hard:
            prio = "hard" if hard else "soft"
            self.pos_task.configure("tcp_position", prio, 1.0)
            self.axis_task.configure("tool_axis", prio, 1.0)
            self._hard = hard
        if velocity_limits:
            self.solver.dt = dt
        self.solver.enable_velocity_limits(velocity_limits)
        self._velocity_limits = velocity_limits

    def _solve_once(self) -> int:
        """One placo step with fallbacks; returns 0 (as configured), 1 (hard, step capped at
        ``fallback_step`` instead of the velocity bound), 2 (soft tasks, step capped).

        Without a step cap, a hard linearised step toward an unreachable or singular target is
        huge; the cap keeps the arm near its last configuration so misses stay local.
        """
        solver = self.solver
        try:
            solver.solve(True)
            self.robot.update_kinematics()
            return 0
        except RuntimeError:
            pass
        dt, vel = solver.dt, self._velocity_limits
        solver.dt = max(dt, self.options.fallback_step / float(self.velocity.min()))
        solver.enable_velocity_limits(True)
        code = 1
        try:
            solver.solve(True)
            self.robot.update_kinematics()
        except RuntimeError:
            code = 2
            self.pos_task.configure("tcp_position", "soft", 1.0)
            self.axis_task.configure("tool_axis", "soft", 1.0)
            try:
                solver.solve(True)
                self.robot.update_kinematics()
            except RuntimeError:
                pass
            finally:
                self.pos_task.configure("tcp_position", "hard", 1.0)
                self.axis_task.configure("tool_axis", "hard", 1.0)
        finally:
            solver.dt = dt
            solver.enable_velocity_limits(vel)
        return code

    def _set_targets(self, p, a, x) -> None:
        self.pos_task.target_world = p
        self.axis_task.targetAxis_world = a
        self.roll_task.targetAxis_world = x

    # ---------------------------------------------------------------- Pinocchio figures
    def tcp_poses(self, Q: np.ndarray):
        """FK of configurations (n, 6) [rad] -> TCP positions (n, 3) [m], rotations (n, 3, 3).

        One Pinocchio ``forwardKinematics`` + ``updateFramePlacement`` per row, on the cell's
        fixed-base model (not the solver's): this is the accuracy check of the IK.
        """
        n = len(Q)
        H = np.empty((n, 4, 4))
        m, d, f = self.pmodel, self.pdata, self.tcp_id
        fk, upd = pin.forwardKinematics, pin.updateFramePlacement
        for i in range(n):
            fk(m, d, Q[i])
            H[i] = upd(m, d, f).homogeneous
        return H[:, :3, 3], H[:, :3, :3]

    def figures(self, Q: np.ndarray):
        """FK, Jacobians and arm-plane points for configurations (n, 6).

        Returns:
            P (n, 3) [m], R (n, 3, 3), J (n, 6, 6) tcp Jacobian LOCAL_WORLD_ALIGNED,
            S (n, 3, 3) world positions of the shoulder-lift, elbow and wrist-1 joints [m].
        """
        n = len(Q)
        H = np.empty((n, 4, 4))
        J = np.empty((n, 6, self.pmodel.nv))
        S = np.empty((n, 3, 3))
        m, d, f = self.pmodel, self.pdata, self.tcp_id
        ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        j1, j2, j3 = self._arm_points
        oMi = d.oMi
        for i in range(n):
            J[i] = pin.computeFrameJacobian(m, d, Q[i], f, ref)
            H[i] = pin.updateFramePlacement(m, d, f).homogeneous
            S[i, 0] = oMi[j1].translation
            S[i, 1] = oMi[j2].translation
            S[i, 2] = oMi[j3].translation
        return H[:, :3, 3], H[:, :3, :3], J[:, :, :6], S

    # ---------------------------------------------------------------- single pose
    def solve_pose(
        self,
        position: np.ndarray,
        axis: np.ndarray,
        seed: np.ndarray,
        *,
        x_axis: np.ndarray | None = None,
        roll_weight: float | None = None,
        iterations: int = 200,
        max_step: float = 0.3,
    ) -> tuple[np.ndarray, float, float]:
        """Solve one pose from a seed (no velocity limits; steps capped at ``max_step`` [rad]).

        Args:
            position: (3,) TCP target [m]; axis: (3,) unit tool axis target.
            seed: (6,) start configuration [rad].
            x_axis: (3,) wanted tcp x direction (projected normal to the axis), default: the
                seed's own x axis (stays on the seed's roll).
            roll_weight: weight of the soft x-axis task during this solve (default: options').
            iterations: cap of placo steps.

        Returns:
            q (6,) [rad], position error [m], axis error [rad].
        """
        o = self.options
        axis = axis / np.linalg.norm(axis)
        self.set_q(seed)
        if x_axis is None:
            x_axis = self.robot.get_T_world_frame(self.tcp_name)[:3, 0]
        x = _project_normal(np.asarray(x_axis, float), axis)
        # far from the target a hard linearised step can be infeasible: soft first, then hard
        self._set_mode(hard=False, velocity_limits=True, dt=max_step / max(self.velocity.min(), 1e-9))
        self.roll_task.configure("spindle_roll", "soft", roll_weight if roll_weight is not None else o.roll_weight)
        self._set_targets(position, axis, x)
        pe = ae = np.inf
        for k in range(iterations):
            self._solve_once()
            T = self.robot.get_T_world_frame(self.tcp_name)
            pe = float(np.linalg.norm(T[:3, 3] - position))
            ae = float(np.arccos(np.clip(T[:3, 2].dot(axis), -1, 1)))
            if pe < 1e-3 and ae < 1e-2:
                break
        self._set_mode(hard=True, velocity_limits=False)
        for k in range(20):
            if pe <= 0.1 * o.tol_position and ae <= 0.1 * o.tol_axis:
                break
            self._solve_once()
            T = self.robot.get_T_world_frame(self.tcp_name)
            pe = float(np.linalg.norm(T[:3, 3] - position))
            ae = float(np.arccos(np.clip(T[:3, 2].dot(axis), -1, 1)))
        self.roll_task.configure("spindle_roll", "soft", o.roll_weight)
        return self.get_q(), pe, ae

    # ---------------------------------------------------------------- classification
    def branch_indicators(self, Q: np.ndarray, J: np.ndarray, S: np.ndarray):
        """Per-row signs (n,) whose changes mark branch changes: shoulder, elbow, wrist.

        The elbow sign is that of ``((e - s) x (w - s)) . n2`` with ``s, e, w`` the shoulder-lift,
        elbow and wrist-1 joint origins and ``n2`` the shoulder-lift axis (Jacobian column), so it
        changes only where the arm stretches or folds; the wrist sign changes where joint 5
        crosses 0 or pi (the wrist singularity).
        """
        n2 = J[:, 3:, 1]
        z1 = J[:, 3:, 0]
        s, e, w = S[:, 0], S[:, 1], S[:, 2]
        elbow = np.sign(_elbow_value(J, S))
        h = np.cross(n2, z1)
        shoulder = np.sign(np.sum((w - s) * h, axis=-1))
        wrist = np.sign(np.sin(Q[:, 4]))
        return shoulder, elbow, wrist

    def elbow_signs(self, Q: np.ndarray) -> np.ndarray:
        """The elbow sign of :meth:`branch_indicators` for configurations (n, 6), without FK.

        ``((e - s) x (w - s)) . n2`` is a triple product of vectors fixed in the shoulder-lift
        link's frame except ``w - e``, which joint 3 turns about its axis: rotating the whole
        arm about joints 1 and 2 leaves it unchanged, so it is exactly ``a + b cos q3 + c sin q3``.
        The coefficients are fitted once with Pinocchio and verified on random configurations;
        if the fit does not hold (another kind of joint 3) this falls back to the Jacobians.
        """
        fit = self._elbow_fit()
        if fit is None:
            _, _, J, S = self.figures(Q)
            return np.sign(_elbow_value(J, S))
        a, b, c = fit
        q3 = Q[:, 2]
        return np.sign(a + b * np.cos(q3) + c * np.sin(q3))

    def _elbow_fit(self):
        if not hasattr(self, "_elbow_coeffs"):
            rng = np.random.default_rng(1)
            lo, hi = np.maximum(self.lower, -math.pi), np.minimum(self.upper, math.pi)
            Q = rng.uniform(lo, hi, (24, len(lo)))
            _, _, J, S = self.figures(Q)
            g = _elbow_value(J, S)
            M = np.column_stack([np.ones(len(Q)), np.cos(Q[:, 2]), np.sin(Q[:, 2])])
            coeffs, *_ = np.linalg.lstsq(M, g, rcond=None)
            ok = np.max(np.abs(M @ coeffs - g)) <= 1e-9 * max(1.0, np.max(np.abs(g)))
            self._elbow_coeffs = tuple(float(x) for x in coeffs) if ok else None
            if not ok:
                log.debug("elbow sign: no closed form for this arm, using the Jacobians")
        return self._elbow_coeffs

    def branch_label(self, q: np.ndarray, roll_deg: float) -> str:
        """Words for the branch of one configuration (6,) [rad], independent of axis signs.

        Shoulder front/back: the wrist-1 joint lies ahead of / behind joint 1's axis along link 1's
        x axis. Elbow up/down: the elbow lies above / below the shoulder-wrist line along the
        base's z axis. Wrist flipped: ``sin(q5) < 0``.
        """
        m, d = self.pmodel, self.pdata
        pin.forwardKinematics(m, d, q)
        j1, j2, j3 = self._arm_points
        M1 = d.oMi[1]
        up = self._base_z
        s, e, w = d.oMi[j1].translation, d.oMi[j2].translation, d.oMi[j3].translation
        front = float((w - M1.translation) @ M1.rotation[:, 0]) >= 0
        dsw = (w - s) / np.linalg.norm(w - s)
        off = (e - s) - ((e - s) @ dsw) * dsw
        elbow_up = float(off @ up) >= 0
        return (
            f"shoulder {'front' if front else 'back'}, elbow {'up' if elbow_up else 'down'}, "
            f"wrist {'not flipped' if math.sin(q[4]) >= 0 else 'flipped'}, spindle roll {roll_deg:.0f}°"
        )

    def reach_distances(self) -> tuple[float, float]:
        """Smallest and largest shoulder-lift joint to TCP distance over the joint ranges [m].

        Sampled (4000 configurations within the limits, fixed seed); computed once.
        """
        if self._reach is None:
            rng = np.random.default_rng(0)
            lo = np.maximum(self.lower, -math.pi)
            hi = np.minimum(self.upper, math.pi)
            Q = rng.uniform(lo, hi, (4000, len(lo)))
            m, d, f = self.pmodel, self.pdata, self.tcp_id
            dist = np.empty(len(Q))
            for i, q in enumerate(Q):
                pin.framesForwardKinematics(m, d, q)
                dist[i] = np.linalg.norm(d.oMf[f].translation - d.oMi[self._arm_points[0]].translation)
            self._reach = (float(dist.min()), float(dist.max()))
        return self._reach

    def task_manipulability(self, J: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """Scaled inverse condition number of the 5-DOF task Jacobian (n,) [-]."""
        e1 = _normalize(np.cross(axes, np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])))
        e2 = np.cross(axes, e1)
        J5 = np.empty((len(J), 5, J.shape[2]))
        J5[:, :3] = J[:, :3] / self.options.length_scale
        J5[:, 3] = np.einsum("nk,nkj->nj", e1, J[:, 3:])
        J5[:, 4] = np.einsum("nk,nkj->nj", e2, J[:, 3:])
        ev = np.linalg.eigvalsh(J5 @ J5.transpose(0, 2, 1))
        return np.sqrt(np.maximum(ev[:, 0], 0.0) / ev[:, -1])

    # ---------------------------------------------------------------- the pass
    def follow(
        self,
        positions: np.ndarray,
        axes: np.ndarray,
        x_ref: np.ndarray,
        q_start: np.ndarray,
        dt: float,
        *,
        solves: int | None = None,
        velocity_limits: bool = True,
        progress: Progress | None = None,
        progress_offset: int = 0,
        progress_total: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The fast loop: warm-started solves along poses, velocity-limited at ``dt`` [s].

        Returns:
            Q (n, 6) [rad], fallback (n,) code of the worst fallback used (0 none, 1 velocity
            limits dropped, 2 tasks softened).
        """
        n = len(positions)
        solves = self.options.solves_per_waypoint if solves is None else solves
        X = _project_normal(np.broadcast_to(x_ref, positions.shape), axes)
        nj = len(self.joint_names)
        fb = np.zeros(n, dtype=np.int8)
        self.set_q(q_start)
        self._set_mode(hard=True, velocity_limits=velocity_limits and dt > 0, dt=dt)
        if n == 0:
            return np.empty((0, nj)), fb
        # the axis and roll targets are set only where they change (a flat part: never)
        set_axis = np.r_[True, np.any(axes[1:] != axes[:-1], axis=1)].tolist()
        set_roll = np.r_[True, np.any(X[1:] != X[:-1], axis=1)].tolist()
        # placo applies q <- q + dq for the revolute arm joints, so the configurations are the
        # running sum of the returned steps (bit-identical to reading robot.state.q, which costs
        # a copy per waypoint); only the last solve of each waypoint is kept by the cumulative sum
        vidx = self.vidx
        DQ = np.zeros((n * solves + 1, self.robot.model.nv))
        DQ[0, vidx] = self.get_q()
        pt, at, rt = self.pos_task, self.axis_task, self.roll_task
        solve, update = self.solver.solve, self.robot.update_kinematics
        chunk = max(256, n // 50)
        report = progress is not None
        k = 1
        for i in range(n):
            pt.target_world = positions[i]
            if set_axis[i]:
                at.targetAxis_world = axes[i]
            if set_roll[i]:
                rt.targetAxis_world = X[i]
            for _ in range(solves):
                try:
                    DQ[k] = solve(True)
                    update()
                except RuntimeError:
                    before = self.get_q()
                    fb[i] = max(fb[i], self._solve_once())
                    DQ[k, vidx] = self.get_q() - before
                k += 1
            if report and (i % chunk == chunk - 1):
                progress(progress_offset + i + 1, progress_total)
        Q = np.cumsum(DQ[:, vidx], axis=0)[solves::solves]
        self._set_mode(hard=True, velocity_limits=False)
        return Q, fb

    def refine(
        self,
        Q: np.ndarray,
        idx: np.ndarray,
        positions: np.ndarray,
        axes: np.ndarray,
        x_ref: np.ndarray,
        iterations: np.ndarray,
    ) -> None:
        """Re-solve waypoints ``idx`` (in order) from their own configuration, in place."""
        o = self.options
        self._set_mode(hard=True, velocity_limits=True, dt=o.fallback_step / float(self.velocity.min()))
        for i in idx:
            a = axes[i]
            p = positions[i]
            self.set_q(Q[i] if i == 0 or i - 1 not in idx else Q[i - 1])
            self._set_targets(p, a, _project_normal(x_ref, a))
            for k in range(o.max_iterations):
                self._solve_once()
                iterations[i] += 1
                T = self.robot.get_T_world_frame(self.tcp_name)
                if (
                    np.linalg.norm(T[:3, 3] - p) <= 0.1 * o.tol_position
                    and math.acos(min(1.0, float(T[:3, 2].dot(a)))) <= 0.1 * o.tol_axis
                ):
                    break
            Q[i] = self.get_q()
        self._set_mode(hard=True, velocity_limits=False)


# --------------------------------------------------------------------------- functions


def _errors(P, R, positions, axes):
    pe = np.linalg.norm(P - positions, axis=1)
    ae = np.arccos(np.clip(np.sum(R[:, :, 2] * _normalize(axes), axis=1), -1.0, 1.0))
    return pe, ae


def _elbow_value(J, S):
    """``((e - s) x (w - s)) . n2`` per row (see :meth:`CellIK.branch_indicators`) [m^2]."""
    s, e, w = S[:, 0], S[:, 1], S[:, 2]
    return np.sum(np.cross(e - s, w - s) * J[:, 3:, 1], axis=-1)


def pose_errors(ik: CellIK, Q: np.ndarray, positions: np.ndarray, axes: np.ndarray):
    """Position [m] and axis [rad] errors of configurations (n, 6) against poses, via Pinocchio."""
    P, R = ik.tcp_poses(Q)
    return _errors(P, R, positions, axes)


def _seed_variants(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:
    """Seeds on other branches: elbow mirrored (q2 + q3, -q3), wrist flipped (q4 + pi, -q5, q6 + pi)."""
    out = [q.copy()]
    e = q.copy()
    e[1], e[2] = q[1] + q[2], -q[2]
    out.append(e)
    for base in (q, e):
        w = base.copy()
        w[3] += math.pi
        w[4] = -base[4]
        w[5] += math.pi
        for j in (3, 5):  # bring back into the limits by whole turns
            while w[j] > upper[j]:
                w[j] -= 2 * math.pi
            while w[j] < lower[j]:
                w[j] += 2 * math.pi
        out.append(w)
    return [np.clip(s, lower, upper) for s in out]


def _start_score(margin, man, dist):
    return np.minimum(margin, 1.0) + 2.0 * np.minimum(man / 0.1, 1.0) - 0.2 * np.minimum(dist, 5.0)


def _preview_score(ik: CellIK, pass_, q, x_ref, dist, dt, samples_per_loop) -> tuple[float, float]:
    """Coarse preview of a pass from start ``q`` (a few waypoints per loop, 3 solves each).

    Returns:
        score (start score with the preview's worst margin and manipulability, minus 10 per
        share of missed preview waypoints), share of missed preview waypoints.
    """
    o = ik.options
    step = max(1, samples_per_loop // max(o.preview_per_loop, 1))
    sub = np.arange(0, len(pass_), step)
    Ps, As = pass_.positions[sub], pass_.axes[sub]
    Qp, _ = ik.follow(Ps, As, x_ref, q, dt, solves=3, velocity_limits=False)
    pe, ae = pose_errors(ik, Qp, Ps, As)
    every = max(1, len(Qp) // 40)
    _, _, Jp, _ = ik.figures(Qp[::every])
    m_p = np.minimum(Qp - ik.lower, ik.upper - Qp).min()
    man_p = ik.task_manipulability(Jp, As[::every]).min()
    miss = float(np.mean((pe > 1e-3) | (ae > 1e-2)))
    return float(_start_score(m_p, man_p, dist)) - 10.0 * miss, miss


@dataclass(frozen=True)
class StartHint:
    """What the previous pass started with, offered to :func:`choose_start` as first candidate.

    Attributes:
        roll: spindle roll of the start: angle of the tcp x axis about the tool axis from the
            pass's roll-zero direction (world -z projected normal to the axis) [rad].
        branch: branch words of the start without the roll (``shoulder ..., elbow ..., wrist ...``).
        score: preview score the start was chosen with [-].
    """

    roll: float
    branch: str
    score: float


def choose_start(
    ik: CellIK,
    pass_,
    q_previous: np.ndarray,
    *,
    dt: float,
    samples_per_loop: int,
    hint: StartHint | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """Choose the start configuration of a pass on purpose.

    Seeds are ``q_previous`` (home for the first pass, the previous pass's end after) and the
    robot's home, each with its elbow-mirrored and wrist-flipped variants; each seed is solved at
    ``options.n_rolls`` spindle rolls (tcp x about the tool axis). Candidates that reach the first
    pose are scored by joint-limit margin, task manipulability and distance from ``q_previous``;
    the best few are previewed along the pass (a few waypoints per loop) and scored again with the
    worst margin and manipulability of the preview.

    With a ``hint`` (the previous pass's start: passes of a raster are alike), the first candidate
    is ``q_previous`` solved at the hint's roll. When it stays on the hint's branch, its preview
    misses nothing and scores at least ``hint.score - options.start_reuse_slack``, it is taken
    and the search above is skipped.

    Returns:
        q (6,) start configuration [rad], x_ref (3,) reference tcp x direction [-], branch text.
    """
    return _choose_start(ik, pass_, q_previous, dt=dt, samples_per_loop=samples_per_loop, hint=hint)[:3]


def _branch_words(text: str) -> str:
    return text.split(", spindle roll")[0]


def _choose_start(ik: CellIK, pass_, q_previous, *, dt, samples_per_loop, hint=None):
    """:func:`choose_start`, also returning the :class:`StartHint` for the next pass."""
    o = ik.options
    p0, a0 = pass_.positions[0], _normalize(pass_.axes[0])
    xr0 = _reference_x(a0)
    q_previous = np.asarray(q_previous, float)
    if hint is not None and o.start_reuse_slack >= 0:
        x = _rotate_about(xr0, a0, hint.roll)
        q, pe, ae = ik.solve_pose(p0, a0, q_previous, x_axis=x, roll_weight=1.0, iterations=150)
        if pe <= o.tol_position and ae <= o.tol_axis:
            x_ref = ik.tcp_poses(q[None])[1][0][:, 0]
            roll = float(_signed_angle(xr0[None], x_ref[None], a0[None])[0])
            text = ik.branch_label(q, math.degrees(roll) % 360.0)
            dist = float(np.max(np.abs(q - q_previous) / ik.velocity))
            s, miss = _preview_score(ik, pass_, q, x_ref, dist, dt, samples_per_loop)
            if _branch_words(text) == hint.branch and miss == 0 and s >= hint.score - o.start_reuse_slack:
                log.info("pass %d start: %s (previous pass's roll and branch, score %.3f)", pass_.index, text, s)
                return q, x_ref, text, StartHint(roll, _branch_words(text), max(s, hint.score))
            log.debug("pass %d: previous start does not carry over (score %.3f, miss %.2f)", pass_.index, s, miss)
    seeds = _seed_variants(q_previous, ik.lower, ik.upper)
    if not np.allclose(q_previous, ik.home):
        seeds += _seed_variants(ik.home, ik.lower, ik.upper)
    rolls = np.arange(o.n_rolls) * (2 * math.pi / o.n_rolls)
    cands = []
    for seed in seeds:
        for r in rolls:
            x = _rotate_about(xr0, a0, float(r))
            q, pe, ae = ik.solve_pose(p0, a0, seed, x_axis=x, roll_weight=1.0, iterations=150)
            if pe <= o.tol_position and ae <= o.tol_axis:
                cands.append(q)
    if not cands:
        log.warning("pass %d: no start candidate reaches the first pose; starting from the previous configuration", pass_.index)
        return q_previous, xr0, "no branch reaches the first pose", None
    C = np.array(cands)
    # drop duplicates (same configuration reached from several seeds)
    keep = []
    for i, q in enumerate(C):
        if all(np.max(np.abs(q - C[k])) > 1e-3 for k in keep):
            keep.append(i)
    C = C[keep]
    v = ik.velocity
    margin = np.minimum(C - ik.lower, ik.upper - C) .min(axis=1)
    _, R, J, S = ik.figures(C)
    man = ik.task_manipulability(J, np.broadcast_to(a0, (len(C), 3)))
    dist = np.max(np.abs(C - q_previous) / v, axis=1)  # [s] at full speed

    s0 = _start_score(margin, man, dist)
    order = np.argsort(-s0)[: o.preview_candidates]
    # coarse preview of the pass from each of the best candidates
    best, best_s = order[0], -np.inf
    for c in order:
        s, _ = _preview_score(ik, pass_, C[c], R[c][:, 0], dist[c], dt, samples_per_loop)
        if s > best_s:
            best, best_s = c, s
    q = C[best]
    x_ref = R[best][:, 0]
    roll = float(_signed_angle(xr0[None], x_ref[None], a0[None])[0])
    text = ik.branch_label(q, math.degrees(roll) % 360.0)
    log.info("pass %d start: %s (%d candidates, score %.3f)", pass_.index, text, len(C), best_s)
    return q, x_ref, text, StartHint(roll, _branch_words(text), float(best_s))


def solve_pass(
    ik: CellIK,
    pass_,
    *,
    dt: float,
    samples_per_loop: int,
    q_previous: np.ndarray,
    progress: Progress | None = None,
    progress_offset: int = 0,
    progress_total: int = 0,
) -> PassJoints:
    """Solve one :class:`~robotpolish.toolpath.Pass`.

    Args:
        ik: the cell's :class:`CellIK`.
        pass_: the pass (positions (n, 3) [m], unit axes (n, 3), world frame).
        dt: time between waypoints [s] (``loop_time / samples_per_loop``).
        samples_per_loop: toolpath samples per loop (for the start preview).
        q_previous: (6,) configuration the robot comes from [rad] (home or the previous pass end).

    Returns:
        :class:`PassJoints` with errors, limit margins, manipulability, roll, events and reasons.
    """
    return _solve_pass(
        ik, pass_, dt=dt, samples_per_loop=samples_per_loop, q_previous=q_previous, progress=progress,
        progress_offset=progress_offset, progress_total=progress_total,
    )[0]


def _solve_pass(ik, pass_, *, dt, samples_per_loop, q_previous, progress=None, progress_offset=0, progress_total=0, hint=None):
    """:func:`solve_pass` with a start hint in and the next pass's hint out."""
    o = ik.options
    P = np.ascontiguousarray(pass_.positions, dtype=float)
    A = np.ascontiguousarray(_normalize(np.asarray(pass_.axes, dtype=float)))
    n = len(P)
    t0 = time.perf_counter()
    q0, x_ref, branch, next_hint = _choose_start(ik, pass_, q_previous, dt=dt, samples_per_loop=samples_per_loop, hint=hint)
    t1 = time.perf_counter()
    Q, fb = ik.follow(P, A, x_ref, q0, dt, progress=progress, progress_offset=progress_offset, progress_total=progress_total)
    iterations = np.full(n, o.solves_per_waypoint, dtype=np.int32)
    t2 = time.perf_counter()
    Pk, R = ik.tcp_poses(Q)  # the accuracy check: Pinocchio FK of every waypoint
    pe, ae = _errors(Pk, R, P, A)
    miss = np.flatnonzero((pe > o.tol_position) | (ae > o.tol_axis))
    t3 = time.perf_counter()
    if miss.size:
        ik.refine(Q, miss, P, A, x_ref, iterations)
    t4 = time.perf_counter()
    if miss.size:
        Pm, Rm = ik.tcp_poses(Q[miss])
        R[miss] = Rm
        pe[miss], ae[miss] = _errors(Pm, Rm, P[miss], A[miss])
    figs = _figures(ik, Q, P, A, q0, dt, pe, ae, R)
    t5 = time.perf_counter()
    pj = PassJoints(
        index=pass_.index,
        u=np.asarray(pass_.u, float),
        q=Q,
        position_error=pe,
        axis_error=ae,
        branch=branch,
        dt=dt,
        iterations=iterations,
        solve_time=(t2 - t1) + (t4 - t3),
        check_time=(t3 - t2) + (t5 - t4),
        start_time=t1 - t0,
        **figs,
    )
    log.info(
        "pass %d: %d waypoints, %.1f µs/waypoint solve, %d re-solved, max error %.2e m / %.2e°, %d events",
        pass_.index, n, 1e6 * pj.solve_time / max(n, 1), miss.size, pe.max(), math.degrees(ae.max()), len(pj.events),
    )
    return pj, next_hint


def _sample_rows(n: int, every: int, extra: np.ndarray) -> np.ndarray:
    """Sorted unique rows: every ``every``-th, the last one and ``extra``."""
    return np.unique(np.r_[np.arange(0, n, max(every, 1)), n - 1, np.asarray(extra, dtype=int)]).astype(int)


def _figures(ik: CellIK, Q, targets, A, q0, dt, pe, ae, R) -> dict:
    """Reach and continuity figures of a solved pass.

    Exact at every waypoint (vectorised from ``Q`` and the Pinocchio FK rotations ``R``): limit
    margins, step ratios, roll, wrist and elbow signs (the elbow in closed form,
    :meth:`CellIK.elbow_signs`), so the continuity events are found at every waypoint.
    The Jacobian figures (manipulability, task manipulability) cost a Jacobian each: they are
    computed every ``options.figures_every``-th waypoint, at the last one, at every waypoint that
    misses the accuracy, and at every waypoint of a stretch whose sampled task manipulability
    comes within twice ``singular_threshold``; in between they are interpolated linearly.
    """
    o = ik.options
    n = len(Q)
    bad = (pe > o.tol_position) | (ae > o.tol_axis)
    margin = np.minimum(Q - ik.lower, ik.upper - Q)
    rows = _sample_rows(n, o.figures_every, np.flatnonzero(bad))
    _, _, J, S = ik.figures(Q[rows])
    tman_r = ik.task_manipulability(J, A[rows])
    low = tman_r < 2.0 * o.singular_threshold
    if low.any() and len(rows) < n:
        near = np.flatnonzero(low[:-1] | low[1:])  # sample intervals touching a low value
        dense = np.concatenate([np.arange(rows[k], rows[k + 1] + 1) for k in near] + [rows[low]])
        more = np.setdiff1d(dense, rows)
        if more.size:
            _, _, Jm, Sm = ik.figures(Q[more])
            rows = np.r_[rows, more]
            order = np.argsort(rows, kind="stable")
            rows, J, S = rows[order], np.concatenate([J, Jm])[order], np.concatenate([S, Sm])[order]
            tman_r = ik.task_manipulability(J, A[rows])
    at = np.arange(n)
    man = np.interp(at, rows, np.abs(np.linalg.det(J)))
    tman = np.interp(at, rows, tman_r)
    x = R[:, :, 0]
    x0 = _project_normal(np.broadcast_to(x[0], x.shape), A)
    roll = np.unwrap(_signed_angle(x0, x, A))
    dq = np.diff(np.vstack([q0, Q]), axis=0)
    ratio = np.abs(dq) / (dt * ik.velocity) if dt > 0 else np.zeros_like(dq)
    events = []
    tol = 1e-6
    names = ik.joint_names
    for i, j in zip(*np.nonzero(ratio > o.velocity_margin * (1 + tol) + tol)):
        events.append({"kind": "jump", "index": int(i), "joint": names[j], "value": float(ratio[i, j])})
    el = ik.elbow_signs(Q)
    wr = np.sign(np.sin(Q[:, 4]))  # as in branch_indicators
    for i in np.flatnonzero(wr[1:] * wr[:-1] < 0) + 1:
        events.append({"kind": "wrist flip", "index": int(i), "joint": names[4], "value": float(Q[i, 4])})
    for i in np.flatnonzero(el[1:] * el[:-1] < 0) + 1:
        events.append({"kind": "elbow change", "index": int(i), "joint": names[2], "value": float(Q[i, 2])})
    events.sort(key=lambda e: (e["index"], e["kind"]))
    reason = np.full(len(Q), "", dtype=object)
    if bad.any():  # every missed waypoint is a sampled row: its figures are exact
        ib = np.flatnonzero(bad)
        kb = np.searchsorted(rows, ib)
        at_limit = margin[ib].min(axis=1) < o.limit_threshold
        singular = tman_r[kb] < o.singular_threshold
        dmin, dmax = ik.reach_distances()
        dist = np.linalg.norm(targets[ib] - S[kb, 0], axis=1)
        beyond = (dist > 0.995 * dmax) | (dist < 1.005 * dmin)
        rb = np.full(len(ib), "out of reach", dtype=object)
        rb[singular] = "singular"
        rb[at_limit] = "joint limit"
        rb[beyond] = "out of reach"
        reason[ib] = rb
    return {
        "limit_margin": margin,
        "manipulability": man,
        "task_manipulability": tman,
        "roll": roll,
        "step_ratio": ratio,
        "events": tuple(events),
        "reason": reason,
    }


#: waypoints from which :func:`solve_toolpath` solves the toolpath in two halves, one per core
SPLIT_MIN_WAYPOINTS = 20_000


def _solve_passes(ik, passes, dt, samples_per_loop, q_prev, hint, progress=None, done=0, total=0) -> list:
    """Solve ``passes`` in order from ``q_prev`` (each from the previous pass's end)."""
    out = []
    for p in passes:
        pj, hint = _solve_pass(ik, p, dt=dt, samples_per_loop=samples_per_loop, q_previous=q_prev,
                               progress=progress, progress_offset=done, progress_total=total, hint=hint)
        out.append(pj)
        done += len(p)
        q_prev = pj.q[-1]
        if progress is not None:
            progress(done, total)
    return out


def solve_toolpath(
    cell_model,
    toolpath,
    *,
    loop_time: float | None = None,
    progress: Progress | None = None,
    options: IKOptions | None = None,
    q_start: np.ndarray | None = None,
    ik: CellIK | None = None,
    split: bool | None = None,
) -> JointPath:
    """Convert every tool pose of a toolpath into joint configurations.

    Passes are solved in order, each starting from the previous pass's end. A toolpath of
    ``SPLIT_MIN_WAYPOINTS`` or more (and 4 passes or more) is solved in two halves, the second
    in a second process: its first pass starts as if it came from the first pass's start, with
    that start as its hint. The split depends on the toolpath only, not on the machine, so the
    result is the same with one core or two.

    Args:
        cell_model: :class:`robotpolish.model.CellModel` of the cell.
        toolpath: :class:`robotpolish.toolpath.Toolpath`.
        loop_time: time per loop the velocity bounds are checked at [s] (default: the
            toolpath's ``loop_time``); each waypoint's step is ``loop_time / samples_per_loop``.
        progress: optional callback ``progress(done, total)`` in waypoints.
        options: :class:`IKOptions`.
        q_start: (6,) configuration before the first pass [rad] (default: the robot's home).
        ik: a prebuilt :class:`CellIK` to reuse.
        split: solve in two halves (see above); default: by the toolpath's size.

    Returns:
        :class:`JointPath`; check it with :func:`reach_report` (nothing raises on a miss).
    """
    ik = ik or CellIK(cell_model, options)
    loop_time = float(toolpath.loop_time if loop_time is None else loop_time)
    dt = loop_time / toolpath.samples_per_loop
    total = toolpath.n_poses
    q_prev = ik.home if q_start is None else np.asarray(q_start, float)
    spl = toolpath.samples_per_loop
    all_passes = toolpath.passes
    if split is None:
        split = total >= SPLIT_MIN_WAYPOINTS and len(all_passes) >= 4
    if split:
        # two halves, the second in a forked process: it starts as if it came from the first
        # pass's start, with the first pass's start as its hint (the passes of a raster are alike)
        m = (len(all_passes) + 1) // 2
        first, hint = _solve_pass(ik, all_passes[0], dt=dt, samples_per_loop=spl, q_previous=q_prev)
        job = parallel.start_call(_solve_passes, ik, all_passes[m:], dt, spl, first.q[0], hint)
        head = [first] + _solve_passes(ik, all_passes[1:m], dt, spl, first.q[-1], hint, progress,
                                       len(all_passes[0]), total)
        passes = head + parallel.result(job)
        if progress is not None:
            progress(total, total)
    else:
        passes = _solve_passes(ik, all_passes, dt, spl, q_prev, None, progress, 0, total)
    jp = JointPath(
        joint_names=ik.joint_names,
        passes=tuple(passes),
        loop_time=loop_time,
        velocity_margin=ik.options.velocity_margin,
        velocity=ik.velocity.copy(),
        lower=ik.lower.copy(),
        upper=ik.upper.copy(),
    )
    st = jp.stats()
    log.info(
        "IK: %d waypoints, %.1f µs/waypoint (solve %.1f, check %.1f), %.2f iterations/waypoint",
        st["waypoints"], st["us_per_waypoint_total"], st["us_per_waypoint_solve"],
        st["us_per_waypoint_check"], st["iterations_per_waypoint"],
    )
    return jp


def solve_pose(
    cell_model,
    position: np.ndarray,
    axis: np.ndarray,
    seed: np.ndarray,
    *,
    x_axis: np.ndarray | None = None,
    ik: CellIK | None = None,
) -> tuple[np.ndarray, float, float]:
    """Solve a single tool pose from a seed configuration (stays on the seed's branch).

    Args:
        position: (3,) TCP [m]; axis: (3,) unit tool axis, world frame.
        seed: (6,) [rad]; x_axis: wanted tcp x direction (default: the seed's).

    Returns:
        q (6,) [rad], position error [m], axis error [rad].
    """
    ik = ik or CellIK(cell_model)
    return ik.solve_pose(np.asarray(position, float), np.asarray(axis, float), np.asarray(seed, float), x_axis=x_axis)


#: largest lift between two seeded solves of approach_configurations [m]
LIFT_STEP = 0.01


def approach_configurations(
    cell_model,
    toolpath,
    joint_path: JointPath,
    distance: float,
    *,
    ik: CellIK | None = None,
) -> tuple[PassEnds, ...]:
    """Configurations above the first and last pose of every pass, lifted along the normal.

    Each is solved from the pass's own first / last configuration (same branch, same spindle
    roll), so the approach and retract moves are short joint moves.

    Args:
        distance: lift along the outward surface normal (``Pass.normals``) [m].

    Returns:
        one :class:`PassEnds` per pass.
    """
    ik = ik or CellIK(cell_model)
    out = []
    for p, pj in zip(toolpath.passes, joint_path.passes):
        res = []
        for k in (0, -1):
            n = p.normals[k] / np.linalg.norm(p.normals[k])
            a = p.axes[k] / np.linalg.norm(p.axes[k])
            # lift in steps of at most LIFT_STEP, each seeded by the last, so the solution follows
            # the pass's own branch instead of jumping to another one
            steps = max(1, int(np.ceil(distance / LIFT_STEP)))
            q = pj.q[k]
            for h in np.linspace(distance / steps, distance, steps):
                pos = p.positions[k] + h * n
                sol = ik.solve_pose(pos, a, q)
                q = sol[0]
            res.append((sol, np.r_[pos, a].reshape(2, 3)))
        (qa, pea, aea), pa = res[0]
        (qr, per, aer), pr = res[1]
        out.append(
            PassEnds(
                index=p.index, approach=qa, retract=qr, approach_pose=pa, retract_pose=pr,
                position_error=np.array([pea, per]), axis_error=np.array([aea, aer]), distance=float(distance),
            )
        )
    return tuple(out)


def reach_report(joint_path: JointPath, tol_pos: float = 1e-5, tol_axis: float = math.radians(0.01)) -> dict:
    """Reach and continuity summary of a joint path (plain JSON-able data).

    Args:
        tol_pos: position accuracy [m]; tol_axis: axis accuracy [rad].

    Returns:
        ``{ok, reach_ok, continuity_ok, tol_position_m, tol_axis_deg, waypoints, max_position_error_m,
        max_axis_error_deg, min_limit_margin_rad, min_task_manipulability, unreachable: [...],
        events: [...], passes: [...]}``. ``unreachable`` holds ranges
        ``{pass, first, last, count, reason, max_position_error_m, max_axis_error_deg,
        min_limit_margin_rad, joint_at_limit, min_task_manipulability}``; ``events`` holds
        ``{pass, kind, index, joint, value}``. ``ok`` is the reach check: every waypoint within
        the accuracy; ``continuity_ok`` is False on any jump, wrist flip or elbow change.
        Errors, limit margins and events are per waypoint; ``min_task_manipulability`` is the
        minimum over the waypoints where it was computed (every ``IKOptions.figures_every``-th,
        every missed waypoint and every waypoint of a near-singular stretch, see
        :func:`solve_pass`), so within an unreachable range it is exact.
    """
    unreachable = []
    events = []
    passes = []
    names = joint_path.joint_names
    for pj in joint_path.passes:
        bad = (pj.position_error > tol_pos) | (pj.axis_error > tol_axis)
        reason = pj.reason if len(pj.reason) == len(pj.u) else np.full(len(pj.u), "", dtype=object)
        for first, last in _ranges(bad):
            sl = slice(first, last + 1)
            rs = [r or "out of reach" for r in reason[sl]]
            main = max(set(rs), key=rs.count)
            lm = pj.limit_margin[sl]
            jmin = int(np.argmin(lm.min(axis=0)))
            entry = {
                "pass": pj.index,
                "first": first,
                "last": last,
                "count": last - first + 1,
                "reason": main,
                "max_position_error_m": float(pj.position_error[sl].max()),
                "max_axis_error_deg": math.degrees(float(pj.axis_error[sl].max())),
                "min_limit_margin_rad": float(lm.min()),
                "joint_at_limit": names[jmin] if main == "joint limit" else None,
            }
            if len(pj.task_manipulability):
                entry["min_task_manipulability"] = float(pj.task_manipulability[sl].min())
            unreachable.append(entry)
        for e in pj.events:
            events.append({"pass": pj.index, **e})
        passes.append(
            {
                "pass": pj.index,
                "waypoints": len(pj.u),
                "branch": pj.branch,
                "max_position_error_m": float(pj.position_error.max()) if len(pj.u) else 0.0,
                "max_axis_error_deg": math.degrees(float(pj.axis_error.max())) if len(pj.u) else 0.0,
                "min_limit_margin_rad": float(pj.limit_margin.min()) if len(pj.u) else 0.0,
                "roll_band_deg": math.degrees(float(np.ptp(pj.roll))) if len(pj.roll) else 0.0,
                "max_step_ratio": float(pj.step_ratio.max()) if pj.step_ratio.size else 0.0,
                "unreachable_waypoints": int(bad.sum()),
                "events": len(pj.events),
            }
        )
    allpe = [pj.position_error for pj in joint_path.passes if len(pj.u)]
    allae = [pj.axis_error for pj in joint_path.passes if len(pj.u)]
    tm = [pj.task_manipulability for pj in joint_path.passes if len(pj.task_manipulability)]
    reach_ok = not unreachable
    return {
        "ok": reach_ok,
        "reach_ok": reach_ok,
        "continuity_ok": not events,
        "tol_position_m": tol_pos,
        "tol_axis_deg": math.degrees(tol_axis),
        "waypoints": joint_path.n_poses,
        "max_position_error_m": float(max((x.max() for x in allpe), default=0.0)),
        "max_axis_error_deg": math.degrees(float(max((x.max() for x in allae), default=0.0))),
        "min_limit_margin_rad": float(min((pj.limit_margin.min() for pj in joint_path.passes if len(pj.u)), default=0.0)),
        "min_task_manipulability": float(min((x.min() for x in tm), default=0.0)),
        "unreachable": unreachable,
        "events": events,
        "passes": passes,
    }
