"""One motion query from a scene file: a robot and obstacles (a part and tools optional).

What ``cellseq plan-motion`` runs: the scene's ``planning`` section, then the caller's
overrides, as the options; the path returned is certified collision-free (robots.motion).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robots.bodies import environment_bodies
from robots.cell import load_cell
from robots.collision import CollisionWorld
from robots.motion import MotionOptions, plan_motion
from robots.robot import Robot, load_robot
from robots.timing import TimingError, time_parameterize


def run_query(
    scene: Path,
    start: Sequence[float],
    goal: Sequence[float],
    tool: str | None,
    overrides: dict,
    timed: bool = False,
) -> dict:
    """Plan from ``start`` to ``goal`` in ``scene``; the JSON-ready result, with ``timed``
    also the path timed by TOPPRA within the robot's limits (as gRPC PlanMotion answers).

    Raises CellError for a bad scene file and ValueError (naming the field) for bad ends,
    an unknown tool or out-of-range options.
    """
    cell = load_cell(scene, scene=True)
    robot = load_robot(cell)
    tools = [t.name for t in cell.tools]
    if tool is not None and tool not in tools:
        raise ValueError(f"--tool: unknown {tool!r}; the scene's tools: {', '.join(tools) or '-'}")
    world = CollisionWorld(robot, tool, environment_bodies(cell), cell)
    options = MotionOptions.from_planning(
        cell.planning, **{k: v for k, v in overrides.items() if v is not None}
    )
    result = plan_motion(world, np.asarray(start, float), np.asarray(goal, float), options)
    found = {
        "ok": result.ok,
        "status": result.status.value,
        "message": "" if result.ok else result.describe(),
        "planner": result.planner,
        "joints": robot.joint_names,
        "path": None if result.path is None else result.path.tolist(),
        "planning_time": result.planning_time,
        "simplify_time": result.simplify_time,
        "total_time": result.total_time,
        "options": dataclasses.asdict(options),  # as planned: scene section, then overrides
    }
    if timed and result.ok:
        found.update(_timed(robot, result.path))
    return found


def _timed(robot: Robot, path: np.ndarray) -> dict:
    """The path timed (its samples and duration) and the seconds the timing took; a path
    the timing cannot follow is a failed query, as gRPC's PLANNING_FAILED."""
    began = time.perf_counter()
    try:
        trajectory = time_parameterize(robot, path)
    except TimingError as e:
        return {"ok": False, "status": "timing_failed", "message": f"timing: {e}"}
    return {
        "timing_time": time.perf_counter() - began,
        "trajectory": {
            "duration": trajectory.duration,
            "t": trajectory.t.tolist(),
            "q": trajectory.q.tolist(),
            "qd": trajectory.qd.tolist(),
            "qdd": trajectory.qdd.tolist(),
        },
    }
