"""Joint-space motion planning between two configurations: RRT-Connect in the compiled
checker, or OMPL's planners.

Two checks of a straight joint-space motion: the discrete one, states ``resolution`` apart
through ``CollisionWorld.valid_mask`` as one batch (OMPL calls back into Python per motion,
so one batch per motion, not one callback per state), and the certificate
(``robots.certify``), which proves the segment free between those states from clearances
and a bound on how far the robot moves. The direct segment tried before any planner runs and
every path returned pass both, segment by segment, so a returned path is collision-free at
any resolution. The search itself checks discretely; only when its path fails the
certificate does a second search certify every motion it accepts.

RRT-Connect (the default) runs inside the compiled checker (robots/native/statecheck.cpp):
search, restarts, certificate and shortcuts in one C++ call, every motion checked there with
no Python call per state or per motion; its random numbers come from the request's seed
alone. The other planners (and RRT-Connect with intermediate states, or on a world without
the compiled checker) are OMPL's, a Python callback per motion.

OMPL's random numbers come from one process-wide seed generator that hands each new
sampler a seed; re-seeding it before each search makes the same request with the same seed
give the same path in a long-running process. Searches in one process therefore take turns
(a lock); the service runs each request in a worker process anyway.
OMPL objects live only inside ``plan_motion``: nanobind reports objects that outlive the
interpreter as leaks.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from robots.cell import RESOLUTION_BOUNDS, Planning
from robots.certify import certify
from robots.collision import CollisionWorld, Contact

# The planners tests/test_motion.py exercises. The asymptotically optimal ones (PRMstar,
# BITstar, InformedRRTstar) and PRM use the whole time limit, improving the path.
PLANNERS = {
    "RRTConnect": og.RRTConnect,
    "RRT": og.RRT,
    "PRM": og.PRM,
    "PRMstar": og.PRMstar,
    "BITstar": og.BITstar,
    "InformedRRTstar": og.InformedRRTstar,
}

ou.setLogLevel(ou.LOG_WARN)
_SEEDING = threading.Lock()  # the seed generator is process-wide: one planner set up at a time

MAX_TIME_LIMIT = 3600.0  # s: a longer limit is a typo (1e9 s), not a plan anyone waits for
MAX_SEED = 2**32 - 1  # OMPL seeds are 32-bit
# Chosen on tests/bench/bench_clutter.py (docs/benchmarks/clutter.md): OMPL's default
# RRTConnect range (a fifth of the space's extent, 2–3 rad for the arms here) misses narrow
# passages in clutter that 1 rad steps find.
DEFAULT_RANGE = 1.0
COARSE = 8  # discrete checks: every 8th state first, the rest only if those are free
# Planners that stop at their first path restart after this many motion checks, then twice
# as many, ... (see _restarts); chosen on tests/bench/bench_clutter.py.
RESTARTING = ("RRTConnect", "RRT")
RESTART_CHECKS = 400
# Random shortcuts the compiled RRT-Connect tries after its vertex reduction: on
# tests/bench/bench_clutter.py's problems 10 cost a third less CPU than 30 for paths as short.
SHORTCUTS = 10


class MotionStatus(StrEnum):
    SUCCESS = "success"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    START_OUT_OF_BOUNDS = "start_out_of_bounds"
    GOAL_OUT_OF_BOUNDS = "goal_out_of_bounds"
    NO_SOLUTION = "no_solution"  # nothing found within the time limit


@dataclass(frozen=True)
class MotionOptions:
    """How to plan one motion. Planner parameters a planner lacks are ignored by it."""

    planner: str = "RRTConnect"
    time_limit: float = 1.0  # s for the search; simplification has its own budget
    seed: int = 1
    resolution: float = 0.02  # rad: the largest joint step between two discretely checked states
    try_direct: bool = True
    simplify: bool = True
    range: float | None = DEFAULT_RANGE  # rad: longest tree step (RRT*); None: OMPL's default
    goal_bias: float = 0.05  # share of samples drawn at the goal (RRT, InformedRRTstar)
    intermediate_states: bool = False  # keep the states inside each tree step (RRT family)
    simplify_time: float = 0.5  # s: budget for simplification, checked between its passes

    @classmethod
    def from_planning(cls, planning: Planning, **overrides) -> MotionOptions:
        """A cell file's ``planning`` section, then ``overrides``, over the defaults."""
        return cls(**{**planning.model_dump(exclude_none=True), **overrides})

    def __post_init__(self) -> None:
        problems = []
        if self.planner not in PLANNERS:
            problems.append(f"planner: unknown {self.planner!r}; known: {', '.join(PLANNERS)}")
        for name, top in (("time_limit", MAX_TIME_LIMIT), ("simplify_time", MAX_TIME_LIMIT)):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 < value <= top):
                problems.append(f"{name}: must be in (0, {top:g}] seconds, got {value!r}")
        low, high = RESOLUTION_BOUNDS
        if not (math.isfinite(self.resolution) and low <= self.resolution <= high):
            problems.append(
                f"resolution: must be in [{low:g}, {high:g}] rad, got {self.resolution!r}"
            )
        if self.range is not None and not (math.isfinite(self.range) and self.range > 0):
            problems.append(f"range: must be a positive number of radians, got {self.range!r}")
        if not (math.isfinite(self.goal_bias) and 0 <= self.goal_bias <= 1):
            problems.append(f"goal_bias: must be in [0, 1], got {self.goal_bias!r}")
        if not 1 <= self.seed <= MAX_SEED:
            problems.append(f"seed: must be in [1, {MAX_SEED}] (OMPL rejects 0), got {self.seed}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class MotionResult:
    """A planned motion or why there is none.

    ``planning_time`` is the search: OMPL's solve, or for ``planner == "direct"`` the checks
    of the straight segment; ``simplify_time`` the simplification; ``total_time`` all of
    ``plan_motion`` (end checks, search, simplification, the final certificate).
    """

    status: MotionStatus
    path: np.ndarray | None  # (K, nq) waypoints from start to goal
    planner: str  # "direct" when the straight segment was free
    planning_time: float = 0.0
    simplify_time: float = 0.0
    contacts: tuple[Contact, ...] = field(default=())
    detail: str = ""  # for an end out of bounds: which joint and its limits
    total_time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status is MotionStatus.SUCCESS

    def describe(self) -> str:
        what = self.status.value.replace("_", " ")
        if self.contacts:
            return f"{what}: {', '.join(map(str, self.contacts))}"
        return f"{what}: {self.detail}" if self.detail else what


def densify(path: np.ndarray, resolution: float) -> np.ndarray:
    """The polyline through ``path`` with no joint moving more than ``resolution`` per step."""
    path = np.atleast_2d(path)
    delta = np.diff(path, axis=0)  # one array expression: a timed path has thousands of pieces
    steps = np.maximum(1, np.ceil(np.max(np.abs(delta), axis=1, initial=0.0) / resolution))
    steps = steps.astype(int)
    piece = np.repeat(np.arange(len(delta)), steps)
    k = np.arange(1, len(piece) + 1) - np.repeat(np.cumsum(steps) - steps, steps)
    fraction = np.where(k == steps[piece], 1.0, k * (1.0 / steps[piece]))  # as np.linspace
    return np.concatenate([path[:1], path[piece] + fraction[:, None] * delta[piece]])


def path_is_free(world: CollisionWorld, path: np.ndarray, resolution: float) -> bool:
    """Free at states ``resolution`` apart (not between them: see ``path_is_certified``)."""
    return bool(np.all(world.valid_mask(densify(path, resolution))))


def path_is_certified(world: CollisionWorld, path: np.ndarray, resolution: float) -> bool:
    """Free everywhere along the polyline: the discrete check, then each segment certified.

    The discrete check tries every ``COARSE``-th state first: most colliding motions are
    refused there at a fraction of the cost of the whole batch.
    """
    return _discrete_free(world, path, resolution) and all(
        certify(world, a, b) for a, b in itertools.pairwise(np.atleast_2d(path))
    )


def _discrete_free(world: CollisionWorld, path: np.ndarray, resolution: float) -> bool:
    if world.native is not None:  # the same states, in the same order, in one C++ call
        return world.native.path_free(np.atleast_2d(path), resolution, COARSE)
    dense = densify(path, resolution)
    coarse = np.zeros(len(dense), dtype=bool)
    coarse[::COARSE] = True
    return bool(np.all(world.valid_mask(dense[coarse]))) and bool(
        np.all(world.valid_mask(dense[~coarse]))
    )


def plan_motion(
    world: CollisionWorld, start: np.ndarray, goal: np.ndarray, options: MotionOptions
) -> MotionResult:
    """A certified collision-free joint path from ``start`` to ``goal``, or why there is none.

    Raises ValueError naming ``start`` or ``goal`` when one is not ``nq`` finite numbers.
    """
    began = time.perf_counter()
    robot = world.robot
    ends = {"start": _joints(start, robot.nq, "start"), "goal": _joints(goal, robot.nq, "goal")}
    for which, q in ends.items():
        outside = _outside(robot, q, which)
        if outside:
            status = MotionStatus[f"{which.upper()}_OUT_OF_BOUNDS"]
            return MotionResult(status, None, options.planner, detail=outside)
        if not world.is_valid(q):
            # No contact by python-fcl: within the compiled checker's margin of one, the
            # closest pair then says where.
            contacts = world.collisions(q) or [world.clearance(q)]
            return MotionResult(
                MotionStatus[f"{which.upper()}_IN_COLLISION"],
                None,
                options.planner,
                contacts=tuple(contacts),
            )
    start, goal = ends["start"], ends["goal"]
    if options.try_direct:
        direct = np.array([start, goal])
        if path_is_certified(world, direct, options.resolution):
            spent = time.perf_counter() - began
            return MotionResult(MotionStatus.SUCCESS, direct, "direct", spent, total_time=spent)
    if (
        world.native is not None
        and options.planner == "RRTConnect"
        and not options.intermediate_states
    ):
        result = _plan_native(world, start, goal, options)
    else:
        result = _plan_with_ompl(world, start, goal, options)
    return _with_total(result, time.perf_counter() - began)


def _joints(q, nq: int, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (nq,):
        raise ValueError(f"{name}: expected {nq} joint positions, got shape {q.shape}")
    bad = np.flatnonzero(~np.isfinite(q))
    if len(bad):
        raise ValueError(f"{name}[{int(bad[0])}]: must be a finite number, got {q[bad[0]]}")
    return q


def _outside(robot, q: np.ndarray, name: str, tol: float = 1e-9) -> str:
    """Which joint of ``q`` is outside its limits, as a person reads it; '' if none."""
    out = np.flatnonzero((q < robot.lower - tol) | (q > robot.upper + tol))
    if not len(out):
        return ""
    i = int(out[0])
    return (
        f"{name}[{i}] ({robot.joint_names[i]}) = {q[i]:.6g} outside "
        f"[{robot.lower[i]:.6g}, {robot.upper[i]:.6g}]"
    )


def _with_total(result: MotionResult, total: float) -> MotionResult:
    return MotionResult(
        result.status,
        result.path,
        result.planner,
        result.planning_time,
        result.simplify_time,
        result.contacts,
        result.detail,
        total,
    )


def _plan_native(
    world: CollisionWorld, start: np.ndarray, goal: np.ndarray, options: MotionOptions
) -> MotionResult:
    """RRT-Connect in the compiled checker, one call: OMPL's search with the same range,
    restarts and discrete motion checks (lazy: a tree motion's coarse states as it grows,
    the rest only where the vertex-reduced path keeps it), nine samples in ten drawn within
    1 rad of the start-goal range of each joint (statecheck.cpp's kNearMargin; the tenth
    anywhere in the planning box), then ``SHORTCUTS`` random
    shortcuts (discrete), the short path certified segment by segment, else the search's
    own, else a search that certifies every motion it accepts."""
    assert world.native is not None
    low, high = _planning_box(world.robot.lower, world.robot.upper, start, goal)
    step = options.range if options.range is not None else 0.2 * float(np.linalg.norm(high - low))
    path, planning_time, simplify_time, detail = world.native.plan(
        start,
        goal,
        low,
        high,
        step,
        options.resolution,
        COARSE,
        options.seed,
        RESTART_CHECKS,
        options.time_limit,
        options.simplify_time if options.simplify else 0.0,
        SHORTCUTS,
    )
    if not len(path):
        return MotionResult(
            MotionStatus.NO_SOLUTION, None, options.planner, planning_time, detail=detail
        )
    path[0], path[-1] = start, goal
    return MotionResult(MotionStatus.SUCCESS, path, options.planner, planning_time, simplify_time)


def _plan_with_ompl(
    world: CollisionWorld, start: np.ndarray, goal: np.ndarray, options: MotionOptions
) -> MotionResult:
    """Searches with discrete motion checks, the path then certified; only where that fails,
    searches in what is left of the time limit that certify every motion they accept.

    Certifying costs more than the discrete check, and most motions a search accepts never
    reach its path; the path found discretely is nearly always certified as it is.
    OMPL runs under the seeding lock: its samplers are made, and seeded, as a search begins.
    """
    deadline = time.perf_counter() + options.time_limit
    with _SEEDING:
        fast = _restarts(world, start, goal, options, False, deadline)
        found = fast.path if fast.ok else None
        if found is None or path_is_certified(world, found, options.resolution):
            return fast
        if time.perf_counter() >= deadline:
            detail = "the path found is not free between its checks and no time is left"
            return MotionResult(MotionStatus.NO_SOLUTION, None, options.planner, detail=detail)
        strict = _restarts(world, start, goal, options, True, deadline)
    status, path, detail = strict.status, strict.path, ""
    if strict.ok and path is not None and not path_is_certified(world, path, options.resolution):
        # Every motion in it passed the certificate; this guards against OMPL changing a
        # path behind the validator (a bug to report, never a path to return).
        status, path, detail = MotionStatus.NO_SOLUTION, None, "path failed certification"
    return MotionResult(
        status,
        path,
        options.planner,
        fast.planning_time + strict.planning_time,
        fast.simplify_time + strict.simplify_time,
        detail=detail,
    )


def _restarts(
    world: CollisionWorld,
    start: np.ndarray,
    goal: np.ndarray,
    options: MotionOptions,
    certified: bool,
    deadline: float,
) -> MotionResult:
    """Planners that stop at their first path (RRTConnect, RRT) start afresh, from a seed of
    their own, after ``RESTART_CHECKS`` motion checks, then twice as many, and so on.

    Their times to a path in clutter are heavy-tailed: a tree that went astray seldom
    recovers, a new one often succeeds at once. Counting checks, not seconds, keeps the
    result reproducible; only the deadline depends on the machine.
    """
    budget = RESTART_CHECKS if options.planner in RESTARTING else math.inf
    spent = 0.0
    for attempt in itertools.count():
        reseed((options.seed - 1 + attempt * 7919) % MAX_SEED + 1)
        result = _search(world, start, goal, options, certified, budget, deadline)
        spent += result.planning_time
        if result.ok or time.perf_counter() >= deadline:
            break
        budget *= 2
    return MotionResult(result.status, result.path, options.planner, spent, result.simplify_time)


def _search(
    world: CollisionWorld,
    start: np.ndarray,
    goal: np.ndarray,
    options: MotionOptions,
    certified: bool,
    checks: float,
    deadline: float,
) -> MotionResult:
    """One OMPL search, stopped after ``checks`` motion checks or at ``deadline``."""
    robot, n = world.robot, world.robot.nq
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
    validator = _MotionValidator(info, world, options.resolution, n, certified)
    info.setMotionValidator(validator)
    a, b = space.allocState(), space.allocState()
    for i in range(n):
        a[i], b[i] = float(start[i]), float(goal[i])
    setup.setStartAndGoalStates(a, b)
    setup.setPlanner(_planner(info, options))
    began = time.perf_counter()
    if math.isinf(checks):  # PRM grows its roadmap in threads of its own: a time limit only
        setup.solve(max(deadline - began, 0.0))
    else:
        stop = ob.PlannerTerminationCondition(
            lambda: validator.calls >= checks or time.perf_counter() >= deadline
        )
        setup.solve(stop)
    planning_time = time.perf_counter() - began
    if not setup.haveExactSolutionPath():
        return MotionResult(MotionStatus.NO_SOLUTION, None, options.planner, planning_time)
    solution = setup.getSolutionPath()
    simplify_time = 0.0
    if options.simplify:
        began = time.perf_counter()
        simplify_path(setup.getPathSimplifier(), solution, options.simplify_time)
        simplify_time = time.perf_counter() - began
    path = np.array([_array(solution.getState(k), n) for k in range(solution.getStateCount())])
    path[0], path[-1] = start, goal
    return MotionResult(MotionStatus.SUCCESS, path, options.planner, planning_time, simplify_time)


def _planner(info: ob.SpaceInformation, options: MotionOptions) -> ob.Planner:
    planner = PLANNERS[options.planner](info)
    if options.range is not None and hasattr(planner, "setRange"):
        planner.setRange(options.range)
    if hasattr(planner, "setGoalBias"):
        planner.setGoalBias(options.goal_bias)
    if hasattr(planner, "setIntermediateStates"):
        planner.setIntermediateStates(options.intermediate_states)
    return planner


def reseed(seed: int) -> None:
    """Re-seed OMPL's seed generator: every sampler made after this draws from ``seed``.

    OMPL logs an error when the generator has been used before (samplers that already exist
    keep their streams, which is what it warns about); none exist here, so it is silenced.
    """
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(seed)
    finally:
        ou.setLogLevel(ou.LOG_WARN)


class _MotionValidator(ob.MotionValidator):
    """A motion is valid when its states ``resolution`` apart are free (one batch) and, if
    ``certified``, the segment between them is certified free."""

    def __init__(
        self,
        info: ob.SpaceInformation,
        world: CollisionWorld,
        resolution: float,
        n: int,
        certified: bool,
    ):
        super().__init__(info)
        self.world, self.resolution, self.n = world, resolution, n
        self.check = path_is_certified if certified else _discrete_free
        self.calls = 0

    def checkMotion(self, s1, s2, *_) -> bool:
        self.calls += 1
        ends = np.array([_array(s1, self.n), _array(s2, self.n)])
        return self.check(self.world, ends, self.resolution)


def simplify_path(simplifier: og.PathSimplifier, path: og.PathGeometric, budget: float) -> None:
    """Vertex reduction, rope shortcutting, then reduction again, while the budget lasts.

    OMPL's full ``simplify`` adds B-spline smoothing and costs several times more; the time
    parameterization smooths the path anyway.
    """
    deadline = time.perf_counter() + budget
    for step in (simplifier.reduceVertices, simplifier.ropeShortcutPath, simplifier.reduceVertices):
        if time.perf_counter() >= deadline:
            return
        step(path)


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
