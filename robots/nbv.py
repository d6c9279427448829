"""Next-best views: where a camera on the robot should look to reveal what blocks a motion.

A motion the conservative model refuses only for unseen space has blocked regions: per way
the optimistic model (unseen space free) allows, the unseen voxels the robot's bodies would
pass through; a task has one per IK solution whose approach the optimistic model allows.
Much of it is often the robot's own shadow: space the fixed cameras cannot see past the
arm. Candidate view configurations are of two kinds: a mounted camera's optical axis aimed
at parts of the regions from a few distances (damped least squares on the point
``distance`` ahead of the camera, from the current configuration, seeds about it and random
seeds), moves from the current configuration (random at several spreads, and one joint
at a time: a wrist turning in place, the arm swung aside so that the fixed cameras see
where it stood and behind it), and the nodes of a tree explored from the current
configuration in short straight steps through known-free space (`explore`: where the arm
stands in its own shadow the moves open to it are a narrow pocket random draws seldom hit;
given the blocked motion's goal, part of its draws grow toward it, and the nodes nearest
the goal, the known-free frontier toward it, are candidates too, the camera aimed from the
nearest). Only configurations free in the conservative model (known-free space) are
candidates. Far configurations (`draw_far`) are drawn over the whole joint range (and the
camera aimed from random starts, some with the base held where it stands), each joint on
the turn nearest the robot's: what blocks a goal beside the base or behind the arm
is often seen only from far in joint space. Those free in the conservative model are
candidates a search may reach; scouts need only be free in the optimistic model, and the
views before open the way there.

Each is scored by what every camera would see with the robot standing there (every stop
captures with every camera, the fixed ones too): one ray per voxel of the regions, from the
camera to the voxel's centre, inside its field of view and range, marched through the voxel
model at fusion's samples (`robots.observation.sample_steps`; a ray reaching the robot is
free up to its surface there too); known solid voxels (CAD, sensed obstacles) and the
robot's own voxels at that configuration (those its surface or volume is in, out to
OCCLUDER_REACH beyond the grid: not those beside it, or no view would look into the arm's
shadow) stop it, and each unseen voxel it crosses first lets it through with
``SEE_THROUGH`` (independently). The
space the robot filled when the cameras looked is free and clear once it has moved: that
is how moving aside opens the arm's shadow. A region's worth is the expected share of its
voxels seen; a candidate's score, per blocked motion or task, the best of its regions (one
way or one IK solution opened is enough), averaged over them.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import trimesh

from robots.cell import Cell, DepthSensor
from robots.collision import CollisionWorld
from robots.motion import densify, path_is_free
from robots.observation import Observation, sample_steps
from robots.robot import Robot
from robots.sensors import camera_rays, sensor_pose
from robots.statecheck import inside_mesh

SEE_THROUGH = 0.8  # chance that an unseen voxel a ray crosses is empty
DISTANCES = (0.25, 0.4, 0.6)  # m from the camera to the point it is aimed at
TARGETS = 3  # points of the blocked regions aimed at
AIM_STARTS = 5  # starts of the aiming: the current configuration, then random ones about it
HELD = (0, 1)  # joints (a serial arm's base and shoulder) held in one aim from where it stands
AIM_SPREAD = 0.6  # rad: standard deviation of the aiming's starts about the current one
LOCAL_MOVES = (0.05, 0.15, 0.3, 0.6)  # rad: standard deviations of the moves sampled
LOCAL_SAMPLES = 25  # moves per standard deviation
JOINT_MOVES = (-1.0, -0.5, -0.2, 0.2, 0.5, 1.0)  # rad: one joint alone
SCORED = 80  # known-free candidates scored, the nearest first
EXPLORE_DRAWS = 150  # draws growing the tree of known-free moves from the robot's configuration
EXPLORE_STEP = 0.15  # rad: the tree's longest edge (largest joint move, checked every resolution)
TOWARD = 0.2  # share of the tree's draws aimed at the blocked motion's goal (of 0.3 random)
TOWARD_SCORED = 12  # tree nodes nearest the goal scored beside the SCORED nearest the robot
BASE = (0,)  # a serial arm's base joint
BASE_AIMS = 12  # random starts a far known-free view is aimed from with the base held
SCOUT_SAMPLES = 200  # configurations over the whole joint range a scout view is drawn from
SCOUT_AIMS = 4  # random starts over the joint range the camera is aimed from, for a scout
SCOUT_SCORED = 40  # of those free, the aimed first, scored
FAR_SAMPLES = 4000  # random configurations a far known-free view is drawn from (few are free)
FAR_SCORED = 40  # of those free, the aimed first, then the nearest, scored
RAY_VOXELS = 400  # region voxels a camera's rays are cast to (a random subset beyond)
SURFACE_SPACING = 0.01  # m between the sample points of a robot body's surface
OCCLUDER_REACH = 0.6  # m beyond the voxel grid a robot link still hides voxels from a camera
INTERIOR_SPACING = 0.015  # m between the sample points inside a robot body (a grid)


@dataclass(frozen=True)
class View:
    """A configuration from which the cameras are expected to see ``gain`` m³ of the blocked
    regions; ``score`` the expected share of the best region per blocked motion."""

    sensor: DepthSensor
    q: np.ndarray
    pose: np.ndarray  # the mounted camera's optical frame in the world
    gain: float
    score: float
    path: np.ndarray | None = None  # a way there through free space found by `explore`


class BodySamples:
    """Points on each robot body's surface and inside it (body frame), to find the voxels it
    passes: a voxel wholly inside a link is the link's too (it refuses the robot there, and
    no camera sees it past the link)."""

    def __init__(self, world: CollisionWorld):
        self.world = world
        points, bounds = [], [0]
        for b in world.robot_bodies:
            count = max(32, int(b.mesh.area / SURFACE_SPACING**2))
            surface = trimesh.sample.sample_surface(b.mesh, count, seed=0)[0]
            lo, hi = b.mesh.bounds
            axes = [
                np.arange(a, z, INTERIOR_SPACING) + INTERIOR_SPACING / 2
                for a, z in zip(lo, hi, strict=True)
            ]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            inside = grid[inside_mesh(b.mesh, grid)] if len(grid) else grid
            points.append(np.vstack([b.mesh.vertices, surface, inside]))
            bounds.append(bounds[-1] + len(points[-1]))
        self.points = np.vstack(points)
        self._slices = [slice(a, b) for a, b in itertools.pairwise(bounds)]

    def voxels(self, configs: np.ndarray, observation: Observation, slack: int = 1) -> np.ndarray:
        """The voxels the robot's bodies touch at any of ``configs``, grown by ``slack``
        voxels along the axes (an L1 ball, as scipy's binary dilation grows them; a body near
        a voxel's face may be refused for it). Marked in a grid padded by ``slack`` about the
        few hundred voxels a body touches: no sort, no dilation over the whole grid."""
        shape = np.array(observation.shape)
        grid = self._marked(configs, observation, slack, 0)
        padded = shape + 2 * slack
        if slack:
            s0, s1 = int(padded[1] * padded[2]), int(padded[2])
            touched = np.flatnonzero(grid)
            for di, dj, dk in _offsets(slack).tolist():
                grid[touched + (di * s0 + dj * s1 + dk)] = True
        cube = grid.reshape(tuple(padded))
        return cube[tuple(slice(slack, slack + n) for n in shape)]

    def beyond(self, q: np.ndarray, observation: Observation, pad: int) -> np.ndarray:
        """Flat indices into the grid grown by ``pad`` voxels on every side: the voxels the
        robot's bodies touch at ``q``, out to ``pad`` beyond the grid too (a link above the
        grid still hides what lies under it from a camera above); repeats left in."""
        return self._touched(q, observation, pad, pad)

    def _marked(
        self, configs: np.ndarray, observation: Observation, pad: int, beyond: int
    ) -> np.ndarray:
        """Flat over the grid padded by ``pad``: the voxels the bodies' points fall in at any
        of ``configs``, out to ``beyond`` voxels outside the grid."""
        grid = np.zeros(int(np.prod(np.array(observation.shape) + 2 * pad)), dtype=bool)
        grid[self._touched(configs, observation, pad, beyond)] = True
        return grid

    def _touched(
        self, configs: np.ndarray, observation: Observation, pad: int, beyond: int
    ) -> np.ndarray:
        """`_marked`'s voxels as flat indices into the padded grid."""
        shape = np.array(observation.shape)
        padded = shape + 2 * pad
        s0, s1 = int(padded[1] * padded[2]), int(padded[2])
        flats = []
        for q in np.atleast_2d(configs):
            rot, pos = self.world.body_poses(q)
            points = np.vstack(
                [self.points[s] @ rot[k].T + pos[k] for k, s in enumerate(self._slices)]
            )
            ijk = np.floor((points - observation.origin) / observation.size).astype(np.int64)
            inside = np.all((ijk >= -beyond) & (ijk < shape + beyond), axis=1)
            ijk = ijk[inside] + pad
            flats.append(ijk[:, 0] * s0 + ijk[:, 1] * s1 + ijk[:, 2])
        return np.concatenate(flats)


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
        centre_only: np.ndarray,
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
        # Fusion frees a voxel beside a return only where a ray passes its very centre
        # (`robots.observation.centre_only`): no view is counted on to reveal one.
        self.revealable = ~centre_only[tuple(cells.T)]
        self.pad = int(np.ceil(OCCLUDER_REACH / observation.size))
        self.padded = tuple(int(n) + 2 * self.pad for n in observation.shape)
        self._body = np.zeros(int(np.prod(self.padded)) + 1, dtype=bool)
        self.padded_flat: np.ndarray = np.asarray(
            np.ravel_multi_index(tuple((cells + self.pad).T), self.padded)
        )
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
        passes the model's voxels before its target and the voxels it crosses, flat over the
        grid padded by ``pad`` (-1: none; the robot may hide the target from outside the
        grid); the rest are never marched."""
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
        steps = sample_steps(near, max(near, float(distance.max(initial=near))), obs.size)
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
        grown = ijk.reshape(*before.shape, 3) + self.pad
        near = np.all((grown >= 0) & (grown < self.padded), axis=-1) & before
        occluders = np.full(before.shape, -1, dtype=np.int64)
        occluders[near] = np.ravel_multi_index(tuple(grown[near].T), self.padded)
        occluders[occluders == self.padded_flat[rows, None]] = -1
        # Two samples a voxel: half the log each.
        return rows, np.exp(passed.sum(axis=1) / 2), occluders

    def chance(self, q: np.ndarray) -> np.ndarray:
        """Per ray (region voxel), the chance that some camera sees it with the robot at ``q``."""
        # The voxels the robot's surface passes: a ray crossing a link passes one (ray samples
        # are half a voxel apart). Not those beside them: a voxel the robot stands beside
        # at ``q`` is seen past it, and that is how the robot's own shadow is looked into.
        # One the robot's body is in is not seen at all.
        touched = self.samples.beyond(q, self.observation, self.pad)
        body = self._body  # the padded grid and a last False for the index -1 (no voxel)
        body[touched] = True
        best = np.zeros(len(self.centres))
        mounted = [self._rays(s, sensor_pose(s, self.robot, q)) for s in self.mounted]
        for rows, chance, occluders in [*mounted, *self.fixed]:
            best[rows] = np.maximum(best[rows], chance * ~body[occluders].any(axis=1))
        best[body[self.padded_flat] | ~self.revealable] = 0.0
        body[touched] = False  # cleared for the next configuration (no new grid per call)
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
        for s in sample_steps(near, far, observation.size):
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
    held: tuple[int, ...] = (),
) -> np.ndarray | None:
    """A configuration whose mounted camera has ``target`` on its optical axis, ``distance``
    ahead (damped least squares from ``start``, the joints ``held`` kept as they start), or
    None."""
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
        point[:, list(held)] = 0.0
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
    count: int = AIM_STARTS,
    distances: tuple[float, ...] = DISTANCES,
) -> list[np.ndarray]:
    """Configurations aiming a mounted camera at one of ``targets`` from each of
    ``distances``, from ``q_now`` (also with the base and shoulder held: the pocket a robot
    stands in in its own shadow is often flat in them) and ``count`` - 1 random starts
    about it."""
    about = q_now + rng.normal(0.0, AIM_SPREAD, (count - 1, robot.nq))
    about = np.clip(about, robot.lower, robot.upper)
    starts = [(q_now, ()), (q_now, HELD), *((q, ()) for q in about)]
    found = []
    for sensor in mounted:
        for target in targets:
            for distance in distances:
                for start, held in starts:
                    q = look_at(robot, sensor, target, distance, start, held=held)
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


def explore(
    world: CollisionWorld,
    q_now: np.ndarray,
    rng: np.random.Generator,
    resolution: float,
    draws: int = EXPLORE_DRAWS,
    toward: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Configurations reached from ``q_now`` through ``world``'s free space in straight
    steps of at most EXPLORE_STEP (a rapidly-exploring tree: each draw, a random
    configuration or one about a node, extends the node nearest it), and each one's parent
    (-1 at ``q_now``). Where the robot stands in its own shadow its known-free moves are a
    narrow pocket a random draw seldom hits: the tree walks out along it."""
    robot = world.robot
    nodes, parents = [np.asarray(q_now, dtype=float)], [-1]
    goals = np.zeros((0, robot.nq)) if toward is None else np.atleast_2d(toward)
    for _ in range(draws):
        draw = rng.random()
        if len(goals) and draw < TOWARD:
            target = goals[rng.integers(len(goals))]
        elif draw < 0.3:  # the goal's share is taken from the random configurations
            target = rng.uniform(robot.lower, robot.upper)
        else:
            target = nodes[rng.integers(len(nodes))] + rng.normal(0.0, 2 * EXPLORE_STEP, robot.nq)
        near = int(np.argmin(np.linalg.norm(np.array(nodes) - target, axis=1)))
        step = target - nodes[near]
        step *= min(1.0, EXPLORE_STEP / max(float(np.max(np.abs(step))), 1e-12))
        new = np.clip(nodes[near] + step, robot.lower, robot.upper)
        edge = densify(np.array([nodes[near], new]), resolution)[1:]
        if world.is_valid(new) and np.all(world.valid_mask(edge[:-1])):
            nodes.append(new)
            parents.append(near)
    return np.array(nodes), np.array(parents)


