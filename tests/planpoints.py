"""Places on a plan's way, for tests that put an obstacle across it by construction (so that
the test keeps its meaning whichever order or path the planner picks)."""

from __future__ import annotations

from robots.cell import Obstacle
from robots.geometry import Pose, Sphere
from robots.kinematics import frame_pose
from robots.robot import Robot
from service.planning.cellplan import CellPlan


def on_the_path(robot: Robot, plan: CellPlan) -> Pose:
    """The flange's place halfway along the plan's longest transit."""
    transits = [s.segment for s in plan.segments if s.segment.kind == "transit"]
    longest = max(transits, key=lambda s: len(s.trajectory.q))
    q = longest.trajectory.q[len(longest.trajectory.q) // 2]
    return Pose(xyz=tuple(float(v) for v in frame_pose(robot, q, robot.flange).translation))


def ball(name: str, pose: Pose, radius: float = 0.05) -> Obstacle:
    return Obstacle(name=name, geometry=Sphere(type="sphere", radius=radius), pose=pose)
