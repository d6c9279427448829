"""An independent collision oracle: pinocchio + coal on the same geometry as a cell's
collision world, its pairs chosen by pinocchio's own SRDF reader. The tests and the clutter
benchmark hold the collision world and the planner's paths to it."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from robots.cell import Obstacle
from robots.geometry import Box, Cylinder, Sphere


def oracle_free(robot, gm: pin.GeometryModel, qs: np.ndarray) -> np.ndarray:
    """True where the oracle finds no collision."""
    data, gdata = robot.model.createData(), gm.createData()
    return np.array([not pin.computeCollisions(robot.model, data, gm, gdata, q, True) for q in qs])


def coal_shape(shape):
    if isinstance(shape, Box):
        return coal.Box(*shape.size)
    if isinstance(shape, Cylinder):
        return coal.Cylinder(shape.radius, shape.length)
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius)
    return coal.MeshLoader().load(shape.file, np.asarray(shape.scale))


def build_coal_oracle(robot, cell, tool: str, include_hidden: bool) -> pin.GeometryModel:
    """pinocchio + coal on the same geometry, pairs chosen by pinocchio's own SRDF reader."""
    gm = robot.collision_model.copy()
    n_robot = gm.ngeoms
    fid = robot.model.getFrameId(robot.flange)
    flange = robot.model.frames[fid]
    for k, s in enumerate(cell.tool(tool).shapes if tool else []):
        gm.addGeometryObject(
            pin.GeometryObject(
                name=f"{tool}[{k}]",
                parent_joint=flange.parentJoint,
                parent_frame=fid,
                placement=flange.placement * s.pose.se3(),
                collision_geometry=coal_shape(s.geometry),
            )
        )
    part = cell.part
    env = [Obstacle(name=f"part:{part.id}", geometry=part.geometry, pose=part.pose)] if part else []
    env += cell.obstacles
    env += cell.hidden if include_hidden else []
    for o in env:
        gm.addGeometryObject(
            pin.GeometryObject(
                name=o.name,
                parent_joint=0,
                parent_frame=0,
                placement=o.pose.se3(),
                collision_geometry=coal_shape(o.geometry),
            )
        )
    gm.addAllCollisionPairs()
    pin.removeCollisionPairs(robot.model, gm, str(robot.srdf_path))
    robot_side = n_robot + (len(cell.tool(tool).shapes) if tool else 0)
    parents = robot.model.parents
    kept = []
    for cp in gm.collisionPairs:
        ja, jb = (
            gm.geometryObjects[cp.first].parentJoint,
            gm.geometryObjects[cp.second].parentJoint,
        )
        against_cell = max(cp.first, cp.second) >= robot_side  # adjacency is among links only
        if against_cell or not (parents[ja] == jb or parents[jb] == ja):
            kept.append((cp.first, cp.second))
    gm.removeAllCollisionPairs()
    for a, b in kept:
        gm.addCollisionPair(pin.CollisionPair(a, b))
    return gm