def tree_path(nodes: np.ndarray, parents: np.ndarray, k: int) -> np.ndarray:
    """The tree's way from its root to node ``k``."""
    chain = [k]
    while parents[chain[-1]] >= 0:
        chain.append(int(parents[chain[-1]]))
    return nodes[chain[::-1]]


@dataclass(frozen=True)
class Drawn:
    """Configurations free in the world a view may be taken from, the nearest the robot's
    first, and per configuration the explored way there (None: not found by `explore`)."""

    configs: np.ndarray
    paths: list[np.ndarray | None]


def draw_views(
    robot: Robot,
    cell: Cell,
    world: CollisionWorld,
    observation: Observation,
    region: np.ndarray,
    q_now: np.ndarray,
    rng: np.random.Generator,
    resolution: float,
    toward: np.ndarray | None = None,
) -> Drawn:
    """Up to SCORED configurations free in ``world``, nearest ``q_now`` first (the cheapest
    to reach): a mounted camera aimed at ``region`` (`_aimed`), moves (`_moves`) and the
    nodes of a tree explored from ``q_now`` (`explore`, with the way there); and, given the
    blocked motion's goals ``toward``, the TOWARD_SCORED tree nodes nearest them and the
    camera aimed from the nearest (the known-free frontier toward the goal looks at what
    blocks the way on from there). Drawn once, they are ranked for every set of regions a
    view is then chosen for (`rank_views`). Without a camera on the robot: none."""
    mounted = [s for s in cell.sensors if s.mount is not None]
    if not mounted or not region.any():
        return Drawn(np.zeros((0, robot.nq)), [])
    targets = aim_points(region, observation)
    configs = np.array([*_aimed(robot, mounted, targets, q_now, rng), *_moves(robot, q_now, rng)])
    configs = configs[world.valid_mask(configs)]
    nodes, parents = explore(world, q_now, rng, resolution, toward=toward)
    paths = [None] * len(configs) + [tree_path(nodes, parents, k) for k in range(1, len(nodes))]
    configs = np.vstack([configs, nodes[1:]])
    order = list(np.argsort(np.linalg.norm(configs - q_now, axis=1), kind="stable")[:SCORED])
    if toward is not None and len(nodes) > 1:
        goals = np.atleast_2d(toward)
        gap = np.min(np.linalg.norm(nodes[1:, None] - goals[None], axis=2), axis=1)
        frontier = np.argsort(gap, kind="stable")
        tree = len(configs) - len(nodes) + 1  # index of the tree's first node in configs
        order += [tree + k for k in frontier[:TOWARD_SCORED] if tree + k not in order]
        edge = frontier[0] + 1  # the nearest node: aimed from, reached along the tree
        for q in _aimed(robot, mounted, targets, nodes[edge], rng, 1, DISTANCES[1:2]):
            if path_is_free(world, np.array([nodes[edge], q]), resolution):
                configs = np.vstack([configs, q])
                paths.append(np.vstack([tree_path(nodes, parents, edge), q]))
                order.append(len(configs) - 1)
    return Drawn(configs[order], [paths[k] for k in order])


