"""The timed joint trajectory of a whole program, as exported."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """Joint trajectory resampled every ``sample_time``.

    Attributes:
        t: (m,) time from start [s], ``t[k] = k * sample_time`` (the last sample may be shorter).
        q: (m, 6) joint angles [rad], robot joint order (``joint_names``).
        qd: (m, 6) joint velocities [rad/s].
        qdd: (m, 6) joint accelerations [rad/s^2].
        pass_index: (m,) pass number while polishing, -1 during link moves.
        u: (m,) pattern parameter [loops] while polishing, NaN during link moves.
        joint_names: robot joint names, in column order.
        sample_time: [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    pass_index: np.ndarray
    u: np.ndarray
    joint_names: tuple[str, ...]
    sample_time: float

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def polishing(self) -> np.ndarray:
        """(m,) bool mask of the samples that are on a polishing pass."""
        return self.pass_index >= 0

    def __len__(self) -> int:
        return len(self.t)


#: the kinds of :class:`Station`: where a link move starts or ends
STATION_KINDS = ("home", "clearance", "approach", "pass", "retract", "clearance_end")


@dataclass(frozen=True)
class Station:
    """Where a link move of the program starts or ends.

    Attributes:
        kind: ``home`` (the home configuration), ``clearance`` (the transit point above pass
            ``index``'s start), ``approach`` (above its start, at the approach distance),
            ``pass`` (the pass itself, at its start or end state), ``retract`` (above its end),
            ``clearance_end`` (the transit point above its end).
        index: the pass index, None for ``home``.
    """

    kind: str
    index: int | None = None

    @property
    def label(self) -> str:
        """``home``, ``clearance 0``, ``approach 0``, ``pass 0``, ``retract 0``, ``clearance 0 end``."""
        if self.index is None:
            return self.kind
        if self.kind == "clearance_end":
            return f"clearance {self.index} end"
        return f"{self.kind} {self.index}"


@dataclass(frozen=True)
class Segment:
    """A piece of the program: a polishing pass, or a link move from one station to another.

    Attributes:
        kind: ``pass`` or ``link``.
        start, end: the stations it leaves and reaches (for a pass: the pass itself, twice).
    """

    kind: str
    start: Station
    end: Station

    @classmethod
    def polishing(cls, index: int) -> Segment:
        """The polishing pass ``index``."""
        return cls("pass", Station("pass", index), Station("pass", index))

    @classmethod
    def link(cls, start: Station, end: Station) -> Segment:
        """The link move from ``start`` to ``end``."""
        return cls("link", start, end)

    @property
    def label(self) -> str:
        """The segment's name in reports and messages: ``pass 3``, ``home->clearance 0``,
        ``pass 3->retract 3``, ``clearance 1 end->home``. A move that reaches the transit point
        above a pass's end is labelled ``retract 3->clearance 3`` (without ``end``, as the
        reports always have)."""
        if self.kind == "pass":
            return self.start.label
        end = Station("clearance", self.end.index) if self.end.kind == "clearance_end" else self.end
        return f"{self.start.label}->{end.label}"

    @property
    def pass_index(self) -> int | None:
        """The pass the segment belongs to: a pass's own index; for a link move the pass it
        reaches, else the one it leaves (None: home to home)."""
        return self.end.index if self.end.index is not None else self.start.index

    @property
    def touches_pass(self) -> bool:
        """Whether the segment is a pass or a link move that leaves or enters one (at the part)."""
        return self.start.kind == "pass" or self.end.kind == "pass"
