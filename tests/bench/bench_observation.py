"""Planning under partial observability: the policies side by side, beside the ground truth.

Problems: transits between the UR5 cell's approach poses, one scene each, with hidden
clutter in the way: one object placed at the flange somewhere along the straight joint path
(kept only where that path then meets it in the ground truth) and two more at random over
the work area. Every object stands at least 4 cm from the robot at both ends (more than a
2 cm voxel's diagonal: the ground truth plans with exact geometry, and no voxel model can
certify an end nearer than its voxels).
The robot stands at the start; two of the cell's fixed cameras (front and top, which leave
much of the cell unseen: with all five the object in the way is seen and no policy meets
it) and a wrist camera observe with it there. Policies, each on that observation: the
ground-truth planner (CAD and the hidden objects exactly), CAD only (no sensing: the plan
the object is in the way of), optimistic (unseen space free), human-guided (optimistic plus
every hidden object sketched as a box annotation 1 cm larger, as a person would),
conservative (unseen space an obstacle), the conservative policy with each of its two
former assumptions put back (unseen voxels against CAD surfaces free; unseen space within
4 cm of the arm at its start free), and conservative + active views (the wrist camera
looks where unseen space blocks the way; `service.planning.activeviews`). Every segment of
every plan (view motions too) is checked in the ground truth at 0.01 rad.

Also: collision checks per second in the observed worlds against the CAD-only world, and
whole-order plans of both example cells per policy (validated in the ground truth after).

Run: nice -n 10 .venv/bin/python tests/bench/bench_observation.py [--problems N] [--quick]
(docs/benchmarks/observation.md)
"""

from __future__ import annotations

import argparse
import copy
import time
from collections.abc import Callable

import numpy as np
import trimesh
from report import COLLISION_CHECKER, stamp, verdict, write_section
from scipy import ndimage

from robots import EXAMPLE_CELLS as CELLS
from robots.bodies import environment_bodies
from robots.cartesian import approach_path
from robots.cell import Annotation, DepthSensor, Obstacle, load_cell
from robots.collision import CollisionWorld
from robots.geometry import Box, Cylinder
from robots.kinematics import IKSolver, frame_pose, task_target
from robots.motion import MotionOptions, densify
from robots.observation import (
    Observation,
    ObservedModel,
    cad_mask,
    observed_model,
    robot_cleared,
)
from robots.reachability import reach_tasks, worlds_for
from robots.robot import Robot, load_robot
from robots.sensors import Scene, observe, robot_meshes
from robots.voxels import VoxelField
from service.learning.ordering import resolve_order
from service.planning.activeviews import VIEW_BUDGET, ActiveViews
from service.planning.cellplan import PlanningError, PlanOptions, plan_transit_looking
from service.planning.validated import plan_and_validate

SECTION = "observation"
MODULES = (
    *COLLISION_CHECKER,
    "robots/observation.py",
    "robots/nbv.py",
    "robots/voxels.py",
    "robots/sensors.py",
    "robots/motion.py",
    "service/planning/activeviews.py",
    "service/planning/cellplan.py",
    "service/planning/observed.py",
)
CAMERAS = "two fixed + wrist"
SLOWDOWN = 2.0  # target: observed worlds' checks within this factor of the CAD-only world's
VOXEL = 0.02  # m: the example cell's voxel size
# m: every hidden object this far from the robot at both ends: more than a voxel's diagonal
# (3.5 cm), so no voxel holding a return from it touches the robot there. The ground truth
# plans with exact geometry; no 2 cm voxel model can certify an end nearer.
END_CLEARANCE = 2 * VOXEL
TRIES = 30  # draws of a problem's clutter before its ends are drawn again
OPTIONS = PlanOptions(motion=MotionOptions(time_limit=0.5))
CAD_LAYER_FREE = "conservative, unseen against CAD free"
ARM_4CM_FREE = "conservative, 4 cm about the arm free"
VIEWS = "conservative + views"
CAD_ONLY = "CAD only"
FIXED_TWO = ("cam-front", "cam-top")  # the fixed cameras that leave clutter unseen
POLICIES = (
    CAD_ONLY,
    "optimistic",
    "human-guided",
    "conservative",
    CAD_LAYER_FREE,
    ARM_4CM_FREE,
    VIEWS,
)


