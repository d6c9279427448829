"""Next-best views: where a camera on the robot should look to reveal what blocks a motion.

A motion the conservative model refuses only for unseen space has blocked regions: per way
the optimistic model (unseen space free) allows, the unseen voxels the robot's bodies would
pass through; a task has one per IK solution whose approach the optimistic model allows.
Much of it is often the robot's own shadow: space the fixed cameras cannot see past the
arm. Candidate view configurations are of two kinds: a mounted camera's optical axis aimed
at parts of the regions from a few distances (damped least squares on the point
``distance`` ahead of the camera, from the current configuration, seeds about it and random
seeds), and moves from the current configuration (random at several spreads, and one joint
at a time: a wrist turning in place, the arm swung aside so that the fixed cameras see
where it stood and behind it). Only configurations free in the conservative model
(known-free space) are candidates.

Each is scored by what every camera would see with the robot standing there (every stop
captures with every camera, the fixed ones too): one ray per voxel of the regions, from the
camera to the voxel's centre, inside its field of view and range, marched through the voxel
model; known solid voxels (CAD, sensed obstacles) and the robot's own voxels at that
configuration stop it, and each unseen voxel it crosses first lets it through with
``SEE_THROUGH`` (independently). The space the robot filled when the cameras looked is free
and clear once it has moved: that is how moving aside opens the arm's shadow. A region's
worth is the expected share of its voxels seen; a candidate's score, per blocked motion or
task, the best of its regions (one way or one IK solution opened is enough), averaged over
them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import trimesh

from robots.cell import Cell, DepthSensor
from robots.collision import CollisionWorld
from robots.observation import Observation
from robots.robot import Robot
from robots.sensors import camera_rays, sensor_pose

SEE_THROUGH = 0.8  # chance that an unseen voxel a ray crosses is empty
DISTANCES = (0.25, 0.4, 0.6)  # m from the camera to the point it is aimed at
TARGETS = 3  # points of the blocked regions aimed at
AIM_STARTS = 5  # starts of the aiming: the current configuration, then random ones about it
AIM_SPREAD = 0.6  # rad: standard deviation of the aiming's starts about the current one
LOCAL_MOVES = (0.05, 0.15, 0.3, 0.6)  # rad: standard deviations of the moves sampled
LOCAL_SAMPLES = 25  # moves per standard deviation
JOINT_MOVES = (-1.0, -0.5, -0.2, 0.2, 0.5, 1.0)  # rad: one joint alone
SCORED = 80  # known-free candidates scored, the nearest first
RAY_VOXELS = 400  # region voxels a camera's rays are cast to (a random subset beyond)
SURFACE_SPACING = 0.01  # m between the sample points of a robot body's surface


@dataclass(frozen=True)
class View:
    """A configuration from which the cameras are expected to see ``gain`` m³ of the blocked
    regions; ``score`` the expected share of the best region per blocked motion."""

    sensor: DepthSensor
    q: np.ndarray
    pose: np.ndarray  # the mounted camera's optical frame in the world
    gain: float
    score: float
    target: np.ndarray


class BodySamples:
    """Points on each robot body's surface (body frame), to find the voxels it passes."""

    def __init__(self, world: CollisionWorld):
        self.world = world
        points, body = [], []
        for k, b in enumerate(world.robot_bodies):
            count = max(32, int(b.mesh.area / SURFACE_SPACING**2))
            surface = trimesh.sample.sample_surface(b.mesh, count, seed=0)[0]
            points.append(np.vstack([b.mesh.vertices, surface]))
            body.append(np.full(len(points[-1]), k))
        self.points, self.body = np.vstack(points), np.concatenate(body)

    def voxels(self, configs: np.ndarray, observation: Observation, slack: int = 1) -> np.ndarray:
        """The voxels the robot's bodies touch at any of ``configs``, grown by ``slack``
        voxels (a body near a voxel's face may be refused for it)."""
        touched = np.zeros(observation.shape, dtype=bool)
        touched.ravel()[self.flat(configs, observation, slack)] = True
        return touched

    def flat(self, configs: np.ndarray, observation: Observation, slack: int = 1) -> np.ndarray:
        """Flat indices of ``voxels``, ascending: the touched voxels grown by offsets within
        ``slack`` steps along the axes, as scipy's binary dilation grows them, but about the
        few hundred voxels a body touches rather than over the whole grid."""
        shape = np.array(observation.shape)
        flats = []
        for q in np.atleast_2d(configs):
            rot, pos = self.world.body_poses(q)
            points = np.einsum("pij,pj->pi", rot[self.body], self.points) + pos[self.body]
            cells, inside = observation.index(points)
            flats.append(np.ravel_multi_index(tuple(cells[inside].T), observation.shape))
        touched = np.unique(np.concatenate(flats))
        if not slack:
            return touched
        cells = np.stack(np.unravel_index(touched, observation.shape), axis=1)
        grown = (cells[:, None, :] + _offsets(slack)[None]).reshape(-1, 3)
        grown = grown[np.all((grown >= 0) & (grown < shape), axis=1)]
        return np.unique(np.ravel_multi_index(tuple(grown.T), observation.shape))


