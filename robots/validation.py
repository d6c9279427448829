"""Simulated cell validation: replay a timed plan in the ground-truth cell.

The ground truth is the cell with its hidden obstacles, which the planner never saw. The
replay runs at ``step`` (1 ms), finer where a joint would otherwise move more than
``joint_step`` between samples. Positions and velocities between the stored samples come
from cubic Hermite interpolation of the samples' q and qd (both continuous in a TOPPRA
trajectory); accelerations, which TOPPRA makes piecewise constant in the path parameter and
so discontinuous at its grid points, and the torques that follow from them are checked at
the stored samples, where they are exact.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from robots.cell import Cell
from robots.collision import CollisionWorld
from robots.kinematics import pose_error, task_target
from robots.robot import Robot
from robots.trajectory import Trajectory

# m: clearance samples the compiled checker ranks this near the least are measured again with
# python-fcl (coal's and python-fcl's distances differ by round-off, far less than this).
RECHECK = 1e-5
# m: near samples of one world the compiled checker ranks this close to each other are one
# measurement. A pair whose distance no joint changes (the UR5's shoulder over its table,
# turning about the vertical) ties at every sample of every transit: the observed plate plan
# had 453 samples within 1e-17 m of its least, 0.36 s of python-fcl for one figure (loaded).
TIE = 1e-9
# A view is a motion to where a camera on the robot looks, ending at rest while it captures.
SEGMENT_KINDS = ("transit", "approach", "retreat", "tool_change", "view")
# The segments at a task: the straight line down to the task pose and back up. The others
# (transits, tool changes at home, views) are the motions between tasks.
AT_TASK = ("approach", "retreat")


@dataclass(frozen=True)
class Segment:
    """One timed piece of a plan; ``start``/``end`` are ``home`` or task ids."""

    kind: str
    start: str
    end: str
    tool: str
    trajectory: Trajectory


@dataclass(frozen=True)
class Tolerances:
    position: float = 1e-3  # m, TCP at the task
    angle: float = np.radians(0.5)  # rad, tool axis at the task
    limit_ratio: float = 1.01  # a limit holds when |value| / limit stays below this
    continuity: float = 1e-6  # rad, between one segment's end and the next one's start


@dataclass(frozen=True)
class CollisionEvent:
    segment: int
    t_start: float  # plan time of the first colliding sample
    t_end: float
    a: str
    b: str
    hidden: bool  # the obstacle is one the planner could not see


@dataclass(frozen=True)
class LimitCheck:
    quantity: str  # position, velocity, acceleration, torque
    worst_ratio: float  # max |value| / limit over the plan (position: 1 + excursion / range)
    joint: str
    t: float

    def holds(self, tolerance: float) -> bool:
        return self.worst_ratio <= tolerance


@dataclass
class ValidationReport:
    step: float
    samples: int
    cycle_time: float
    collisions: list[CollisionEvent] = field(default_factory=list)
    min_clearance: float = float("inf")  # m, over the whole plan
    clearance_pair: str = ""
    transit_clearance: float = float("inf")  # over the motions between tasks
    transit_clearance_pair: str = ""
    task_clearance: float = float("inf")  # over the approaches and retreats (AT_TASK)
    task_clearance_pair: str = ""
    limits: list[LimitCheck] = field(default_factory=list)
    task_pose_errors: list[str] = field(default_factory=list)
    precedence_violations: list[str] = field(default_factory=list)
    missing_tasks: list[str] = field(default_factory=list)
    repeated_tasks: list[str] = field(default_factory=list)
    unknown_tasks: list[str] = field(default_factory=list)
    continuity_errors: list[str] = field(default_factory=list)
    order_errors: list[str] = field(default_factory=list)  # the plan's stated order
    limit_tolerance: float = 1.01
    views: list[str] = field(default_factory=list)  # where the plan stops to look
    view_time: float = 0.0  # s of the cycle spent moving to views and capturing

    @property
    def valid(self) -> bool:
        problems = (
            self.collisions,
            self.task_pose_errors,
            self.precedence_violations,
            self.missing_tasks,
            self.repeated_tasks,
            self.unknown_tasks,
            self.continuity_errors,
            self.order_errors,
        )
        return not any(problems) and all(c.holds(self.limit_tolerance) for c in self.limits)

    def to_json(self) -> dict:
        out = {"valid": self.valid, **asdict(self)}
        for name in ("min_clearance", "transit_clearance", "task_clearance"):
            if not np.isfinite(out[name]):
                out[name] = None  # no segment of the kind was replayed
        return out


def validate_plan(
    robot: Robot,
    cell: Cell,
    segments: list[Segment],
    step: float = 0.001,
    joint_step: float = 0.005,
    clearance_every: float = 0.05,
    tolerances: Tolerances | None = None,
    order: list[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ValidationReport:
    """Replay ``segments`` in the ground-truth cell and report everything that is wrong;
    ``order``, the task order a plan file states, is checked against the part and against
    the tasks the segments do. ``progress``, if given, is called after each segment's
    replay with (segments done, total), so a caller can show how far a long replay is."""
    replay = Replay(robot, cell, step, joint_step, clearance_every)
    replays = []
    for k, seg in enumerate(segments):
        replays.append(replay.segment(seg))
        if progress is not None:
            progress(k + 1, len(segments))
    return replay.report(segments, replays, tolerances, order)


@dataclass(frozen=True)
class SegmentReplay:
    """One segment replayed on its own, its times from its own start: a plan's report is
    assembled from these, so each segment can be replayed as soon as it is planned."""

    t: np.ndarray  # the replayed samples (``resample``)
    q: np.ndarray
    qd: np.ndarray
    collisions: tuple[tuple[float, float, str, str], ...]  # first and last time, the pair
    ranked: np.ndarray  # the compiled checker's clearance of each clearance sample
    near: np.ndarray  # those samples' configurations
    tau: np.ndarray  # the joint torques at the trajectory's own samples


class Replay:
    """The ground-truth cell (its worlds built per tool when first needed) replaying segments
    one at a time, and the report of a plan from its segments' replays."""

    def __init__(
        self,
        robot: Robot,
        cell: Cell,
        step: float = 0.001,
        joint_step: float = 0.005,
        clearance_every: float = 0.05,
    ):
        self.robot, self.cell = robot, cell
        self.step, self.joint_step = step, joint_step
        self.every = max(1, round(clearance_every / step))  # replayed samples a clearance one
        self.truth: dict[str, CollisionWorld] = {}
        self.skips: dict[str, frozenset[int]] = {}  # per tool, the tool-part pairs
        self._data = robot.model.createData()

    def world(self, tool: str) -> CollisionWorld:
        if tool not in self.truth:
            world = CollisionWorld.for_cell(self.robot, self.cell, tool, include_hidden=True)
            self.truth[tool], self.skips[tool] = world, world.tool_part_pairs()
        return self.truth[tool]

    def segment(self, seg: Segment) -> SegmentReplay:
        t, q, qd = resample(seg.trajectory, self.step, self.joint_step)
        world = self.world(seg.tool)
        near = q[:: self.every]
        ranked = world.clearances(near, self.skips[seg.tool])
        tr, model, data = seg.trajectory, self.robot.model, self._data
        tau = np.array(
            [pin.rnea(model, data, a, b, c) for a, b, c in zip(tr.q, tr.qd, tr.qdd, strict=True)]
        ).reshape(-1, self.robot.nq)
        return SegmentReplay(t, q, qd, _collisions(world, t, q), ranked, near, tau)

    def report(
        self,
        segments: list[Segment],
        replays: list[SegmentReplay],
        tolerances: Tolerances | None = None,
        order: list[str] | None = None,
    ) -> ValidationReport:
        """The plan's report from each of its ``segments``' replay, in plan order."""
        tol, robot, cell = tolerances or Tolerances(), self.robot, self.cell
        hidden = {o.name for o in cell.hidden}
        report = ValidationReport(
            step=self.step, samples=0, cycle_time=sum(s.trajectory.duration for s in segments)
        )
        report.limit_tolerance = tol.limit_ratio
        report.views = [s.end for s in segments if s.kind == "view"]
        report.view_time = sum(s.trajectory.duration for s in segments if s.kind == "view")
        offset = 0.0
        fine: list[tuple[np.ndarray, ...]] = []  # replayed samples: t, q, qd
        stored: list[tuple[np.ndarray, ...]] = []  # the trajectories' own: t, qdd, torque
        nearest = {"transit": _Nearest(), "task": _Nearest()}
        for k, (seg, run) in enumerate(zip(segments, replays, strict=True)):
            report.samples += len(run.t)
            report.collisions += [
                CollisionEvent(k, offset + first, offset + last, a, b, b in hidden)
                for first, last, a, b in run.collisions
            ]
            where = nearest["task" if seg.kind in AT_TASK else "transit"]
            where.rank(self.world(seg.tool), run.ranked, run.near, self.skips[seg.tool])
            fine.append((offset + run.t, run.q, run.qd))
            tr = seg.trajectory
            stored.append((offset + tr.t, tr.qdd, run.tau))
            offset += tr.duration
        report.transit_clearance, report.transit_clearance_pair = nearest["transit"].measure()
        report.task_clearance, report.task_clearance_pair = nearest["task"].measure()
        report.min_clearance, report.clearance_pair = min(
            (report.transit_clearance, report.transit_clearance_pair),
            (report.task_clearance, report.task_clearance_pair),
            key=lambda c: c[0],
        )
        report.limits = _limits(robot, fine, stored)
        report.continuity_errors = _continuity(robot, segments, tol.continuity)
        _tasks(report, robot, cell, segments, tol)
        if order is not None:
            report.order_errors = order_errors(order, cell, segments)
        return report