def wrist_camera(cell) -> DepthSensor:
    """The cell's camera on the robot, or one like the mold cell's on the UR5's tool0."""
    mounted = [s for s in cell.sensors if s.mount is not None]
    if mounted:
        return mounted[0]
    return DepthSensor(
        name="cam-wrist",
        mount={"link": "tool0", "pose": {"xyz": [0.0, -0.07, 0.03], "rpy": [-0.17, 0.0, 0.0]}},
        fov_deg=(80.0, 60.0),
        resolution=(96, 72),
        range=(0.1, 1.5),
        noise_std=0.002,
    )


def with_cameras(cell, fixed: tuple[str, ...] | None, wrist: bool):
    """The cell with the fixed cameras named (None: all) and the wrist camera or none."""
    sensors = [s for s in cell.sensors if s.mount is None]
    if fixed is not None:
        sensors = [s for s in sensors if s.name in fixed]
    if wrist:
        sensors.append(wrist_camera(cell))
    return cell.model_copy(update={"sensors": sensors})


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


def in_the_way(robot: Robot, rng: np.random.Generator, qa, qb) -> list[Obstacle]:
    """One object at the flange somewhere along the straight way, two at random."""
    middle = frame_pose(robot, qa + rng.uniform(0.3, 0.7) * (qb - qa), "tool0").translation
    hidden = [obstacle_near(rng, middle + rng.normal(0.0, 0.02, 3), 0)]
    return hidden + [
        obstacle_near(rng, rng.uniform([0.25, -0.35, 0.9], [0.75, 0.35, 1.3]), k) for k in (1, 2)
    ]


def sketch(obstacle: Obstacle) -> Annotation:
    mesh = obstacle.geometry.mesh().apply_transform(obstacle.pose.matrix())
    lo, hi = mesh.bounds
    box = Box(type="box", size=tuple(hi - lo + 0.02))
    return Annotation(
        kind="obstacle", name=obstacle.name, geometry=box, pose={"xyz": list((lo + hi) / 2)}
    )


def approach_starts(robot: Robot, cell) -> list[np.ndarray]:
    """The first configuration of each drill task's approach (its first IK solution)."""
    cad = CollisionWorld.for_cell(robot, cell, "drill-5")
    starts = []
    for reach in reach_tasks(robot, cell, worlds_for(robot, cell)):
        if reach.tool == "drill-5" and reach.solutions:
            move = approach_path(cad, reach.solutions[0], 0.05)
            if move.ok:
                starts.append(move.path[0])
    return starts


def end_clearance(robot_at: list, hidden: list[Obstacle]) -> float:
    """The least distance (m) from the robot (one collision manager per end) to a hidden
    object."""
    objects = trimesh.collision.CollisionManager()
    for h in hidden:
        objects.add_object(h.name, h.geometry.mesh().apply_transform(h.pose.matrix()))
    return float(min(body.min_distance_other(objects) for body in robot_at))


def robot_manager(world: CollisionWorld, q: np.ndarray):
    """The robot's meshes at ``q`` in one trimesh collision manager."""
    body = trimesh.collision.CollisionManager()
    for k, mesh in enumerate(robot_meshes(world, q)):
        body.add_object(str(k), mesh)
    return body


Clutter = Callable[[Robot, np.random.Generator, np.ndarray, np.ndarray], list[Obstacle]]


def problems(robot: Robot, cell0, count: int, seed: int, clutter: Clutter, way: bool):
    """``count`` problems (hidden objects, start, goal), each object at least END_CLEARANCE
    from the robot at both ends; with ``way``, the first object meets the straight joint path
    (the ground-truth world built only for clutter clear of both ends)."""
    starts = approach_starts(robot, cell0)
    cad = CollisionWorld.for_cell(robot, cell0, "drill-5")
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        i, j = rng.choice(len(starts), size=2, replace=False)
        qa, qb = starts[i], starts[j]
        robot_at = [robot_manager(cad, qa), robot_manager(cad, qb)]
        for _ in range(TRIES):
            hidden = clutter(robot, rng, qa, qb)
            if end_clearance(robot_at, hidden) < END_CLEARANCE:
                continue
            if way:
                truth = CollisionWorld.for_cell(
                    robot,
                    cell0.model_copy(update={"hidden": hidden}),
                    "drill-5",
                    include_hidden=True,
                )
                if truth.valid_mask(densify(np.array([qa, qb]), 0.02)).all():
                    continue
            out.append((hidden, qa, qb))
            break
    return out


