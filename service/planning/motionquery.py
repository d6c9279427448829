"""One motion query from a scene file: a robot and obstacles (a part and tools optional).

What ``cellseq plan-motion`` runs: the scene's ``planning`` section, then the caller's
overrides, as the options; the path returned is certified collision-free (robots.motion).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from robots.bodies import environment_bodies
from robots.cell import load_cell
from robots.collision import CollisionWorld
from robots.motion import MotionOptions, plan_motion
from robots.robot import load_robot


def parse_joints(text: str, field: str) -> np.ndarray:
    """Comma-separated joint values; ValueError naming ``field`` for anything else."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as e:
        raise ValueError(f"{field}: expected comma-separated numbers, got {text!r}") from e
    bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"{field}[{bad[0]}]: must be a finite number")
    return np.array(values)


def run_query(
    scene: Path, start: np.ndarray, goal: np.ndarray, tool: str | None, overrides: dict
) -> dict:
    """Plan from ``start`` to ``goal`` in ``scene``; the JSON-ready result.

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
    result = plan_motion(world, start, goal, options)
    return {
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
