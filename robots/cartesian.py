"""Straight tool-frame lines: the approach to a task and the retreat from it.

The TCP moves along the task normal with the tool axis held along it, from a standoff above
the surface to the task pose; the spin about the tool axis stays free unless the task fixes
it (``x_axis``), as it is at the task itself. Each point is solved by IK seeded with the
previous solution (seeded restarts where that stalls), so the joint path is continuous; a
jump larger than ``max_joint_step`` (a wrist flip near a singularity) fails the line rather
than passing it to the timing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.collision import CollisionWorld, Contact
from robots.kinematics import IKSolver, TaskTarget, frame_pose
from robots.motion import densify


@dataclass(frozen=True)
class LinearMove:
    path: np.ndarray | None  # (K, nq) from the standoff pose to the task pose
    reason: str = ""
    contacts: tuple[Contact, ...] = ()

    @property
    def ok(self) -> bool:
        return self.path is not None


def approach_path(
    world: CollisionWorld,
    q_task: np.ndarray,
    standoff: float,
    x_axis: np.ndarray | None = None,
    step: float = 0.005,
    max_joint_step: float = 0.15,
    resolution: float = 0.01,
) -> LinearMove:
    """Joint path of the straight approach ending at ``q_task``; reverse it for the retreat."""
    robot, tool = world.robot, world.tool
    if tool is None:
        raise ValueError("approach_path needs a tool: the collision world has none mounted")
    frame = robot.tool_frames[tool]
    solver = IKSolver(robot, tool)  # seeded restarts, for where tracking stalls at a limit
    pose = frame_pose(robot, q_task, frame)
    axis = pose.rotation[:, 2].copy()
    path = [q_task]
    for d in np.linspace(0.0, standoff, max(2, int(np.ceil(standoff / step)) + 1))[1:]:
        target = TaskTarget(pose.translation - d * axis, axis, x_axis)
        q = solver.descend(path[-1], target)  # tracking: from the point before
        if q is None:
            found = solver.solve(target, reference=path[-1])
            if not found:
                return LinearMove(None, f"no IK {d * 1000:.0f} mm above the task")
            q = found[0]
        if np.max(np.abs(q - path[-1])) > max_joint_step:
            return LinearMove(None, f"joint jump {d * 1000:.0f} mm above the task (singularity)")
        path.append(q)
    joint_path = np.array(path[::-1])
    dense = densify(joint_path, resolution)
    valid = world.valid_mask(dense)
    if not valid.all():
        first = dense[int(np.argmin(valid))]
        return LinearMove(None, "the straight line collides", tuple(world.collisions(first)))
    return LinearMove(joint_path)
