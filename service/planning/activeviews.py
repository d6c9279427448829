"""Active views: look with the robot's camera before committing to a motion through the unseen.

Under the conservative policy unseen space is an obstacle, so a task or transit whose way
no camera has seen is refused. ``ActiveViews`` is the cell plan's view taker for that case:
the way the optimistic model (unseen space free) allows, the straight one or, where sensed
clutter refuses that (no view opens it), the one its planner finds, gives a blocked region,
the unseen voxels (`robots.observation.unseen`) it would sweep (the goal's alone while
unseen space refuses the goal: a way may go round what it has not seen, the goal cannot);
a blocked task gives one per IK solution whose approach the optimistic model allows.
``robots.nbv`` proposes and scores configurations from which the cameras would see most of
the best region (aimed, moved, and the nodes of a tree explored through known-free space),
and the best one reachable through known-free space (straight, along the explored tree, or
planned in the conservative model; certified, timed and re-checked as every motion) is
added to the plan as a view segment. Where none near is expected to see the regions well
(WEAK), known-free configurations over the whole joint range are drawn and the best few
searched for (what lies behind the elbow or beside the base is often seen only with the
arm turned far from where it stands). Where none of those is reached either, the view is
chosen for the regions and for what widens the known-free space the next view is taken
from: the robot's own surroundings (the unseen voxels within SHADOW voxels of its bodies:
standing in its shadow the robot can hardly move, and a view of where it stands, the fixed
cameras looking past it once it has moved aside, opens them), the voxels that refuse each
joint's move out of where it stands (any one seen lets it out), and the stretch of unseen
space where the optimistic way to a scout view first meets it (a configuration anywhere the
optimistic model allows from which the cameras would see the regions well: views in a
chain walk the known-free space out to it). Each view ends at rest for ``CAPTURE_TIME``
while the cameras capture: the mounted ones from there, the fixed ones with the robot now
standing there (its own shadow moves with it). Everything it chooses from is the planner's
own model: the observation, CAD and the robot; only the images a view captures come from
the scene (a real cell's cameras). The views are fused into the same observation, the
models rebuilt, and the plan resumes from the view, until the motion goes through or the
budget is spent (then the plan fails as it would have without views: the robot never moves
into what it has not seen).
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import trimesh

from robots.cartesian import approach_path
from robots.cell import Annotation, Cell
from robots.collision import CollisionWorld
from robots.kinematics import IKSolver, task_target
from robots.motion import MotionStatus, densify, path_is_certified, path_is_free, plan_motion
from robots.nbv import (
    BASE_AIMS,
    FAR_SAMPLES,
    FAR_SCORED,
    BodySamples,
    Drawn,
    View,
    Visibility,
    draw_far,
    draw_views,
    rank_views,
)
from robots.observation import (
    UNKNOWN,
    Observation,
    ObservedModel,
    cad_mask,
    centre_only,
    observed_model,
    unseen,
)
from robots.robot import Robot
from robots.sensors import Scene, robot_meshes
from robots.trajectory import Trajectory
from robots.voxels import VoxelField
from service.planning.cellplan import PlanningError, PlanOptions

VIEW_BUDGET = 16  # views per plan
STALLED_PER_BLOCK = 3  # views in a row that revealed little, for one blocked motion: give up
STALLED = 0.05  # a view revealed little: under this share of each blocked group's unseen voxels
CAPTURE_TIME = 0.2  # s at rest at a view while the cameras capture
REACH_TRIES = 4  # best views tried in turn until one is reachable through known-free space
WIDEN_TRIES = 3  # scout views and draws of widening views before a blocked motion has no view
REGION_STEP = 0.05  # rad between the configurations whose bodies make the blocked region
NEW_VIEW = 0.05  # rad: a view this close (every joint) to one taken would see the same again
SOLUTIONS = 4  # IK solutions of a blocked task whose approaches are looked at
# Tuned by hand (issue 28 item 2), see docs/benchmarks/views.md for on which problems:
WEAK = 0.1  # a view expected to see less of its blocked motions' regions: widen known-free first
SCOUT_STEPS = 10  # configurations (REGION_STEP apart) of a scout's way, from where it first meets
# unseen space, whose unseen voxels a widening view looks at (every other try: the whole way's)
SHADOW = 3  # voxels about the robot's bodies whose unseen ones a widening view looks at
EXIT = 0.2  # rad: a joint's move out of where the robot stands, whose unseen blockers it looks at


@dataclass(frozen=True)
class ViewTaken:
    """One stop to look: what it was for, where, what it was expected to and did reveal."""

    name: str  # the plan's place name of the view (the view segment's end)
    reason: str  # the blocked motion or tasks
    sensor: str
    q: list[float]
    camera: list[float]  # position of the camera in the world
    expected_m3: float  # expected unknown volume of the blocked region seen
    region_voxels: int  # unknown voxels of the blocked region before the view
    revealed_voxels: int  # of those, known (free or occupied) after it
    duration: float  # s: the motion there and the capture
    planning_time: float  # s: choosing the view and planning the motion
    planning_cpu: float  # s of the process's CPU time for the same (the wall time on a loaded
    # machine is mostly waiting)


class ActiveViews:
    """The view taker of one plan: the observation grows with every view it takes."""

    def __init__(
        self,
        robot: Robot,
        cell: Cell,
        observation: Observation,
        scene: Scene,
        robot_at_observation: list[trimesh.Trimesh],
        options: PlanOptions,
        annotations: list[Annotation] | None = None,
        budget: int = VIEW_BUDGET,
        seed: int = 0,
        policy: str = "conservative",
    ):
        self.robot, self.cell, self.options = robot, cell, options
        self.policy = policy
        self.observation, self.scene = observation, scene
        self.robot_at_observation = robot_at_observation
        self.annotations = annotations
        self.budget = budget
        self.taken: list[ViewTaken] = []
        self._stalled: Counter[str] = Counter()  # per blocked motion or task set
        self.gave_up: dict[str, str] = {}  # per blocked motion or task set: why no more views
        self._rng = np.random.default_rng(seed)
        self._samples: dict[str, BodySamples] = {}
        self._solutions: dict[str, list[np.ndarray]] = {}  # IK solutions per task
        self.rebuild()

    def rebuild(self) -> None:
        """The plan's model (its policy's) and worlds from the observation as it now stands,
        and the optimistic ones (the same without unknown voxels) that say where the way may
        be. Under the optimistic policy unknown space blocks nothing, and there is nothing to
        look at."""
        self.unseen = unseen(
            self.cell, self.observation, self.robot_at_observation, self.annotations
        )
        self.model = observed_model(
            self.cell,
            self.observation,
            self.robot_at_observation,
            self.policy,
            self.annotations,
            self.unseen,
        )
        sensed = [v for v in self.model.voxels if v.name != "voxels:unknown"]
        self.worlds = _Worlds(self.model, self.robot, self.cell)
        if not hasattr(self, "optimistic") or not _same(self.optimistic.voxels, sensed):
            # What was sensed seldom changes with a view: its worlds are kept until it does.
            self.optimistic = ObservedModel(self.model.bodies, sensed, "optimistic")
            self._optimistic_worlds = _Worlds(self.optimistic, self.robot, self.cell)
        cad = cad_mask(self.cell, self.observation)
        self.solid = cad | (self.observation.unexplained_hits > 0)
        self.centre_only = centre_only(self.observation, cad)

    def reveal_motion(self, builder, goal: np.ndarray, name: str) -> bool:
        """Look along the ways from where the robot is to ``goal``, if unseen space is all
        that blocks them: the straight one and the one the optimistic model's planner finds."""
        reason = f"transit to {name}"
        if not self._allowed(reason):
            return False
        began = (time.perf_counter(), time.process_time())
        if self._unseen_only(builder.tool, goal):  # no way around an unseen goal: it first
            return self._look(builder, [[goal[None]]], reason, began, goal[None])
        world = self._optimistic(builder.tool)
        way = np.array([builder.q, goal])
        if not path_is_free(world, way, self.options.motion.resolution):
            # Sensed clutter refuses the straight way: no view opens it. The planner's way
            # round, or, if it finds none in its time, still the straight one's surroundings.
            found = plan_motion(world, builder.q, goal, self.options.motion)
            if found.ok:
                way = found.path
            elif found.status is not MotionStatus.NO_SOLUTION:  # an end meets the known
                return False
        return self._look(builder, [[densify(way, REGION_STEP)]], reason, began, goal[None])

    def _unseen_only(self, tool: str, q: np.ndarray) -> bool:
        """Whether ``q`` is refused, and only for unknown space: the optimistic model, the
        same without the unknown voxels, allows it."""
        return not self.worlds[tool].is_valid(q) and self._optimistic(tool).is_valid(q)

    def reveal_tasks(self, builder, tasks: list[str]) -> bool:
        """Look at the approaches of tasks the conservative model leaves unreachable: per
        task, those of up to SOLUTIONS IK solutions the optimistic model allows (opening
        any one of them is enough)."""
        reason = f"tasks {', '.join(tasks)}"
        if not self._allowed(reason):
            return False
        began = (time.perf_counter(), time.process_time())
        by_id = {t.id: t for t in self.cell.part.tasks}
        groups = []
        for task_id in tasks:
            task = by_id[task_id]
            world = self._optimistic(task.tool)
            target = task_target(self.cell, task)
            if task_id not in self._solutions:  # the same for every model: solved once
                self._solutions[task_id] = IKSolver(self.robot, task.tool).solve(target)
            solutions = [q for q in self._solutions[task_id] if world.is_valid(q)]
            moves = (
                approach_path(world, q, self.options.standoff, target.x_axis) for q in solutions
            )
            paths = [densify(m.path, REGION_STEP) for m in moves if m.ok][:SOLUTIONS]
            if paths:
                groups.append(paths)
        if not groups:
            return False
        goals = np.array([p[0] for g in groups for p in g])
        return self._look(builder, groups, reason, began, goals)

    def _allowed(self, reason: str) -> bool:
        if len(self.taken) >= self.budget:
            self.gave_up[reason] = f"view budget ({self.budget}) spent"
        return len(self.taken) < self.budget and self._stalled[reason] < STALLED_PER_BLOCK

    def _optimistic(self, tool: str):
        return self._optimistic_worlds[tool]

    def _look(
        self,
        builder,
        ways: list[list[np.ndarray]],
        reason: str,
        began: tuple[float, float],
        goals: np.ndarray,
    ) -> bool:
        """Choose a view of what the ``ways`` (per blocked motion or task, the configurations
        of each alternative) would sweep, go there, capture, rebuild. ``goals``: where the
        blocked motions end (the known-free tree the views are drawn from grows toward them)."""
        groups = [[self.blocked_region(builder.tool, configs) for configs in g] for g in ways]
        groups = [[r for r in g if r.any()] for g in groups]
        groups = [g for g in groups if g]
        if not groups:
            return False
        world = self.worlds[builder.tool]
        name = f"view:{len(self.taken) + 1}"
        drawn = self._draw(world, builder.q, groups, goals)
        view = self._go_to_view(builder, world, groups, name, [drawn], least=WEAK)
        if view is None:  # far in joint space, searched for
            far = self._far(world, builder.q, groups)
            view = self._go_to_view(builder, world, groups, name, [far], WEAK, REACH_TRIES)
        if view is None:
            shadow = self._surroundings(builder.tool, builder.q)
            exits = self._exits(builder.tool, builder.q)
        for attempt in range(WIDEN_TRIES if view is None else 0):
            # Nothing seen well from known-free space: widen it first, toward a scout view
            # (each try draws its own, and candidates again).
            stretch = SCOUT_STEPS if attempt % 2 == 0 else None  # then the whole way
            scout, toward = self._scout(builder.tool, builder.q, groups, stretch)
            wide = [*groups, *([r] for r in (shadow, scout) if r.any())]
            wide += [exits] if exits else []  # any one exit opened is enough
            redrawn = self._draw(world, builder.q, wide, np.vstack([goals, toward]))
            draws = [drawn, redrawn] if attempt == 0 else [redrawn]
            view = self._go_to_view(builder, world, wide, name, draws)
            if view is not None:
                groups = wide
                break
        if view is None:
            self._stalled[reason] = STALLED_PER_BLOCK  # no reachable view: nothing more to try
            self.gave_up[reason] = "no view reachable through known-free space"
            return False
        region = _union(groups)
        _hold(builder, CAPTURE_TIME)
        planning_time = time.perf_counter() - began[0]
        planning_cpu = time.process_time() - began[1]
        scene = self.scene.with_robot(robot_meshes(world, view.q))
        self.observation.integrate(
            *scene.capture_all(self.cell.sensors, self.robot, view.q, self._rng, label=name)
        )
        self.rebuild()
        builder.worlds = self.worlds
        known = self.observation.state != UNKNOWN
        revealed = int((region & known).sum())
        # Little: under STALLED of every region (one way or solution opened is enough, and a
        # small goal's few voxels count as much as the wide surroundings a widening view
        # looks at). Views in a row: one that reveals enough starts the count again.
        little = max((r & known).sum() / r.sum() for g in groups for r in g) < STALLED
        self._stalled[reason] = self._stalled[reason] + 1 if little else 0
        if self._stalled[reason] >= STALLED_PER_BLOCK:
            self.gave_up[reason] = f"{STALLED_PER_BLOCK} views revealed little"
        self.taken.append(
            ViewTaken(
                name=name,
                reason=reason,
                sensor=view.sensor.name,
                q=[round(float(v), 6) for v in view.q],
                camera=[round(float(v), 4) for v in view.pose[:3, 3]],
                expected_m3=round(view.gain, 6),
                region_voxels=int(region.sum()),
                revealed_voxels=revealed,
                duration=round(builder.segments[-1].segment.trajectory.duration, 6),
                planning_time=round(planning_time, 4),
                planning_cpu=round(planning_cpu, 4),
            )
        )
        return True

    def blocked_region(self, tool: str, configs: np.ndarray) -> np.ndarray:
        """The unseen voxels (`robots.observation.unseen`, before the safety margin grows
        them) that refuse the robot at any of ``configs``: those its bodies' surface samples
        fall in, or lie within the margin of (if none, a voxel further: a body that only
        grazes a voxel may fall in none of them). Not the margin grown about them, which
        may be known free: counting it would make every view look as if it revealed much,
        and a blocked motion would never be given up as stalled."""
        if self.policy != "conservative":
            return np.zeros(self.observation.shape, dtype=bool)
        if tool not in self._samples:
            self._samples[tool] = BodySamples(self.worlds[tool])
        grown = int(np.ceil(self.cell.unknown_space.margin / self.observation.size))
        samples = self._samples[tool]
        region = samples.voxels(configs, self.observation, slack=grown) & self.unseen
        if not region.any():  # the refusing voxel only grazed: its neighbours, then
            region = samples.voxels(configs, self.observation, slack=1 + grown) & self.unseen
        return region

    def _surroundings(self, tool: str, q: np.ndarray) -> np.ndarray:
        """The unseen voxels within SHADOW voxels of the robot's bodies at ``q``: standing in
        its own shadow the robot can hardly move, and what it sees there (with the fixed
        cameras, once it has moved within known-free space and looks back) widens the
        known-free space it can move through to see more."""
        if tool not in self._samples:
            self._samples[tool] = BodySamples(self.worlds[tool])
        return self._samples[tool].voxels(q, self.observation, slack=SHADOW) & self.unseen

    def _exits(self, tool: str, q: np.ndarray) -> list[np.ndarray]:
        """Per joint move of EXIT from ``q`` (each joint alone, both ways) refused only for
        unseen space, the unseen voxels that refuse it: a view of any one of them lets the
        robot out of where it stands. Caged in its own shadow (the shoulder held by a few
        voxels behind the elbow no fixed camera sees), the wide surroundings a view looks at
        seldom show the few that hold it."""
        world, optimistic = self.worlds[tool], self._optimistic(tool)
        regions = []
        for joint, sign in itertools.product(range(len(q)), (-1.0, 1.0)):
            end = q.copy()
            end[joint] += sign * EXIT
            end = np.clip(end, self.robot.lower, self.robot.upper)
            configs = densify(np.array([q, end]), REGION_STEP)[1:]
            refused = configs[~world.valid_mask(configs)]
            if len(refused) and optimistic.valid_mask(refused).all():
                region = self.blocked_region(tool, refused)
                if region.any():
                    regions.append(region)
        return regions

    def _scout(
        self, tool: str, q: np.ndarray, groups: list[list[np.ndarray]], stretch: int | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The unseen voxels on the optimistic model's way from ``q`` to a scout view (the
        best of the blocked regions from anywhere the optimistic model allows, out of reach
        through known-free space), and the scout's configuration (none: no rows). A view of
        them opens the way toward it, and the view after may be taken from nearer (views in
        a chain). ``stretch``: only those of so many configurations (REGION_STEP apart) from
        where the way first meets unseen space (None: the whole way's); the nearest stretch
        is the one the next move needs, the whole way may hold more that one view sees."""
        world = self._optimistic(tool)
        region = _union(groups)
        drawn = draw_far(self.robot, self.cell, world, self.observation, region, q, self._rng)
        ranked = rank_views(self.robot, self.cell, self._visibility(tool, groups), drawn, q)
        none = (np.zeros(self.observation.shape, dtype=bool), np.zeros((0, len(q))))
        if not ranked or ranked[0].score <= WEAK:
            return none
        goal = ranked[0].q
        way = np.array([q, goal])
        if not path_is_free(world, way, self.options.motion.resolution):
            motion = plan_motion(world, q, goal, self.options.motion)
            if not motion.ok or motion.path is None:
                return none
            way = motion.path
        configs = densify(way, REGION_STEP)
        for k, config in enumerate(configs):  # where the way first meets the unseen on
            if self.blocked_region(tool, config[None]).any():
                end = None if stretch is None else k + stretch
                return self.blocked_region(tool, configs[k:end]), goal[None]
        return none

    def _visibility(self, tool: str, groups: list[list[np.ndarray]]) -> Visibility:
        return Visibility(
            self.cell,
            self.robot,
            self.observation,
            self.solid,
            self.unseen,
            self.centre_only,
            groups,
            self._samples[tool],
            self._rng,
        )

    def _go_to_view(
        self,
        builder,
        world: CollisionWorld,
        groups: list[list[np.ndarray]],
        name: str,
        draws: Iterable[Drawn],
        least: float = 0.0,
        searches: int = 1,
    ) -> View | None:
        """The best fresh view of the blocked regions (its score above ``least``) the robot
        reaches through known-free space, its motion added to the plan; None if none among
        the ``draws`` of candidates (they are random: a second draw often finds known-free
        space the first missed; each is drawn only when the one before has no view)."""
        visibility = self._visibility(builder.tool, groups)
        been = [np.array(v.q) for v in self.taken]
        resolution = self.options.motion.resolution
        for drawn in draws:
            candidates = rank_views(self.robot, self.cell, visibility, drawn, builder.q)
            fresh = [
                v
                for v in candidates
                if v.score > least and all(np.max(np.abs(v.q - b)) > NEW_VIEW for b in been)
            ]
            # The best few reached in a straight move or along the explored tree through
            # known-free space, else a search to the best: each search that fails spends the
            # motion's whole time limit.
            ways = [(v, self._way(world, builder.q, v)) for v in fresh[: 4 * REACH_TRIES]]
            reached = [(v, way) for v, way in ways if way is not None]
            searched = [(v, None) for v in fresh[:searches] if not any(v is w for w, _ in reached)]
            for view, way in [*reached[:REACH_TRIES], *searched]:
                if way is None or len(way) == 2 or not path_is_certified(world, way, resolution):
                    motion = plan_motion(world, builder.q, view.q, self.options.motion)
                    if not motion.ok:
                        continue
                    way, planner = motion.path, motion.planner
                else:
                    planner = "explored"
                try:
                    builder.add("view", builder.at, name, way, planner)
                except PlanningError:  # the timed curve leaves known-free space
                    continue
                return view
        return None

    def _draw(
        self,
        world: CollisionWorld,
        q: np.ndarray,
        groups: list[list[np.ndarray]],
        goals: np.ndarray,
    ) -> Drawn:
        region = _union(groups)
        resolution = self.options.motion.resolution
        return draw_views(
            self.robot, self.cell, world, self.observation, region, q, self._rng, resolution, goals
        )

    def _far(self, world: CollisionWorld, q: np.ndarray, groups: list[list[np.ndarray]]) -> Drawn:
        region = _union(groups)
        return draw_far(
            self.robot,
            self.cell,
            world,
            self.observation,
            region,
            q,
            self._rng,
            FAR_SAMPLES,
            FAR_SCORED,
            BASE_AIMS,
        )

    def _way(self, world: CollisionWorld, q: np.ndarray, view: View) -> np.ndarray | None:
        """A way from ``q`` to the view free at the motion's resolution: the straight move,
        else the explored tree's (each corner skipped where a straight move spares it)."""
        resolution = self.options.motion.resolution
        if path_is_free(world, np.array([q, view.q]), resolution):
            return np.array([q, view.q])
        if view.path is None:
            return None
        way, k = [view.path[0]], 0
        while k < len(view.path) - 1:
            far = next(
                j
                for j in range(len(view.path) - 1, k, -1)
                if j == k + 1 or path_is_free(world, view.path[[k, j]], resolution)
            )
            way.append(view.path[far])
            k = far
        return np.array(way)


class _Worlds(Mapping):
    """A model's collision world per tool of the part (and any other asked for), each built
    when first asked for: a rebuild after every view should not build the worlds of tools
    the plan no longer needs."""

    def __init__(self, model: ObservedModel, robot: Robot, cell: Cell):
        self.model, self.robot, self.cell = model, robot, cell
        self.tools = sorted({t.tool for t in cell.part.tasks}) if cell.part else []
        self._built: dict[str, CollisionWorld] = {}

    def __getitem__(self, tool: str) -> CollisionWorld:
        if tool not in self._built:
            self._built[tool] = self.model.world(self.robot, self.cell, tool)
        return self._built[tool]

    def __iter__(self) -> Iterator[str]:
        return iter(self.tools)

    def __len__(self) -> int:
        return len(self.tools)


def _union(groups: list[list[np.ndarray]]) -> np.ndarray:
    """Every blocked region of every group, as one mask."""
    return np.logical_or.reduce([r for g in groups for r in g])


def _same(a: list[VoxelField], b: list[VoxelField]) -> bool:
    """Whether two lists of voxel fields hold the same voxels under the same names."""
    return [v.name for v in a] == [v.name for v in b] and all(
        np.array_equal(x.mask, y.mask) for x, y in zip(a, b, strict=True)
    )


def _hold(builder, seconds: float) -> None:
    """Extend the last segment by ``seconds`` at rest at its end."""
    planned = builder.segments[-1]
    tr = planned.segment.trajectory
    zero = np.zeros((1, tr.q.shape[1]))
    held = Trajectory(
        np.append(tr.t, tr.t[-1] + seconds),
        np.vstack([tr.q, tr.q[-1:]]),
        np.vstack([tr.qd, zero]),
        np.vstack([tr.qdd, zero]),
    )
    segment = dataclasses.replace(planned.segment, trajectory=held)
    builder.segments[-1] = dataclasses.replace(planned, segment=segment)
