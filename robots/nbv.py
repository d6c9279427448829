"""Next-best views: where a camera on the robot should look to reveal what blocks a motion.

A motion the conservative model refuses only for unknown space has a blocked region: the
unknown voxels the robot's bodies would pass through along the path the optimistic model
allows. Much of it is often the robot's own shadow: space the fixed cameras cannot see past
the arm. Candidate view configurations are of two kinds: a mounted camera's optical axis
aimed at parts of the region from a few distances (damped least squares on the point
``distance`` ahead of the camera, from the current configuration, seeds about it and random
seeds; the known-free ones nearest the robot kept), and
small moves from the current configuration (random, and one joint at a time: a wrist turning
in place), which shift the arm's shadow or turn the camera. Each is scored by
the expected volume of the region that all cameras would see with the robot standing there
(the fixed ones too: every stop captures with every camera): their rays are marched through
the voxel model up to the first known surface (CAD, voxels with unexplained returns, the
robot itself at that configuration), and an unknown voxel of the region counts with the
probability that the unknown voxels the ray crossed before it were all empty (each is
taken to be, independently, with ``SEE_THROUGH``). Only configurations free in the
conservative model (known-free space) are candidates; which of them the robot can reach
through known-free space is for the caller's motion planner to say, best first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import trimesh
from scipy import ndimage
from trimesh.ray.ray_pyembree import RayMeshIntersector

from robots.bodies import environment_bodies
from robots.cell import Cell, DepthSensor
from robots.collision import CollisionWorld
from robots.geometry import concatenate
from robots.observation import UNKNOWN, Observation
from robots.robot import Robot
from robots.sensors import camera_rays, first_hits, robot_meshes, sensor_pose
from robots.voxels import boundary_surface

SEE_THROUGH = 0.8  # chance that an unknown voxel a ray crosses is empty
DISTANCES = (0.25, 0.35, 0.55)  # m from the camera to the point it is aimed at
TARGETS = 3  # points of the blocked region aimed at
# Random starts of the aiming, besides the current configuration: most aimed configurations
# meet the unknown or the robot itself, and with one start a region beside the shoulder was
# never aimed at from known-free space.
RANDOM_SEEDS = 8
NEAR_SEEDS = 8  # starts about the current configuration (σ NEAR_SPREAD): known free nearby
NEAR_SPREAD = 0.5  # rad
AIMED_KEPT = 24  # known-free aimed configurations scored, the nearest the robot's first
RAY_STRIDE = 3  # every third pixel in each direction when scoring
LOCAL_MOVES = (0.1, 0.25, 0.5)  # rad: standard deviations of the small moves sampled
LOCAL_SAMPLES = 6  # small moves per standard deviation
JOINT_MOVES = (-0.6, 0.6)  # rad: one joint alone (a wrist turning in place)
SURFACE_SPACING = 0.01  # m between the sample points of a robot body's surface


@dataclass(frozen=True)
class View:
    """A configuration from which ``sensor`` is expected to see ``gain`` m³ of the region."""

    sensor: DepthSensor
    q: np.ndarray
    pose: np.ndarray  # camera's optical frame in the world
    gain: float
    target: np.ndarray


class BodySamples:
    """Points on each robot body's surface (body frame), to find the voxels it passes."""

    def __init__(self, world: CollisionWorld):
        self.world = world
        self.points = []
        for body in world.robot_bodies:
            count = max(32, int(body.mesh.area / SURFACE_SPACING**2))
            surface = trimesh.sample.sample_surface(body.mesh, count, seed=0)[0]
            self.points.append(np.vstack([body.mesh.vertices, surface]))

    def voxels(self, configs: np.ndarray, observation: Observation, slack: int = 1) -> np.ndarray:
        """The voxels the robot's bodies touch at any of ``configs``, grown by ``slack``
        voxels (a body near a voxel's face may be refused for it)."""
        touched = np.zeros(observation.shape, dtype=bool)
        for q in np.atleast_2d(configs):
            rot, pos = self.world.body_poses(q)
            for pts, r, p in zip(self.points, rot, pos, strict=True):
                ijk, inside = observation.index(pts @ r.T + p)
                touched[tuple(ijk[inside].T)] = True
        return ndimage.binary_dilation(touched, iterations=slack) if slack else touched


