"""Moving robot bodies against voxel obstacle fields (robots.voxels.VoxelField), in python-fcl.

A body hits a field where its box meets an occupied voxel and a point of the body lies in
one, or its shape meets the field's boundary surface, or it wholly holds a connected set of
the field's voxels (that set's anchor inside its mesh: no surface meets then). Distances are
to the boundary surface. For the certificate's cheap bound a field is ``VOXEL_CLEAR`` away
from a body where no voxel lies that near the body's box.
"""

from __future__ import annotations

from collections.abc import Iterator

import fcl
import numpy as np

from robots import statecheck
from robots.bodies import Body
from robots.broadphase import BroadPhase
from robots.narrowphase import NarrowPhase
from robots.voxels import VoxelField

# m: voxel pairs farther apart than this get it as their cheap distance bound.
VOXEL_CLEAR = 0.1


class VoxelCheck:
    """Each moving robot body against each voxel field; the distance pairs (field, body)
    are numbered field by field, ``moving`` in order within each."""

    def __init__(
        self,
        voxels: list[VoxelField],
        robot_bodies: list[Body],
        broad: BroadPhase,
        narrow: NarrowPhase,
    ):
        self.voxels = voxels
        self._is_moving = np.array([b.joint > 0 for b in robot_bodies])
        self.moving = np.flatnonzero(self._is_moving)  # robot body indices
        self._anchor = np.array([b.mesh.vertices[0] for b in robot_bodies])  # a point on each
        self._meshes = [b.mesh for b in robot_bodies]
        self._broad = broad
        self._narrow = narrow
        self._request = fcl.CollisionRequest()

    def hits(
        self, rot: np.ndarray, pos: np.ndarray, alive: np.ndarray, first_only: bool
    ) -> Iterator[tuple[VoxelField, int, int]]:
        """(voxel field, config, body) for moving bodies that hit voxel obstacles, configurations
        in ``alive`` only; with ``first_only`` one hit per configuration is enough."""
        if not self.voxels:
            return
        c, h = self._broad.centres(rot, pos), self._broad.extents(rot)
        anchors = pos + np.einsum("bgij,gj->bgi", rot, self._anchor)
        alive = alive.copy()
        for grid in self.voxels:
            near = grid.any_within(c - h, c + h) & self._is_moving
            inside = near & grid.contains(anchors)
            for b, g in np.argwhere(near & alive[:, None]).tolist():
                if not alive[b] and first_only:
                    continue
                hit = (
                    inside[b, g]
                    or fcl.collide(
                        self._narrow.placed(rot[b], pos[b], g),
                        grid.boundary,
                        self._request,
                        fcl.CollisionResult(),
                    )
                    or self._holds(
                        grid, rot[b, g], pos[b, g], c[b, g] - h[b, g], c[b, g] + h[b, g], g
                    )
                )
                if hit:
                    if first_only:
                        alive[b] = False
                    yield grid, b, g

    def distances(
        self, rot: np.ndarray, pos: np.ndarray
    ) -> Iterator[tuple[VoxelField, int, float]]:
        """(voxel field, body, distance to its surface) for every field and moving body, at
        one configuration's body poses."""
        for grid in self.voxels:
            for g in self.moving.tolist():
                yield grid, g, self._distance(rot, pos, grid, g)

    def distance(self, rot: np.ndarray, pos: np.ndarray, v: int) -> float:
        """Distance pair ``v`` (a field and a moving body) at one configuration's body poses."""
        grid = self.voxels[v // len(self.moving)]
        return self._distance(rot, pos, grid, int(self.moving[v % len(self.moving)]))

    def bounds(self, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Per configuration and distance pair (B, V·M): 0 where a voxel of the field lies
        within ``VOXEL_CLEAR`` of the body's box, else ``VOXEL_CLEAR``."""
        m = self.moving
        out = np.zeros((len(rot), len(self.voxels) * len(m)))
        c = self._broad.centres(rot, pos)[:, m]
        h = self._broad.extents(rot)[:, m] + VOXEL_CLEAR
        for v, grid in enumerate(self.voxels):
            near = grid.any_within(c - h, c + h)
            out[:, v * len(m) : (v + 1) * len(m)] = np.where(near, 0.0, VOXEL_CLEAR)
        return out

    def _distance(self, rot: np.ndarray, pos: np.ndarray, grid: VoxelField, g: int) -> float:
        obj = self._narrow.placed(rot, pos, g)
        return float(fcl.distance(obj, grid.boundary, fcl.DistanceRequest(), fcl.DistanceResult()))

    def _holds(
        self,
        grid: VoxelField,
        rot: np.ndarray,
        pos: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        g: int,
    ) -> bool:
        """Whether body ``g`` (placed at ``rot``, ``pos``, its world box [lo, hi]) holds a
        connected set of the grid's voxels wholly inside: the set's anchor inside its mesh."""
        centres = grid.anchors_within(lo, hi)
        if not len(centres):
            return False
        return bool(statecheck.inside_mesh(self._meshes[g], (centres - pos) @ rot).any())
