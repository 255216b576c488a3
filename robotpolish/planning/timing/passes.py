"""One pass timed at ``du/dt = 1/loop_time`` wherever the joint limits allow (:func:`time_pass`).

Where ``1/loop_time`` is feasible the time law is the closed form ``u(t) = u0 + t/loop_time``.
Only the windows of ``u`` around the places where it is not (sharp reversals, a loop time that
is too short) are timed with TOPP-RA, with the path speed capped at ``1/loop_time`` and entered
and left at that rate, so the pass keeps ``u`` proportional to time everywhere else.

Units: joint angles [rad], ``u`` [loops], time [s], rates ``du/dt`` [loops/s].
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from robotpolish.errors import CellError, CheckFailed
from robotpolish.planning.ik import PassJoints
from robotpolish.planning.timing.rate import (
    OFF_RATE_TOLERANCE,
    RATE_RTOL,
    JointLimits,
    UniformRate,
    max_uniform_rate,
    pass_spline,
)
from robotpolish.planning.timing.windows import TimeLaw, WindowLaw, toppra_window, window_ranges

logger = logging.getLogger(__name__)

#: A joint state: q (dof,) [rad], qd (dof,) [rad/s], qdd (dof,) [rad/s^2].
JointState = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class SlowedRange:
    """A stretch of a pass where ``du/dt * loop_time < 1 - OFF_RATE_TOLERANCE``.

    Attributes:
        u_start, u_end: range of the pattern parameter [loops] (at TOPP-RA gridpoint resolution).
        min_rate_ratio: smallest ``du/dt * loop_time`` in the range.
        u_min: where it is smallest [loops].
        time_lost_s: time spent in the range minus ``(u_end - u_start) * loop_time`` [s].
    """

    u_start: float
    u_end: float
    min_rate_ratio: float
    u_min: float
    time_lost_s: float


@dataclass(frozen=True)
class TimingWarning:
    """The requested loop time is shorter than a pass allows at constant rate (not an error).

    The pass is still timed (TOPP-RA, slower where needed); ``u`` is then not proportional to
    time there.

    Attributes:
        pass_index: pass number.
        loop_time_s: requested seconds per loop [s].
        min_feasible_loop_time_s: shortest loop time at constant rate [s].
        joint, u, kind: the binding joint (0-based), where it binds [loops] and which limit
            (``"velocity"`` or ``"acceleration"``).
        joint_name: that joint as the robot file names it (messages).
    """

    pass_index: int
    loop_time_s: float
    min_feasible_loop_time_s: float
    joint: int
    u: float
    kind: str
    joint_name: str = ""

    @property
    def message(self) -> str:
        return (
            f"pass {self.pass_index}: loop_time {self.loop_time_s:.4g} s is shorter than the "
            f"{self.min_feasible_loop_time_s:.4g} s the joints allow at constant rate "
            f"({self.joint_name or f'joint {self.joint + 1}'} {self.kind} binds at u = {self.u:.4g}); TOPP-RA slows "
            "down there"
        )


@dataclass(frozen=True)
class TimedPass:
    """One pass, timed.

    Attributes:
        index: pass number.
        loop_time: requested seconds per loop [s]; the cap is ``rate = 1/loop_time``.
        spline: the pass spline ``q(u)`` [rad].
        law: the pass's time law ``u(t)``, t from the pass start.
        uniform: maximum uniform rate and where it binds.
        at_rate: True if the constant rate holds over the whole pass (closed form, no TOPP-RA).
        toppra_windows: ``(u0, u1)`` [loops] of each window timed with TOPP-RA.
        toppra_gridpoints: number of TOPP-RA gridpoints used (0 for a closed-form pass).
        slowed: the ranges where TOPP-RA slowed below the rate.
        warning: set if ``loop_time`` is shorter than the minimum feasible loop time.
        limit_ratio: largest joint velocity or acceleration over its limit along the pass,
            exact for the closed form, checked between gridpoints for TOPP-RA.
    """

    index: int
    loop_time: float
    spline: CubicSpline = field(repr=False)
    law: TimeLaw = field(repr=False)
    uniform: UniformRate
    at_rate: bool
    toppra_windows: tuple[tuple[float, float], ...]
    toppra_gridpoints: int
    slowed: tuple[SlowedRange, ...]
    warning: TimingWarning | None
    limit_ratio: float

    @property
    def rate(self) -> float:
        """Requested rate ``du/dt`` [loops/s]."""
        return 1.0 / self.loop_time

    @property
    def duration(self) -> float:
        """[s]."""
        return self.law.duration

    @property
    def loops(self) -> float:
        """[loops]."""
        return float(self.law.s[-1] - self.law.s[0])

    @property
    def toppra_used(self) -> bool:
        return self.toppra_gridpoints > 0

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Joint state at times ``t`` [s] from the pass start (vectorised).

        Returns:
            q (m, dof) [rad], qd [rad/s], qdd [rad/s^2], u (m,) [loops], du/dt (m,) [loops/s].
        """
        s, sd, sdd = self.law(t)
        q = self.spline(s)
        d1 = self.spline(s, 1)
        d2 = self.spline(s, 2)
        qd = d1 * sd[:, None]
        qdd = d2 * (sd**2)[:, None] + d1 * sdd[:, None]
        return q, qd, qdd, s, sd

    def end_states(self) -> tuple[JointState, JointState]:
        """Joint states at the pass start and end: ``((q, qd, qdd), (q, qd, qdd))``."""
        start, end = (
            self._state(s, sd, sdd)
            for s, sd, sdd in (
                (self.law.s[0], self.law.sd[0], self.law.sdd[0]),
                (self.law.s[-1], self.law.sd[-1], self.law.sdd[-1]),
            )
        )
        return start, end

    def _state(self, s: float, sd: float, sdd: float) -> JointState:
        d1, d2 = self.spline(s, 1), self.spline(s, 2)
        return self.spline(s), d1 * sd, d2 * sd**2 + d1 * sdd


