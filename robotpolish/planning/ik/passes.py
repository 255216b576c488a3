"""Passes to joints: :func:`solve_pass`, :func:`solve_toolpath` and the values they return.

Every tool pose of a :class:`~robotpolish.planning.toolpath.Toolpath` (TCP position and unit tool axis,
world frame) becomes a joint configuration of the cell's robot. Each pass starts from a
configuration chosen on purpose (:func:`~robotpolish.planning.ik.start.choose_start`) and placo follows it
with warm-started, velocity-limited solves (:meth:`CellIK.follow`) on every
``IKOptions.follow_stride``-th waypoint; every waypoint is then solved exactly from the spline
through those configurations, keeping placo's spindle roll
(:func:`~robotpolish.planning.ik.exact.exact_poses`, Gauss-Newton on all waypoints at once), and
checked by forward kinematics (Pinocchio's, or the vectorised kernel that checks itself against
it). Where that misses, passes a joint limit or jumps, placo follows
every waypoint, the result is checked with Pinocchio waypoint by waypoint and the misses are
re-solved with more iterations (:meth:`CellIK.refine`). A pass solved again with other corner
blends starts from its previous solution (:func:`resolve_pass`). Nothing raises on a miss: misses
and continuity events are data (:func:`reach_report`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from robotpolish.planning.ik.exact import _exact_checked
from robotpolish.planning.ik.geometry import normalize
from robotpolish.planning.ik.reach import continuity_events, fk_errors, pass_figures
from robotpolish.planning.ik.solver import CellIK, IKOptions, Progress, follow_stride
from robotpolish.planning.ik.start import StartHint, choose_start_and_hint

log = logging.getLogger(__name__)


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
        iterations: (n,) solver steps spent on each waypoint: placo solves, or the Gauss-Newton
            steps of the exact solve (:func:`exact_poses`).
        events: continuity events, dicts ``{kind, index, joint, value}``, kind in
            ``jump`` (step beyond the velocity bound), ``wrist flip``, ``elbow change``.
        reason: (n,) why a waypoint misses the accuracy: "" (it does not), ``out of reach``,
            ``joint limit`` or ``singular``.
        dt: time step between waypoints [s].
        solve_time: wall time of the pass's solve (fast loop + re-solves) [s].
        check_time: wall time of the Pinocchio check and figures [s].
        start_time: wall time of the start-configuration search [s].
        starts: the start candidates previewed for this pass, best first, each a dict (branch,
            roll_deg, score, clearance_mm and the pair where it binds, limit_margin_rad,
            task_manipulability, distance_s, miss, chosen, how): why this roll and branch.
        clearance: smallest clearance of the pass's preview from the chosen start [m] (coal, the
            cell model's environment and self pairs; inf when not measured).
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
    starts: tuple = ()
    clearance: float = math.inf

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
            "starts": [{"pass": p.index, "branch": p.branch,
                        "preview_clearance_mm": 1e3 * p.clearance if np.isfinite(p.clearance) else None,
                        "candidates": list(p.starts)} for p in self.passes],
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
    """Solve one :class:`~robotpolish.planning.toolpath.Pass`.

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


