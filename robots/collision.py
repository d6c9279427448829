"""The collision world: the robot's links and tool against the part and the cell, in python-fcl.

Checking is two-phase. A vectorized broad phase over whole batches of configurations
(numpy: batched forward kinematics, then the world-aligned boxes around every body) keeps
only the (configuration, pair) combinations whose boxes overlap; python-fcl's exact narrow
phase decides those. (fcl's own DynamicAABBTree managers do the same job one configuration
at a time; tests/bench/bench_collision.py measures them side by side as the baseline.)

Pairs checked: every moving robot body against every environment body, and robot bodies
against each other except bodies on one link, links adjacent in the kinematic tree and
link pairs the SRDF disables. Bodies fixed to the robot's base never move, so their contacts
with the environment (the base standing on its table) are computed once, reported in
``static_contacts`` and not checked per configuration.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import coal
import fcl
import numpy as np
import pinocchio as pin
import trimesh

from robots.cell import Cell, Obstacle
from robots.geometry import Box, Cylinder, Shape, Sphere
from robots.kinematics import BatchFK
from robots.robot import Robot

# Box tests get this much slack so that the narrow phase, not round-off, decides contacts.
BROAD_PHASE_PAD = 1e-6


@dataclass
class Body:
    """One collision shape: on a robot joint (``joint`` ≥ 0) or fixed in the world (−1)."""

    name: str
    link: str
    joint: int
    placement: np.ndarray  # 4×4: in the joint's frame (robot) or the world (environment)
    mesh: trimesh.Trimesh  # the same geometry as a mesh, for bounds, oracles and pictures
    geometry: fcl.CollisionGeometry
    center: np.ndarray = field(init=False)  # local box around the shape
    half: np.ndarray = field(init=False)
    obj: fcl.CollisionObject = field(init=False)

    def __post_init__(self) -> None:
        lo, hi = self.mesh.bounds
        self.center, self.half = (lo + hi) / 2, (hi - lo) / 2
        self.obj = fcl.CollisionObject(self.geometry, _tf(self.placement))


@dataclass(frozen=True)
class Contact:
    """A colliding or closest pair, named as ``link/body`` for robot parts."""

    a: str
    b: str
    distance: float = 0.0

    def __str__(self) -> str:
        return f"{self.a} <-> {self.b}"


class CollisionWorld:
    """A robot with one tool mounted, in a fixed environment."""

    def __init__(self, robot: Robot, tool: str, environment: list[Body], cell: Cell):
        self.robot = robot
        self.tool = tool
        self.fk = BatchFK(robot)
        self.robot_bodies = _robot_bodies(robot) + _tool_bodies(robot, cell, tool)
        self.env_bodies = environment
        moving = [i for i, b in enumerate(self.robot_bodies) if b.joint > 0]
        self.env_pairs = np.array(
            [(i, e) for i in moving for e in range(len(environment))], dtype=int
        ).reshape(-1, 2)
        self.self_pairs = _self_pairs(robot, self.robot_bodies)
        self.static_contacts = self._static_contacts()
        self._env_center = np.array([_world_box(b)[0] for b in environment]).reshape(-1, 3)
        self._env_half = np.array([_world_box(b)[1] for b in environment]).reshape(-1, 3)
        self._request = fcl.CollisionRequest()

    @classmethod
    def for_cell(
        cls, robot: Robot, cell: Cell, tool: str, include_hidden: bool = False
    ) -> CollisionWorld:
        """The planner's world (CAD: part and known obstacles) or, with hidden, the truth."""
        return cls(robot, tool, environment_bodies(cell, include_hidden), cell)

    # -------------------------------------------------------------------- queries

    def is_valid(self, q: np.ndarray) -> bool:
        return bool(self.valid_mask(np.asarray(q, dtype=float)[None])[0])

    def valid_mask(self, qs: np.ndarray) -> np.ndarray:
        """True where a configuration is collision-free (joint limits are the caller's)."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        rot, pos = self._body_poses(qs)
        valid = np.ones(len(qs), dtype=bool)
        for b, i, j in self._candidates(rot, pos):
            if valid[b] and self._collide(rot[b], pos[b], i, j):
                valid[b] = False
        return valid

    def collisions(self, q: np.ndarray) -> list[Contact]:
        """Every colliding pair at ``q``, by name."""
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        return [
            Contact(self._name(i), self._name(j))
            for _, i, j in self._candidates(rot, pos)
            if self._collide(rot[0], pos[0], i, j)
        ]

    def clearance(self, q: np.ndarray) -> Contact:
        """The closest pair and its distance; 0 with the pair when something collides."""
        hits = self.collisions(q)
        if hits:
            return hits[0]
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        pairs = self._all_pairs()
        lower = self._box_gaps(rot[0], pos[0], pairs)
        best = Contact("", "", float("inf"))
        for k in np.argsort(lower):
            if lower[k] >= best.distance:
                break
            i, j = pairs[k]
            d = self._distance(rot[0], pos[0], i, j)
            if d < best.distance:
                best = Contact(self._name(i), self._name(j), d)
        return best

    def body_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (G, 3, 3) and translations (G, 3) of the robot's bodies at ``q``."""
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        return rot[0], pos[0]

    # ------------------------------------------------------------------- internals

    def _name(self, index: int) -> str:
        """Robot bodies are 0..G-1, environment bodies G.. in pair indices."""
        g = len(self.robot_bodies)
        if index < g:
            b = self.robot_bodies[index]
            return f"{b.link}/{b.name}"
        return self.env_bodies[index - g].name

    def _body_poses(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        jr, jp = self.fk(qs)
        joints = np.array([b.joint if b.joint > 0 else 0 for b in self.robot_bodies])
        pr = np.array([b.placement[:3, :3] for b in self.robot_bodies])
        pp = np.array([b.placement[:3, 3] for b in self.robot_bodies])
        r = jr[:, joints]
        return r @ pr, jp[:, joints] + np.einsum("bgij,gj->bgi", r, pp)

    def _robot_boxes(self, rot: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        centers = np.array([b.center for b in self.robot_bodies])
        halves = np.array([b.half for b in self.robot_bodies])
        c = pos + np.einsum("bgij,gj->bgi", rot, centers)
        h = np.einsum("bgij,gj->bgi", np.abs(rot), halves)
        return c, h

    def _candidates(self, rot: np.ndarray, pos: np.ndarray) -> list[tuple[int, int, int]]:
        """(config, a, b) whose boxes overlap, a and b in pair indices, sorted by config."""
        c, h = self._robot_boxes(rot, pos)
        g = len(self.robot_bodies)
        out: list[np.ndarray] = []
        if len(self.env_pairs):
            i, e = self.env_pairs[:, 0], self.env_pairs[:, 1]
            gap = np.abs(c[:, i] - self._env_center[e]) - h[:, i] - self._env_half[e]
            b, k = np.nonzero(np.all(gap <= BROAD_PHASE_PAD, axis=2))
            out.append(np.column_stack([b, i[k], e[k] + g]))
        if len(self.self_pairs):
            i, j = self.self_pairs[:, 0], self.self_pairs[:, 1]
            gap = np.abs(c[:, i] - c[:, j]) - h[:, i] - h[:, j]
            b, k = np.nonzero(np.all(gap <= BROAD_PHASE_PAD, axis=2))
            out.append(np.column_stack([b, i[k], j[k]]))
        if not out:
            return []
        cand = np.concatenate(out)
        return [tuple(x) for x in cand[np.argsort(cand[:, 0], kind="stable")].tolist()]

    def _place(self, rot: np.ndarray, pos: np.ndarray, index: int) -> fcl.CollisionObject:
        g = len(self.robot_bodies)
        if index >= g:
            return self.env_bodies[index - g].obj
        obj = self.robot_bodies[index].obj
        obj.setRotation(rot[index])
        obj.setTranslation(pos[index])
        return obj

    def _collide(self, rot: np.ndarray, pos: np.ndarray, i: int, j: int) -> bool:
        result = fcl.CollisionResult()
        return (
            fcl.collide(self._place(rot, pos, i), self._place(rot, pos, j), self._request, result)
            > 0
        )

    def _distance(self, rot: np.ndarray, pos: np.ndarray, i: int, j: int) -> float:
        result = fcl.DistanceResult()
        return float(
            fcl.distance(
                self._place(rot, pos, i), self._place(rot, pos, j), fcl.DistanceRequest(), result
            )
        )

    def _all_pairs(self) -> np.ndarray:
        g = len(self.robot_bodies)
        env = self.env_pairs + np.array([0, g])
        return np.concatenate([env, self.self_pairs]).astype(int)

    def _box_gaps(self, rot: np.ndarray, pos: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """A lower bound on each pair's distance: the gap between their world boxes."""
        c, h = self._robot_boxes(rot[None], pos[None])
        centers = np.concatenate([c[0], self._env_center])
        halves = np.concatenate([h[0], self._env_half])
        gap = (
            np.abs(centers[pairs[:, 0]] - centers[pairs[:, 1]])
            - halves[pairs[:, 0]]
            - halves[pairs[:, 1]]
        )
        return np.linalg.norm(np.maximum(gap, 0.0), axis=1)

    def _static_contacts(self) -> list[Contact]:
        out = []
        for body in (b for b in self.robot_bodies if b.joint <= 0):
            body.obj.setTransform(_tf(body.placement))
            for env in self.env_bodies:
                if fcl.collide(body.obj, env.obj, fcl.CollisionRequest(), fcl.CollisionResult()):
                    out.append(Contact(f"{body.link}/{body.name}", env.name))
        return out


# ------------------------------------------------------------------------- building


def environment_bodies(cell: Cell, include_hidden: bool = False) -> list[Body]:
    """The part and the known obstacles; the hidden ones too for the ground-truth world."""
    part = cell.part
    bodies = [_env_body(f"part:{part.id}", part.geometry, part.pose.matrix())]
    obstacles: list[Obstacle] = [*cell.obstacles, *(cell.hidden if include_hidden else [])]
    bodies += [_env_body(o.name, o.geometry, o.pose.matrix()) for o in obstacles]
    return bodies


def _env_body(name: str, shape: Shape, pose: np.ndarray) -> Body:
    mesh = shape.mesh()
    return Body(name, name, -1, pose, mesh, _fcl_shape(shape, mesh))


def _fcl_shape(shape: Shape, mesh: trimesh.Trimesh) -> fcl.CollisionGeometry:
    if isinstance(shape, Box):
        return fcl.Box(*shape.size)
    if isinstance(shape, Cylinder):
        return fcl.Cylinder(shape.radius, shape.length)
    if isinstance(shape, Sphere):
        return fcl.Sphere(shape.radius)
    return _bvh(mesh)


def _bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    model.endModel()
    return model


def _robot_bodies(robot: Robot) -> list[Body]:
    """The URDF collision geometry, as pinocchio loaded it, rebuilt for python-fcl."""
    bodies = []
    for g in robot.collision_model.geometryObjects:
        mesh, geometry = _from_coal(g)
        link = robot.model.frames[g.parentFrame].name
        bodies.append(
            Body(g.name, link, int(g.parentJoint), g.placement.homogeneous, mesh, geometry)
        )
    return bodies


def _from_coal(g: pin.GeometryObject) -> tuple[trimesh.Trimesh, fcl.CollisionGeometry]:
    geom = g.geometry
    if isinstance(geom, coal.Box):
        size = 2 * np.asarray(geom.halfSide)
        return trimesh.creation.box(extents=size), fcl.Box(*size)
    if isinstance(geom, coal.Sphere):
        return trimesh.creation.icosphere(3, geom.radius), fcl.Sphere(geom.radius)
    if isinstance(geom, coal.Cylinder):
        mesh = trimesh.creation.cylinder(geom.radius, 2 * geom.halfLength, sections=32)
        return mesh, fcl.Cylinder(geom.radius, 2 * geom.halfLength)
    if isinstance(geom, coal.Capsule):
        mesh = trimesh.creation.capsule(2 * geom.halfLength, geom.radius)
        return mesh, fcl.Capsule(geom.radius, 2 * geom.halfLength)
    if g.meshPath:
        mesh = trimesh.load(g.meshPath, force="mesh")
        mesh.apply_scale(np.asarray(g.meshScale))
        return mesh, _bvh(mesh)
    raise ValueError(f"collision geometry {g.name!r}: {type(geom).__name__} is not supported")


def _tool_bodies(robot: Robot, cell: Cell, tool: str) -> list[Body]:
    flange = robot.model.frames[robot.model.getFrameId(robot.flange)]
    bodies = []
    for k, shape in enumerate(cell.tool(tool).shapes):
        placement = flange.placement.homogeneous @ shape.pose.matrix()
        mesh = shape.geometry.mesh()
        name = f"{tool}[{k}]"
        bodies.append(
            Body(
                name,
                f"tool:{tool}",
                int(flange.parentJoint),
                placement,
                mesh,
                _fcl_shape(shape.geometry, mesh),
            )
        )
    return bodies


def _self_pairs(robot: Robot, bodies: list[Body]) -> np.ndarray:
    model = robot.model
    adjacent = {frozenset((j, int(model.parents[j]))) for j in range(1, model.njoints)}
    pairs = []
    for (i, a), (k, b) in itertools.combinations(enumerate(bodies), 2):
        ja, jb = max(a.joint, 0), max(b.joint, 0)
        if ja == jb or frozenset((ja, jb)) in adjacent:
            continue
        if frozenset((a.link, b.link)) in robot.disabled_link_pairs:
            continue
        pairs.append((i, k))
    return np.array(pairs, dtype=int).reshape(-1, 2)


def _world_box(body: Body) -> tuple[np.ndarray, np.ndarray]:
    r, t = body.placement[:3, :3], body.placement[:3, 3]
    return r @ body.center + t, np.abs(r) @ body.half


def _tf(m: np.ndarray) -> fcl.Transform:
    return fcl.Transform(m[:3, :3], m[:3, 3])
