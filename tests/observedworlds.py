"""The UR5 cell's conservative observed model, for checker tests that need a voxel world: the
robot at home, seen by the cell's fixed cameras (or some of them), tens of thousands of
unknown voxels around the arm's own shadow with two."""

from __future__ import annotations

import numpy as np

from robots.cell import Cell
from robots.collision import CollisionWorld
from robots.observation import Observation, ObservedModel, observed_model
from robots.robot import Robot
from robots.sensors import Scene, robot_meshes


def conservative_model(
    robot: Robot, cell: Cell, cameras: tuple[str, ...] | None
) -> tuple[Cell, ObservedModel]:
    """``cell`` with only its fixed ``cameras`` (all of them: None), and the conservative
    model of what they see, the robot at home."""
    sensors = [s for s in cell.sensors if s.mount is None]
    sensors = [s for s in sensors if cameras is None or s.name in cameras]
    seen = cell.model_copy(update={"sensors": sensors})
    at_home = robot_meshes(CollisionWorld.for_cell(robot, seen, "drill-5"), robot.home)
    observation = Observation.for_cell(seen)
    observation.integrate(
        *Scene(seen, at_home).capture_all(sensors, robot, robot.home, np.random.default_rng(0))
    )
    return seen, observed_model(seen, observation, at_home, "conservative")
