"""The broad phase: which (configuration, pair) combinations the narrow phase must decide.

Vectorized over whole batches of configurations in numpy: world-aligned boxes around every
body cull most pairs cheaply, then a separating-axis test on the oriented boxes culls most
of the rest. fcl's own DynamicAABBTree managers do the same job one configuration at a time;
tests/bench/bench_collision.py measures them side by side as the baseline.

Bodies are indexed in one space: robot bodies 0..G-1, environment bodies G..G+E-1.
"""

from __future__ import annotations

import numpy as np

from robots.bodies import Body

# Box tests get this much slack so that the narrow phase, not round-off, decides contacts.
BROAD_PHASE_PAD = 1e-6
# Below this many box-overlap candidates, fcl is cheaper than the vectorized box test.
OBB_TEST_MIN_CANDIDATES = 32


class BroadPhase:
    """The boxes around every body and the pairs (P, 2) they are tested in."""

    def __init__(self, robot_bodies: list[Body], env_bodies: list[Body], pairs: np.ndarray):
        self.pairs = pairs
        # Per pair, its rank among a configuration's candidates: the likeliest hits first.
        self.order = np.zeros(len(pairs), dtype=int)
        self._env_center = np.array(
            [b.placement[:3, :3] @ b.center + b.placement[:3, 3] for b in env_bodies]
        ).reshape(-1, 3)
        self._env_rot = np.array([b.placement[:3, :3] for b in env_bodies]).reshape(-1, 3, 3)
        self._local_center = np.array([b.center for b in robot_bodies])
        self._half = np.array([b.half for b in [*robot_bodies, *env_bodies]])
        self._robot = len(robot_bodies)

    def centres(self, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """World centres (B, G, 3) of the robot bodies' boxes, at body poses (B, G, ...)."""
        return pos + np.einsum("bgij,gj->bgi", rot, self._local_center)

    def extents(self, rot: np.ndarray) -> np.ndarray:
        """Half extents (B, G, 3) of the world-aligned boxes around the robot bodies' boxes."""
        return np.einsum("bgij,gj->bgi", np.abs(rot), self._half[: self._robot])

    def boxes(self, rot: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Oriented boxes of all bodies, robot then environment: centres, rotations, halves."""
        b = len(rot)
        env_c = np.broadcast_to(self._env_center, (b, *self._env_center.shape))
        env_r = np.broadcast_to(self._env_rot, (b, *self._env_rot.shape))
        c = np.concatenate([self.centres(rot, pos), env_c], axis=1)
        return c, np.concatenate([rot, env_r], axis=1), self._half

    def gaps(self, c: np.ndarray, r: np.ndarray, half: np.ndarray) -> np.ndarray:
        """Per pair and axis, the gap between world-aligned boxes (B, P, 3); ≤ 0 is overlap."""
        aligned = np.einsum("bgij,gj->bgi", np.abs(r), half)
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        return np.abs(c[:, i] - c[:, j]) - aligned[:, i] - aligned[:, j]

    def bounds(self, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Per configuration and pair (B, P), a lower bound on the pair's distance: the gap
        between their world-aligned boxes."""
        gap = self.gaps(*self.boxes(rot, pos))
        return np.linalg.norm(np.maximum(gap, 0.0), axis=2)

    def candidates(self, rot: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(config, pair) whose boxes overlap; per config, the pairs likeliest to hit first.

        The separating-axis test on the oriented boxes runs only where there are enough
        candidates to repay its fixed cost in numpy calls.
        """
        c, r, half = self.boxes(rot, pos)
        gap = self.gaps(c, r, half)
        configs, pairs = np.nonzero(np.all(gap <= BROAD_PHASE_PAD, axis=2))
        if len(pairs) > OBB_TEST_MIN_CANDIDATES:
            i, j = self.pairs[pairs, 0], self.pairs[pairs, 1]
            keep = obb_overlap(
                c[configs, i], r[configs, i], half[i], c[configs, j], r[configs, j], half[j]
            )
            configs, pairs = configs[keep], pairs[keep]
        order = np.lexsort((self.order[pairs], configs))
        return configs[order], pairs[order]


def obb_overlap(
    ca: np.ndarray,
    ra: np.ndarray,
    ha: np.ndarray,
    cb: np.ndarray,
    rb: np.ndarray,
    hb: np.ndarray,
    eps: float = 1e-6,
) -> np.ndarray:
    """Separating-axis test for K pairs of oriented boxes (Gottschalk, Lin, Manocha 1996).

    Centres (K, 3), rotations (K, 3, 3), half extents (K, 3); True where the boxes overlap.
    ``eps`` pads the rotation terms against near-parallel axes, erring towards overlap.
    """
    r = np.einsum("kji,kjl->kil", ra, rb)  # B's axes in A's frame
    t = np.einsum("kji,kj->ki", ra, cb - ca)  # B's centre in A's frame
    ar = np.abs(r) + eps
    sep = np.any(np.abs(t) > ha + np.einsum("kij,kj->ki", ar, hb), axis=1)
    sep |= np.any(
        np.abs(np.einsum("kji,kj->ki", r, t)) > hb + np.einsum("kji,kj->ki", ar, ha), axis=1
    )
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            reach = ha[:, i1] * ar[:, i2, j] + ha[:, i2] * ar[:, i1, j]
            reach += hb[:, j1] * ar[:, i, j2] + hb[:, j2] * ar[:, i, j1]
            sep |= np.abs(t[:, i2] * r[:, i1, j] - t[:, i1] * r[:, i2, j]) > reach
    return ~sep
