"""Collision bodies: the robot's URDF geometry, its tool's shapes, the part and the obstacles.

Each body is one python-fcl shape with the same geometry as a trimesh mesh (for bounds,
inside tests, rendering and the compiled checker), placed on a robot joint or in the world.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import coal
import fcl
import numpy as np
import pinocchio as pin
import trimesh

from robots.cell import Cell, Obstacle, Part
from robots.geometry import Box, Cylinder, Shape, Sphere
from robots.robot import Robot

# A mesh whose hull exceeds its volume by less than this share counts as convex.
HULL_EXACT = 1e-3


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
        self.obj = fcl.CollisionObject(self.geometry, fcl_transform(self.placement))
        self.convex, self.convex_exact = self.obj, True
        if isinstance(self.geometry, fcl.BVHModel):
            hull = self.mesh.convex_hull
            faces = np.hstack([np.full((len(hull.faces), 1), 3), hull.faces]).ravel()
            shape = fcl.Convex(np.asarray(hull.vertices), len(hull.faces), faces)
            self.convex = fcl.CollisionObject(shape, fcl_transform(self.placement))
            # Convex up to round-off (1 ‰ of volume): the mesh's distance would add nothing.
            self.convex_exact = bool(hull.volume <= self.mesh.volume * (1 + HULL_EXACT))

    def corners(self) -> np.ndarray:
        """The 8 corners of the local box, in the joint's frame (or the world's)."""
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
        local = self.center + signs * self.half
        return local @ self.placement[:3, :3].T + self.placement[:3, 3]


def environment_bodies(cell: Cell, include_hidden: bool = False) -> list[Body]:
    """The part and the known obstacles (grown by their padding); the hidden ones too, and
    the known ones as they are, for the ground-truth world."""
    part = cell.part
    bodies = [_part_body(part)] if part else []
    known = cell.obstacles if include_hidden else [o.padded() for o in cell.obstacles]
    obstacles: list[Obstacle] = [*known, *(cell.hidden if include_hidden else [])]
    bodies += [env_body(o.name, o.geometry, o.pose.matrix()) for o in obstacles]
    return bodies


def env_body(name: str, shape: Shape, pose: np.ndarray) -> Body:
    """A body fixed in the world at ``pose``."""
    mesh = shape.mesh()
    return Body(name, name, -1, pose, mesh, _fcl_shape(shape, mesh))


def _part_body(part: Part) -> Body:
    """The part as a body: a loaded cell's part has its geometry (load_cell requires it)."""
    if part.geometry is None:
        raise ValueError(f"part {part.id!r} has no geometry to collide with")
    return env_body(f"part:{part.id}", part.geometry, part.pose.matrix())


def robot_bodies(robot: Robot) -> list[Body]:
    """The URDF collision geometry, as pinocchio loaded it, rebuilt for python-fcl."""
    bodies = []
    for g in robot.collision_model.geometryObjects:
        mesh, geometry = _from_coal(g)
        link = robot.model.frames[g.parentFrame].name
        bodies.append(
            Body(g.name, link, int(g.parentJoint), g.placement.homogeneous, mesh, geometry)
        )
    return bodies


def tool_bodies(robot: Robot, cell: Cell, tool: str | None) -> list[Body]:
    """The shapes of ``tool`` (none for None), on the robot's flange."""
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


def bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    """The mesh's triangles as a python-fcl bounding-volume hierarchy."""
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    model.endModel()
    return model


def fcl_transform(m: np.ndarray) -> fcl.Transform:
    """A 4×4 homogeneous matrix as python-fcl's transform."""
    return fcl.Transform(m[:3, :3], m[:3, 3])


def _fcl_shape(shape: Shape, mesh: trimesh.Trimesh) -> fcl.CollisionGeometry:
    if isinstance(shape, Box):
        return fcl.Box(*shape.size)
    if isinstance(shape, Cylinder):
        return fcl.Cylinder(shape.radius, shape.length)
    if isinstance(shape, Sphere):
        return fcl.Sphere(shape.radius)
    return bvh(mesh)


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
        return _mesh_file(g.meshPath, tuple(float(s) for s in g.meshScale))
    raise ValueError(f"collision geometry {g.name!r}: {type(geom).__name__} is not supported")


@functools.lru_cache(maxsize=64)
def _mesh_file(path: str, scale: tuple[float, ...]) -> tuple[trimesh.Trimesh, fcl.BVHModel]:
    """A URDF mesh file, scaled, and its python-fcl hierarchy: read once a process, since
    every collision world of a robot is built from the same files (reading and hulling them
    was half the cost of a world). Shared: callers copy a body's mesh before moving it."""
    mesh = trimesh.load_mesh(path)
    mesh.apply_scale(np.asarray(scale))
    return mesh, bvh(mesh)
