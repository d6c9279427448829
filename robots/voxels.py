"""Voxel obstacles for the collision world: a boolean grid, merged into boxes for python-fcl.

Thousands of voxels would make thousands of collision pairs. Instead the grid answers "is
any obstacle voxel inside this box?" in constant time from a summed-volume table, for every
(configuration, robot body) at once; only where it says yes are the merged boxes
(greedy box merging: runs along x, grown along y, then z) tested with python-fcl.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np


@dataclass
class VoxelField:
    """Obstacle voxels of one kind (``name``) on a regular grid starting at ``origin``."""

    name: str
    mask: np.ndarray  # (nx, ny, nz) bool
    origin: np.ndarray  # world position of the grid's min corner
    size: float
    boxes: np.ndarray = field(init=False)  # (M, 6) int: i0, j0, k0, i1, j1, k1 (exclusive)
    centers: np.ndarray = field(init=False)
    halves: np.ndarray = field(init=False)
    objects: list[fcl.CollisionObject] = field(init=False)
    _sums: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.mask = np.asarray(self.mask, dtype=bool)
        self.origin = np.asarray(self.origin, dtype=float)
        self.boxes = merge_boxes(self.mask)
        lo = self.origin + self.boxes[:, :3] * self.size
        hi = self.origin + self.boxes[:, 3:] * self.size
        self.centers, self.halves = (lo + hi) / 2, (hi - lo) / 2
        self.objects = [
            fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform(c))
            for c, h in zip(self.centers, self.halves, strict=True)
        ]
        self._sums = (
            np.pad(self.mask.astype(np.int32), ((1, 0), (1, 0), (1, 0)))
            .cumsum(0)
            .cumsum(1)
            .cumsum(2)
        )

    @property
    def count(self) -> int:
        return int(self.mask.sum())

    def any_within(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """For world boxes [lo, hi] (..., 3): does any obstacle voxel overlap them?"""
        shape = np.array(self.mask.shape)
        a = np.clip(np.floor((lo - self.origin) / self.size).astype(int), 0, shape)
        b = np.clip(np.floor((hi - self.origin) / self.size).astype(int) + 1, 0, shape)
        empty = np.any(b <= a, axis=-1)
        s = self._sums
        x0, y0, z0 = a[..., 0], a[..., 1], a[..., 2]
        x1, y1, z1 = b[..., 0], b[..., 1], b[..., 2]
        total = (
            s[x1, y1, z1]
            - s[x0, y1, z1]
            - s[x1, y0, z1]
            - s[x1, y1, z0]
            + s[x0, y0, z1]
            + s[x0, y1, z0]
            + s[x1, y0, z0]
            - s[x0, y0, z0]
        )
        return (total > 0) & ~empty


def merge_boxes(mask: np.ndarray) -> np.ndarray:
    """Cover the true cells of ``mask`` with disjoint boxes, greedily (x runs, then y, then z)."""
    left = mask.copy()
    nx, ny, nz = mask.shape
    out = []
    for i, j, k in np.argwhere(mask):
        if not left[i, j, k]:
            continue
        i1 = i + 1
        while i1 < nx and left[i1, j, k]:
            i1 += 1
        j1 = j + 1
        while j1 < ny and left[i:i1, j1, k].all():
            j1 += 1
        k1 = k + 1
        while k1 < nz and left[i:i1, j:j1, k1].all():
            k1 += 1
        left[i:i1, j:j1, k:k1] = False
        out.append((i, j, k, i1, j1, k1))
    return np.array(out, dtype=int).reshape(-1, 6)
