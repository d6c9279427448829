"""Where a validated plan comes close: the points of the closest approach and of contacts.

A validation report names the closest pair (``clearance_pair``) and its distance, and each
collision's pair and time, but no places: a picture needs points. These functions find
them for a named pair along the same samples the replay checked clearance at (so the
distance found is the report's own, which checks that the report belongs to the plan), and
the contact point of a collision at its first colliding sample, with python-fcl's nearest
points and contacts.
"""

from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np

from robots.collision import CollisionWorld
from robots.validation import Segment, hermite, resample


@dataclass(frozen=True)
class Approach:
    """Two bodies at their nearest: the distance and a point on each, at plan time ``t``."""

    t: float
    distance: float
    a: np.ndarray  # on the first body of the pair
    b: np.ndarray  # on the second


def bodies_named(world: CollisionWorld, name: str) -> list[int]:
    """Indices of the world's bodies a report calls ``name`` (a link may have several)."""
    count = len(world.robot_bodies) + len(world.env_bodies)
    return [i for i in range(count) if world.body_name(i) == name]


def nearest_points(world: CollisionWorld, q: np.ndarray, a: str, b: str) -> Approach:
    """The nearest points of the bodies named ``a`` and ``b`` at ``q`` (t is 0 here)."""
    rot, pos = world.body_poses(q)
    best = Approach(0.0, float("inf"), np.zeros(3), np.zeros(3))
    for i in bodies_named(world, a):
        for j in bodies_named(world, b):
            request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
            result = fcl.DistanceResult()
            d = fcl.distance(
                _placed(world, rot, pos, i), _placed(world, rot, pos, j), request, result
            )
            if d < best.distance:
                pa, pb = (np.asarray(p, dtype=float) for p in result.nearest_points)
                best = Approach(0.0, float(d), pa, pb)
    return best


def closest_approach(
    worlds: dict[str, CollisionWorld],
    segments: list[Segment],
    a: str,
    b: str,
    step: float = 0.001,
    joint_step: float = 0.005,
    clearance_every: float = 0.05,
) -> Approach:
    """The pair's nearest approach over the samples ``robots.validation.validate_plan`` checks
    clearance at (its defaults here), each segment in the world of its tool."""
    best = Approach(0.0, float("inf"), np.zeros(3), np.zeros(3))
    offset = 0.0
    every = max(1, round(clearance_every / step))
    for seg in segments:
        t, q, _ = resample(seg.trajectory, step, joint_step)
        for tk, qk in zip(t[::every], q[::every], strict=True):
            found = nearest_points(worlds[seg.tool], qk, a, b)
            if found.distance < best.distance:
                best = Approach(float(offset + tk), found.distance, found.a, found.b)
        offset += seg.trajectory.duration
    return best


def contact_point(world: CollisionWorld, q: np.ndarray, a: str, b: str) -> np.ndarray:
    """Where bodies ``a`` and ``b`` touch at ``q`` (a point of fcl's contact), or the middle
    of their nearest points where fcl finds no contact."""
    rot, pos = world.body_poses(q)
    for i in bodies_named(world, a):
        for j in bodies_named(world, b):
            request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=True)
            result = fcl.CollisionResult()
            oi, oj = _placed(world, rot, pos, i), _placed(world, rot, pos, j)
            if fcl.collide(oi, oj, request, result) and result.contacts:
                return np.asarray(result.contacts[0].pos, dtype=float)
    near = nearest_points(world, q, a, b)
    return (near.a + near.b) / 2


def configuration_at(segment: Segment, t: float) -> np.ndarray:
    """The segment's configuration at its own time ``t`` (clamped), as the replay
    interpolates it."""
    tr = segment.trajectory
    if len(tr.t) < 2:
        return tr.q[0]
    return hermite(tr, np.array([float(np.clip(t, 0.0, tr.duration))]))[0][0]


def _placed(world: CollisionWorld, rot: np.ndarray, pos: np.ndarray, index: int):
    """A body's fcl object where it is: a robot body at the given pose, else as placed."""
    g = len(world.robot_bodies)
    if index >= g:
        return world.env_bodies[index - g].obj
    return fcl.CollisionObject(
        world.robot_bodies[index].geometry, fcl.Transform(rot[index], pos[index])
    )