def without(model: ObservedModel, drop: np.ndarray) -> ObservedModel:
    """The model with the unseen voxels in ``drop`` counted free (an assumption put back)."""
    voxels = [
        VoxelField(v.name, v.mask & ~drop, v.origin, v.size) if v.name == "voxels:unknown" else v
        for v in model.voxels
    ]
    return ObservedModel(model.bodies, voxels, model.policy)


def solve(robot, cell, truth, hidden, qa, qb, policies, seed: int) -> dict[str, dict]:
    """Each policy on one observation made with the robot at ``qa`` (the views policy on
    its own copy: its views add to it), every plan checked in the ground truth."""
    at_start = robot_meshes(truth, qa)
    scene = Scene(cell, at_start)
    observation = Observation.for_cell(cell)
    observation.integrate(*scene.capture_all(cell.sensors, robot, qa, np.random.default_rng(seed)))
    conservative = observed_model(cell, observation, at_start, "conservative")
    rows = {}
    for policy in policies:
        began = time.perf_counter()
        views = None
        if policy == CAD_ONLY:
            model = ObservedModel(environment_bodies(cell), [], "cad")
        elif policy == "optimistic":
            model = observed_model(cell, observation, at_start, "optimistic")
        elif policy == "human-guided":
            sketches = [sketch(o) for o in hidden]
            model = observed_model(cell, observation, at_start, "optimistic", sketches)
        elif policy == CAD_LAYER_FREE:
            model = without(conservative, ndimage.binary_dilation(cad_mask(cell, observation)))
        elif policy == ARM_4CM_FREE:
            near = ndimage.binary_dilation(robot_cleared(at_start, observation), iterations=2)
            model = without(conservative, near)
        else:
            model = conservative
        worlds = {"drill-5": model.world(robot, cell, "drill-5")}
        if policy == VIEWS:
            views = ActiveViews(
                robot, cell, copy.deepcopy(observation), scene, at_start, OPTIONS, seed=seed
            )
            worlds = views.worlds
        rows[policy] = plan_and_check(robot, truth, worlds, qa, qb, views, began)
    return rows


def plan_and_check(robot, truth, worlds, qa, qb, views, began: float) -> dict:
    """Plan the transit (with views if given), check every segment in the ground truth."""
    why = ""
    try:
        segments = plan_transit_looking(
            robot, worlds, "drill-5", ("a", qa), ("b", qb), OPTIONS, views
        )
    except PlanningError as error:
        segments, why = None, cause(str(error))
        if views is not None and views.gave_up:  # why the views stopped looking
            why += f" ({list(views.gave_up.values())[-1]})"

    row = {"ok": segments is not None, "plan_s": time.perf_counter() - began, "why": why}
    row["views"] = len(views.taken) if views else 0
    row["view_s"] = [v.planning_time for v in views.taken] if views else []
    row["view_cpu"] = [v.planning_cpu for v in views.taken] if views else []
    if segments is not None:
        row["collides"] = any(
            not truth.valid_mask(densify(s.segment.trajectory.q, 0.01)).all() for s in segments
        )
        row["duration"] = sum(s.segment.trajectory.duration for s in segments)
    return row


def cause(message: str) -> str:
    """Why a transit failed, from the planner's last refusal: which end (or the way), and
    whether sensed clutter or unseen space refused it."""
    for end in ("start", "goal"):
        if f"{end} in collision" in message:
            what = "beside sensed clutter" if "voxels:occupied" in message else "unseen"
            return f"{end} {what}"
    if "no solution" in message:
        return "no way found"
    return "timing left free space" if "leaves free space" in message else message


