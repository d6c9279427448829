"""The cell plan: for a task order, every motion home → task 1 → … → task N → home, timed.

Per task: the IK solution is chosen (among the collision-free ones whose straight approach
works) so that joint travel between the task poses over the whole order is least (a Viterbi
pass over the solutions; an approach is computed only for a solution the pass picks); the
robot comes down a straight line along the normal from ``standoff`` above the task and goes
back up the same line (the approach's timed motion reversed in time). Between tasks, OMPL
plans the transit. A tool change happens at home: the robot returns there, dwells
``tool_change_time`` seconds, and leaves with the next tool.

Every other motion is timed by TOPPRA and the timed curve is checked again for collision: the
smooth spline may leave the checked polyline. Where it collides, the path is densified
(the spline then hugs the polyline) and retimed.

With a view taker (``service.planning.activeviews``), a task or transit the worlds refuse is not
given up at once: the view taker may move the robot to look (view segments in the plan), rebuild the
worlds from what it saw, and the planning resumes from where the robot then stands.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from robots.cartesian import approach_path
from robots.cell import Cell
from robots.collision import CollisionWorld
from robots.kinematics import task_target
from robots.motion import MotionOptions, densify, plan_motion
from robots.reachability import reach_tasks, worlds_for
from robots.robot import Robot
from robots.timing import Timer
from robots.trajectory import Trajectory
from robots.validation import Segment
from service.planning.progress import planned, report

# Densify-and-retime spacings (rad) tried in turn when the timed curve leaves free space.
RETIME_SPACINGS = (0.1, 0.03, 0.01)
TRANSIT_ATTEMPTS = 3


@dataclass(frozen=True)
class PlanOptions:
    motion: MotionOptions = field(default_factory=MotionOptions)
    standoff: float = 0.05  # m above the task where the straight approach starts
    dt: float = 0.004  # s between stored trajectory samples
    torque_limits: bool = True
    tool_change_time: float = 4.0  # s at home per tool change


@dataclass(frozen=True)
class PlannedSegment:
    segment: Segment
    planner: str  # OMPL planner, "direct", "linear" (approach/retreat) or "dwell"
    planning_time: float = 0.0
    timing_time: float = 0.0
    retimes: int = 0


@dataclass(frozen=True)
class CellPlan:
    cell: str
    part: str
    robot: str
    joints: list[str]
    order: list[str]
    segments: list[PlannedSegment]

    @property
    def cycle_time(self) -> float:
        return sum(s.segment.trajectory.duration for s in self.segments)

    @property
    def planning_time(self) -> float:
        return sum(s.planning_time for s in self.segments)

    @property
    def timing_time(self) -> float:
        return sum(s.timing_time for s in self.segments)


class PlanningError(RuntimeError):
    """The order cannot be planned; the message says which task or motion and why."""


class TaskUnreachable(PlanningError):
    """A task the robot cannot reach: no collision-free IK solution, or none with a straight
    approach and retreat along its normal (gRPC's NO_IK_SOLUTION)."""


class ViewTaker(Protocol):
    """Looks where the worlds block a motion (``service.planning.activeviews.ActiveViews``):
    appends the view motions to the builder and gives it the worlds rebuilt from what it saw; False
    when it has nothing (more) to look at."""

    def reveal_motion(self, builder: _Builder, goal: np.ndarray, name: str) -> bool: ...

    def reveal_tasks(self, builder: _Builder, tasks: list[str]) -> bool: ...


def plan_cell(
    robot: Robot,
    cell: Cell,
    order: list[str],
    options: PlanOptions | None = None,
    worlds: dict[str, CollisionWorld] | None = None,
    views: ViewTaker | None = None,
) -> CellPlan:
    """Plan and time the whole order in ``worlds`` (default: the cell as CAD knows it),
    letting ``views`` look where they block a task or a transit."""
    options = options or PlanOptions()
    tasks = {t.id: t for t in cell.part.tasks}
    unknown = [t for t in order if t not in tasks]
    if unknown:
        raise ValueError(f"order: unknown task ids {unknown}")
    builder = _Builder(
        robot, worlds or worlds_for(robot, cell), options, tool=tasks[order[0]].tool, views=views
    )
    chosen = _chosen_approaches(robot, cell, builder, order, options.standoff, views)
    report("planning", 0, len(order))
    for k, (task_id, path) in enumerate(zip(order, chosen, strict=True)):
        tool = tasks[task_id].tool
        if tool != builder.tool:
            builder.transit(robot.home, "home")
            builder.tool_change(tool)
        builder.transit(path[0], f"above:{task_id}")
        builder.add("approach", f"above:{task_id}", task_id, path, "linear")
        builder.retrace("retreat", f"above:{task_id}", path[::-1])
        report("planning", k + 1, len(order))
    builder.transit(robot.home, "home")
    return CellPlan(
        cell.name, cell.part.id, robot.name, robot.joint_names, list(order), builder.segments
    )


def plan_transit(
    robot: Robot,
    worlds: dict[str, CollisionWorld],
    tool: str,
    start: tuple[str, np.ndarray],
    goal: tuple[str, np.ndarray],
    options: PlanOptions,
) -> PlannedSegment:
    """One transit, planned, timed and re-checked as in a cell plan: (name, q) at each end."""
    segments = plan_transit_looking(robot, worlds, tool, start, goal, options)
    if len(segments) != 1:
        raise PlanningError(f"transit {start[0]} -> {goal[0]}: start and goal are the same")
    return segments[0]


def plan_transit_looking(
    robot: Robot,
    worlds: dict[str, CollisionWorld],
    tool: str,
    start: tuple[str, np.ndarray],
    goal: tuple[str, np.ndarray],
    options: PlanOptions,
    views: ViewTaker | None = None,
) -> list[PlannedSegment]:
    """A transit as in a cell plan, with the view motions ``views`` took on the way first."""
    builder = _Builder(robot, worlds, options, tool=tool, views=views)
    builder.at, builder.q = start[0], np.asarray(start[1], dtype=float).copy()
    builder.transit(np.asarray(goal[1], dtype=float), goal[0])
    return builder.segments


def replan_transit(
    robot: Robot, worlds: dict[str, CollisionWorld], planned: PlannedSegment, options: PlanOptions
) -> PlannedSegment:
    """The same transit (same ends, same tool) planned and timed again in ``worlds``."""
    seg = planned.segment
    if seg.kind != "transit":
        raise ValueError(f"only transits are replanned alone, not {seg.kind}")
    ends = (seg.start, seg.trajectory.q[0]), (seg.end, seg.trajectory.q[-1])
    return plan_transit(robot, worlds, seg.tool, *ends, options)


def _chosen_approaches(
    robot: Robot,
    cell: Cell,
    builder: _Builder,
    order: list[str],
    standoff: float,
    views: ViewTaker | None,
) -> list[np.ndarray]:
    """Per task of ``order``, the joint path of its straight approach, for the IK solutions
    (collision-free, approach working) whose joint travel over the order is least.

    The approach of a solution is computed only once the travel picks it (most solutions are
    never picked); one that fails drops its solution and the travel is chosen again. Tasks
    with no solution left are looked at by ``views`` (from home, before the first task)."""
    candidates: dict[str, list[_Candidate]] = {}
    pending = list(dict.fromkeys(order))
    while True:
        blocked = _solve_tasks(robot, cell, builder.worlds, pending, candidates)
        reached = [t for t in order if t not in blocked]
        chosen, stuck = _least_travel(robot, cell, builder.worlds, reached, candidates, standoff)
        blocked |= stuck  # all the tasks views may open, in one look
        if not blocked:
            return chosen
        if views is None or not views.reveal_tasks(builder, list(blocked)):
            raise TaskUnreachable(next(iter(blocked.values())))
        pending = list(blocked)


@dataclass(eq=False)  # one candidate is itself only: removed by identity, not by its arrays
class _Candidate:
    """A collision-free IK solution of a task, and its straight approach once computed."""

    q: np.ndarray
    path: np.ndarray | None = None


def _solve_tasks(
    robot: Robot,
    cell: Cell,
    worlds: dict[str, CollisionWorld],
    tasks: list[str],
    candidates: dict[str, list[_Candidate]],
) -> dict[str, str]:
    """The collision-free IK solutions of ``tasks`` into ``candidates``; the tasks with none,
    each with why."""
    report("IK", 0, len(tasks))
    reach = {r.task: r for r in reach_tasks(robot, cell, worlds, tasks=tasks)}
    blocked = {}
    for task_id in tasks:  # in the order's order: the first blocked is the one reported
        r = reach[task_id]
        candidates[task_id] = [_Candidate(q) for q in r.solutions]
        if not r.reachable:
            why = "; ".join(str(c) for c in r.rejected[0]) if r.rejected else "no IK solution"
            blocked[task_id] = f"task {task_id}: unreachable ({why})"
    report("IK", len(tasks), len(tasks))
    return blocked


def _least_travel(
    robot: Robot,
    cell: Cell,
    worlds: dict[str, CollisionWorld],
    order: list[str],
    candidates: dict[str, list[_Candidate]],
    standoff: float,
) -> tuple[list[np.ndarray], dict[str, str]]:
    """The approaches of the candidates of least joint travel between task poses, picked
    again while a picked one has no straight approach; and the tasks whose every candidate
    failed, each with why (then no approaches)."""
    tasks = {t.id: t for t in cell.part.tasks}
    blocked: dict[str, str] = {}
    while True:
        left = [t for t in order if t not in blocked]
        if not left:
            return [], blocked
        tools = [tasks[t].tool for t in left]
        picks = _viterbi(robot.home, tools, [[c.q for c in candidates[t]] for t in left])
        failed = False
        for task_id, k in zip(left, picks, strict=True):
            pick = candidates[task_id][k]
            if pick.path is not None:
                continue
            x_axis = task_target(cell, tasks[task_id]).x_axis
            move = approach_path(worlds[tasks[task_id].tool], pick.q, standoff, x_axis)
            if move.ok:
                pick.path = move.path
                continue
            failed = True  # the travel changes with the pick gone: chosen again
            candidates[task_id].remove(pick)
            if not candidates[task_id]:
                blocked[task_id] = f"task {task_id}: no straight approach works ({move.reason})"
        if not failed:
            if blocked:
                return [], blocked
            return [candidates[t][k].path for t, k in zip(left, picks, strict=True)], {}


def _viterbi(home: np.ndarray, tools: list[str], options: list[list[np.ndarray]]) -> list[int]:
    """Per task the index of the option minimising total joint travel from home, through one
    option per task, back home (tool changes go through home)."""

    def hop(a: np.ndarray, b: np.ndarray, change: bool) -> float:
        return float(
            np.linalg.norm(a - home) + np.linalg.norm(home - b) if change else np.linalg.norm(a - b)
        )

    cost = [np.array([hop(home, p, False) for p in options[0]])]
    back: list[np.ndarray] = []
    for k in range(1, len(options)):
        change = tools[k] != tools[k - 1]
        step = np.array([[hop(a, b, change) for b in options[k]] for a in options[k - 1]])
        total = cost[-1][:, None] + step
        back.append(np.argmin(total, axis=0))
        cost.append(total.min(axis=0))
    final = cost[-1] + np.array([hop(p, home, False) for p in options[-1]])
    pick = [int(np.argmin(final))]
    for b in reversed(back):
        pick.append(int(b[pick[-1]]))
    return pick[::-1]


class _Builder:
    """Appends timed segments, tracking where the robot is and which tool it holds."""

    def __init__(
        self,
        robot: Robot,
        worlds: dict[str, CollisionWorld],
        options: PlanOptions,
        tool: str,
        views: ViewTaker | None = None,
    ):
        self.robot, self.worlds, self.options, self.tool = robot, worlds, options, tool
        self.views = views
        self.timer = Timer(robot, options.torque_limits)  # its constraints built once
        self.q, self.at = robot.home.copy(), "home"
        self.segments: list[PlannedSegment] = []

    def transit(self, goal: np.ndarray, name: str) -> None:
        """A motion from where the robot is to ``goal`` (a place called ``name``); where the
        worlds refuse it, the view taker may look and the motion is tried again from the
        view."""
        while True:
            try:
                return self._transit(goal, name)
            except PlanningError:
                if self.views is None or not self.views.reveal_motion(self, goal, name):
                    raise

    def _transit(self, goal: np.ndarray, name: str) -> None:
        """An OMPL motion from where the robot is to ``goal``.

        A path OMPL checked at its resolution can still graze an obstacle between two checked
        states; the timed check then finds it and no densifying helps, so the motion is
        planned again (OMPL's random stream has moved on) up to TRANSIT_ATTEMPTS times.
        """
        if np.allclose(goal, self.q, atol=1e-9):
            self.at = name
            return
        for attempt in range(TRANSIT_ATTEMPTS):
            result = plan_motion(self.worlds[self.tool], self.q, goal, self.options.motion)
            if not result.ok:
                raise PlanningError(
                    f"transit {self.at} -> {name} with {self.tool}: {result.describe()}"
                )
            try:
                self.add(
                    "transit",
                    self.at,
                    name,
                    result.path,
                    result.planner,
                    result.planning_time + result.simplify_time,
                )
                return
            except PlanningError:
                if attempt == TRANSIT_ATTEMPTS - 1:
                    raise

    def tool_change(self, tool: str) -> None:
        zeros = np.zeros((2, len(self.q)))
        still = Trajectory(
            np.array([0.0, self.options.tool_change_time]), np.array([self.q, self.q]), zeros, zeros
        )
        self.segments.append(
            PlannedSegment(Segment("tool_change", "home", "home", tool, still), "dwell")
        )
        planned(self.segments[-1])
        self.tool = tool

    def add(
        self,
        kind: str,
        start: str,
        end: str,
        path: np.ndarray,
        planner: str,
        planning_time: float = 0.0,
    ) -> None:
        """Time ``path`` and append it; the robot is then at its last configuration."""
        began = time.perf_counter()
        trajectory, retimes = self._timed(path)
        timing_time = time.perf_counter() - began
        segment = Segment(kind, start, end, self.tool, trajectory)
        self.segments.append(PlannedSegment(segment, planner, planning_time, timing_time, retimes))
        planned(self.segments[-1])
        self.q, self.at = path[-1].copy(), end

    def retrace(self, kind: str, end: str, path: np.ndarray) -> None:
        """The last segment's motion backwards, to ``end`` along ``path`` (its path reversed):
        its trajectory reversed in time, not timed again. The velocity and acceleration limits
        are symmetric and the joint torques do not change when every velocity flips sign (the
        velocity terms are quadratic in it), so the reversed motion keeps every limit and is as
        fast, up to TOPPRA's discretization: timed anew, each of the UR5 plate's 24 retreats took
        its approach's duration to 1e-11 s, and a third of the plan's timing time. It is checked
        in the world as every timed motion is; where the check refuses it (round-off), ``path``
        is timed anew."""
        last = self.segments[-1]
        began = time.perf_counter()
        back = last.segment.trajectory.reversed()
        world, resolution = self.worlds[self.tool], self.options.motion.resolution
        if not np.all(world.valid_mask(densify(back.q, resolution))):
            return self.add(kind, self.at, end, path, last.planner)
        segment = Segment(kind, self.at, end, self.tool, back)
        spent = time.perf_counter() - began
        self.segments.append(PlannedSegment(segment, last.planner, 0.0, spent, last.retimes))
        planned(self.segments[-1])
        self.q, self.at = path[-1].copy(), end

    def _timed(self, path: np.ndarray) -> tuple[Trajectory, int]:
        world, resolution = self.worlds[self.tool], self.options.motion.resolution
        denser = (densify(path, spacing) for spacing in RETIME_SPACINGS)  # made when needed
        for retimes, candidate in enumerate(itertools.chain([path], denser)):
            trajectory = self.timer(candidate, self.options.dt)
            if np.all(world.valid_mask(densify(trajectory.q, resolution))):
                return trajectory, retimes
        raise PlanningError(
            f"the timed motion from {self.at} with {self.tool} leaves free space even densified"
        )
