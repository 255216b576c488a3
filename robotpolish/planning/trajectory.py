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
