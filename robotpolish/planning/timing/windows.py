"""Time laws ``u(t)`` and TOPP-RA on windows of a pass spline.

Every time law here (closed form or TOPP-RA) is represented the same way, as a
:class:`TimeLaw`: knots ``s_k`` with path velocities ``sd_k`` and constant path acceleration
between knots. That is exactly TOPP-RA's ``ParametrizeConstAccel`` parametrisation; the closed
form is the special case of two knots at the same velocity.

Only the windows of ``u`` where the constant rate is not feasible are timed with TOPP-RA
(:func:`toppra_window`), on the pass spline restricted to the window (the same curve) with the
path speed capped at the rate; :func:`window_ranges` picks those windows.

Units: joint angles [rad], ``u`` and ``s`` [loops], time [s], path velocity [loops/s].
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from robotpolish.errors import CheckFailed
from robotpolish.planning.timing.rate import OFF_RATE_TOLERANCE, JointLimits
from robotpolish.runtime.heavy import toppra

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TimeLaw:
    """Path parameter against time, constant path acceleration between knots.

    Attributes:
        s: (k+1,) knots of the path parameter [loops], increasing.
        sd: (k+1,) path velocity ``ds/dt`` at the knots [loops/s], >= 0, no two consecutive zeros.
        t: (k+1,) time at the knots from the start of the law [s], ``t[0] = 0``.
    """

    s: np.ndarray
    sd: np.ndarray
    t: np.ndarray

    @classmethod
    def from_knots(cls, s: np.ndarray, sd: np.ndarray) -> TimeLaw:
        """The law through knots ``s`` [loops] at path velocities ``sd`` [loops/s]."""
        s = np.asarray(s, dtype=float)
        sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
        dt = 2.0 * np.diff(s) / (sd[:-1] + sd[1:])
        if not np.all(np.isfinite(dt)):
            raise CheckFailed("timing: a time law stops between two knots (zero path velocity)")
        t = np.concatenate(([0.0], np.cumsum(dt)))
        for a in (s, sd, t):
            a.setflags(write=False)
        return cls(s, sd, t)

    @classmethod
    def constant(cls, s0: float, s1: float, rate: float) -> TimeLaw:
        """The closed form ``s(t) = s0 + rate t`` on [s0, s1] [loops], ``rate`` [loops/s]."""
        return cls.from_knots(np.array([s0, s1]), np.array([rate, rate]))

    @property
    def duration(self) -> float:
        """[s]."""
        return float(self.t[-1])

    @property
    def sdd(self) -> np.ndarray:
        """(k,) path acceleration on each segment [loops/s^2]."""
        return (self.sd[1:] ** 2 - self.sd[:-1] ** 2) / (2.0 * np.diff(self.s))

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate at times ``t`` [s] (clipped to the law's span).

        Returns:
            s [loops], sd [loops/s], sdd [loops/s^2]: each shaped like ``t``.
        """
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t[-1])
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.s) - 2)
        tau = t - self.t[k]
        sdd = self.sdd[k]
        sd0 = self.sd[k]
        s = np.minimum(self.s[k] + sd0 * tau + 0.5 * sdd * tau**2, self.s[k + 1])
        sd = np.maximum(sd0 + sdd * tau, 0.0)
        return s, sd, sdd

    def time_off_rate(self, rate: float, tol: float = OFF_RATE_TOLERANCE) -> float:
        """Time [s] during which ``|sd/rate - 1| > tol``, exact (``sd`` is linear in time)."""
        a, b = self.sd[:-1] / rate, self.sd[1:] / rate
        dt = np.diff(self.t)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        span = hi - lo
        overlap = np.clip(np.minimum(hi, 1 + tol) - np.maximum(lo, 1 - tol), 0.0, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            inside = np.where(span > 0, dt * overlap / span, np.where(np.abs(a - 1) <= tol, dt, 0.0))
        return float(np.sum(dt - inside))


def window_ranges(bad: np.ndarray, margin: int) -> list[list[int]]:
    """Index ranges ``[i0, i1)`` of intervals: runs of ``bad`` widened by ``margin``, merged.

    Args:
        bad: (n,) bool, one per interval.
        margin: widening on each side [intervals], >= 0.
    """
    n = len(bad)
    if not bad.any():
        return []
    d = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    out: list[list[int]] = []
    for a, b in zip(np.maximum(starts - margin, 0), np.minimum(ends + margin, n)):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([int(a), int(b)])
    return out


# --------------------------------------------------------------------------------------------
# toppra objects: the classes derive from toppra's, so they are made on first use (toppra's
# import is slow, see robotpolish.runtime.heavy)
# --------------------------------------------------------------------------------------------


@functools.cache
def _window_path_class() -> type:
    class WindowPath(toppra().interpolator.AbstractGeometricPath):  # type: ignore[misc]  # toppra's, on first use
        """A toppra geometric path: the pass spline restricted to [s0, s1] (same curve)."""

        def __init__(self, spline: CubicSpline, s0: float, s1: float):
            self._spline = spline
            self._s0, self._s1 = s0, s1
            self._d1 = spline.derivative(1)
            self._d2 = spline.derivative(2)

        def __call__(self, s, order=0):
            if order == 0:
                return self._spline(s)
            if order == 1:
                return self._d1(s)
            if order == 2:
                return self._d2(s)
            raise ValueError(f"Invalid order {order}")

        @property
        def dof(self):
            return self._spline.c.shape[2]

        @property
        def path_interval(self):
            return np.array([self._s0, self._s1])

        @property
        def waypoints(self):
            x = self._spline.x
            m = (x >= self._s0) & (x <= self._s1)
            return x[m], self._spline(x[m])

    return WindowPath


@functools.cache
def _path_speed_cap_class() -> type:
    class PathSpeedCap(toppra().constraint.LinearConstraint):  # type: ignore[misc]  # toppra's, on first use
        """toppra constraint ``sd <= rate``, i.e. ``x = sd^2 <= rate^2`` at every gridpoint."""

        def __init__(self, rate: float):
            super().__init__()
            self.identical = True
            self.dof = 0
            self._rate = rate

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            xbound = np.zeros((len(gridpoints), 2))
            xbound[:, 1] = self._rate**2
            return None, None, None, None, None, None, xbound

    return PathSpeedCap


def _law_excess(
    spline: CubicSpline, grid: np.ndarray, sd: np.ndarray, limits: JointLimits, per_segment: int = 8
) -> np.ndarray:
    """Largest ``|qd|/v_max`` and ``|qdd|/a_max`` between gridpoints, per grid segment.

    Evaluated at ``per_segment`` points inside each segment of the constant-acceleration law
    (``x = sd^2`` is linear in ``s`` there).

    Returns:
        (len(grid) - 1,) max ratio over joints, velocity and acceleration.
    """
    x = sd**2
    ds = np.diff(grid)
    sdd = np.diff(x) / (2.0 * ds)
    f = (np.arange(per_segment) + 0.5) / per_segment
    ss = grid[:-1, None] + ds[:, None] * f[None, :]
    xx = x[:-1, None] + np.diff(x)[:, None] * f[None, :]
    d1 = spline(ss.ravel(), 1)
    d2 = spline(ss.ravel(), 2)
    qd = d1 * np.sqrt(np.maximum(xx.ravel(), 0.0))[:, None]
    qdd = d2 * xx.ravel()[:, None] + d1 * np.repeat(sdd, per_segment)[:, None]
    ratio = np.maximum(np.abs(qd) / limits.velocity, np.abs(qdd) / limits.acceleration).max(axis=1)
    return ratio.reshape(len(ds), per_segment).max(axis=1)


@dataclass(frozen=True)
class WindowLaw:
    """TOPP-RA's law on one window.

    Attributes:
        grid: (k+1,) gridpoints [loops], the knots of a :class:`TimeLaw`.
        sd: (k+1,) path velocity at the gridpoints [loops/s].
        excess: largest joint velocity or acceleration over its limit between gridpoints.
    """

    grid: np.ndarray
    sd: np.ndarray
    excess: float


def toppra_window(
    spline: CubicSpline,
    s0: float,
    s1: float,
    rate: float,
    limits: JointLimits,
    sd_start: float,
    sd_end: float,
    density: np.ndarray,
    safety: float,
    max_refine: int = 3,
    tolerance: float = 1e-3,
) -> WindowLaw | float | None:
    """TOPP-RA on [s0, s1] [loops] with the path speed capped at ``rate``, refined where it overshoots.

    Gridpoints: every waypoint (spline knot) in the window, waypoint interval ``i`` split into
    ``density[i]`` equal parts. After each solve the law is checked between gridpoints
    (:func:`_law_excess`); the waypoint intervals where a joint exceeds its limit by more than
    ``tolerance`` get twice as many gridpoints and the window is solved again (at most
    ``max_refine`` times).

    Args:
        rate: path speed cap [loops/s].
        sd_start, sd_end: path velocity at the window's ends [loops/s] (capped at ``rate``).
        density: (number of waypoint intervals in the window,) initial gridpoints per interval.
        safety: factor (<= 1) on the velocity and acceleration limits inside TOPP-RA.

    Returns:
        the :class:`WindowLaw`; or, if ``sd_start`` is too fast to slow down in time, the
        fastest controllable start velocity [loops/s] (a float); or ``None`` if ``sd_end``
        cannot be reached at all.
    """
    tp = toppra()
    knots = spline.x[(spline.x > s0) & (spline.x < s1)]
    knots = np.concatenate(([s0], knots, [s1]))
    density = np.asarray(density, dtype=int).copy()
    path = _window_path_class()(spline, s0, s1)
    constraints = [
        tp.constraint.JointVelocityConstraint(limits.velocity * safety),
        tp.constraint.JointAccelerationConstraint(limits.acceleration * safety),
        _path_speed_cap_class()(rate),
    ]
    sd_start = min(sd_start, rate)
    sd_end = min(sd_end, rate)
    for it in range(max_refine + 1):
        owner = np.repeat(np.arange(len(density)), density)  # waypoint interval of each segment
        frac = np.concatenate([np.arange(m) / m for m in density])
        grid = np.append(knots[owner] + np.diff(knots)[owner] * frac, s1)
        inst = tp.algorithm.TOPPRA(
            constraints, path, gridpoints=grid, solver_wrapper="seidel",
            parametrizer="ParametrizeConstAccel",
        )
        _, sd, _, K = inst.compute_parameterization(sd_start, sd_end, return_data=True)
        if sd is None or not np.all(np.isfinite(sd)):
            if K is not None and np.all(np.isfinite(K)):
                return float(np.sqrt(max(K[0, 1], 0.0)))  # fastest controllable start
            return None
        sd = np.minimum(np.maximum(sd, 0.0), rate)
        sd[0], sd[-1] = sd_start, sd_end  # remove solver round-off at the joined ends
        excess = _law_excess(spline, grid, sd, limits)
        over = np.unique(owner[excess > 1.0 + tolerance])
        if len(over) == 0 or it == max_refine:
            break
        density[over] *= 2
    if len(over):
        logger.warning(
            "TOPP-RA window u %.4g..%.4g: joints exceed their limits by up to %.2f %% between "
            "gridpoints after %d refinements", s0, s1, 100 * (excess.max() - 1), max_refine,
        )
    return WindowLaw(grid, sd, float(excess.max()))
