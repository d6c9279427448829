"""python-fcl's narrow phase: the exact collision and distance of one pair of bodies.

The collision world's own route when the compiled checker (robots.statecheck) is off, and
always for what that checker does not report: contact names, clearances and the
certificate's per-pair bounds. A query takes one configuration's body poses; robot bodies'
fcl objects are posed in place, environment bodies never move.
"""

from __future__ import annotations

import fcl
import numpy as np

from robots.bodies import Body


class NarrowPhase:
    """Exact tests of the body pairs (P, 2): robot bodies 0..G-1, environment G..G+E-1."""

    def __init__(self, robot_bodies: list[Body], env_bodies: list[Body], pairs: np.ndarray):
        self.pairs = pairs
        self._bodies = [*robot_bodies, *env_bodies]
        self._robot = len(robot_bodies)
        self._request = fcl.CollisionRequest()

    def placed(
        self, rot: np.ndarray, pos: np.ndarray, index: int, obj: fcl.CollisionObject | None = None
    ) -> fcl.CollisionObject:
        """Body ``index``'s fcl object (or ``obj``, its hull) where the body poses put it."""
        obj = self._bodies[index].obj if obj is None else obj
        if index < self._robot:
            obj.setRotation(rot[index])
            obj.setTranslation(pos[index])
        return obj

    def collide(self, rot: np.ndarray, pos: np.ndarray, k: int) -> bool:
        """Whether pair ``k`` is in contact."""
        i, j = self.pairs[k]
        a, b = self.placed(rot, pos, i), self.placed(rot, pos, j)
        return fcl.collide(a, b, self._request, fcl.CollisionResult()) > 0

    def distance(self, rot: np.ndarray, pos: np.ndarray, k: int) -> float:
        """The exact distance of pair ``k`` (negative or 0 in contact)."""
        i, j = self.pairs[k]
        a, b = self.placed(rot, pos, i), self.placed(rot, pos, j)
        return float(fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()))

    def bound(self, rot: np.ndarray, pos: np.ndarray, k: int, need: float) -> float:
        """Pair ``k``'s distance: its convex hulls' where that is exact or reaches ``need``
        (several times cheaper than a mesh's), else the exact one."""
        i, j = self.pairs[k]
        a, b = self._bodies[i], self._bodies[j]
        d = float(
            fcl.distance(
                self.placed(rot, pos, i, a.convex),
                self.placed(rot, pos, j, b.convex),
                fcl.DistanceRequest(),
                fcl.DistanceResult(),
            )
        )
        if d >= need or (a.convex_exact and b.convex_exact):
            return d
        return self.distance(rot, pos, k)
