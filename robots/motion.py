"""Joint-space motion planning between two configurations with OMPL, checked by python-fcl.

OMPL calls back into Python for every state and motion it checks, so motions are checked as
one batch each: the straight joint-space segment is cut so that no joint moves more than
``resolution`` between checked states, and the whole set goes through
``CollisionWorld.valid_mask`` at once. The same check decides the direct connection tried
before any planner runs (most transit motions in an open cell need none).

OMPL objects live only inside ``plan_motion``: nanobind reports objects that outlive the
interpreter as leaks.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from robots.collision import CollisionWorld, Contact

# The planners tests/test_motion.py exercises. The asymptotically optimal ones (PRMstar,
# BITstar, InformedRRTstar) and PRM use the whole time limit, improving the path.
PLANNERS = {
    "RRTConnect": og.RRTConnect,
    "PRM": og.PRM,
    "PRMstar": og.PRMstar,
    "BITstar": og.BITstar,
    "InformedRRTstar": og.InformedRRTstar,
}

ou.setLogLevel(ou.LOG_WARN)


class MotionStatus(StrEnum):
    SUCCESS = "success"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    START_OUT_OF_BOUNDS = "start_out_of_bounds"
    GOAL_OUT_OF_BOUNDS = "goal_out_of_bounds"
    NO_SOLUTION = "no_solution"  # nothing found within the time limit


@dataclass(frozen=True)
class MotionOptions:
    planner: str = "RRTConnect"
    time_limit: float = 1.0  # seconds for the planner (simplification comes after)
    seed: int = 1
    resolution: float = 0.02  # rad: the largest joint step between two checked states
    try_direct: bool = True
    simplify: bool = True

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner: unknown {self.planner!r}; known: {', '.join(PLANNERS)}")
        if self.time_limit <= 0 or self.resolution <= 0:
            raise ValueError("time_limit and resolution must be positive")
        if self.seed < 1:
            raise ValueError("seed must be a positive integer (OMPL rejects 0)")


@dataclass(frozen=True)
class MotionResult:
    status: MotionStatus
    path: np.ndarray | None  # (K, nq) waypoints from start to goal
    planner: str  # "direct" when the straight segment was free
    planning_time: float = 0.0
    simplify_time: float = 0.0
    contacts: tuple[Contact, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return self.status is MotionStatus.SUCCESS

    def describe(self) -> str:
        what = self.status.value.replace("_", " ")
        return f"{what}: {', '.join(map(str, self.contacts))}" if self.contacts else what


def densify(path: np.ndarray, resolution: float) -> np.ndarray:
    """The polyline through ``path`` with no joint moving more than ``resolution`` per step."""
    path = np.atleast_2d(path)
    pieces = [path[:1]]
    for a, b in itertools.pairwise(path):
        steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        pieces.append(a + np.linspace(0.0, 1.0, steps + 1)[1:, None] * (b - a))
    return np.concatenate(pieces)


def path_is_free(world: CollisionWorld, path: np.ndarray, resolution: float) -> bool:
    return bool(np.all(world.valid_mask(densify(path, resolution))))


def plan_motion(
    world: CollisionWorld, start: np.ndarray, goal: np.ndarray, options: MotionOptions
) -> MotionResult:
    """A collision-free joint path from ``start`` to ``goal``, or why there is none."""
    robot = world.robot
    for q, which in ((start, "START"), (goal, "GOAL")):
        if not robot.within_limits(q):
            return MotionResult(MotionStatus[f"{which}_OUT_OF_BOUNDS"], None, options.planner)
        if not world.is_valid(q):
            contacts = tuple(world.collisions(q))
            return MotionResult(
                MotionStatus[f"{which}_IN_COLLISION"], None, options.planner, contacts=contacts
            )
    began = time.perf_counter()
    if options.try_direct and path_is_free(world, np.array([start, goal]), options.resolution):
        return MotionResult(
            MotionStatus.SUCCESS, np.array([start, goal]), "direct", time.perf_counter() - began
        )
    return _plan_with_ompl(world, start, goal, options)


def _plan_with_ompl(
    world: CollisionWorld, start: np.ndarray, goal: np.ndarray, options: MotionOptions
) -> MotionResult:
    robot, n = world.robot, world.robot.nq
    _seed_once(options.seed)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    low, high = _planning_box(robot.lower, robot.upper, start, goal)
    for i in range(n):
        bounds.setLow(i, float(low[i]))
        bounds.setHigh(i, float(high[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: world.is_valid(_array(s, n)))
    info = setup.getSpaceInformation()
    info.setMotionValidator(_BatchedMotionValidator(info, world, options.resolution, n))
    a, b = space.allocState(), space.allocState()
    for i in range(n):
        a[i], b[i] = float(start[i]), float(goal[i])
    setup.setStartAndGoalStates(a, b)
    setup.setPlanner(PLANNERS[options.planner](info))
    began = time.perf_counter()
    setup.solve(options.time_limit)
    planning_time = time.perf_counter() - began
    if not setup.haveExactSolutionPath():
        return MotionResult(MotionStatus.NO_SOLUTION, None, options.planner, planning_time)
    solution = setup.getSolutionPath()
    simplify_time = 0.0
    if options.simplify:
        began = time.perf_counter()
        _simplify(setup.getPathSimplifier(), solution)
        simplify_time = time.perf_counter() - began
    path = np.array([_array(solution.getState(k), n) for k in range(solution.getStateCount())])
    path[0], path[-1] = start, goal
    return MotionResult(MotionStatus.SUCCESS, path, options.planner, planning_time, simplify_time)


class _BatchedMotionValidator(ob.MotionValidator):
    """Checks a motion's interpolated states in one batch instead of one callback each."""

    def __init__(self, info: ob.SpaceInformation, world: CollisionWorld, resolution: float, n: int):
        super().__init__(info)
        self.world, self.resolution, self.n = world, resolution, n

    def checkMotion(self, s1, s2, *_) -> bool:
        return path_is_free(
            self.world, np.array([_array(s1, self.n), _array(s2, self.n)]), self.resolution
        )


def _simplify(simplifier: og.PathSimplifier, path: og.PathGeometric) -> None:
    """Vertex reduction, rope shortcutting, then reduction again.

    OMPL's full ``simplify`` adds B-spline smoothing and costs several times more; the time
    parameterization smooths the path anyway.
    """
    simplifier.reduceVertices(path)
    simplifier.ropeShortcutPath(path)
    simplifier.reduceVertices(path)


def _planning_box(lower, upper, start, goal) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits, cut to half a turn beyond the start-goal range of each joint.

    ±2π wrists make the space four times wider than any sensible motion needs; sampling it
    all only slows the search.
    """
    return np.maximum(lower, np.minimum(start, goal) - np.pi), np.minimum(
        upper, np.maximum(start, goal) + np.pi
    )


def _array(state, n: int) -> np.ndarray:
    return np.fromiter((state[i] for i in range(n)), dtype=float, count=n)


_seeded: list[int] = []


def _seed_once(seed: int) -> None:
    """OMPL's seed can be set once per process, before its first random number."""
    if not _seeded:
        ou.RNG.setSeed(seed)
        _seeded.append(seed)