def run_problems(family, cameras, policies, log: str = "") -> list[dict]:
    """Rows (id, policy, figures) of ``policies`` and the ground truth on ``family``'s
    problems, the cell seen by ``cameras`` ((fixed names or None, wrist))."""
    cell0 = with_cameras(load_cell(CELLS / "ur5-drill-plate.yaml"), None, True)
    if cell0.unknown_space.voxel_size != VOXEL:
        raise ValueError(f"VOXEL is {VOXEL} m, the cell's voxels {cell0.unknown_space.voxel_size}")
    robot = load_robot(cell0)
    rows = []
    for k, (hidden, qa, qb) in enumerate(family(robot, cell0)):
        base = cell0.model_copy(update={"hidden": hidden})
        truth = CollisionWorld.for_cell(robot, base, "drill-5", include_hidden=True)
        began = time.perf_counter()
        reference = plan_and_check(robot, truth, {"drill-5": truth}, qa, qb, None, began)
        rows.append({"id": k, "set": "-", "policy": "ground truth", **reference})
        for label, (fixed, wrist) in cameras.items():
            cell = with_cameras(base, fixed, wrist)
            solved = solve(robot, cell, truth, hidden, qa, qb, policies, 100 + k)
            rows += [{"id": k, "set": label, "policy": p, **r} for p, r in solved.items()]
        brief = " ".join(
            f"{r['policy']}:{'ok' if r['ok'] else '-'}{'!' if r.get('collides') else ''}"
            f"{r['views'] or ''}"
            for r in rows
            if r["id"] == k
        )
        print(f"{log}problem {k}: {brief}", flush=True)
    return rows


