"""Which tasks the robot can reach: an IK solution, within limits, free of collision."""

from __future__ import annotations

from dataclasses import dataclass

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
    rejected: list[list[Contact]]  # for each IK solution that collides, what it hits

    @property
    def reachable(self) -> bool:
        return bool(self.solutions)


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
    collide are rejected with their contacts. Each task's seeds are its own (its index in the
    part), so a task has the same solutions whichever others are solved with it."""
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
                rejected=[
                    world.collisions(q) for q, ok in zip(candidates, mask, strict=True) if not ok
                ],
            )
        )
    return out