def _offsets(slack: int) -> np.ndarray:
    """Voxel offsets within ``slack`` steps along the axes (an L1 ball)."""
    r = np.arange(-slack, slack + 1)
    grid = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    return grid[np.abs(grid).sum(axis=1) <= slack]


class Visibility:
    """The chance that some camera sees each voxel of the blocked regions from a robot
    configuration (module docstring): rays to the voxels' centres through the voxel model."""

    def __init__(
        self,
        cell: Cell,
        robot: Robot,
        observation: Observation,
        solid: np.ndarray,
        unseen: np.ndarray,
        regions: list[list[np.ndarray]],
        samples: BodySamples,
        rng: np.random.Generator,
    ):
        self.cell, self.robot, self.observation, self.samples = cell, robot, observation, samples
        union = np.logical_or.reduce([r for group in regions for r in group])
        cells = np.argwhere(union)
        if len(cells) > RAY_VOXELS:
            cells = cells[np.sort(rng.choice(len(cells), RAY_VOXELS, replace=False))]
        self.weight = union.sum() / max(len(cells), 1)  # region voxels each ray stands for
        self.centres = observation.origin + (cells + 0.5) * observation.size
        self.flat: np.ndarray = np.asarray(np.ravel_multi_index(tuple(cells.T), observation.shape))
        # Per group (blocked motion or task), per region: which rays' voxels it holds.
        self.members = [[region[tuple(cells.T)] for region in group] for group in regions]
        log_pass = np.where(unseen, np.log(SEE_THROUGH), 0.0)
        self.log_pass = np.where(solid, -np.inf, log_pass).ravel()
        # A fixed camera's view changes only with the robot's voxels; and it sees none of the
        # voxels its pixel rays never pass (`passed`), however often it captures.
        self.fixed = []
        for s in cell.sensors:
            if s.pose is None:  # on the robot: its rays move with it (`chance`)
                continue
            rows, chance, flat = self._rays(s, s.pose.matrix())
            chance = chance * passed(s, observation)[tuple(cells[rows].T)]
            keep = chance > 0
            self.fixed.append((rows[keep], chance[keep], flat[keep]))
        self.mounted = [s for s in cell.sensors if s.mount is not None]

    def _rays(
        self, sensor: DepthSensor, pose: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rays inside the field of view and range (indices), for each the chance it
        passes the model's voxels before its target and the flat voxel indices it crosses
        (-1: none); the rest are never marched."""
        obs = self.observation
        offset = self.centres - pose[:3, 3]
        distance = np.linalg.norm(offset, axis=1)
        local = offset @ pose[:3, :3]  # in the camera frame, optical axis z
        half = np.tan(np.radians(np.asarray(sensor.fov_deg)) / 2)
        near, far = sensor.range
        with np.errstate(divide="ignore", invalid="ignore"):
            in_view = (
                (local[:, 2] > 0)
                & (np.abs(local[:, 0] / local[:, 2]) <= half[0])
                & (np.abs(local[:, 1] / local[:, 2]) <= half[1])
                & (distance >= near)
                & (distance <= far)
            )
        rows = np.flatnonzero(in_view)
        offset, distance = offset[rows], distance[rows]
        steps = np.arange(near, max(near, float(distance.max(initial=near))), obs.size / 2)
        direction = offset / np.maximum(distance, 1e-9)[:, None]
        points = pose[:3, 3] + steps[None, :, None] * direction[:, None, :]
        ijk, inside = obs.index(points.reshape(-1, 3))
        before = steps[None, :] < distance[:, None]
        inside = inside.reshape(before.shape) & before
        flat = np.full(before.shape, -1, dtype=np.int64)
        voxels = ijk.reshape(*before.shape, 3)[inside]
        flat[inside] = np.ravel_multi_index(tuple(voxels.T), obs.shape)
        flat[flat == self.flat[rows, None]] = -1  # the target voxel itself does not hide it
        passed = np.where(flat >= 0, self.log_pass[flat], 0.0)
        # Two samples a voxel: half the log each.
        return rows, np.exp(passed.sum(axis=1) / 2), flat

    def chance(self, q: np.ndarray) -> np.ndarray:
        """Per ray (region voxel), the chance that some camera sees it with the robot at ``q``."""
        # The voxels about the robot's surface: a ray crossing a link passes at least one.
        body = np.zeros(self.log_pass.size + 1, dtype=bool)
        body[self.samples.flat(q, self.observation, slack=1)] = True
        best = np.zeros(len(self.centres))
        mounted = [self._rays(s, sensor_pose(s, self.robot, q)) for s in self.mounted]
        for rows, chance, flat in [*mounted, *self.fixed]:
            best[rows] = np.maximum(best[rows], chance * ~body[flat].any(axis=1))
        return best

    def score(self, seen: np.ndarray) -> float:
        """The expected share of the best region per group, averaged over the groups."""
        return float(
            np.mean([max(seen[m].sum() / max(m.sum(), 1) for m in group) for group in self.members])
        )


_PASSED: dict[tuple, np.ndarray] = {}


def passed(sensor: DepthSensor, observation: Observation) -> np.ndarray:
    """The voxels a fixed camera's pixel rays pass, sampled as fusion samples them (every
    half voxel within range; nothing in the way): a voxel between its rays is never seen
    by it, however often it captures (computed once per camera and grid)."""
    key = (sensor.model_dump_json(), tuple(observation.origin), observation.size, observation.shape)
    if key not in _PASSED:
        origin, directions = camera_rays(sensor)
        near, far = sensor.range
        out = np.zeros(observation.shape, dtype=bool)
        for s in np.arange(near, far, observation.size / 2):
            ijk, inside = observation.index(origin + s * directions)
            out[tuple(ijk[inside].T)] = True
        _PASSED[key] = out
    return _PASSED[key]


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
    mounted: list[DepthSensor],
    targets: np.ndarray,
    q_now: np.ndarray,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Configurations aiming a mounted camera at one of ``targets`` from each distance."""
    about = q_now + rng.normal(0.0, AIM_SPREAD, (AIM_STARTS - 1, robot.nq))
    starts = [q_now, *np.clip(about, robot.lower, robot.upper)]
    found = []
    for sensor in mounted:
        for target in targets:
            for distance in DISTANCES:
                for start in starts:
                    q = look_at(robot, sensor, target, distance, start)
                    if q is not None:
                        found.append(q)
    return found


