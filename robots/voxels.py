"""Voxel obstacles for the collision world: a boolean grid and the surface that bounds it.

Thousands of voxels would make thousands of collision pairs. Instead the grid answers "is
any obstacle voxel inside this box?" in constant time from a summed-volume table, for every
(configuration, robot body) at once. Only where it says yes does python-fcl test the body
against the voxels' boundary surface (one triangle mesh, one call; the compiled checker,
robots.statecheck, tests a mesh body's triangles against the voxels instead, and python-fcl's
tree of that surface is built only when first asked for: 1.5 s for 40,000 unseen voxels, and
every view rebuilds the fields). A body that
crosses no boundary face is clear of the voxels, wholly inside them (one voxel lookup at
any point of the body tells), or holds a connected set of them wholly inside itself (a
small unseen pocket or a sensed bolt inside a link's volume: the set's anchor voxel has its
centre inside the body). The last was missed until 2026-12-18: such a state counted free.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import fcl
import numpy as np
from scipy import ndimage


@dataclass
class VoxelField:
    """Obstacle voxels of one kind (``name``) on a regular grid starting at ``origin``."""

    name: str
    mask: np.ndarray  # (nx, ny, nz) bool
    origin: np.ndarray  # world position of the grid's min corner
    size: float
    vertices: np.ndarray = field(init=False)  # the boundary's triangles (the compiled checker's)
    faces: np.ndarray = field(init=False)
    # One voxel (i, j, k) of each connected set of voxels (26-neighbours): a set a body holds
    # wholly inside, its surface meeting none of them, has this voxel's centre inside it.
    anchors: np.ndarray = field(init=False)
    _sums: np.ndarray = field(init=False)
    _anchor_sums: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.mask = np.asarray(self.mask, dtype=bool)
        self.origin = np.asarray(self.origin, dtype=float)
        self.vertices, self.faces = boundary_surface(self.mask, self.origin, self.size)
        self._sums = _summed(self.mask)
        labels, _ = ndimage.label(self.mask, structure=np.ones((3, 3, 3), dtype=bool))
        flat = np.flatnonzero(labels)
        _, first = np.unique(labels.ravel()[flat], return_index=True)
        self.anchors = np.stack(np.unravel_index(flat[first], self.mask.shape), axis=1)
        marked = np.zeros_like(self.mask)
        marked[tuple(self.anchors.T)] = True
        self._anchor_sums = _summed(marked)

    @cached_property
    def boundary(self) -> fcl.CollisionObject | None:
        """The boundary surface in python-fcl (None: no voxels, no surface)."""
        if not len(self.faces):  # an empty BVH makes fcl print an error (worlds drop it)
            return None
        model = fcl.BVHModel()
        model.beginModel(len(self.vertices), len(self.faces))
        model.addSubModel(self.vertices, self.faces)
        model.endModel()
        return fcl.CollisionObject(model, fcl.Transform())

    @property
    def count(self) -> int:
        return int(self.mask.sum())

    def any_within(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """For world boxes [lo, hi] (..., 3): does any obstacle voxel overlap them?"""
        return self._any(self._sums, lo, hi)

    def anchors_within(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Centres (K, 3) of the anchor voxels the world box [lo, hi] overlaps."""
        if not self._any(self._anchor_sums, lo, hi):
            return np.zeros((0, 3))
        a = np.clip(np.floor((lo - self.origin) / self.size).astype(int), 0, self.mask.shape)
        b = np.clip(np.floor((hi - self.origin) / self.size).astype(int) + 1, 0, self.mask.shape)
        ijk = self.anchors[np.all((self.anchors >= a) & (self.anchors < b), axis=1)]
        return self.origin + (ijk + 0.5) * self.size

    def _any(self, sums: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        shape = np.array(self.mask.shape)
        a = np.clip(np.floor((lo - self.origin) / self.size).astype(int), 0, shape)
        b = np.clip(np.floor((hi - self.origin) / self.size).astype(int) + 1, 0, shape)
        empty = np.any(b <= a, axis=-1)
        s = sums
        x0, y0, z0 = a[..., 0], a[..., 1], a[..., 2]
        x1, y1, z1 = b[..., 0], b[..., 1], b[..., 2]
        total = (
            s[x1, y1, z1] - s[x0, y1, z1] - s[x1, y0, z1] - s[x1, y1, z0]
            + s[x0, y0, z1] + s[x0, y1, z0] + s[x1, y0, z0] - s[x0, y0, z0]
        )  # fmt: skip
        return (total > 0) & ~empty

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether world points (..., 3) lie in an obstacle voxel."""
        ijk = np.floor((points - self.origin) / self.size).astype(int)
        inside = np.all((ijk >= 0) & (ijk < np.array(self.mask.shape)), axis=-1)
        out = np.zeros(points.shape[:-1], dtype=bool)
        out[inside] = self.mask[tuple(ijk[inside].T)]
        return out


def _summed(mask: np.ndarray) -> np.ndarray:
    """Summed volumes of a boolean grid, a zero plane in front of each axis."""
    padded = np.pad(mask.astype(np.int32), ((1, 0), (1, 0), (1, 0)))
    return padded.cumsum(0).cumsum(1).cumsum(2)


def boundary_surface(
    mask: np.ndarray, origin: np.ndarray, size: float
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of every voxel face between an obstacle voxel and a free one (or the grid's
    edge): the closed surface of the voxel set."""
    padded = np.pad(mask, 1)
    exposed_quads: list[np.ndarray] = []  # per axis and side: (n, 4, 3) corners
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for step in (-1, 1):
            exposed = padded & ~np.roll(padded, -step, axis=axis)
            idx = np.argwhere(exposed[1:-1, 1:-1, 1:-1]).astype(float)
            corner = idx.copy()
            corner[:, axis] += step > 0
            du, dv = np.zeros(3), np.zeros(3)
            du[u], dv[v] = 1.0, 1.0
            exposed_quads.append(
                np.stack([corner, corner + du, corner + du + dv, corner + dv], axis=1)
            )
    quads = np.concatenate(exposed_quads) if exposed_quads else np.zeros((0, 4, 3))
    vertices = origin + quads.reshape(-1, 3) * size
    base = np.arange(len(quads))[:, None] * 4
    faces = np.concatenate([base + np.array([0, 1, 2]), base + np.array([0, 2, 3])])
    return vertices, faces.astype(np.int64)