def _slowed_ranges(law: TimeLaw, rate: float) -> tuple[SlowedRange, ...]:
    """The runs of law segments below ``rate`` [loops/s] by more than ``OFF_RATE_TOLERANCE``."""
    ratio = law.sd / rate
    slow_seg = np.minimum(ratio[:-1], ratio[1:]) < 1.0 - OFF_RATE_TOLERANCE
    out = []
    for a, b in window_ranges(slow_seg, 0):
        seg = slice(a, b + 1)
        k = a + int(np.argmin(ratio[seg]))
        du = law.s[b] - law.s[a]
        out.append(
            SlowedRange(
                u_start=float(law.s[a]),
                u_end=float(law.s[b]),
                min_rate_ratio=float(ratio[k]),
                u_min=float(law.s[k]),
                time_lost_s=float(law.t[b] - law.t[a] - du / rate),
            )
        )
    return tuple(out)


def _join(x: np.ndarray, rate: float, pieces: list[tuple[int, int, WindowLaw]]) -> TimeLaw:
    """One law over the whole pass: the windows' laws, constant-rate single segments between.

    Args:
        x: (n_int + 1,) the pass's waypoints [loops].
        rate: [loops/s].
        pieces: ``(a, b, law)`` of each window on waypoint intervals ``[a, b)``, in order.
    """
    n_int = len(x) - 1
    s_parts, sd_parts, cursor = [], [], 0
    for a, b, win in pieces:
        if a > cursor:
            s_parts.append(np.array([x[cursor]]))
            sd_parts.append(np.array([rate]))
        s_parts.append(win.grid)
        sd_parts.append(win.sd)
        cursor = b
    if cursor < n_int:
        s_parts.append(np.array([x[-1]]))
        sd_parts.append(np.array([rate]))
    s_all = np.concatenate(s_parts)
    sd_all = np.concatenate(sd_parts)
    keep = np.concatenate(([True], np.diff(s_all) > 0))
    return TimeLaw.from_knots(s_all[keep], sd_all[keep])


class _Windows:
    """The TOPP-RA windows of one pass (see :func:`time_pass`), each solved once."""

    def __init__(self, spline, limits: JointLimits, rate: float, bad: np.ndarray, entry: str, density0: int,
                 safety: float):
        self.spline, self.limits, self.rate, self.bad, self.entry = spline, limits, rate, bad, entry
        self.density0, self.safety = density0, safety
        self.n_int = len(spline.x) - 1
        self.cache: dict[tuple[int, int], WindowLaw | None] = {}

    def solve(self, a: int, b: int) -> WindowLaw | None:
        """TOPP-RA on intervals [a, b): the window's law, or None (widen the window)."""
        if (a, b) in self.cache:
            return self.cache[(a, b)]
        x, rate, bad, entry, n_int = self.spline.x, self.rate, self.bad, self.entry, self.n_int
        # at a pass end the rate is kept where feasible (entry "rate"), else the pass end is at rest
        sd0 = rate if (a > 0 or (entry == "rate" and not bad[0])) else 0.0
        sd1 = rate if (b < n_int or (entry == "rate" and not bad[-1])) else 0.0
        dens = np.full(b - a, self.density0)
        args = (self.spline, x[a], x[b], rate, self.limits)
        res = toppra_window(*args, sd0, sd1, dens, self.safety)
        if res is None and b == n_int and sd1 > 0:
            sd1 = 0.0
            res = toppra_window(*args, sd0, sd1, dens, self.safety)
        if isinstance(res, float) and a == 0:
            # the pass start cannot be at the rate: start as fast as is controllable
            res = toppra_window(*args, res * (1 - 1e-9), sd1, dens, self.safety)
        win = res if isinstance(res, WindowLaw) else None
        self.cache[(a, b)] = win
        return win

    def pieces(self, margin: int, index: int) -> list[tuple[int, int, WindowLaw]]:
        """``(a, b, law)`` of every window, widened (margin doubled) until each is solved.

        Raises:
            CheckFailed: no law even for the whole pass.
        """
        x = self.spline.x
        while True:
            pieces: list[tuple[int, int, WindowLaw]] = []
            failed = None
            for a, b in window_ranges(self.bad, margin):
                win = self.solve(a, b)
                if win is None:
                    failed = (a, b)
                    break
                pieces.append((a, b, win))
            if failed is None:
                return pieces
            if failed == (0, self.n_int):
                raise CheckFailed(
                    f"timing: TOPP-RA found no parametrisation for pass {index} "
                    f"(u {x[0]:.4g} to {x[-1]:.4g}) within the joint limits",
                    report={"pass": index},
                )
            logger.debug("pass %d: widening TOPP-RA window %s (margin %d)", index, failed, margin)
            margin *= 2


