"""The collision world: the robot's links and tool against the part and the cell.

Checking is two-phase: a vectorized broad phase over whole batches of configurations
(robots.broadphase: batched forward kinematics, then box tests) keeps only the
(configuration, pair) combinations whose boxes overlap, and an exact narrow phase decides
those: the compiled checker (robots.statecheck, coal) for validity and the certificate, or
python-fcl (robots.narrowphase), which also names contacts and measures clearances. Voxel
obstacle fields are checked against the moving bodies (robots.voxelcheck); the bodies
themselves are built in robots.bodies.

Pairs checked: every moving robot body against every environment body, and robot bodies
against each other except bodies on one link, links adjacent in the kinematic tree and
link pairs the SRDF disables. Bodies fixed to the robot's base never move, so their contacts
with the environment (the base standing on its table) are computed once, reported in
``static_contacts`` and not checked per configuration.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import fcl
import numpy as np
import pinocchio as pin

from robots import certify, statecheck
from robots.bodies import Body, environment_bodies, fcl_transform, robot_bodies, tool_bodies
from robots.broadphase import BroadPhase
from robots.cell import Cell
from robots.kinematics import BatchFK
from robots.narrowphase import NarrowPhase
from robots.robot import Robot
from robots.voxelcheck import VOXEL_CLEAR, VoxelCheck
from robots.voxels import VoxelField

# Batches are cut into chunks this size so that the broad phase's arrays stay in cache.
CHUNK = 1024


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
        self.robot_bodies = robot_bodies(robot) + tool_bodies(robot, cell, tool)
        self.env_bodies = environment
        g = len(self.robot_bodies)
        moving = [i for i, b in enumerate(self.robot_bodies) if b.joint > 0]
        env_pairs = [(i, g + e) for i in moving for e in range(len(environment))]
        self.pairs = np.array(env_pairs + _self_pairs(robot, self.robot_bodies), dtype=int).reshape(
            -1, 2
        )
        self.static_contacts = self._static_contacts()
        self._joints = np.array([max(b.joint, 0) for b in self.robot_bodies])
        self._place_rot = np.array([b.placement[:3, :3] for b in self.robot_bodies])
        self._place_pos = np.array([b.placement[:3, 3] for b in self.robot_bodies])
        self._radius = np.linalg.norm(np.array([b.half for b in self.robot_bodies]), axis=1)
        self._broad = BroadPhase(self.robot_bodies, environment, self.pairs)
        self._narrow = NarrowPhase(self.robot_bodies, environment, self.pairs)
        self._voxels = VoxelCheck(self.voxels, self.robot_bodies, self._broad, self._narrow)
        corners = [b.corners() for b in self.robot_bodies]
        joints = [b.joint for b in self.robot_bodies]
        self.reach = certify.reach_radii(robot.model, joints, corners, robot.lower, robot.upper)
        self.distance_pairs = self._distance_pairs()
        self._q_joint, self._revolute_q = _coordinate_joints(robot.model, robot.nq)
        # The compiled checker answers state, motion and certificate queries, voxel fields
        # included; native=False (its tests' second opinion) goes through python-fcl. Either
        # way it ranks the pairs first.
        checker = self._compiled()
        self._broad.order = self._pair_order(checker)
        self._native_pairs = np.argsort(self._broad.order)  # the checker's k: pair k here
        checker.set_pairs(self.pairs[self._native_pairs])
        self.native = checker if native else None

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
        _, pairs = self._broad.candidates(rot, pos)
        hits = [
            Contact(*self.pair_names(k))
            for k in pairs.tolist()
            if self._narrow.collide(rot[0], pos[0], k)
        ]
        for grid, _, g in self._voxels.hits(rot, pos, np.ones(1, dtype=bool), first_only=False):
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
        lower = self._broad.bounds(rot, pos)[0]
        best = Contact("", "", float("inf"))
        for k in np.argsort(lower).tolist():
            if lower[k] >= best.distance:
                break
            if k in skip:
                continue
            d = self._narrow.distance(rot[0], pos[0], k)
            if d < best.distance:
                best = Contact(*self.pair_names(k), d)
        for grid, g, d in self._voxels.distances(rot[0], pos[0]):
            if d < best.distance:
                best = Contact(self.body_name(g), grid.name, max(d, 0.0))
        return best

    def clearances(self, qs: np.ndarray, skip: frozenset[int] = frozenset()) -> np.ndarray:
        """Per configuration the smallest distance between pairs (``skip`` aside) and to the
        voxels, 0 where one collides: from the compiled checker (coal's distances, python-fcl's
        within round-off), one call for the batch; ``clearance`` names the pair."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if self.native is None:
            return np.array([self.clearance(q, skip).distance for q in qs])
        skipped = np.isin(self._native_pairs, np.fromiter(skip, dtype=int, count=len(skip)))
        return self.native.clearances(qs, skipped)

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
        centres = self._broad.centres(rot, pos)
        spans = np.linalg.norm(centres[:, :, None] - jp[:, None, self._q_joint], axis=3)
        spans += self._radius[None, :, None]
        spans[:, :, ~self._revolute_q] = np.inf
        out = np.zeros((len(rot), len(self.distance_pairs)))
        p = len(self.pairs)
        out[:, :p] = self._broad.bounds(rot, pos)
        if self.voxels:
            out[:, p:] = self._voxels.bounds(rot, pos)
        return rot, pos, out, spans

    def pair_bound(self, rot: np.ndarray, pos: np.ndarray, k: int, need: float) -> float:
        """Distance pair ``k`` at one configuration's body poses: the convex hulls' distance
        where it is exact or reaches ``need``, else the exact distance; negative in contact."""
        p = len(self.pairs)
        if k >= p:
            return self._voxels.distance(rot, pos, k - p)
        return self._narrow.bound(rot, pos, k, need)

    def body_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (G, 3, 3) and translations (G, 3) of the robot's bodies at ``q``."""
        rot, pos = self._body_poses(np.asarray(q, dtype=float)[None])
        return rot[0], pos[0]

    def body_name(self, index: int) -> str:
        """A body as a person names it: the link (or ``tool:drill-5[1]``), or the obstacle."""
        g = len(self.robot_bodies)
        if index >= g:
            return self.env_bodies[index - g].name
        b = self.robot_bodies[index]
        return f"tool:{b.name}" if b.link.startswith("tool:") else b.link

    # ------------------------------------------------------------------- internals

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
        configs, pairs = self._broad.candidates(rot, pos)
        for b, k in zip(configs.tolist(), pairs.tolist(), strict=True):
            if valid[b] and self._narrow.collide(rot[b], pos[b], k):
                valid[b] = False
        for _, b, _ in self._voxels.hits(rot, pos, valid, first_only=True):
            valid[b] = False
        return valid

    def _distance_pairs(self) -> np.ndarray:
        """(D, 2) robot body indices of each distance pair; an obstacle or voxel field is G."""
        g = len(self.robot_bodies)
        pairs = np.minimum(self.pairs, g)
        voxel = [(m, g) for _ in self.voxels for m in self._voxels.moving.tolist()]
        return np.concatenate([pairs, np.array(voxel, dtype=int).reshape(-1, 2)])

    def _pair_order(self, checker: statecheck.Checker, samples: int = 512) -> np.ndarray:
        """Rank pairs by how often they collide when their boxes overlap (seeded samples,
        counted by the compiled ``checker``).

        Only the order of narrow-phase calls depends on it, never a result: a configuration is
        settled by its first hit, so the candidates likeliest to be real hits go first.
        """
        rng = np.random.default_rng(0)
        lo, hi = np.maximum(self.robot.lower, -np.pi), np.minimum(self.robot.upper, np.pi)
        seen, hits = checker.pair_hits(rng.uniform(lo, hi, size=(samples, self.robot.nq))).T
        precision = (hits + 1) / (seen + 2)  # Laplace: unseen pairs rank in the middle
        return np.argsort(np.argsort(-precision, kind="stable"))

    def _static_contacts(self) -> list[Contact]:
        out = []
        for body in (b for b in self.robot_bodies if b.joint <= 0):
            body.obj.setTransform(fcl_transform(body.placement))
            for env in self.env_bodies:
                if fcl.collide(body.obj, env.obj, fcl.CollisionRequest(), fcl.CollisionResult()):
                    out.append(Contact(body.link, env.name))
        return out

    def _compiled(self) -> statecheck.Checker:
        """The compiled checker of this world's pairs (in their own order until ranked)."""
        return statecheck.build(
            self.robot.model,
            self.robot.nq,
            self.robot_bodies,
            self.env_bodies,
            self.pairs,
            self.reach,
            self._revolute_q,
            self._q_joint,
            self.voxels,
            VOXEL_CLEAR,
        )


def _self_pairs(robot: Robot, bodies: list[Body]) -> list[tuple[int, int]]:
    """Robot body pairs that can meet: not on one link or adjacent links, nor SRDF-disabled."""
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


def _coordinate_joints(model: pin.Model, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """Per configuration coordinate, the joint it moves and whether that joint turns."""
    q_joint = np.zeros(nq, dtype=int)
    revolute_q = np.zeros(nq, dtype=bool)
    for j in range(1, model.njoints):
        q_joint[model.joints[j].idx_q] = j
        revolute_q[model.joints[j].idx_q] = certify.joint_axis(model, j)[1]
    return q_joint, revolute_q