def _solve_pass(
    ik: CellIK,
    pass_,
    *,
    dt: float,
    samples_per_loop: int,
    q_previous: np.ndarray,
    progress: Progress | None = None,
    progress_offset: int = 0,
    progress_total: int = 0,
    hint: StartHint | None = None,
    start: tuple | None = None,
) -> tuple[PassJoints, StartHint | None]:
    """:func:`solve_pass` with a start hint in and the next pass's hint out (``start``: the pass's
    :func:`_pass_start`, when already chosen)."""
    o = ik.options
    P = np.ascontiguousarray(pass_.positions, dtype=float)
    A = np.ascontiguousarray(normalize(np.asarray(pass_.axes, dtype=float)))
    n = len(P)
    if start is None:
        start = _pass_start(ik, pass_, q_previous, dt, samples_per_loop, hint)
    (q0, x_ref, branch, next_hint, starts), start_time = start
    chosen = [r for r in starts if r["chosen"]]
    clearance = chosen[0]["clearance_mm"] / 1e3 if chosen and chosen[0]["clearance_mm"] is not None else math.inf
    t1 = time.perf_counter()
    stride = follow_stride(o, samples_per_loop)
    strided = _follow_strided(ik, P, A, pass_.u, x_ref, q0, dt, stride, progress, progress_offset, progress_total)
    figs = None
    if strided is not None:
        Q, pe, ae, R, steps = strided
        iterations = np.full(n, steps, dtype=np.int32)
        t2 = t3 = t4 = time.perf_counter()
        figs = pass_figures(ik, Q, P, A, q0, dt, pe, ae, R)
        if any(e["kind"] == "jump" for e in figs["events"]):
            figs = None  # placo follows every waypoint, each step within the velocity bound
    how = f"placo every {stride}th waypoint, exact in between" if figs is not None else "placo throughout"
    if figs is None:
        t1 = time.perf_counter()
        Q, _ = ik.follow(P, A, x_ref, q0, dt, progress=progress, progress_offset=progress_offset,
                         progress_total=progress_total)
        iterations = np.full(n, o.solves_per_waypoint, dtype=np.int32)
        t2 = time.perf_counter()
        Pk, R = ik.tcp_poses(Q)  # the accuracy check: Pinocchio FK of every waypoint
        pe, ae = fk_errors(Pk, R, P, A)
        miss = np.flatnonzero((pe > o.tol_position) | (ae > o.tol_axis))
        t3 = time.perf_counter()
        if miss.size:
            ik.refine(Q, miss, P, A, x_ref, iterations)
        t4 = time.perf_counter()
        if miss.size:
            Pm, Rm = ik.tcp_poses(Q[miss])
            R[miss] = Rm
            pe[miss], ae[miss] = fk_errors(Pm, Rm, P[miss], A[miss])
        figs = pass_figures(ik, Q, P, A, q0, dt, pe, ae, R)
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
        start_time=start_time,
        starts=starts,
        clearance=clearance,
        **figs,
    )
    log.info(
        "pass %d: %d waypoints, %.1f µs/waypoint solve, %s, max error %.2e m / %.2e°, %d events",
        pass_.index, n, 1e6 * pj.solve_time / max(n, 1),
        how,
        pe.max(), math.degrees(ae.max()), len(pj.events),
    )
    return pj, next_hint


def _pass_start(ik: CellIK, pass_, q_previous, dt: float, samples_per_loop: int, hint: StartHint | None):
    """The pass's start (:func:`~robotpolish.planning.ik.start.choose_start_and_hint`, at the rank
    ``IKOptions.start_ranks`` asks for) and the seconds it took."""
    t = time.perf_counter()
    rank = dict(ik.options.start_ranks).get(pass_.index, 0)
    start = choose_start_and_hint(ik, pass_, q_previous, dt=dt, samples_per_loop=samples_per_loop, hint=hint,
                                  rank=rank)
    return start, time.perf_counter() - t


def _exact_again(ik: CellIK, pass_, previous: PassJoints):
    """``(P, A, exact)``: the pass's TCP positions and unit axes, and :func:`_exact_checked` from
    ``previous``'s joints; None where the waypoint counts differ or it declines."""
    P = np.ascontiguousarray(pass_.positions, dtype=float)
    A = np.ascontiguousarray(normalize(np.asarray(pass_.axes, dtype=float)))
    if len(P) != len(previous.q):
        return None
    exact = _exact_checked(ik, P, A, previous.q)
    return None if exact is None else (P, A, exact)


def _new_events(events: list[dict], previous: PassJoints) -> bool:
    """Whether ``events`` has a kind of continuity event that ``previous`` has not."""
    return bool({e["kind"] for e in events} - {e["kind"] for e in previous.events})


def resolved_joints(ik: CellIK, pass_, previous: PassJoints) -> np.ndarray | None:
    """The joints (n, 6) [rad] :func:`resolve_pass` gives ``pass_`` from ``previous``, or None
    where it declines, without the figures it computes: what a loop time figure needs."""
    again = _exact_again(ik, pass_, previous)
    if again is None:
        return None
    Q = again[2][0]
    return None if _new_events(continuity_events(ik, Q, Q[0], previous.dt), previous) else Q


def resolve_pass(ik: CellIK, pass_, previous: PassJoints) -> PassJoints | None:
    """The joints of ``pass_`` from a solution of a nearby pass: the same pass with other corner
    blends (the same samples, moved by a fraction of a millimetre), every waypoint solved exactly
    from ``previous`` on its spindle roll (:func:`exact_poses`), or None when that does not give an
    equally good pass (the caller then follows the pass with placo, :func:`solve_pass`).

    Declined: what :func:`exact_poses` declines, a different number of waypoints, a waypoint that
    misses the accuracy, a configuration past a joint limit, or a continuity event (jump, wrist flip,
    elbow change) that ``previous`` does not have. The start's figures (branch, the candidates
    previewed, clearance, the search's time) are carried over from ``previous``: its start is kept.
    """
    t0 = time.perf_counter()
    again = _exact_again(ik, pass_, previous)
    if again is None:
        return None
    P, A, (Q, pe, ae, R, steps) = again
    t1 = time.perf_counter()
    figs = pass_figures(ik, Q, P, A, Q[0], previous.dt, pe, ae, R)
    if _new_events(figs["events"], previous):
        return None
    t2 = time.perf_counter()
    return PassJoints(
        index=pass_.index, u=np.asarray(pass_.u, float), q=Q, position_error=pe, axis_error=ae,
        branch=previous.branch, dt=previous.dt, iterations=np.full(len(Q), steps, dtype=np.int32),
        solve_time=t1 - t0, check_time=t2 - t1, start_time=previous.start_time, starts=previous.starts,
        clearance=previous.clearance, **figs,
    )