def known_surfaces(
    cell: Cell, obstacles: np.ndarray, observation: Observation
) -> RayMeshIntersector:
    """A ray intersector for what the model knows to be solid: CAD and sensed obstacles."""
    meshes = [b.mesh.copy().apply_transform(b.placement) for b in environment_bodies(cell)]
    if obstacles.any():
        vertices, faces = boundary_surface(obstacles, observation.origin, observation.size)
        meshes.append(trimesh.Trimesh(vertices, faces, process=False))
    return RayMeshIntersector(concatenate(meshes))


def chance_seen(
    observation: Observation,
    state: np.ndarray,
    occluders: list[RayMeshIntersector],
    sensor: DepthSensor,
    pose: np.ndarray,
    region: np.ndarray,
) -> np.ndarray:
    """Per voxel (flattened), the chance that a view from ``pose`` sees it, for the unknown
    voxels of ``region`` (0 elsewhere); ``occluders`` are ray intersectors of known surfaces.
    Only rays through the region's bounding box are cast and marched, and no further than
    it: the others see none of it (most of a fixed camera's rays, for a region by the arm)."""
    origin, directions = camera_rays(sensor, pose)
    w, h = sensor.resolution
    directions = directions.reshape(h, w, 3)[::RAY_STRIDE, ::RAY_STRIDE].reshape(-1, 3)
    near, far = sensor.range
    cells = np.argwhere(region)
    if not len(cells):
        return np.zeros(state.size)
    box = (
        observation.origin + np.array([cells.min(axis=0), cells.max(axis=0) + 1]) * observation.size
    )
    enter, leave = _through_grid(observation, origin, directions)
    first = max(near, float(enter.min()))  # where the samples start, as if every ray were cast
    into, out_of = _through_box(box[0], box[1], origin, directions)
    through = (out_of > into) & (into < far)
    directions, enter, leave = directions[through], enter[through], leave[through]
    if not len(directions):
        return np.zeros(state.size)
    depth = np.min([first_hits(o, origin, directions, far)[0] for o in occluders], axis=0)
    stop = np.minimum(np.minimum(np.minimum(depth, far), leave), out_of[through])
    if not np.any(stop > np.maximum(enter, near)):
        return np.zeros(state.size)
    steps = np.arange(first, float(stop.max()), observation.size / 2)
    points = origin + steps[None, :, None] * directions[:, None, :]
    alive = steps[None, :] < stop[:, None]
    ijk, inside = observation.index(points.reshape(-1, 3))
    inside = inside.reshape(alive.shape) & alive
    flat = np.zeros(alive.shape, dtype=np.int64)
    flat[inside] = np.ravel_multi_index(tuple(ijk.reshape(*alive.shape, 3)[inside].T), state.shape)
    unknown = inside & (state.ravel()[flat] == UNKNOWN)
    crossed = np.cumsum(unknown, axis=1) - unknown  # samples, two per voxel
    chance = SEE_THROUGH ** (crossed / 2)
    wanted = unknown & region.ravel()[flat]
    best = np.zeros(state.size)
    np.maximum.at(best, flat[wanted], chance[wanted])
    return best