def draw_far(
    robot: Robot,
    cell: Cell,
    world: CollisionWorld,
    observation: Observation,
    region: np.ndarray,
    q_now: np.ndarray,
    rng: np.random.Generator,
    samples: int = SCOUT_SAMPLES,
    scored: int = SCOUT_SCORED,
    based: int = 0,
) -> Drawn:
    """Up to ``scored`` configurations over the whole joint range free in ``world``, a
    mounted camera aimed at ``region`` from random starts (at the middle distance), and from
    ``based`` random starts with the base held where it stands (at the nearest distance: a
    robot whose base turn its own shadow holds reaches these by folding the arm) first,
    then ``samples`` random ones, the nearest ``q_now`` first; each joint on the turn
    (2π apart, within its limits) nearest ``q_now``: the same pose, a shorter way there.
    What blocks a goal beside the base or behind the arm is often seen only with the arm
    far from where it stands (the elbow flipped, the wrist turned over). In the known-free
    world they are views a search may reach; in the optimistic one, scouts: reached, if at
    all, through space other views open first. No ways there."""
    mounted = [s for s in cell.sensors if s.mount is not None]
    if not mounted or not region.any():
        return Drawn(np.zeros((0, robot.nq)), [])
    targets = aim_points(region, observation)
    aimed = [
        q
        for start in rng.uniform(robot.lower, robot.upper, (SCOUT_AIMS, robot.nq))
        for q in _aimed(robot, mounted, targets, start, rng, 1, DISTANCES[1:2])
    ]
    starts = rng.uniform(robot.lower, robot.upper, (based, robot.nq))
    starts[:, BASE] = q_now[BASE]
    held = [
        look_at(robot, sensor, target, DISTANCES[0], start, held=BASE)
        for start in starts
        for sensor in mounted
        for target in targets
    ]
    aimed += [q for q in held if q is not None]
    spread = rng.uniform(robot.lower, robot.upper, (samples, robot.nq))
    configs = nearest_turn(robot, np.array([*aimed, *spread]), q_now)
    free = world.valid_mask(configs)
    first = np.arange(len(configs)) < len(aimed)
    gap = np.linalg.norm(configs - q_now, axis=1)
    order = np.lexsort((gap, ~first))  # aimed first, then the nearest
    configs = configs[order[free[order]]][:scored]
    return Drawn(configs, [None] * len(configs))


