"""Planning under partial observability: conservative, optimistic and human-guided models.

Problems: transits between the UR5 cell's approach poses, in scenes whose hidden clutter is
placed in the way of some of them (one object around the middle of a problem's flange path,
two more at random over the work area); the cell's five cameras observe each scene with the
robot at home. Each policy plans the same problems as a cell plan would (OMPL, TOPPRA, the
timed curve re-checked in the planning world); every timed trajectory is then checked in the
ground truth at 0.01 rad. Human-guided: the optimistic model plus every hidden object
sketched as an obstacle annotation (its bounding box, 1 cm larger), as a person would.

Also: collision checks per second in the observed worlds against the CAD-only world (target:
within 2×), and whole-order plans of both example cells per policy.

Run: .venv/bin/python tests/bench/bench_observation.py  (docs/benchmarks/observation.md)
"""

from __future__ import annotations

import time

import numpy as np
from report import COLLISION_CHECKER, stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots.cartesian import approach_path
from robots.cell import Annotation, Obstacle, load_cell
from robots.collision import CollisionWorld
from robots.geometry import Box, Cylinder
from robots.kinematics import IKSolver, frame_pose, task_target
from robots.motion import MotionOptions, densify
from robots.observation import observed_model
from robots.reachability import reach_tasks, worlds_for
from robots.robot import load_robot
from robots.sensors import observe, robot_meshes
from service.learning.ordering import resolve_order
from service.planning.cellplan import PlanningError, PlanOptions, plan_transit
from service.planning.validated import plan_and_validate

SECTION = "observation"
MODULES = (
    *COLLISION_CHECKER,
    "robots/observation.py",
    "robots/voxels.py",
    "robots/sensors.py",
    "robots/motion.py",
    "service/planning/cellplan.py",
    "service/planning/observed.py",
)
SLOWDOWN = 2.0  # target: observed worlds' checks within this factor of the CAD-only world's
SCENES = 20
PROBLEMS = 10
POLICIES = ("conservative", "optimistic", "human-guided")
OPTIONS = PlanOptions(motion=MotionOptions(time_limit=0.5))


def obstacle_near(rng: np.random.Generator, centre: np.ndarray, k: int) -> Obstacle:
    if rng.random() < 0.5:
        geometry = Box(type="box", size=tuple(rng.uniform(0.03, 0.08, 3)))
    else:
        geometry = Cylinder(
            type="cylinder",
            radius=float(rng.uniform(0.01, 0.03)),
            length=float(rng.uniform(0.05, 0.15)),
        )
    return Obstacle(
        name=f"clutter-{k}",
        geometry=geometry,
        pose={"xyz": list(centre), "rpy": list(rng.uniform(-1, 1, 3))},
    )


def sketch(obstacle: Obstacle) -> Annotation:
    mesh = obstacle.geometry.mesh().apply_transform(obstacle.pose.matrix())
    lo, hi = mesh.bounds
    box = Box(type="box", size=tuple(hi - lo + 0.02))
    return Annotation(
        kind="obstacle", name=obstacle.name, geometry=box, pose={"xyz": list((lo + hi) / 2)}
    )


def problem_rows(cameras: tuple[str, ...] | None) -> list[dict]:
    """Every policy on the same problems; ``cameras`` names the views used (None: all)."""
    cell0 = load_cell(CELLS / "ur5-drill-plate.yaml")
    if cameras is not None:
        cell0 = cell0.model_copy(
            update={"sensors": [s for s in cell0.sensors if s.name in cameras]}
        )
    robot = load_robot(cell0)
    cad = CollisionWorld.for_cell(robot, cell0, "drill-5")
    starts = []
    for reach in reach_tasks(robot, cell0, worlds_for(robot, cell0)):
        if reach.tool == "drill-5" and reach.solutions:
            move = approach_path(cad, reach.solutions[0], 0.05)
            if move.ok:
                starts.append(move.path[0])
    rng = np.random.default_rng(11)
    meshes = robot_meshes(cad, robot.home)
    rows = []
    for _ in range(SCENES):
        problems = [
            tuple(starts[i] for i in rng.choice(len(starts), size=2, replace=False))
            for _ in range(PROBLEMS)
        ]
        qa, qb = problems[0]
        hidden = [obstacle_near(rng, frame_pose(robot, (qa + qb) / 2, "tool0").translation, 0)]
        hidden += [
            obstacle_near(rng, rng.uniform([0.25, -0.35, 0.9], [0.75, 0.35, 1.3]), k)
            for k in (1, 2)
        ]
        cell = cell0.model_copy(update={"hidden": hidden})
        truth = CollisionWorld.for_cell(robot, cell, "drill-5", include_hidden=True)
        observation = observe(cell, cad, robot.home, seed=int(rng.integers(1000)))
        models = {
            "conservative": observed_model(cell, observation, meshes, "conservative"),
            "optimistic": observed_model(cell, observation, meshes, "optimistic"),
            "human-guided": observed_model(
                cell, observation, meshes, "optimistic", [sketch(o) for o in hidden]
            ),
        }
        worlds = {p: m.world(robot, cell, "drill-5") for p, m in models.items()}
        for qa, qb in problems:
            if not (truth.is_valid(qa) and truth.is_valid(qb)):
                continue
            for policy, world in worlds.items():
                began = time.perf_counter()
                try:
                    planned = plan_transit(
                        robot, {"drill-5": world}, "drill-5", ("a", qa), ("b", qb), OPTIONS
                    )
                except PlanningError:
                    planned = None
                row = {
                    "policy": policy,
                    "ok": planned is not None,
                    "plan_s": time.perf_counter() - began,
                }
                if planned is not None:
                    trajectory = planned.segment.trajectory
                    dense = densify(trajectory.q, 0.01)
                    row["collides"] = not truth.valid_mask(dense).all()
                    row["length"] = float(np.sum(np.linalg.norm(np.diff(dense, axis=0), axis=1)))
                    row["duration"] = trajectory.duration
                rows.append(row)
    return rows


