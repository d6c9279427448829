"""Planning in a cell seen only in part: plan on what the cell's cameras saw, never on the truth.

The planner's worlds are the CAD bodies plus what the cell's cameras saw, with unknown space treated
by the policy. Under the conservative policy, with a camera on the robot, a task or transit that
only unknown space blocks sends the robot to look first (``service.planning.activeviews``): the
views are motions of the plan, chosen from the planner's own model. Nothing here reads the cell's
hidden obstacles beyond what the simulated cameras return; replaying the finished plan in the
ground-truth cell is evaluation, and happens after (``service.planning.validated``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from robots.cell import Annotation, Cell
from robots.collision import CollisionWorld
from robots.observation import Observation, ObservedModel, observed_model
from robots.robot import Robot
from robots.sensors import Scene, observe, robot_meshes
from service.planning.activeviews import VIEW_BUDGET, ActiveViews, ViewTaken
from service.planning.cellplan import CellPlan, PlanOptions, plan_cell


@dataclass
class ObservedPlan:
    plan: CellPlan
    policy: str
    model: ObservedModel
    observation: Observation
    views_taken: list[ViewTaken] = field(default_factory=list)  # active views, in plan order

    def summary(self) -> dict:
        """What the plan file records of how the plan saw the cell."""
        return {
            "policy": self.policy,
            "views": self.observation.views,
            "voxel_size": self.observation.size,
            "voxels": {v.name: v.count for v in self.model.voxels},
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
    seed: int = 0,
    view_budget: int | None = None,
) -> ObservedPlan:
    """Observe from home, then plan on the observed model, looking first where unknown space
    blocks the way, within ``view_budget`` views: by default VIEW_BUDGET with a camera on the
    robot and the conservative policy, else none."""
    options = options or PlanOptions()
    policy = policy or cell.unknown_space.policy
    tools = sorted({t.tool for t in cell.part.tasks})
    observer = CollisionWorld.for_cell(robot, cell, tools[0])
    robot_at_home = robot_meshes(observer, robot.home)
    observation = observe(cell, observer, robot.home, seed)
    if view_budget is None:
        mounted = any(s.mount is not None for s in cell.sensors)
        view_budget = VIEW_BUDGET if mounted and policy == "conservative" else 0
    if view_budget > 0:  # its model is the plan's, rebuilt with every view it takes
        looker = ActiveViews(
            robot,
            cell,
            observation,
            Scene(cell, robot_at_home),
            robot_at_home,
            options,
            annotations,
            view_budget,
            seed,
            policy,
        )
        plan = plan_cell(robot, cell, order, options, looker.worlds, looker)
        return ObservedPlan(plan, policy, looker.model, observation, looker.taken)
    model = observed_model(cell, observation, robot_at_home, policy, annotations)
    worlds = {tool: model.world(robot, cell, tool) for tool in tools}
    plan = plan_cell(robot, cell, order, options, worlds)
    return ObservedPlan(plan, policy, model, observation)
