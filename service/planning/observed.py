"""Planning in a cell seen only in part: plan on the observed model, validate on the truth.

The planner's worlds are the CAD bodies plus what the cell's cameras saw, with unknown space treated
by the policy. Under the conservative policy, with a camera on the robot, a task or transit that
only unknown space blocks sends the robot to look first (``service.planning.activeviews``): the
views are motions of the plan. The plan is then replayed in the ground-truth cell; every collision
with something the planner could not see sends a further camera view to the place of the contact,
the model is rebuilt, and the colliding transit is planned again (a colliding approach or retreat
replans the whole order, since its task pose may change). The rounds are reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots.cell import Annotation, Cell, DepthSensor
from robots.collision import CollisionWorld
from robots.geometry import Pose, look_at_rpy
from robots.observation import Observation, ObservedModel, observed_model
from robots.robot import Robot
from robots.sensors import Scene, observe, robot_meshes
from robots.validation import ValidationReport, validate_plan
from service.planning.activeviews import VIEW_BUDGET, ActiveViews, ViewTaken
from service.planning.cellplan import CellPlan, PlanOptions, plan_cell, replan_transit

# A re-observation camera looks at the contact from this far above and beside it (m); it is
# a copy of the cell's first camera, or of this one where the cell has none.
REOBSERVE_OFFSET = np.array([0.25, 0.0, 0.6])
DEFAULT_CAMERA = DepthSensor(
    name="reobserve",
    pose=Pose(),
    fov_deg=(70.0, 55.0),
    resolution=(96, 72),
    range=(0.2, 3.0),
    noise_std=0.002,
)


@dataclass(frozen=True)
class Reobservation:
    round: int
    segment: int
    t: float
    robot_body: str
    obstacle: str
    view: str
    view_position: list[float]
    newly_occupied: int  # voxels occupied in the model after the view that were not before
    replanned: str  # "segment" or "whole order"


@dataclass
class ObservedPlan:
    plan: CellPlan
    validation: ValidationReport
    policy: str
    model: ObservedModel
    observation: Observation
    first_validation: ValidationReport  # before any re-observation
    rounds: list[Reobservation] = field(default_factory=list)
    views_taken: list[ViewTaken] = field(default_factory=list)  # active views, in plan order

    def summary(self) -> dict:
        """What the plan file records of how the plan saw the cell."""
        return {
            "policy": self.policy,
            "views": self.observation.views,
            "voxel_size": self.observation.size,
            "voxels": {v.name: v.count for v in self.model.voxels},
            "collisions_before_reobservation": len(self.first_validation.collisions),
            "reobservations": [r.__dict__ for r in self.rounds],
            "views_taken": [v.__dict__ for v in self.views_taken],
            "view_time": round(sum(v.duration for v in self.views_taken), 6),
        }


# A cell without unknown_space.bounds has no voxel grid to observe into.
OBSERVED_NEEDS_BOUNDS = "needed to plan on the observed model (the voxel grid's extent)"


def plan_observed(
    robot: Robot,
    cell: Cell,
    order: list[str],
    options: PlanOptions | None = None,
    policy: str | None = None,
    annotations: list[Annotation] | None = None,
    max_rounds: int = 3,
    seed: int = 0,
    view_budget: int | None = None,
) -> ObservedPlan:
    """Observe, plan (looking first where unknown space blocks the way, within
    ``view_budget`` views: by default VIEW_BUDGET with a camera on the robot and the
    conservative policy, else none), validate; re-observe and replan where the plan met the
    unseen."""
    options = options or PlanOptions()
    policy = policy or cell.unknown_space.policy
    tools = sorted({t.tool for t in cell.part.tasks})
    observer = CollisionWorld.for_cell(robot, cell, tools[0])
    robot_at_home = robot_meshes(observer, robot.home)
    observation = observe(cell, observer, robot.home, seed)
    scene = Scene(cell, robot_at_home)
    if view_budget is None:
        mounted = any(s.mount is not None for s in cell.sensors)
        view_budget = VIEW_BUDGET if mounted and policy == "conservative" else 0
    looker = None
    if view_budget > 0:  # its model is the plan's, rebuilt with every view it takes
        looker = ActiveViews(
            robot,
            cell,
            observation,
            scene,
            robot_at_home,
            options,
            annotations,
            view_budget,
            seed,
            policy,
        )
        plan = plan_cell(robot, cell, order, options, looker.worlds, looker)
        model, worlds = looker.model, looker.worlds  # as the views left them
    else:
        model = observed_model(cell, observation, robot_at_home, policy, annotations)
        worlds = {tool: model.world(robot, cell, tool) for tool in tools}
        plan = plan_cell(robot, cell, order, options, worlds)
    report = first = validate_plan(robot, cell, _segments(plan))
    rounds: list[Reobservation] = []
    rng = np.random.default_rng(seed + 1)
    for round_ in range(1, max_rounds + 1):
        events = _first_event_per_segment(report)
        if not events:
            break
        before = {v.name: v.mask.copy() for v in model.voxels}
        views = []
        for k, event in enumerate(events):
            where = _contact_point(
                robot, worlds[plan.segments[event.segment].segment.tool], plan, event
            )
            template = cell.sensors[0] if cell.sensors else DEFAULT_CAMERA
            view = _view_towards(template, f"reobserve-{round_}-{k}", where)
            observation.integrate(scene.capture(view, rng))
            views.append((event, view))
        model = observed_model(cell, observation, robot_at_home, policy, annotations)
        worlds = {tool: model.world(robot, cell, tool) for tool in tools}
        gained = _newly_occupied(before, model)
        colliding = [e.segment for e in events]
        plan, how = _replan(robot, cell, order, options, worlds, plan, colliding, looker)
        rounds += [
            Reobservation(
                round_, e.segment, e.t_start, e.a, e.b, v.name, list(v.pose.xyz), gained, how
            )
            for e, v in views
        ]
        report = validate_plan(robot, cell, _segments(plan))
    taken = looker.taken if looker else []
    return ObservedPlan(plan, report, policy, model, observation, first, rounds, taken)


def _segments(plan: CellPlan):
    return [s.segment for s in plan.segments]


def _first_event_per_segment(report: ValidationReport):
    seen, out = set(), []
    for event in report.collisions:
        if event.segment not in seen:
            seen.add(event.segment)
            out.append(event)
    return out


def _contact_point(robot: Robot, world: CollisionWorld, plan: CellPlan, event) -> np.ndarray:
    """Where the colliding robot body was when the collision began."""
    seg = plan.segments[event.segment].segment
    start = sum(s.segment.trajectory.duration for s in plan.segments[: event.segment])
    k = int(
        np.clip(
            np.searchsorted(seg.trajectory.t, event.t_start - start), 0, len(seg.trajectory.t) - 1
        )
    )
    rot, pos = world.body_poses(seg.trajectory.q[k])
    names = [world.body_name(i) for i in range(len(world.robot_bodies))]
    i = names.index(event.a) if event.a in names else 0
    body = world.robot_bodies[i]
    return pos[i] + rot[i] @ body.center


def _view_towards(template: DepthSensor, name: str, target: np.ndarray) -> DepthSensor:
    eye = target + REOBSERVE_OFFSET
    pose = Pose(xyz=tuple(float(v) for v in eye), rpy=tuple(look_at_rpy(eye, target)))
    return template.model_copy(update={"name": name, "pose": pose, "mount": None})


def _newly_occupied(before: dict[str, np.ndarray], model: ObservedModel) -> int:
    now = next((v.mask for v in model.voxels if v.name == "voxels:occupied"), None)
    old = before.get("voxels:occupied")
    if now is None:
        return 0
    return int(now.sum()) if old is None else int((now & ~old).sum())


def _replan(
    robot, cell, order, options, worlds, plan: CellPlan, colliding: list[int], looker
) -> tuple[CellPlan, str]:
    if all(plan.segments[k].segment.kind == "transit" for k in colliding):
        segments = list(plan.segments)
        for k in colliding:
            segments[k] = replan_transit(robot, worlds, segments[k], options)
        return CellPlan(
            plan.cell, plan.part, plan.robot, plan.joints, plan.order, segments
        ), "segment"
    if looker:  # the new plan looks again, from what is now known, with its own budget
        looker.rebuild()
        looker.taken.clear()
    return plan_cell(robot, cell, order, options, worlds, looker), "whole order"