def _follow_strided(ik: CellIK, P, A, u, x_ref, q0, dt, k, progress, progress_offset, progress_total):
    """Placo follows every ``k``-th waypoint (and the last) at ``k`` times ``dt``; every waypoint is
    then solved exactly from the cubic spline through those configurations in ``u``
    (:func:`_exact_checked`: ``(Q, position errors, axis errors, rotations, steps)``), or None: too
    few waypoints, or what :func:`_exact_checked` declines (placo then follows them all)."""
    n = len(P)
    if k < 2 or n < 8 * k:
        return None
    idx = np.unique(np.r_[np.arange(0, n, k), n - 1])
    if progress is not None:  # in the pass's own waypoints
        report = progress
        progress = lambda d, t: report(progress_offset + min(n, (d - progress_offset) * k), t)
    Qk, _ = ik.follow(P[idx], A[idx], x_ref, q0, dt * k, progress=progress, progress_offset=progress_offset,
                      progress_total=progress_total)
    guess = CubicSpline(np.asarray(u, float)[idx], Qk, axis=0)(np.asarray(u, float))
    return _exact_checked(ik, P, A, guess)


#: waypoints from which :func:`solve_toolpath` solves the toolpath in two halves, one per core
SPLIT_MIN_WAYPOINTS = 20_000


def _solve_passes(ik: CellIK, passes, dt: float, samples_per_loop: int, q_prev: np.ndarray, hint: StartHint | None,
                  progress: Progress | None = None, done: int = 0, total: int = 0) -> list[PassJoints]:
    """Solve ``passes`` in order from ``q_prev`` [rad] (each from the previous pass's end).

    ``done`` and ``total`` [waypoints] place these passes in the ``progress`` of the whole toolpath.
    """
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
    executor=None,
) -> JointPath:
    """Convert every tool pose of a toolpath into joint configurations.

    Passes are solved in order, each starting from the previous pass's end. A toolpath of
    ``SPLIT_MIN_WAYPOINTS`` or more (and 4 passes or more) is solved in two halves: the first
    pass of the second half starts as if it came from the first pass's start, with that start as
    its hint. Given an ``executor`` with more than one worker, the second half is submitted to it
    and solved there while the first half is solved here; otherwise both are solved here, one
    after the other. The split depends on the toolpath only, not on the executor or the machine,
    so the result is the same either way.

    Args:
        cell_model: :class:`robotpolish.model.scene.CellModel` of the cell.
        toolpath: :class:`robotpolish.planning.toolpath.Toolpath`.
        loop_time: time per loop the velocity bounds are checked at [s] (default: the
            toolpath's ``loop_time``); each waypoint's step is ``loop_time / samples_per_loop``.
        progress: optional callback ``progress(done, total)`` in waypoints (here, of the first half
            only while the second half runs on the executor).
        options: :class:`IKOptions`.
        q_start: (6,) configuration before the first pass [rad] (default: the robot's home).
        ik: a prebuilt :class:`CellIK` to reuse.
        split: solve in two halves (see above); default: by the toolpath's size.
        executor: where the second half may run (:mod:`robotpolish.runtime.executors`: ``submit(fn, *args)``
            returning a call with ``result()``, and ``workers``); default: here.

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
        # two halves: the second starts as if it came from the first pass's start, with the first
        # pass's start as its hint (the passes of a raster are alike)
        # (the second half needs only the first pass's start: it starts before the first pass is followed)
        m = (len(all_passes) + 1) // 2
        start = _pass_start(ik, all_passes[0], q_prev, dt, spl, None)
        second = (ik, all_passes[m:], dt, spl, start[0][0], start[0][3])
        call = executor.submit(_solve_passes, *second) if executor is not None and executor.workers > 1 else None
        first, hint = _solve_pass(ik, all_passes[0], dt=dt, samples_per_loop=spl, q_previous=q_prev, start=start)
        head = [first] + _solve_passes(ik, all_passes[1:m], dt, spl, first.q[-1], hint, progress,
                                       len(all_passes[0]), total)
        passes = head + (call.result() if call is not None else _solve_passes(*second))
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

