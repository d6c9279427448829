"""The collision world: the robot's links and tool against the part and the cell, in python-fcl.

Checking is two-phase. A vectorized broad phase over whole batches of configurations
(numpy: batched forward kinematics, world-aligned boxes, then a separating-axis test on the
oriented boxes around every body) keeps only the (configuration, pair) combinations whose
boxes overlap; python-fcl's exact narrow phase decides those. fcl's own DynamicAABBTree
managers do the same job one configuration at a time; tests/bench/bench_collision.py
measures them side by side as the baseline.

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

from robots import certify, statecheck
from robots.cell import Cell, Obstacle
from robots.geometry import Box, Cylinder, Shape, Sphere
from robots.kinematics import BatchFK
from robots.robot import Robot
from robots.voxels import VoxelField

# Box tests get this much slack so that the narrow phase, not round-off, decides contacts.
BROAD_PHASE_PAD = 1e-6
# Below this many box-overlap candidates, fcl is cheaper than the vectorized box test.
OBB_TEST_MIN_CANDIDATES = 32
# m: voxel pairs farther apart than this get it as their cheap distance bound.
VOXEL_CLEAR = 0.1
# A mesh whose hull exceeds its volume by less than this share counts as convex.
HULL_EXACT = 1e-3
# Batches are cut into chunks this size so that the broad phase's arrays stay in cache.
CHUNK = 1024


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
    # For a mesh: its convex hull, whose distance (GJK) is several times cheaper than the
    # mesh's (BVH) and a lower bound on it; exact when the mesh is convex. Else the shape.
    convex: fcl.CollisionObject = field(init=False)
    convex_exact: bool = field(init=False)

    def __post_init__(self) -> None:
        lo, hi = self.mesh.bounds
        self.center, self.half = (lo + hi) / 2, (hi - lo) / 2
        self.obj = fcl.CollisionObject(self.geometry, _tf(self.placement))
        self.convex, self.convex_exact = self.obj, True
        if isinstance(self.geometry, fcl.BVHModel):
            hull = self.mesh.convex_hull
            faces = np.hstack([np.full((len(hull.faces), 1), 3), hull.faces]).ravel()
            shape = fcl.Convex(np.asarray(hull.vertices), len(hull.faces), faces)
            self.convex = fcl.CollisionObject(shape, _tf(self.placement))
            # Convex up to round-off (1 ‰ of volume): the mesh's distance would add nothing.
            self.convex_exact = bool(hull.volume <= self.mesh.volume * (1 + HULL_EXACT))


@dataclass(frozen=True)
class Contact:
    """A colliding or closest pair of bodies, by name."""

    a: str
    b: str
    distance: float = 0.0

    def __str__(self) -> str:
        return f"{self.a} <-> {self.b}"


class CollisionWorld:
    """A robot with one tool mounted (or none: ``tool=None``), in a fixed environment.

    Pairs are indexed in one space: robot bodies 0..G-1, environment bodies G..G+E-1.
    """

    def __init__(
        self,
        robot: Robot,
        tool: str | None,
        environment: list[Body],
        cell: Cell,
        voxels: list[VoxelField] | None = None,
        native: bool = True,
    ):
        self.robot = robot
        self.tool = tool
        self.voxels = [v for v in voxels or [] if v.count]
        self.fk = BatchFK(robot)
        self.robot_bodies = _robot_bodies(robot) + _tool_bodies(robot, cell, tool)
        self.env_bodies = environment
        g = len(self.robot_bodies)
        moving = [i for i, b in enumerate(self.robot_bodies) if b.joint > 0]
        env_pairs = [(i, g + e) for i in moving for e in range(len(environment))]
        self.pairs = np.array(env_pairs + _self_pairs(robot, self.robot_bodies), dtype=int).reshape(
            -1, 2
        )
        self.static_contacts = self._static_contacts()
        self._env_center = np.array(
            [b.placement[:3, :3] @ b.center + b.placement[:3, 3] for b in environment]
        ).reshape(-1, 3)
        self._env_rot = np.array([b.placement[:3, :3] for b in environment]).reshape(-1, 3, 3)
        self._joints = np.array([max(b.joint, 0) for b in self.robot_bodies])
        self._place_rot = np.array([b.placement[:3, :3] for b in self.robot_bodies])
        self._place_pos = np.array([b.placement[:3, 3] for b in self.robot_bodies])
        self._local_center = np.array([b.center for b in self.robot_bodies])
        self._half = np.array([b.half for b in [*self.robot_bodies, *environment]])
        self._objects = [b.obj for b in self.robot_bodies] + [b.obj for b in environment]
        self._moving = np.array([b.joint > 0 for b in self.robot_bodies])
        self._anchor = np.array([b.mesh.vertices[0] for b in self.robot_bodies])
        self._request = fcl.CollisionRequest()
        self._order = self._pair_order()
        corners = [_box_corners(b) for b in self.robot_bodies]
        joints = [b.joint for b in self.robot_bodies]
        self.reach = certify.reach_radii(robot.model, joints, corners, robot.lower, robot.upper)
        self.distance_pairs = self._distance_pairs()
        model = robot.model
        self._q_joint = np.zeros(robot.nq, dtype=int)  # the joint each coordinate moves
        self._revolute_q = np.zeros(robot.nq, dtype=bool)
        for j in range(1, model.njoints):
            self._q_joint[model.joints[j].idx_q] = j
            self._revolute_q[model.joints[j].idx_q] = certify.joint_axis(model, j)[1]
        # The compiled checker (robots.statecheck) answers state, motion and certificate
        # queries, voxel fields included; native=False (its tests' second opinion) goes
        # through python-fcl.
        self.native = (
            statecheck.build(
                model,
                robot.nq,
                self.robot_bodies,
                environment,
                self.pairs[np.argsort(self._order)],
                self.reach,
                self._revolute_q,
                self._q_joint,
                self.voxels,
                VOXEL_CLEAR,
            )
            if native
            else None
        )

    @classmethod
    def for_cell(
        cls,
        robot: Robot,
        cell: Cell,
        tool: str | None,
        include_hidden: bool = False,
        native: bool = True,
    ) -> CollisionWorld:
        """The planner's world (CAD: part and known obstacles) or, with hidden, the truth."""
        return cls(robot, tool, environment_bodies(cell, include_hidden), cell, native=native)

    def pair_names(self, k: int) -> tuple[str, str]:
        i, j = self.pairs[k]
        return self.body_name(i), self.body_name(j)

    # -------------------------------------------------------------------- queries

    def is_valid(self, q: np.ndarray) -> bool:
        if self.native is not None:
            return self.native.valid(np.asarray(q, dtype=float))
        return bool(self.valid_mask(np.asarray(q, dtype=float)[None])[0])

    def valid_mask(self, qs: np.ndarray) -> np.ndarray:
        """True where a configuration is collision-free (joint limits are the caller's)."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if self.native is not None:
            return self.native.valid_mask(qs)
        return np.concatenate(
            [self._valid_chunk(qs[k : k + CHUNK]) for k in range(0, len(qs), CHUNK)]
        )

    def collisions(self, q: np.ndarray) -> list[Contact]:
        """Every colliding pair at ``q``, by name."""
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        _, pairs = self._candidates(rot, pos)
        hits = [
            Contact(*self.pair_names(k)) for k in pairs.tolist() if self._collide(rot[0], pos[0], k)
        ]
        for grid, _, g in self._voxel_hits(rot, pos, np.ones(1, dtype=bool), first_only=False):
            hits.append(Contact(self.body_name(g), grid.name))
        return hits

    def tool_part_pairs(self) -> frozenset[int]:
        """Pairs of a tool shape and the part: in contact by design at a task pose."""
        g = len(self.robot_bodies)
        return frozenset(
            k
            for k, (i, j) in enumerate(self.pairs.tolist())
            if self.robot_bodies[i].link.startswith("tool:")
            and j >= g
            and self.env_bodies[j - g].name.startswith("part:")
        )

    def clearance(self, q: np.ndarray, skip: frozenset[int] = frozenset()) -> Contact:
        """The closest pair and its distance, pairs in ``skip`` aside; distance 0 with the pair
        when something collides."""
        hits = self.collisions(q)
        if hits:
            return hits[0]
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        gap = self._aligned_gaps(*self._boxes(rot, pos))[0]
        lower = np.linalg.norm(np.maximum(gap, 0.0), axis=1)  # box gap: a lower bound on distance
        best = Contact("", "", float("inf"))
        for k in np.argsort(lower).tolist():
            if lower[k] >= best.distance:
                break
            if k in skip:
                continue
            d = self._distance(rot[0], pos[0], k)
            if d < best.distance:
                best = Contact(*self.pair_names(k), d)
        return self._voxel_clearance(rot[0], pos[0], best)

    def cheap_bounds(self, qs: np.ndarray) -> tuple[np.ndarray, ...]:
        """For the certificate, per configuration: body poses (B, G, 3, 3), (B, G, 3); per
        distance pair (``distance_pairs``: the pairs, then every moving body against each
        voxel field) a cheap lower bound on its distance (B, D): the world-aligned box gap, for
        voxels ``VOXEL_CLEAR`` where no voxel lies that near the body's box, else 0
        (``pair_bound`` refines one); and per body and joint the farthest any point of the
        body is from the joint's origin (B, G, nq; infinite for prismatic joints).
        """
        jr, jp = self.fk(np.atleast_2d(np.asarray(qs, dtype=float)))
        rot, pos = self._poses_from(jr, jp)
        centres = pos + np.einsum("bgij,gj->bgi", rot, self._local_center)
        spans = np.linalg.norm(centres[:, :, None] - jp[:, None, self._q_joint], axis=3)
        spans += np.linalg.norm(self._half[: len(self.robot_bodies)], axis=1)[None, :, None]
        spans[:, :, ~self._revolute_q] = np.inf
        gap = self._aligned_gaps(*self._boxes(rot, pos))
        out = np.zeros((len(rot), len(self.distance_pairs)))
        p = len(self.pairs)
        out[:, :p] = np.linalg.norm(np.maximum(gap, 0.0), axis=2)
        moving = np.flatnonzero(self._moving)
        if self.voxels:
            c = pos[:, moving] + np.einsum(
                "bgij,gj->bgi", rot[:, moving], self._local_center[moving]
            )
            h = np.einsum("bgij,gj->bgi", np.abs(rot[:, moving]), self._half[moving]) + VOXEL_CLEAR
            for v, grid in enumerate(self.voxels):
                near = grid.any_within(c - h, c + h)
                out[:, p + v * len(moving) : p + (v + 1) * len(moving)] = np.where(
                    near, 0.0, VOXEL_CLEAR
                )
        return rot, pos, out, spans

    def pair_bound(self, rot: np.ndarray, pos: np.ndarray, k: int, need: float) -> float:
        """Distance pair ``k`` at one configuration's body poses: the convex hulls' distance
        where it is exact or reaches ``need``, else the exact distance; negative in contact."""
        p = len(self.pairs)
        if k >= p:
            moving = np.flatnonzero(self._moving)
            grid = self.voxels[(k - p) // len(moving)]
            obj = self._placed(rot, pos, int(moving[(k - p) % len(moving)]))
            return float(
                fcl.distance(obj, grid.boundary, fcl.DistanceRequest(), fcl.DistanceResult())
            )
        i, j = self.pairs[k]
        a, b = self._body(i), self._body(j)
        d = float(
            fcl.distance(
                self._placed(rot, pos, i, a.convex),
                self._placed(rot, pos, j, b.convex),
                fcl.DistanceRequest(),
                fcl.DistanceResult(),
            )
        )
        if d >= need or (a.convex_exact and b.convex_exact):
            return d
        return self._distance(rot, pos, k)

    def body_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (G, 3, 3) and translations (G, 3) of the robot's bodies at ``q``."""
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        return rot[0], pos[0]

    # ------------------------------------------------------------------- internals

    def body_name(self, index: int) -> str:
        """A body as a person names it: the link (or ``tool:drill-5[1]``), or the obstacle."""
        g = len(self.robot_bodies)
        if index >= g:
            return self.env_bodies[index - g].name
        b = self.robot_bodies[index]
        return f"tool:{b.name}" if b.link.startswith("tool:") else b.link

    def _body_poses(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._poses_from(*self.fk(qs))

    def _poses_from(self, jr: np.ndarray, jp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = jr[:, self._joints]
        return r @ self._place_rot, jp[:, self._joints] + np.einsum(
            "bgij,gj->bgi", r, self._place_pos
        )

    def _valid_chunk(self, qs: np.ndarray) -> np.ndarray:
        rot, pos = self._body_poses(qs)
        valid = np.ones(len(qs), dtype=bool)
        configs, pairs = self._candidates(rot, pos)
        for b, k in zip(configs.tolist(), pairs.tolist(), strict=True):
            if valid[b] and self._collide(rot[b], pos[b], k):
                valid[b] = False
        for _, b, _ in self._voxel_hits(rot, pos, valid, first_only=True):
            valid[b] = False
        return valid

    def _voxel_hits(self, rot: np.ndarray, pos: np.ndarray, alive: np.ndarray, first_only: bool):
        """(voxel field, config, body) for moving bodies that hit voxel obstacles, configurations
        in ``alive`` only; with ``first_only`` one hit per configuration is enough."""
        if not self.voxels:
            return
        c = pos + np.einsum("bgij,gj->bgi", rot, self._local_center)
        h = np.einsum("bgij,gj->bgi", np.abs(rot), self._half[: len(self.robot_bodies)])
        anchors = pos + np.einsum("bgij,gj->bgi", rot, self._anchor)  # a point on each body
        alive = alive.copy()
        for grid in self.voxels:
            near = grid.any_within(c - h, c + h) & self._moving
            inside = near & grid.contains(anchors)
            for b, g in np.argwhere(near & alive[:, None]).tolist():
                if not alive[b] and first_only:
                    continue
                hit = (
                    inside[b, g]
                    or fcl.collide(
                        self._placed(rot[b], pos[b], g),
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

    def _holds(self, grid: VoxelField, rot, pos, lo, hi, g: int) -> bool:
        """Whether body ``g`` (placed at ``rot``, ``pos``, its world box [lo, hi]) holds a
        connected set of the grid's voxels wholly inside: the set's anchor inside its mesh."""
        centres = grid.anchors_within(lo, hi)
        if not len(centres):
            return False
        return bool(statecheck.inside_mesh(self.robot_bodies[g].mesh, (centres - pos) @ rot).any())

    def _voxel_clearance(self, rot: np.ndarray, pos: np.ndarray, best: Contact) -> Contact:
        """Lower ``best`` to the distance to any voxel field's surface, where that is nearer."""
        for grid in self.voxels:
            for g in np.flatnonzero(self._moving).tolist():
                result = fcl.DistanceResult()
                obj = self._placed(rot, pos, g)
                d = float(fcl.distance(obj, grid.boundary, fcl.DistanceRequest(), result))
                if d < best.distance:
                    best = Contact(self.body_name(g), grid.name, max(d, 0.0))
        return best

    def _distance_pairs(self) -> np.ndarray:
        """(D, 2) robot body indices of each distance pair; an obstacle or voxel field is G."""
        g = len(self.robot_bodies)
        pairs = np.minimum(self.pairs, g)
        voxel = [(m, g) for _ in self.voxels for m in np.flatnonzero(self._moving).tolist()]
        return np.concatenate([pairs, np.array(voxel, dtype=int).reshape(-1, 2)])

    def _boxes(self, rot: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Oriented boxes of all bodies, robot then environment: centres, rotations, halves."""
        b = len(rot)
        c = pos + np.einsum("bgij,gj->bgi", rot, self._local_center)
        env_c = np.broadcast_to(self._env_center, (b, *self._env_center.shape))
        env_r = np.broadcast_to(self._env_rot, (b, *self._env_rot.shape))
        return np.concatenate([c, env_c], axis=1), np.concatenate([rot, env_r], axis=1), self._half

    def _aligned_gaps(self, c: np.ndarray, r: np.ndarray, half: np.ndarray) -> np.ndarray:
        """Per pair and axis, the gap between world-aligned boxes (B, P, 3); ≤ 0 is overlap."""
        aligned = np.einsum("bgij,gj->bgi", np.abs(r), half)
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        return np.abs(c[:, i] - c[:, j]) - aligned[:, i] - aligned[:, j]

    def _candidates(self, rot: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(config, pair) whose boxes overlap; per config, the pairs likeliest to hit first.

        World-aligned boxes around the oriented ones cull most pairs cheaply; the exact
        separating-axis test on the oriented boxes culls most of the rest, where there are
        enough candidates to repay its fixed cost in numpy calls.
        """
        c, r, half = self._boxes(rot, pos)
        gap = self._aligned_gaps(c, r, half)
        configs, pairs = np.nonzero(np.all(gap <= BROAD_PHASE_PAD, axis=2))
        if len(pairs) > OBB_TEST_MIN_CANDIDATES:
            i, j = self.pairs[pairs, 0], self.pairs[pairs, 1]
            keep = obb_overlap(
                c[configs, i], r[configs, i], half[i], c[configs, j], r[configs, j], half[j]
            )
            configs, pairs = configs[keep], pairs[keep]
        order = np.lexsort((self._order[pairs], configs))
        return configs[order], pairs[order]

    def _collide(self, rot: np.ndarray, pos: np.ndarray, k: int) -> bool:
        i, j = self.pairs[k]
        return (
            fcl.collide(
                self._placed(rot, pos, i),
                self._placed(rot, pos, j),
                self._request,
                fcl.CollisionResult(),
            )
            > 0
        )

    def _distance(self, rot: np.ndarray, pos: np.ndarray, k: int) -> float:
        i, j = self.pairs[k]
        result = fcl.DistanceResult()
        return float(
            fcl.distance(
                self._placed(rot, pos, i), self._placed(rot, pos, j), fcl.DistanceRequest(), result
            )
        )

    def _body(self, index: int) -> Body:
        g = len(self.robot_bodies)
        return self.robot_bodies[index] if index < g else self.env_bodies[index - g]

    def _placed(
        self, rot: np.ndarray, pos: np.ndarray, index: int, obj: fcl.CollisionObject | None = None
    ) -> fcl.CollisionObject:
        obj = self._objects[index] if obj is None else obj
        if index < len(self.robot_bodies):
            obj.setRotation(rot[index])
            obj.setTranslation(pos[index])
        return obj

    def _pair_order(self, samples: int = 512) -> np.ndarray:
        """Rank pairs by how often they collide when their boxes overlap (seeded samples).

        Only the order of narrow-phase calls depends on it, never a result: a configuration is
        settled by its first hit, so the candidates likeliest to be real hits go first.
        """
        rng = np.random.default_rng(0)
        lo, hi = np.maximum(self.robot.lower, -np.pi), np.minimum(self.robot.upper, np.pi)
        rot, pos = self._body_poses(rng.uniform(lo, hi, size=(samples, self.robot.nq)))
        self._order = np.zeros(len(self.pairs), dtype=int)
        hits, seen = np.zeros(len(self.pairs)), np.zeros(len(self.pairs))
        for b, k in zip(*(a.tolist() for a in self._candidates(rot, pos)), strict=True):
            hits[k] += self._collide(rot[b], pos[b], k)
            seen[k] += 1
        precision = (hits + 1) / (seen + 2)  # Laplace: unseen pairs rank in the middle
        return np.argsort(np.argsort(-precision, kind="stable"))

    def _static_contacts(self) -> list[Contact]:
        out = []
        for body in (b for b in self.robot_bodies if b.joint <= 0):
            body.obj.setTransform(_tf(body.placement))
            for env in self.env_bodies:
                if fcl.collide(body.obj, env.obj, fcl.CollisionRequest(), fcl.CollisionResult()):
                    out.append(Contact(body.link, env.name))
        return out


# ------------------------------------------------------------------------- building


def environment_bodies(cell: Cell, include_hidden: bool = False) -> list[Body]:
    """The part and the known obstacles; the hidden ones too for the ground-truth world."""
    part = cell.part
    bodies = [env_body(f"part:{part.id}", part.geometry, part.pose.matrix())] if part else []
    obstacles: list[Obstacle] = [*cell.obstacles, *(cell.hidden if include_hidden else [])]
    bodies += [env_body(o.name, o.geometry, o.pose.matrix()) for o in obstacles]
    return bodies


def env_body(name: str, shape: Shape, pose: np.ndarray) -> Body:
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


def _tool_bodies(robot: Robot, cell: Cell, tool: str | None) -> list[Body]:
    if tool is None:
        return []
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


def _self_pairs(robot: Robot, bodies: list[Body]) -> list[tuple[int, int]]:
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
    return pairs


def obb_overlap(ca, ra, ha, cb, rb, hb, eps: float = 1e-6) -> np.ndarray:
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


def _box_corners(body: Body) -> np.ndarray:
    """The 8 corners of a robot body's local box, in its joint's frame."""
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    local = body.center + signs * body.half
    return local @ body.placement[:3, :3].T + body.placement[:3, 3]


def _tf(m: np.ndarray) -> fcl.Transform:
    return fcl.Transform(m[:3, :3], m[:3, 3])
