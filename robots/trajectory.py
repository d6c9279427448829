"""A timed joint trajectory as samples: what timing produces and a replay reads.

Apart from robots.timing so that reading and validating a plan does not import toppra
(which imports matplotlib).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """Samples of a timed joint trajectory, at rest at both ends."""

    t: np.ndarray  # (M,)
    q: np.ndarray  # (M, nq)
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def reversed(self) -> Trajectory:
        """The same motion backwards: q(T - t), so the velocities flip sign and the
        accelerations do not."""
        t = self.t[-1] - self.t[::-1]
        return Trajectory(t, self.q[::-1].copy(), -self.qd[::-1], self.qdd[::-1].copy())

    @classmethod
    def still(cls, q: np.ndarray) -> Trajectory:
        zeros = np.zeros((1, len(q)))
        return cls(np.zeros(1), np.array([q]), zeros, zeros.copy())
