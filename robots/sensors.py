"""Simulated depth cameras: what a camera in the cell would return, ray-cast on the truth.

The true scene is the part, the known obstacles, the hidden ones and the robot itself at its
observation pose, ray-cast with trimesh (Embree); a camera fixed in the cell looks from its
pose, one mounted on a robot link from where that link is at the robot's configuration.
Each pixel ray returns the depth of its first surface (with the sensor's noise), whether
that surface is the robot's, the depth the CAD model predicts along the ray (the same
camera rendered in the CAD scene), and the depth the robot's own model predicts there (the
robot alone at its configuration: known from its kinematics, as a real self-filter renders
it). The planner's model (robots.observation) fuses these images; nothing here decides what
they mean.
"""

from __future__ import annotations

import numpy as np
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from robots.bodies import environment_bodies
from robots.cell import Cell, DepthSensor
from robots.collision import CollisionWorld
from robots.geometry import concatenate
from robots.kinematics import frame_pose
from robots.observation import DepthImage, Observation
from robots.robot import Robot


class Scene:
    """The true scene as one mesh, remembering which faces belong to the robot, and the CAD
    scene (part and known obstacles) that predicts what each ray should see."""

    def __init__(
        self,
        cell: Cell,
        robot_meshes: list[trimesh.Trimesh],
        _cad: RayMeshIntersector | None = None,
    ):
        world = [
            b.mesh.copy().apply_transform(b.placement)
            for b in environment_bodies(cell, include_hidden=True)
        ]
        self.cell = cell
        self.mesh = concatenate([*world, *robot_meshes])
        n_world = sum(len(m.faces) for m in world)
        self.robot_face = np.arange(len(self.mesh.faces)) >= n_world
        self._rays = RayMeshIntersector(self.mesh)
        # The robot's own model alone: where each ray meets its surface (fusion clears up to it)
        self._robot = RayMeshIntersector(concatenate(robot_meshes)) if robot_meshes else None
        if _cad is None:
            cad = [b.mesh.copy().apply_transform(b.placement) for b in environment_bodies(cell)]
            _cad = RayMeshIntersector(concatenate(cad))
        self._cad = _cad

    def with_robot(self, robot_meshes: list[trimesh.Trimesh]) -> Scene:
        """The same cell with the robot standing elsewhere (the CAD scene is shared)."""
        return Scene(self.cell, robot_meshes, self._cad)

    def cast(
        self, origin: np.ndarray, directions: np.ndarray, far: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the first surface along each ray (inf beyond ``far``), and whether it
        is the robot's."""
        depth, faces = first_hits(self._rays, origin, directions, far)
        robot = np.zeros(len(directions), dtype=bool)
        seen = faces >= 0
        robot[seen] = self.robot_face[faces[seen]]
        return depth, robot

    def expected(self, origin: np.ndarray, directions: np.ndarray, far: float) -> np.ndarray:
        """The depth CAD predicts along each ray (inf where it predicts nothing)."""
        return first_hits(self._cad, origin, directions, far)[0]

    def capture(
        self,
        sensor: DepthSensor,
        rng: np.random.Generator,
        pose: np.ndarray | None = None,
        label: str = "",
    ) -> DepthImage:
        """One depth image from ``pose`` (default: a fixed camera's own), with its noise."""
        origin, directions = camera_rays(sensor, pose)
        depth, on_robot = self.cast(origin, directions, sensor.range[1])
        expected = self.expected(origin, directions, sensor.range[1])
        robot_depth = np.full(len(directions), np.inf)
        if self._robot is not None:
            robot_depth = first_hits(self._robot, origin, directions, sensor.range[1])[0]
        if sensor.noise_std > 0:
            depth = depth + rng.normal(0.0, sensor.noise_std, size=depth.shape)
        return DepthImage(sensor, origin, directions, depth, on_robot, expected, robot_depth, label)

    def capture_all(
        self,
        sensors: list[DepthSensor],
        robot: Robot,
        q: np.ndarray,
        rng: np.random.Generator,
        label: str = "",
    ) -> list[DepthImage]:
        """An image from every sensor, the robot standing at ``q`` (as this scene shows it);
        ``label`` names the stop in each view's name."""
        return [self.capture(s, rng, sensor_pose(s, robot, q), label) for s in sensors]


def first_hits(
    intersector: RayMeshIntersector, origin: np.ndarray, directions: np.ndarray, far: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the first surface along each ray (inf beyond ``far``) and its face (-1)."""
    origins = np.broadcast_to(origin, directions.shape)
    locations, rays, faces = intersector.intersects_location(
        origins, directions, multiple_hits=False
    )
    depth = np.full(len(directions), np.inf)
    face = np.full(len(directions), -1, dtype=np.int64)
    d = np.linalg.norm(locations - origin, axis=1)
    keep = d <= far
    depth[rays[keep]] = d[keep]
    face[rays[keep]] = faces[keep]
    return depth, face


def sensor_pose(sensor: DepthSensor, robot: Robot, q: np.ndarray) -> np.ndarray:
    """The camera's optical frame in the world (4×4): fixed, or carried by its link at ``q``."""
    if sensor.mount is not None:
        return frame_pose(robot, q, sensor.mount.link).homogeneous @ sensor.mount.pose.matrix()
    assert sensor.pose is not None  # DepthSensor: exactly one of pose and mount
    return sensor.pose.matrix()


def camera_rays(
    sensor: DepthSensor, pose: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Origin and unit directions of a pinhole camera's pixel rays (optical z forward), the
    camera at ``pose`` (default: a fixed camera's own)."""
    w, h = sensor.resolution
    fx, fy = (np.tan(np.radians(f) / 2) for f in sensor.fov_deg)
    u = (np.arange(w) + 0.5) / w * 2 - 1
    v = (np.arange(h) + 0.5) / h * 2 - 1
    uu, vv = np.meshgrid(u * fx, v * fy)
    local = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
    local /= np.linalg.norm(local, axis=1, keepdims=True)
    if pose is None:
        if sensor.pose is None:
            raise ValueError(f"sensor {sensor.name!r} rides on the robot: give its pose")
        pose = sensor.pose.matrix()
    return pose[:3, 3].copy(), local @ pose[:3, :3].T


def robot_meshes(world: CollisionWorld, q: np.ndarray) -> list[trimesh.Trimesh]:
    """The robot's collision bodies as world meshes at ``q``."""
    rot, pos = world.body_poses(q)
    out = []
    for b, r, p in zip(world.robot_bodies, rot, pos, strict=True):
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = r, p
        out.append(b.mesh.copy().apply_transform(m))
    return out


def observe(cell: Cell, world: CollisionWorld, q: np.ndarray, seed: int = 0) -> Observation:
    """Fuse every sensor of the cell, the robot standing at ``q``."""
    observation = Observation.for_cell(cell)
    scene = Scene(cell, robot_meshes(world, q))
    rng = np.random.default_rng(seed)
    observation.integrate(*scene.capture_all(cell.sensors, world.robot, q, rng))
    return observation