def policy_table(rows: list[dict]) -> list[str]:
    """Per camera set and policy: shares of the ground truth's solved problems, refusals,
    collisions in the ground truth, views and their planning time."""
    truth = {r["id"]: r for r in rows if r["policy"] == "ground truth"}
    solvable = {k for k, r in truth.items() if r["ok"]}
    table = [
        "| cameras | policy | problems | solved (of ground truth's) | refused | plans colliding "
        "in the ground truth | views per problem (max) | s to plan a view, median "
        "| added cycle s (mean) | planning s median |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = list(dict.fromkeys((r["set"], r["policy"]) for r in rows))
    for label, policy in keys:
        mine = [r for r in rows if (r["set"], r["policy"]) == (label, policy)]
        fair = [r for r in mine if r["id"] in solvable]
        solved = [r for r in fair if r["ok"] and not r["collides"]]
        refused = sum(not r["ok"] for r in mine)
        hits = sum(r["collides"] for r in mine if r["ok"])
        views = [r["views"] for r in mine]
        view_s = [s for r in mine for s in r["view_s"]]
        added = [r["duration"] - truth[r["id"]]["duration"] for r in solved]
        table.append(
            f"| {label} | {policy} | {len(mine)} | {len(solved) / max(len(fair), 1):.0%} "
            f"of {len(fair)} | {refused} | {hits} | {np.mean(views):.2f} ({max(views)}) "
            f"| {np.median(view_s) if view_s else float('nan'):.2f} "
            f"| {np.mean(added) if added else 0:+.2f} "
            f"| {np.median([r['plan_s'] for r in mine]):.2f} |"
        )
    return table


def separates(rows: list[dict]) -> list[str]:
    """Issue 28 item 5's verdict from the rows: the clutter is in the way of most CAD-only
    plans, optimistic collides, conservative refuses and never collides, and conservative +
    views never collides and solves more than conservative alone."""
    solvable = {r["id"] for r in rows if r["policy"] == "ground truth" and r["ok"]}

    def of(policy: str) -> tuple[int, int, int, int]:
        mine = [r for r in rows if r["policy"] == policy]
        hits = sum(r["ok"] and r["collides"] for r in mine)
        refused = sum(not r["ok"] for r in mine)
        solved = sum(r["ok"] and not r["collides"] for r in mine if r["id"] in solvable)
        return len(mine), hits, refused, solved

    n, cad_hits, _, _ = of(CAD_ONLY)
    _, opt_hits, _, _ = of("optimistic")
    _, con_hits, con_refused, con_solved = of("conservative")
    _, views_hits, _, views_solved = of(VIEWS)
    met = (
        cad_hits > n / 2
        and opt_hits > 0
        and con_hits == 0
        and con_refused > 0
        and views_hits == 0
        and views_solved > con_solved
    )
    share = len(solvable) or 1
    return [
        f"- Clutter in the way of the CAD-only plan: {cad_hits} of {n} problems.",
        f"- Optimistic: {opt_hits} plans collide in the ground truth.",
        f"- Conservative: {con_hits} collide, {con_refused} refused, solves "
        f"{con_solved / share:.0%} of the ground truth's {len(solvable)}.",
        f"- Conservative + views: {views_hits} collide, solves {views_solved / share:.0%}.",
        "",
        "The benchmark separates the policies (clutter in the way of most CAD-only plans,",
        "optimistic collides, conservative refuses without colliding, views solve more than",
        f"conservative without colliding): {verdict(met)}.",
    ]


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
            try:
                result = plan_and_validate(robot, cell, order, policy=policy)
            except PlanningError as error:
                out.append((cell.name, policy, "–", f"refused ({error})", "–", "–", "–"))
                continue
            seconds = time.perf_counter() - began
            taken = result.observed.views_taken if result.observed else []
            out.append(
                (
                    cell.name,
                    policy,
                    len(taken),
                    "yes" if result.validation.valid else "no",
                    len(result.validation.collisions),
                    f"{result.plan.cycle_time:.1f}",
                    f"{seconds:.1f}",
                )
            )
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--problems", type=int, default=8, help="transit problems")
    parser.add_argument(
        "--quick", action="store_true", help="6 problems, no whole orders; implies --no-write"
    )
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    if args.quick:
        args.problems, args.no_write = 6, True
    began = time.perf_counter()
    rows = run_problems(
        lambda robot, cell: problems(robot, cell, args.problems, 11, in_the_way, way=True),
        {CAMERAS: (FIXED_TWO, True)},
        POLICIES,
    )
    table = policy_table(rows)
    print("\n".join(table), f"\n{time.perf_counter() - began:.0f} s", flush=True)
    separation = separates(rows)
    rates = ["| cell | model | CAD-only /s | observed /s | slowdown |", "|---|---|---|---|---|"]
    measured = check_rates()
    worst = max(base / observed for *_, base, observed in measured)
    for name, policy, base, observed in measured:
        rates.append(
            f"| {name} | {policy} | {base:,.0f} | {observed:,.0f} | {base / observed:.2f}× |"
        )
        print(rates[-1])
    orders = [
        "| cell | policy | views taken | valid in the ground truth | collisions | cycle s "
        "| plan + validate s |",
        "|---|---|---|---|---|---|---|",
    ]
    if not args.quick:
        for row in whole_orders():
            orders.append("| " + " | ".join(str(v) for v in row) + " |")
            print(orders[-1])
    body = [
        "## Partial observability",
        "",
        stamp(SECTION, MODULES),
        f"{args.problems} transits in the UR5 cell, one scene each, hidden clutter in the way",
        "of every one (an object where the straight joint path meets it, two at random), each",
        f"object at least {END_CLEARANCE * 100:.0f} cm from the robot at both ends. The robot stands at",
        "the start; two fixed cameras (front, top) and a wrist camera observe with it there",
        "(with all five fixed cameras the object in the way is seen, and no policy meets it).",
        "CAD only plans without sensing: its collisions count the problems whose clutter is in",
        "the way of the plan CAD alone gives. Solved: planned and free in the ground truth",
        "(every segment, view motions too, at 0.01 rad), as a share of the problems the",
        "ground-truth planner solves; refused: no plan. The two middle conservative rows put",
        "back one former assumption each: unseen voxels against CAD surfaces free (until",
        "2026-12-23), unseen space within 4 cm (two voxels) of the arm at its start free",
        f"(until issue 16's review). Views: at most {VIEW_BUDGET} a problem.",
        "",
        *table,
        "",
        *separation,
        "",
        "Collision checks near the tasks (task IK solutions + N(0, 0.15 rad), 20,000",
        "configurations, best of 3), observed worlds against the CAD-only world:",
        "",
        *rates,
        "",
        f"Target: within {SLOWDOWN:g}× of the CAD-only world: {verdict(worst <= SLOWDOWN)} "
        f"(worst {worst:.2f}×).",
        "",
    ]
    if not args.quick:
        body += [
            "Whole orders (nearest neighbour) of the example cells with their own cameras,",
            "planned on the observed model from home (views where unseen space blocks the way",
            "and a camera rides on the robot), then validated at 1 ms in the ground truth:",
            "",
            *orders,
        ]
    if args.no_write:
        print("\n".join(body))
    else:
        write_section(SECTION, "\n".join(body))


if __name__ == "__main__":
    main()
