"""The whole program timed and resampled: home -> (approach -> pass -> retract)* -> home.

:func:`time_program` times every pass (:func:`~robotpolish.planning.timing.passes.time_pass`), joins them
with ruckig link moves (:func:`~robotpolish.planning.timing.links.link_move`) and resamples the whole
program every ``sample_time`` into one :class:`robotpolish.planning.trajectory.Trajectory`. By default a
pass is entered *at its rate*: ruckig brings the robot to the pass start with the pass's own
start velocity and acceleration, so the pass runs at constant rate from its first sample and
velocity and acceleration are continuous at every junction.

Units: joint angles [rad], ``u`` [loops], time [s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robotpolish.errors import CellError
from robotpolish.planning.ik import JointPath
from robotpolish.planning.timing.links import LinkMove, link_move
from robotpolish.planning.timing.passes import JointState, TimedPass, TimingWarning, time_pass
from robotpolish.planning.timing.rate import JointLimits
from robotpolish.planning.trajectory import Segment, Station, Trajectory


@dataclass(frozen=True)
class TimedSegment:
    """One piece of the program on the common clock.

    Attributes:
        segment: what it is (a pass, or a link move between two stations).
        t0, t1: start and end time [s].
    """

    segment: Segment
    t0: float
    t1: float

    @property
    def kind(self) -> str:
        """``"link"`` or ``"pass"``."""
        return self.segment.kind

    @property
    def index(self) -> int:
        """The pass index for a pass, -1 for a link move."""
        i = self.segment.start.index
        return i if self.segment.kind == "pass" and i is not None else -1

    @property
    def label(self) -> str:
        """e.g. ``home->approach 0``, ``pass 0``, ``pass 0->retract 0`` (:attr:`Segment.label`)."""
        return self.segment.label


@dataclass(frozen=True)
class TimedProgram:
    """A timed program: the resampled trajectory and how it was made.

    Attributes:
        trajectory: the whole program every ``sample_time``.
        passes: timing of each pass (:class:`TimedPass`: rate max, binding joint and ``u``,
            TOPP-RA windows, slowed ranges, warning).
        links: the link moves in program order.
        segments: every link move and pass on the common clock, in order.
        warnings: the passes whose loop time is too short for a constant rate.
        metrics: ``cycle_time_s``, ``polishing_time_s``, ``time_proportionality_error``
            (max ``|du/dt * loop_time - 1|`` while polishing), ``time_share_off_rate`` (share
            of polishing time off the rate by more than 1 %), ``min_feasible_loop_time_s``
            (max over passes) [s or dimensionless]; JSON-shaped (the report reads it).
    """

    trajectory: Trajectory
    passes: tuple[TimedPass, ...]
    links: tuple[LinkMove, ...]
    segments: tuple[TimedSegment, ...]
    warnings: tuple[TimingWarning, ...]
    metrics: dict[str, float]


#: A piece of the program in order: its segment and the link move or pass.
_Piece = tuple[Segment, LinkMove | TimedPass]


def _pieces(
    passes: tuple[TimedPass, ...],
    A0: np.ndarray,
    A1: np.ndarray,
    home: np.ndarray,
    limits: JointLimits,
    C0: np.ndarray | None,
    C1: np.ndarray | None,
    vias: dict | None = None,
) -> list[_Piece]:
    """The link moves and passes in program order (see :func:`time_program`)."""
    zero = np.zeros(limits.dof)
    lim = (limits.velocity, limits.acceleration, limits.jerk)
    out: list[_Piece] = []

    def link(start: Station, end: Station, a: JointState, b: JointState) -> None:
        seg = Segment.link(start, end)
        for v in (vias or {}).get(seg.label, ()):  # through via points, at rest at each (same segment)
            v = np.asarray(v, dtype=float)
            out.append((seg, link_move(a[0], a[1], v, zero, *lim, a0=a[2], a1=zero)))
            a = (v, zero, zero)
        out.append((seg, link_move(a[0], a[1], b[0], b[1], *lim, a0=a[2], a1=b[2])))

    prev: JointState = (home, zero, zero)
    at = Station("home")
    for i, tp in enumerate(passes):
        pass_start, pass_end = tp.end_states()
        if C0 is not None:  # transit above the part, then straight down to the approach point
            link(at, Station("clearance", i), prev, (C0[i], zero, zero))
            prev, at = (C0[i], zero, zero), Station("clearance", i)
        link(at, Station("approach", i), prev, (A0[i], zero, zero))
        link(Station("approach", i), Station("pass", i), (A0[i], zero, zero), pass_start)
        out.append((Segment.polishing(tp.index), tp))
        link(Station("pass", i), Station("retract", i), pass_end, (A1[i], zero, zero))
        prev, at = (A1[i], zero, zero), Station("retract", i)
        if C1 is not None:
            link(at, Station("clearance_end", i), prev, (C1[i], zero, zero))
            prev, at = (C1[i], zero, zero), Station("clearance_end", i)
    link(at, Station("home"), prev, (home, zero, zero))
    return out


def _resample(
    pieces: list[_Piece], segments: list[TimedSegment], total: float, sample_time: float, dof: int,
    joint_names: tuple[str, ...],
) -> Trajectory:
    """The program every ``sample_time`` [s] (the last sample at ``total`` [s]), one vectorised
    evaluation per segment."""
    m = int(np.floor(total / sample_time + 1e-9)) + 1
    t = np.arange(m) * sample_time
    if total - t[-1] > 1e-9 * max(1.0, total):
        t = np.append(t, total)
    m = len(t)
    q = np.empty((m, dof))
    qd = np.empty((m, dof))
    qdd = np.empty((m, dof))
    pidx = np.full(m, -1, dtype=int)
    uu = np.full(m, np.nan)
    bounds = np.array([s.t0 for s in segments] + [total])
    seg_of = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(segments) - 1)
    starts = np.searchsorted(seg_of, np.arange(len(segments)), side="left")
    stops = np.searchsorted(seg_of, np.arange(len(segments)), side="right")
    for (_, piece), seg, a, b in zip(pieces, segments, starts, stops):
        if b <= a:
            continue
        tl = t[a:b] - seg.t0
        if isinstance(piece, TimedPass):
            q[a:b], qd[a:b], qdd[a:b], uu[a:b], _ = piece.at(tl)
            pidx[a:b] = seg.index
        else:
            q[a:b], qd[a:b], qdd[a:b] = piece.at(tl)
    return Trajectory(t, q, qd, qdd, pidx, uu, joint_names, float(sample_time))


def _metrics(passes: tuple[TimedPass, ...], total: float, loop_time: float) -> dict[str, float]:
    """The program's timing metrics, exact from the time laws (independent of the sample time)."""
    pol = sum(tp.duration for tp in passes)
    err = max((float(np.max(np.abs(tp.law.sd * loop_time - 1.0))) for tp in passes), default=0.0)
    off = sum(tp.law.time_off_rate(tp.rate) for tp in passes)
    return {
        "cycle_time_s": float(total),
        "polishing_time_s": float(pol),
        "time_proportionality_error": err,
        "time_share_off_rate": float(off / pol) if pol > 0 else 0.0,
        "min_feasible_loop_time_s": max((tp.uniform.min_feasible_loop_time_s for tp in passes), default=0.0),
    }


