"""What the checks share: their tolerances, their typed result, the protocol every check follows,
the verification of all three, and how a failure names its place in the trajectory.

Units: SI throughout: [m], [rad], [s].
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Tolerances", "Details", "CheckResult", "Check", "Verification", "CHECK_NAMES"]

#: the checks of :func:`robotpolish.checks.verify`, in the order of their results
CHECK_NAMES = ("reach", "limits", "collision")


@dataclass(frozen=True)
class Tolerances:
    """What the checks accept (SI units).

    Attributes:
        position_m: TCP position error at the IK waypoints, and along the surface normal between
            them [m] (0.01 mm: 5 % of a 0.2 mm nominal penetration).
        axis_rad: tool-axis error, everywhere [rad] (0.01 deg).
        tangential_chord_fraction: tangential TCP error allowed between waypoints, as a fraction
            of the longest chord between consecutive toolpath samples of the pass [-].
        limit_rtol: relative excess over a velocity, acceleration or jerk limit that is accepted
            (TOPP-RA's own refinement tolerance between gridpoints is 1e-3) [-].
        position_limit_rad: excess over a joint position limit that is accepted [rad].
        jump_rtol: ``|dq| <= v_max dt (1 + jump_rtol)`` between exported samples [-].
        dense_rate_hz: re-evaluation rate of the program's segments [Hz] (>= 1 kHz).
        collision_spacing_m: largest motion of any body point between collision checks [m].
        rate_tolerance: ``|du/dt * loop_time - 1|`` above this counts as off the rate [-].
        rate_share: largest accepted share of polishing time off the rate [-].
        process_excess_m: interference of the abrasive with the workpiece beyond the nominal
            penetration that fails the collision check [m]; ``None``: reported only.
        process_samples_max: polishing samples at most on which the interference is evaluated
            (evenly subsampled above; mesh surfaces cost ~0.8 ms per evaluation).
        coverage_slack_s: time [s] at each end of a pass that the samples may leave out beyond
            one of their own steps. 0 for the planned trajectory; for a program's samples on
            another clock, the trajectory's sample time (a new sample is labelled polishing only
            between two of the trajectory's polishing samples, whose first and last lie up to one
            step inside the pass).
    """

    position_m: float = 1e-5
    axis_rad: float = math.radians(0.01)
    tangential_chord_fraction: float = 0.25
    limit_rtol: float = 2e-3
    position_limit_rad: float = 1e-9
    jump_rtol: float = 1e-3
    dense_rate_hz: float = 1000.0
    collision_spacing_m: float = 2e-3
    rate_tolerance: float = 0.01
    rate_share: float = 0.01
    process_excess_m: float | None = 1e-3
    process_samples_max: int = 500
    coverage_slack_s: float = 0.0


#: field metadata of a :class:`Details` field left out of the JSON when it is None
OPTIONAL = {"optional": True}


def _json(value: Any) -> Any:
    return value.to_json() if isinstance(value, Details) else value


class Details(Mapping):
    """The figures of a check, a frozen dataclass (a subclass says the fields, their units and
    their order). :meth:`to_json` is ``report.json``'s ``checks.<name>.details``: every field in
    order, a nested :class:`Details` as its JSON, a field with :data:`OPTIONAL` metadata left out
    when None. It reads as that mapping too (``details["first"]``, ``details.get("rate")``), for
    code written against the JSON; the typed fields are the better way. Subclasses are
    ``@dataclass(frozen=True, eq=False)``: they compare as mappings, equal to their JSON."""

    def to_json(self) -> dict:
        return {f.name: _json(getattr(self, f.name)) for f in fields(self)  # type: ignore[arg-type]
                if not (f.metadata.get("optional") and getattr(self, f.name) is None)}

    def __getitem__(self, key: str) -> Any:
        return self.to_json()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_json())

    def __len__(self) -> int:
        return len(self.to_json())


@dataclass(frozen=True)
class CheckResult:
    """The result of one check.

    Attributes:
        name: ``reach`` | ``limits`` | ``collision``.
        ok: whether the check passed (for ``limits``: the limits; the rate is in
            ``details["rate"]["ok"]``, see :attr:`Verification.failures`).
        first_failure: one line naming the first failure (time [s], pass, waypoint, pair or
            joint); for ``limits`` with the limits held but the rate not, the rate's line; None
            when nothing failed.
        details: the figures (:class:`~robotpolish.checks.reach.ReachDetails`,
            :class:`~robotpolish.checks.limits.LimitsDetails`,
            :class:`~robotpolish.checks.collision.CollisionDetails`); their ``to_json()`` is
            ``report.json``'s ``checks.<name>.details``.
    """

    name: str
    ok: bool
    first_failure: str | None
    details: Details

    def to_json(self) -> dict:
        """``{"ok": ok, "details": details.to_json()}``, as in ``report.json``."""
        return {"ok": self.ok, "details": self.details.to_json()}


@runtime_checkable
class Check(Protocol):
    """A check of the exported trajectory (see :func:`robotpolish.checks.verify` for the arguments)."""

    name: str

    def __call__(self, cell_model, trajectory, toolpath, *, limits, tolerances: Tolerances,
                 program=None) -> CheckResult: ...


def rate_line(rate: Mapping) -> str:
    """The one-line message of a rate that does not hold (``details["rate"]`` of the limits)."""
    f = rate["first"]
    return (f"rate: {100 * rate['time_share_off_rate']:.1f} % of the polishing time is off "
            f"1/loop_time by more than {100 * rate['tolerance']:.0f} % (first at t = "
            f"{f['time_s']:.3f} s, pass {f['pass']}, u = {f['u']:.4g})")


@dataclass(frozen=True)
class Verification:
    """Result of :func:`robotpolish.checks.verify`.

    Attributes:
        results: the :class:`CheckResult` of reach, limits and collision, in that order; the
            details name the first failure (time [s], pass, waypoint, pair or joint) and hold
            the figures.
        metrics: ``max_joint_velocity_ratio``, ``max_joint_acceleration_ratio``,
            ``min_collision_distance_m``, ``max_position_error_m``, ``max_axis_error_rad``,
            ``max_normal_error_m``, ``max_process_interference_m``, ``max_process_excess_m``,
            ``min_polishing_interference_m``, ``time_share_off_rate_samples``.
        seconds: wall time per check [s].
    """

    results: tuple[CheckResult, ...]
    metrics: dict
    seconds: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> CheckResult:
        for r in self.results:
            if r.name == name:
                return r
        raise KeyError(name)

    @property
    def checks(self) -> dict:
        """``{"reach" | "limits" | "collision": {"ok": bool, "details": {...}}}`` (``report.json``'s)."""
        return {r.name: r.to_json() for r in self.results}

    @property
    def ok(self) -> bool:
        """All three checks pass and the rate holds (``checks.limits.details.rate.ok``)."""
        return not self.failures

    @property
    def failures(self) -> list[str]:
        """Names of what failed: ``reach``, ``limits``, ``limits.rate``, ``collision``."""
        out = [r.name for r in self.results if not r.ok]
        rate = self["limits"].details.get("rate", {})
        if not rate.get("ok", True):
            out.append("limits.rate")
        return out

    def summary(self) -> str:
        """One line per failure, for the CLI."""
        lines = []
        for name in self.failures:
            if name == "limits.rate":
                lines.append(rate_line(self["limits"].details["rate"]))
                continue
            f = self[name].details.get("first") or {}
            lines.append(f"{name}: {f.get('message', 'failed')}")
        return "\n".join(lines)


def first_message(ok: bool, details: Mapping) -> str | None:
    """``first_failure`` of a check: the message of ``details["first"]`` unless ``ok``."""
    if ok:
        return None
    return (details.get("first") or {}).get("message", "failed")

# --------------------------------------------------------------------------- where in the trajectory


def segment_of(program, t: float) -> str:
    """Name of the program segment at time ``t`` [s] ("" without a program, or outside it)."""
    if program is None:
        return ""
    for s in program.segments:
        if s.t0 - 1e-12 <= t <= s.t1 + 1e-12:
            return s.label
    return ""


def _waypoint(u: float, samples_per_loop: int) -> int | None:
    return None if not np.isfinite(u) else int(round(u * samples_per_loop))


def where(trajectory, k: int, toolpath, program) -> dict:
    """Time, pass, u, nearest waypoint and segment of exported sample ``k``."""
    t = float(trajectory.t[k])
    p = int(trajectory.pass_index[k])
    u = float(trajectory.u[k])
    return {"time_s": t, "sample": int(k), "pass": p, "u": u if p >= 0 else None,
            "waypoint": _waypoint(u, toolpath.samples_per_loop) if p >= 0 else None,
            "segment": segment_of(program, t) or (f"pass {p}" if p >= 0 else "link move")}


def unit(v):
    """Rows of ``v`` scaled to unit length."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)