def order_errors(order: list[str], cell: Cell, segments: list[Segment]) -> list[str]:
    """Unknown, repeated and missing task ids in a stated order, and where it differs from
    the order the approach segments do the tasks in."""
    tasks = cell.require_part().tasks
    ids = {t.id for t in tasks}
    errors = [
        f"order[{k}]: unknown task id {tid!r}" for k, tid in enumerate(order) if tid not in ids
    ]
    first: dict[str, int] = {}
    for k, tid in enumerate(order):
        if tid in first:
            errors.append(f"order[{k}]: task {tid!r} repeated (first at order[{first[tid]}])")
        first.setdefault(tid, k)
    errors += [f"order: task {t.id!r} missing" for t in tasks if t.id not in first]
    done = [s.end for s in segments if s.kind == "approach"]
    if not errors and done != order:
        pairs = enumerate(zip(order, done, strict=False))
        k = next((k for k, (a, b) in pairs if a != b), min(len(order), len(done)))
        errors.append(f"order[{k}]: the segments do the tasks in another order than stated")
    return errors


def resample(
    traj: Trajectory, step: float, joint_step: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions and velocities every ``step`` s, finer where a joint would move more than
    ``joint_step`` between samples."""
    if traj.duration == 0.0:
        return traj.t, traj.q, traj.qd
    fastest = float(np.max(np.abs(traj.qd)))
    # Never finer than a tenth of the step: a joint that fast is far past its velocity
    # limit, which the replay reports anyway, and an unbounded refinement has no end.
    dt = max(min(step, joint_step / fastest), step / 10) if fastest > 0 else step
    t = np.append(np.arange(0.0, traj.duration, dt), traj.duration)
    return (t, *hermite(traj, t))


def hermite(traj: Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolation of the (q, qd) samples at times ``t``: q and qd."""
    k = np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, len(traj.t) - 2)
    h = (traj.t[k + 1] - traj.t[k])[:, None]
    s = ((t - traj.t[k])[:, None]) / h
    p0, p1 = traj.q[k], traj.q[k + 1]
    m0, m1 = traj.qd[k] * h, traj.qd[k + 1] * h
    h00, h10, h01, h11 = (
        2 * s**3 - 3 * s**2 + 1,
        s**3 - 2 * s**2 + s,
        -2 * s**3 + 3 * s**2,
        s**3 - s**2,
    )
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    q = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    qd = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / h
    return q, qd