def _through_grid(
    observation: Observation, origin: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per ray, the distances where it enters and leaves the voxel grid's box."""
    lo = observation.origin
    return _through_box(lo, lo + np.array(observation.shape) * observation.size, origin, directions)


def _through_box(
    lo: np.ndarray, hi: np.ndarray, origin: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per ray, the distances where it enters and leaves the box [lo, hi] (slab test; it
    leaves at 0 if it misses the box)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (lo - origin) / directions
        b = (hi - origin) / directions
    enter = np.nanmax(np.minimum(a, b), axis=1).clip(min=0.0)
    leave = np.nanmin(np.maximum(a, b), axis=1)
    return enter, np.where(leave > enter, leave, 0.0)


def look_at(
    robot: Robot,
    sensor: DepthSensor,
    target: np.ndarray,
    distance: float,
    start: np.ndarray,
    iterations: int = 80,
    tolerance: float = 0.01,
) -> np.ndarray | None:
    """A configuration whose mounted camera has ``target`` on its optical axis, ``distance``
    ahead (damped least squares from ``start``), or None."""
    if sensor.mount is None:
        raise ValueError(f"sensor {sensor.name!r} is fixed in the cell: the robot cannot aim it")
    model, data = robot.model, robot.model.createData()
    frame = model.getFrameId(sensor.mount.link)
    mount = sensor.mount.pose.matrix()
    ahead = mount[:3, :3] @ np.array([0.0, 0.0, distance]) + mount[:3, 3]  # in the link
    q = np.array(start, dtype=float)
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        link = data.oMf[frame]
        arm = link.rotation @ ahead
        error = target - (link.translation + arm)
        if np.linalg.norm(error) < tolerance:
            return q
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        point = jac[:3] - pin.skew(arm) @ jac[3:]  # velocity of the aimed-at point
        dq = point.T @ np.linalg.solve(point @ point.T + 1e-4 * np.eye(3), error)
        step = np.max(np.abs(dq))
        if step > 0.3:
            dq *= 0.3 / step
        q = np.clip(q + dq, robot.lower, robot.upper)
    return None


def aim_points(region: np.ndarray, observation: Observation, count: int = TARGETS) -> np.ndarray:
    """Up to ``count`` voxel centres spread over the region: the one nearest its centroid,
    then each farthest from those picked."""
    centres = observation.origin + (np.argwhere(region) + 0.5) * observation.size
    picked = [centres[np.argmin(np.linalg.norm(centres - centres.mean(axis=0), axis=1))]]
    while len(picked) < min(count, len(centres)):
        gaps = np.min([np.linalg.norm(centres - p, axis=1) for p in picked], axis=0)
        picked.append(centres[np.argmax(gaps)])
    return np.array(picked)


def _aimed(
    robot: Robot,
    world: CollisionWorld,
    mounted: list[DepthSensor],
    targets: np.ndarray,
    q_now: np.ndarray,
    rng: np.random.Generator,
) -> list[tuple[DepthSensor, np.ndarray, np.ndarray]]:
    """Known-free configurations aiming a mounted camera at one of ``targets``: up to
    AIMED_KEPT, the nearest ``q_now`` (the cheapest to reach) first."""
    near = np.clip(
        q_now + rng.normal(0.0, NEAR_SPREAD, (NEAR_SEEDS, robot.nq)), robot.lower, robot.upper
    )
    starts = [q_now, *near, *rng.uniform(robot.lower, robot.upper, (RANDOM_SEEDS, robot.nq))]
    found = []
    for sensor in mounted:
        for target in targets:
            for distance in DISTANCES:
                for start in starts:
                    q = look_at(robot, sensor, target, distance, start)
                    if q is not None:
                        found.append((sensor, q, target))
    if not found:
        return []
    free = world.valid_mask(np.array([q for _, q, _ in found]))
    kept = [f for f, ok in zip(found, free, strict=True) if ok]
    kept.sort(key=lambda f: float(np.linalg.norm(f[1] - q_now)))
    return kept[:AIMED_KEPT]


def view_candidates(
    robot: Robot,
    cell: Cell,
    world: CollisionWorld,
    observation: Observation,
    obstacles: np.ndarray,
    region: np.ndarray,
    q_now: np.ndarray,
    rng: np.random.Generator,
) -> list[View]:
    """Views of ``region`` from configurations free in ``world``, most expected gain first
    (views expected to see nothing left out). Without a camera on the robot: none."""
    mounted = [s for s in cell.sensors if s.mount is not None]
    if not mounted or not region.any():
        return []
    found = _aimed(robot, world, mounted, aim_points(region, observation), q_now, rng)
    centre = aim_points(region, observation, 1)[0]
    for sigma in LOCAL_MOVES:
        moves = q_now + rng.normal(0.0, sigma, (LOCAL_SAMPLES, robot.nq))
        found += [(mounted[0], q, centre) for q in np.clip(moves, robot.lower, robot.upper)]
    for joint in range(robot.nq):
        for delta in JOINT_MOVES:
            q = q_now.copy()
            q[joint] = np.clip(q[joint] + delta, robot.lower[joint], robot.upper[joint])
            found.append((mounted[0], q, centre))
    free = world.valid_mask(np.array([q for _, q, _ in found]))
    state = observation.state
    known = known_surfaces(cell, obstacles, observation)
    views = []
    for (sensor, q, target), ok in zip(found, free, strict=True):
        if not ok:
            continue
        body = concatenate(robot_meshes(world, q))
        occluders = [known, RayMeshIntersector(body)]
        best = np.max(
            [
                chance_seen(observation, state, occluders, s, sensor_pose(s, robot, q), region)
                for s in cell.sensors
            ],
            axis=0,
        )
        gain = float(best.sum() * observation.size**3)
        if gain > 0:
            views.append(View(sensor, q, sensor_pose(sensor, robot, q), gain, target))
    # Equal gains: the view nearer the robot's configuration first (less to move).
    return sorted(views, key=lambda v: (-v.gain, float(np.linalg.norm(v.q - q_now))))