def time_program(
    joint_path: JointPath,
    approach_start: ArrayLike,
    approach_end: ArrayLike,
    home: ArrayLike,
    limits: JointLimits,
    loop_time: float,
    sample_time: float,
    *,
    entry: str = "rate",
    gridpoints_per_interval: int = 4,
    window_margin: int = 8,
    safety: float = 0.995,
    clearance_start: ArrayLike | None = None,
    clearance_end: ArrayLike | None = None,
    vias: dict | None = None,
) -> TimedProgram:
    """Time a whole program: home -> (approach -> pass -> retract)* -> home.

    With ``clearance_start`` / ``clearance_end`` ((n_passes, dof) configurations high above each
    pass's start and end [rad]) the transits run through them: ``... -> clearance -> approach ->
    pass -> retract -> clearance -> ...``, so the long joint moves happen above the part and only
    the short moves near it.

    Link moves (ruckig, jerk-limited): ``home -> approach_start[0]``, ``approach_start[i] ->
    pass i start``, ``pass i end -> approach_end[i]``, ``approach_end[i] ->
    approach_start[i+1]``, ``approach_end[-1] -> home``. The approach configurations and home
    are reached at rest.

    Entry onto a pass (``entry="rate"``, the default): ruckig brings the robot from rest at the
    approach configuration to the pass start *with the pass's start velocity and acceleration*
    (``q'(u0)/loop_time`` and ``q''(u0)/loop_time^2`` for a constant-rate start), and leaves the
    pass end the same way. The pass then runs at constant rate from its first sample to its
    last, so ``u`` is proportional to time over the whole pass (what the paper needs) and
    position, velocity and acceleration are continuous at every junction. The price is that the
    tool arrives on the part moving; the approach move's shape in Cartesian space is ruckig's
    (time-optimal per joint), so the collision check must cover link moves.
    ``entry="rest"`` starts and stops each pass at rest instead (TOPP-RA ramps at both ends of
    the pass; ``u`` is then not proportional to time on the ramps).

    Args:
        joint_path: the IK stage's joint path.
        approach_start, approach_end: (n_passes, dof) configurations above each pass's start
            and end [rad].
        home: (dof,) home configuration [rad].
        limits: joint limits (already scaled).
        loop_time: seconds per loop [s].
        sample_time: resampling period [s].
        entry, gridpoints_per_interval, window_margin, safety: see :func:`time_pass`.
        clearance_start, clearance_end: (n_passes, dof) transit configurations [rad], or None.
        vias: link move label (:attr:`Segment.label`, e.g. ``home->clearance 0``) ->
            configurations [rad] the move goes through, at rest at each (a way around an
            obstacle); the pieces keep the move's segment.

    Raises:
        CellError: non-positive ``loop_time`` or ``sample_time`` (keys ``process.loop_time``,
            ``export.sample_time``) or bad limits (``limits.*``).
        CheckFailed: TOPP-RA or ruckig found no solution.
        ValueError: arrays of the wrong shape (a programming error, not a user's).
    """
    if not (np.isfinite(sample_time) and sample_time > 0):
        raise CellError(f"expected a positive number of seconds, got {sample_time!r}", key="export.sample_time")
    n = len(joint_path.passes)
    dof = limits.dof
    A0 = np.asarray(approach_start, dtype=float).reshape(-1, dof)
    A1 = np.asarray(approach_end, dtype=float).reshape(-1, dof)
    home = np.asarray(home, dtype=float).reshape(dof)
    if len(A0) != n or len(A1) != n:
        raise ValueError(f"expected {n} approach_start and approach_end configurations, got {len(A0)}, {len(A1)}")

    passes = tuple(
        time_pass(
            pj, limits, loop_time, entry=entry, gridpoints_per_interval=gridpoints_per_interval,
            window_margin=window_margin, safety=safety,
        )
        for pj in joint_path.passes
    )
    C0 = None if clearance_start is None else np.asarray(clearance_start, dtype=float).reshape(-1, dof)
    C1 = None if clearance_end is None else np.asarray(clearance_end, dtype=float).reshape(-1, dof)
    pieces = _pieces(passes, A0, A1, home, limits, C0, C1, vias)

    segments: list[TimedSegment] = []
    t0 = 0.0
    for seg, piece in pieces:
        segments.append(TimedSegment(seg, t0, t0 + piece.duration))
        t0 += piece.duration
    total = t0

    names = tuple(joint_path.joint_names) if joint_path.joint_names else tuple(f"j{k}" for k in range(dof))
    traj = _resample(pieces, segments, total, sample_time, dof, names)
    warnings = tuple(tp.warning for tp in passes if tp.warning is not None)
    links = tuple(piece for _, piece in pieces if isinstance(piece, LinkMove))
    return TimedProgram(traj, passes, links, tuple(segments), warnings, _metrics(passes, total, loop_time))