def _collisions(
    world: CollisionWorld, t: np.ndarray, q: np.ndarray
) -> tuple[tuple[float, float, str, str], ...]:
    """One event per pair and run of consecutive colliding samples: its first and last time."""
    bad = ~world.valid_mask(q)
    if not bad.any():
        return ()
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    return tuple(
        (float(t[first]), float(t[stop - 1]), c.a, c.b)
        for first, stop in zip(edges[::2], edges[1::2], strict=True)
        for c in world.collisions(q[first])
    )


class _Nearest:
    """The closest approach over a set of segments: each segment's clearance samples as the
    compiled checker ranked them (one call a segment); at the end, the samples within
    ``RECHECK`` of the least measured again by python-fcl, whose figure and pair the report
    gives (the view finds the same approach with it)."""

    def __init__(self) -> None:
        self.least = float("inf")
        self.near: list[tuple[float, CollisionWorld, np.ndarray]] = []  # ranked, world, q
        self.skips: dict[int, frozenset[int]] = {}  # per world, the tool-part pairs

    def rank(
        self, world: CollisionWorld, ranked: np.ndarray, q: np.ndarray, skip: frozenset[int]
    ) -> None:
        """Samples ``q`` of ``world`` (pairs in ``skip`` aside) that the checker ranked."""
        self.skips[id(world)] = skip
        if not len(ranked) or ranked.min() - RECHECK > self.least:
            return
        self.least = min(self.least, float(ranked.min()))
        keep = ranked <= ranked.min() + RECHECK
        self.near += [(float(r), world, c) for r, c in zip(ranked[keep], q[keep], strict=True)]
        self.near = [n for n in self.near if n[0] <= self.least + RECHECK]

    def measure(self) -> tuple[float, str]:
        """The least distance (inf when nothing was ranked) and its pair: the near samples
        measured in the order ranked, a sample that ties (``TIE``) with one measured in its
        world aside (its figure differs by round-off)."""
        best = (float("inf"), "")
        measured: list[tuple[float, CollisionWorld]] = []
        for ranked, world, config in sorted(self.near, key=lambda n: n[0]):
            if any(w is world and ranked - r <= TIE for r, w in measured):
                continue
            measured.append((ranked, world))
            c = world.clearance(config, skip=self.skips[id(world)])
            if c.distance < best[0]:
                best = (float(c.distance), str(c))
        return best