def nearest_turn(robot: Robot, configs: np.ndarray, q_now: np.ndarray) -> np.ndarray:
    """Each joint of ``configs`` moved by whole turns toward ``q_now`` where its limits
    allow (a revolute joint a turn away stands the same)."""
    turn = 2 * np.pi
    moved = configs - turn * np.round((configs - q_now) / turn)
    inside = (moved >= robot.lower) & (moved <= robot.upper)
    return np.where(inside, moved, configs)


def rank_views(
    robot: Robot, cell: Cell, visibility: Visibility, drawn: Drawn, q_now: np.ndarray
) -> list[View]:
    """Views from the ``drawn`` configurations of the regions ``visibility`` was made for,
    best score first (views expected to see nothing left out)."""
    mounted = [s for s in cell.sensors if s.mount is not None]
    size3 = visibility.observation.size**3
    views = []
    for q, path in zip(drawn.configs, drawn.paths, strict=True):
        seen = visibility.chance(q)
        gain = float(seen.sum() * visibility.weight * size3)
        if gain > 0:
            pose = sensor_pose(mounted[0], robot, q)
            views.append(View(mounted[0], q, pose, gain, visibility.score(seen), path))
    # Equal scores: the view nearer the robot's configuration first (less to move).
    return sorted(views, key=lambda v: (-round(v.score, 3), float(np.linalg.norm(v.q - q_now))))