def check_rates() -> list[tuple[str, str, float, float]]:
    """Configurations per second near the tasks, observed worlds against the CAD world."""
    out = []
    for path in sorted(CELLS.glob("*.yaml")):
        cell = load_cell(path)
        robot = load_robot(cell)
        tool = cell.part.tasks[0].tool
        cad = CollisionWorld.for_cell(robot, cell, tool)
        rng = np.random.default_rng(0)
        solver = IKSolver(robot, tool)
        centres = np.array(
            [
                solver.solve(task_target(cell, t), seed=k)[0]
                for k, t in enumerate(cell.part.tasks[:10])
                if t.tool == tool
            ]
        )
        qs = np.clip(
            centres[rng.integers(len(centres), size=20_000)]
            + rng.normal(0, 0.15, (20_000, robot.nq)),
            robot.lower,
            robot.upper,
        )
        observation = observe(cell, cad, robot.home)
        meshes = robot_meshes(cad, robot.home)
        base = _rate(cad, qs)
        for policy in ("optimistic", "conservative"):
            world = observed_model(cell, observation, meshes, policy).world(robot, cell, tool)
            out.append((cell.name, policy, base, _rate(world, qs)))
    return out


def _rate(world: CollisionWorld, qs: np.ndarray) -> float:
    best = 0.0
    for _ in range(3):
        began = time.perf_counter()
        world.valid_mask(qs)
        best = max(best, len(qs) / (time.perf_counter() - began))
    return best


def whole_orders() -> list[tuple]:
    out = []
    for path in sorted(CELLS.glob("*.yaml")):
        cell = load_cell(path)
        robot = load_robot(cell)
        order = resolve_order("nearest", cell.part)
        for policy in ("conservative", "optimistic"):
            began = time.perf_counter()
            result = plan_and_validate(robot, cell, order, policy=policy)
            seconds = time.perf_counter() - began
            out.append(
                (
                    cell.name,
                    policy,
                    len(result.validation.collisions),
                    result.validation.valid,
                    result.plan.cycle_time,
                    seconds,
                )
            )
    return out


def main() -> None:
    table = [
        "| cameras | model | problems | success | collisions in validation | mean path rad | mean duration s | planning ms median |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, cameras in (("all 5", None), ("front + top", ("cam-front", "cam-top"))):
        rows = problem_rows(cameras)
        for policy in POLICIES:
            mine = [r for r in rows if r["policy"] == policy]
            ok = [r for r in mine if r["ok"]]
            hits = sum(r["collides"] for r in ok)
            length = f"{np.mean([r['length'] for r in ok]):.2f}" if ok else "–"
            duration = f"{np.mean([r['duration'] for r in ok]):.2f}" if ok else "–"
            table.append(
                f"| {label} | {policy} | {len(mine)} | {len(ok) / len(mine):.0%} | {hits} ({hits / max(len(ok), 1):.1%} of plans) "
                f"| {length} | {duration} | {np.median([r['plan_s'] for r in mine]) * 1000:.1f} |"
            )
            print(table[-1])
    rates = ["| cell | model | CAD-only /s | observed /s | slowdown |", "|---|---|---|---|---|"]
    measured = check_rates()
    worst = max(base / observed for *_, base, observed in measured)
    for name, policy, base, observed in measured:
        rates.append(
            f"| {name} | {policy} | {base:,.0f} | {observed:,.0f} | {base / observed:.2f}× |"
        )
        print(rates[-1])
    orders = [
        "| cell | policy | collisions in validation | valid | cycle s | plan + validate s |",
        "|---|---|---|---|---|---|",
    ]
    for name, policy, collisions, valid, cycle, seconds in whole_orders():
        orders.append(
            f"| {name} | {policy} | {collisions} | {'yes' if valid else 'no'} | {cycle:.1f} | {seconds:.1f} |"
        )
        print(orders[-1])
    body = "\n".join(
        [
            "## Partial observability",
            "",
            stamp(SECTION, MODULES),
            f"{SCENES} scenes × {PROBLEMS} transits in the UR5 cell with hidden clutter (one object in",
            "the way of one problem, two at random), observed by all five cameras of the cell, or by",
            "two; problems whose ends collide in the ground truth are dropped. Each policy plans as",
            "a cell plan does; collisions: timed trajectories checked in the ground truth at",
            "0.01 rad. Human-guided = optimistic + the hidden objects sketched as box annotations.",
            "",
            *table,
            "",
            "Collision checks near the tasks (task IK solutions + N(0, 0.15 rad), 20,000",
            "configurations, best of 3), observed worlds against the CAD-only world:",
            "",
            *rates,
            "",
            f"Target: within {SLOWDOWN:g}× of the CAD-only world: {verdict(worst <= SLOWDOWN)} "
            f"(worst {worst:.2f}×).",
            "",
            "Whole orders (nearest neighbour) of the example cells, planned on the observed model",
            "and validated at 1 ms in the ground truth, re-observing where the plan met the unseen:",
            "",
            *orders,
        ]
    )
    write_section(SECTION, body)


if __name__ == "__main__":
    main()