def _limits(
    robot: Robot, fine: list[tuple[np.ndarray, ...]], stored: list[tuple[np.ndarray, ...]]
) -> list[LimitCheck]:
    """Worst ratio to each limit: position and velocity over the fine replay, acceleration
    and torque over the stored samples."""
    t, q, qd = (np.concatenate([tr[i] for tr in fine]) for i in range(3))
    ts, qdds, tau = (np.concatenate([tr[i] for tr in stored]) for i in range(3))
    excursion = np.maximum(q - robot.upper, robot.lower - q).clip(min=0.0)
    ratios = {
        "position": (t, 1.0 + excursion / (robot.upper - robot.lower)),
        "velocity": (t, np.abs(qd) / robot.velocity_limits),
        "acceleration": (ts, np.abs(qdds) / robot.acceleration_limits),
        "torque": (ts, np.abs(tau) / robot.effort_limits),
    }
    out = []
    for name, (times, r) in ratios.items():
        i, j = np.unravel_index(int(np.argmax(r)), r.shape)
        out.append(LimitCheck(name, float(r[i, j]), robot.joint_names[j], float(times[i])))
    return out


def _continuity(robot: Robot, segments: list[Segment], tolerance: float) -> list[str]:
    errors = []
    for k in range(1, len(segments)):
        gap = float(np.max(np.abs(segments[k].trajectory.q[0] - segments[k - 1].trajectory.q[-1])))
        if gap > tolerance:
            errors.append(f"segments[{k}] starts {gap:.4g} rad from where segments[{k - 1}] ends")
    for k, seg in enumerate(segments):
        for end, row in (("start", 0), ("end", -1)):
            if np.max(np.abs(seg.trajectory.qd[row])) > 1e-6:
                errors.append(f"segments[{k}] is not at rest at its {end}")
    return errors


def _tasks(
    report: ValidationReport, robot: Robot, cell: Cell, segments: list[Segment], tol: Tolerances
) -> None:
    tasks = {t.id: t for t in cell.require_part().tasks}
    done = [s.end for s in segments if s.kind == "approach"]
    report.unknown_tasks = sorted({d for d in done if d not in tasks})
    report.repeated_tasks = sorted({d for d in done if done.count(d) > 1})
    report.missing_tasks = [t for t in tasks if t not in done]
    position = {task: k for k, task in enumerate(done)}
    for task in tasks.values():
        for before in task.after:
            if task.id in position and position.get(before, len(done)) > position[task.id]:
                report.precedence_violations.append(f"{task.id} done before {before}")
    for seg in (s for s in segments if s.kind == "approach" and s.end in tasks):
        task = tasks[seg.end]
        if seg.tool != task.tool:
            report.task_pose_errors.append(f"{task.id}: done with {seg.tool}, needs {task.tool}")
            continue
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, seg.trajectory.q[-1])
        dp, da = pose_error(data.oMf[robot.tool_frames[seg.tool]], task_target(cell, task))
        if dp > tol.position or da > tol.angle:
            report.task_pose_errors.append(
                f"{task.id}: TCP {dp * 1000:.2f} mm, {np.degrees(da):.2f}° off the task pose"
            )