def _moves(robot: Robot, q_now: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Moves from ``q_now``: random at each spread, and each joint alone."""
    found = [
        q
        for sigma in LOCAL_MOVES
        for q in q_now + rng.normal(0.0, sigma, (LOCAL_SAMPLES, robot.nq))
    ]
    for joint in range(robot.nq):
        for delta in JOINT_MOVES:
            q = q_now.copy()
            q[joint] += delta
            found.append(q)
    return [np.clip(q, robot.lower, robot.upper) for q in found]


def view_candidates(
    robot: Robot,
    cell: Cell,
    world: CollisionWorld,
    visibility: Visibility,
    regions: list[list[np.ndarray]],
    q_now: np.ndarray,
    rng: np.random.Generator,
) -> list[View]:
    """Views of the blocked ``regions`` (per blocked motion or task, its alternatives) from
    configurations free in ``world``, best score first (views expected to see nothing left
    out). Without a camera on the robot: none."""
    mounted = [s for s in cell.sensors if s.mount is not None]
    union = np.logical_or.reduce([r for group in regions for r in group])
    if not mounted or not union.any():
        return []
    targets = aim_points(union, visibility.observation)
    configs = np.array([*_aimed(robot, mounted, targets, q_now, rng), *_moves(robot, q_now, rng)])
    configs = configs[world.valid_mask(configs)]
    distance = np.linalg.norm(configs - q_now, axis=1)
    size3 = visibility.observation.size**3
    views = []
    for k in np.argsort(distance)[:SCORED]:  # the nearest: the cheapest to reach
        seen = visibility.chance(configs[k])
        gain = float(seen.sum() * visibility.weight * size3)
        if gain > 0:
            q = configs[k]
            pose = sensor_pose(mounted[0], robot, q)
            views.append(View(mounted[0], q, pose, gain, visibility.score(seen), targets[0]))
    # Equal scores: the view nearer the robot's configuration first (less to move).
    return sorted(views, key=lambda v: (-round(v.score, 3), float(np.linalg.norm(v.q - q_now))))
