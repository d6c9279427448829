"""Which tasks the robot can reach: an IK solution, within limits, free of collision."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from robots.cell import Cell
from robots.collision import CollisionWorld, Contact
from robots.kinematics import IKSolver, task_target
from robots.robot import Robot


@dataclass(frozen=True)
class TaskReach:
    task: str
    tool: str
    solutions: list[np.ndarray]  # collision-free IK solutions, closest to the reference first
    colliding: list[np.ndarray]  # the IK solutions that collide, in the same order
    world: CollisionWorld = field(repr=False, compare=False)

    @property
    def reachable(self) -> bool:
        return bool(self.solutions)

    @cached_property
    def rejected(self) -> list[list[Contact]]:
        """For each colliding solution, what it hits. Named when asked: a plan asks only of
        blocked tasks, and naming contacts in an observed world builds python-fcl trees of
        its voxel surface (0.14 s of an observed plan, loaded)."""
        return [self.world.collisions(q) for q in self.colliding]


def worlds_for(robot: Robot, cell: Cell, include_hidden: bool = False) -> dict[str, CollisionWorld]:
    """One collision world per tool the part's tasks use."""
    tools = sorted({t.tool for t in cell.require_part().tasks})
    return {tool: CollisionWorld.for_cell(robot, cell, tool, include_hidden) for tool in tools}


def reach_tasks(
    robot: Robot,
    cell: Cell,
    worlds: dict[str, CollisionWorld],
    reference: np.ndarray | None = None,
    tasks: list[str] | None = None,
) -> list[TaskReach]:
    """IK for every task of the part (or of ``tasks``, in the part's order); solutions that
    collide are rejected, their contacts named when asked. Each task's seeds are its own
    (its index in the part), so a task has the same solutions whichever others are solved
    with it."""
    solvers = {tool: IKSolver(robot, tool) for tool in worlds}
    wanted = None if tasks is None else set(tasks)
    out = []
    for k, task in enumerate(cell.require_part().tasks):
        if wanted is not None and task.id not in wanted:
            continue
        world = worlds[task.tool]
        candidates = solvers[task.tool].solve(task_target(cell, task), reference, seed=k)
        mask = world.valid_mask(np.array(candidates)) if candidates else np.zeros(0, bool)
        out.append(
            TaskReach(
                task=task.id,
                tool=task.tool,
                solutions=[q for q, ok in zip(candidates, mask, strict=True) if ok],
                colliding=[q for q, ok in zip(candidates, mask, strict=True) if not ok],
                world=world,
            )
        )
    return out