def time_pass(
    pj: PassJoints,
    limits: JointLimits,
    loop_time: float,
    *,
    entry: str = "rate",
    gridpoints_per_interval: int = 4,
    window_margin: int = 8,
    safety: float = 0.995,
) -> TimedPass:
    """Time one pass at ``du/dt = 1/loop_time`` wherever the joint limits allow.

    Where the constant rate is feasible over the whole pass, the time law is the closed form
    ``u = u0 + t/loop_time`` (no TOPP-RA). Otherwise the waypoint intervals where it is not are
    widened by ``window_margin`` intervals on each side and timed with TOPP-RA (joint velocity,
    joint acceleration, path speed ``<= 1/loop_time``), entered and left at the rate; a window
    whose entry speed cannot be slowed in time is widened (margin doubled) and solved again.

    Args:
        pj: the pass's joints (``u`` [loops], ``q`` (n, dof) [rad]).
        limits: joint limits; velocity and acceleration are used.
        loop_time: seconds per loop [s].
        entry: ``"rate"``: the pass starts and ends at its rate where that is feasible (the link
            moves match the pass's velocity and acceleration); ``"rest"``: the pass starts and
            ends at rest (TOPP-RA ramps at both ends).
        gridpoints_per_interval: initial TOPP-RA gridpoints per waypoint interval (>= 1);
            intervals where the law exceeds a limit between gridpoints are refined (x2, up to
            3 times).
        window_margin: initial widening of a TOPP-RA window [waypoint intervals].
        safety: factor (<= 1) applied to the limits inside TOPP-RA only, to absorb the
            overshoot between gridpoints; the closed form is exact and uses the full limits.

    Raises:
        CellError: non-positive ``loop_time`` (key ``process.loop_time``).
        CheckFailed: TOPP-RA found no parametrisation.
    """
    if not (np.isfinite(loop_time) and loop_time > 0):
        raise CellError(f"expected a positive number of seconds, got {loop_time!r}", key="process.loop_time")
    if entry not in ("rate", "rest"):
        raise ValueError(f"entry must be 'rate' or 'rest', got {entry!r}")
    spline = pass_spline(pj.u, pj.q)
    uni = max_uniform_rate(spline, limits)
    rate = 1.0 / loop_time
    x = spline.x
    warning = None
    if not uni.allows(loop_time):
        warning = TimingWarning(pj.index, loop_time, uni.min_feasible_loop_time_s, uni.joint, uni.u, uni.kind,
                                limits.name(uni.joint))
        logger.warning(warning.message)

    bad = uni.interval_rate < rate * (1.0 - RATE_RTOL)
    if entry == "rest":
        bad = bad.copy()
        bad[0] = bad[-1] = True
    if not bad.any():
        max_ratio = (rate / uni.rate_max) ** 2 if uni.kind == "acceleration" else rate / uni.rate_max
        law = TimeLaw.constant(x[0], x[-1], rate)
        return TimedPass(pj.index, loop_time, spline, law, uni, True, (), 0, (), warning, max_ratio)

    windows = _Windows(spline, limits, rate, bad, entry, max(int(gridpoints_per_interval), 1), safety)
    pieces = windows.pieces(max(int(window_margin), 1), pj.index)
    n_grid = sum(len(win.grid) for _, _, win in pieces)
    excess = max(win.excess for _, _, win in pieces)

    law = _join(x, rate, pieces)
    slowed = _slowed_ranges(law, rate)
    wins_u = tuple((float(x[a]), float(x[b])) for a, b, _ in pieces)
    logger.info(
        "pass %d: TOPP-RA on %d window(s), %d gridpoints; %d slowed range(s)",
        pj.index, len(pieces), n_grid, len(slowed),
    )
    return TimedPass(pj.index, loop_time, spline, law, uni, False, wins_u, n_grid, slowed, warning, excess)
