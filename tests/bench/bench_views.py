"""Active views and CAD-depth differencing under partial observability.

Transit problems in the UR5 cell with hidden clutter: the scenes of bench_observation.py
(same generator, same seed: one object in the way of one problem, two at random) and
scenes whose clutter lies within 2 cm of a CAD surface (on the table, the riser, beside a
clamp or the back stop). The robot stands at the start of each problem; the cameras
(per camera set) observe with it there, its own volume there is known free. Per policy:
the ground-truth planner (CAD and hidden objects exactly), conservative, optimistic, and
conservative + active views (with the wrist camera). Every segment a plan has (view
motions included) is checked in the ground truth at 0.01 rad; success counts the problems
the ground-truth planner solves; beside it, the share of those whose ends both stand at least
a voxel from every hidden object (the ground truth plans with exact geometry; a voxel model
cannot certify an end nearer clutter than its voxels). The failures of two fixed + wrist
with views are tallied by cause (the planner's last refusal).

Detection: hidden objects within 2 cm of a CAD surface, all fixed cameras, robot at home: a
scene counts as detected when an obstacle voxel of the model lies on or beside the object;
CAD-depth differencing (robots.observation) against the one-voxel proximity rule it
replaced (returns within a voxel of a CAD surface dropped).

With ``--history`` every conservative policy runs a second time knowing what a cycle would
know by then, which the problems above leave out: the cameras also looked with the robot at
home (every plan begins there, `plan_observed`), and what the robot swept there and on the
approach of the task it stands above (it has just drilled there and come back up) is free.

Run: nice -n 10 .venv/bin/python tests/bench/bench_views.py [--scenes N] [--near-scenes N]
[--history]  (docs/benchmarks/views.md)
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import trimesh
from bench_observation import OPTIONS, obstacle_near
from report import COLLISION_CHECKER, stamp, verdict, write_section
from scipy import ndimage

from robots import EXAMPLE_CELLS as CELLS
from robots.cartesian import approach_path
from robots.cell import DepthSensor, Obstacle, load_cell
from robots.collision import CollisionWorld
from robots.geometry import Box, Cylinder
from robots.kinematics import frame_pose
from robots.motion import densify
from robots.observation import OCCUPIED, Observation, cad_mask, observed_model
from robots.reachability import reach_tasks, worlds_for
from robots.robot import load_robot
from robots.sensors import Scene, robot_meshes
from service.planning.activeviews import STALLED, STALLED_PER_BLOCK, VIEW_BUDGET, ActiveViews
from service.planning.cellplan import PlanningError, plan_transit_looking

PROBLEMS = 10
HISTORY = "with history"  # the policies that also know the cycle's past (--history)
SWEEP_STEP = 0.01  # rad between the configurations whose volume the approach sweeps
VOXEL = 0.02  # m: the example cell's voxel size; no voxel model certifies an end nearer clutter
SECTION = "views"
MODULES = (
    *COLLISION_CHECKER,
    "robots/observation.py",
    "robots/nbv.py",
    "robots/voxels.py",
    "robots/sensors.py",
    "robots/motion.py",
    "service/planning/activeviews.py",
    "service/planning/cellplan.py",
)
VIEWS = ("two fixed + wrist", "conservative + views")  # the target
TARGET = 0.95  # issue 16: share of the ground truth's solvable transits VIEWS solves, 0 collisions
# The wrist camera alone rarely finds known-free space to move in: fewer views keep the run short.
WRIST_ONLY_BUDGET = 3
FIXED_TWO = ("cam-front", "cam-top")
CAMERA_SETS = {
    "all fixed": (None, False),
    "two fixed": (FIXED_TWO, False),
    "two fixed + wrist": (FIXED_TWO, True),
    "wrist only": ((), True),
}
# Near-CAD clutter: (x, y) ranges on a CAD top surface at height z (m).
SURFACES = (
    ("table", (0.15, 0.9), (-0.45, 0.45), 0.75),
    ("riser", (0.32, 0.68), (-0.14, 0.14), 0.80),
    ("plate", (0.34, 0.66), (-0.15, 0.15), 0.81),
)


def wrist_camera(cell) -> DepthSensor:
    """The wrist camera of the example cell (robots/examples/cells.py), or one like it."""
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
    sensors = [s for s in cell.sensors if s.mount is None]
    if fixed is not None:
        sensors = [s for s in sensors if s.name in fixed]
    if wrist:
        sensors.append(wrist_camera(cell))
    return cell.model_copy(update={"sensors": sensors})


def near_cad(rng: np.random.Generator, k: int) -> Obstacle:
    """A box or cylinder resting 0–2 cm above a CAD top surface."""
    _, xs, ys, z = SURFACES[rng.integers(len(SURFACES))]
    gap = rng.uniform(0.0, 0.02)
    if rng.random() < 0.5:
        size = rng.uniform(0.03, 0.07, 3)
        geometry, half = Box(type="box", size=tuple(size)), size[2] / 2
    else:
        radius, length = float(rng.uniform(0.01, 0.03)), float(rng.uniform(0.04, 0.12))
        geometry, half = Cylinder(type="cylinder", radius=radius, length=length), length / 2
    centre = [rng.uniform(*xs), rng.uniform(*ys), z + gap + half]
    return Obstacle(
        name=f"near-{k}", geometry=geometry, pose={"xyz": centre, "rpy": [0, 0, rng.uniform(-3, 3)]}
    )


def scenes(robot, starts, count: int, near: bool) -> list[tuple[list[Obstacle], list]]:
    """(hidden objects, problems) per scene; the first family as bench_observation.py."""
    rng = np.random.default_rng(11 if not near else 23)
    out = []
    for _ in range(count):
        problems = [
            tuple(starts[i] for i in rng.choice(len(starts), size=2, replace=False))
            for _ in range(PROBLEMS)
        ]
        if near:
            hidden = [near_cad(rng, k) for k in range(3)]
        else:
            qa, qb = problems[0]
            middle = frame_pose(robot, (qa + qb) / 2, "tool0").translation
            hidden = [obstacle_near(rng, middle, 0)]
            hidden += [
                obstacle_near(rng, rng.uniform([0.25, -0.35, 0.9], [0.75, 0.35, 1.3]), k)
                for k in (1, 2)
            ]
        out.append((hidden, problems))
    return out


def solve(robot, cell, truth, qa, qb, approach, policies: list[str], seed: int) -> list[dict]:
    """One problem under each policy, all planning on one observation made with the robot at
    ``qa`` (each views policy on its own copy: its views add to it). Policies ending in
    HISTORY know what a cycle would have by then: the cameras' views with the robot at home
    as well, and free what it has swept at home and on the task's approach (``approach``:
    the task pose up to ``qa``), which it has just done."""
    at_start = robot_meshes(truth, qa)
    scene = Scene(cell, at_start)
    observation = Observation.for_cell(cell)
    observation.integrate(*scene.capture_all(cell.sensors, robot, qa, np.random.default_rng(seed)))
    past, been = observation, at_start
    if any(p.endswith(HISTORY) for p in policies):
        at_home = robot_meshes(truth, robot.home)
        past = copy.deepcopy(observation)
        home = Scene(cell, at_home)
        rng = np.random.default_rng(seed + 1)
        past.integrate(*home.capture_all(cell.sensors, robot, robot.home, rng))
        been = at_home + [m for q in approach for m in robot_meshes(truth, q)]
    rows = []
    for policy in policies:
        began = time.perf_counter()
        base, history, _ = policy.partition(f", {HISTORY}")
        seen, known = (past, been) if history else (observation, at_start)
        model_policy = "optimistic" if base == "optimistic" else "conservative"
        model = observed_model(cell, seen, known, model_policy)
        worlds = {"drill-5": model.world(robot, cell, "drill-5")}
        views = None
        if base == "conservative + views":
            fixed = any(s.mount is None for s in cell.sensors)
            budget = VIEW_BUDGET if fixed else WRIST_ONLY_BUDGET
            views = ActiveViews(
                robot, cell, copy.deepcopy(seen), scene, known, OPTIONS, budget=budget, seed=seed
            )
        rows.append(plan_and_check(robot, truth, worlds, qa, qb, views, began))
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
    row = {"ok": segments is not None, "plan_s": time.perf_counter() - began, "why": why}
    row["views"] = len(views.taken) if views else 0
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


def end_clearance(robot, truth: CollisionWorld, hidden: list[Obstacle], qs) -> float:
    """The least distance (m) from the robot at any of ``qs`` to a hidden object."""
    objects = trimesh.collision.CollisionManager()
    for h in hidden:
        objects.add_object(h.name, h.geometry.mesh().apply_transform(h.pose.matrix()))
    gaps = []
    for q in qs:
        body = trimesh.collision.CollisionManager()
        for k, mesh in enumerate(robot_meshes(truth, q)):
            body.add_object(str(k), mesh)
        gaps.append(body.min_distance_other(objects))
    return float(min(gaps))


def transit_rows(near: bool, count: int, history: bool = False) -> list[dict]:
    cell0 = load_cell(CELLS / "ur5-drill-plate.yaml")
    if cell0.unknown_space.voxel_size != VOXEL:
        raise ValueError(f"VOXEL is {VOXEL} m, the cell's voxels {cell0.unknown_space.voxel_size}")
    robot = load_robot(with_cameras(cell0, None, True))
    cad = CollisionWorld.for_cell(robot, cell0, "drill-5")
    starts, approaches = [], []
    for reach in reach_tasks(robot, cell0, worlds_for(robot, cell0)):
        if reach.tool == "drill-5" and reach.solutions:
            move = approach_path(cad, reach.solutions[0], 0.05)
            if move.ok:
                starts.append(move.path[0])
                approaches.append(densify(np.asarray(move.path), SWEEP_STEP))
    rows = []
    for s, (hidden, problems) in enumerate(scenes(robot, starts, count, near)):
        base = cell0.model_copy(update={"hidden": hidden})
        truth = CollisionWorld.for_cell(robot, base, "drill-5", include_hidden=True)
        for p, (qa, qb) in enumerate(problems):
            if not (truth.is_valid(qa) and truth.is_valid(qb)):
                continue
            approach = approaches[next(i for i, q in enumerate(starts) if q is qa)]
            if history and not truth.valid_mask(np.vstack([approach, robot.home])).all():
                continue  # the robot could not have stood at home or done the task below it
            began = time.perf_counter()
            reference = plan_and_check(robot, truth, {"drill-5": truth}, qa, qb, None, began)
            reference["clearance"] = end_clearance(robot, truth, hidden, (qa, qb))
            rows.append({"set": "-", "policy": "ground truth", "id": (s, p), **reference})
            for label, (fixed, wrist) in CAMERA_SETS.items():
                cell = with_cameras(base, fixed, wrist)
                policies = ["conservative", "optimistic"]
                if wrist:
                    policies.append("conservative + views")
                if history:
                    policies += [
                        f"{policy}, {HISTORY}" for policy in policies if policy != "optimistic"
                    ]
                solved = solve(robot, cell, truth, qa, qb, approach, policies, 100 * s + p)
                for policy, row in zip(policies, solved, strict=True):
                    rows.append({"set": label, "policy": policy, "id": (s, p), **row})
            brief = " ".join(
                f"{r['set']}/{r['policy']}:{'ok' if r['ok'] else '-'}{r['views'] or ''}"
                for r in rows
                if r["id"] == (s, p)
            )
            print(f"scene {s} problem {p}: {brief}", flush=True)
    return rows


def transit_table(rows: list[dict]) -> list[str]:
    truth = {r["id"]: r for r in rows if r["policy"] == "ground truth"}
    solvable = {k for k, r in truth.items() if r["ok"]}
    clear = {k for k in solvable if truth[k]["clearance"] >= VOXEL}
    table = [
        "| cameras | policy | solvable problems | solved (of ground truth) "
        f"| solved, ends ≥ {VOXEL * 100:.0f} cm from clutter | collisions in validation "
        "| views per problem (max) | added cycle s (mean) | planning s median |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    keys = [("-", "ground truth")] + [
        (label, policy)
        for label, (_, wrist) in CAMERA_SETS.items()
        for base in ("conservative", "optimistic", *(("conservative + views",) if wrist else ()))
        for policy in (base, f"{base}, {HISTORY}")
    ]
    for label, policy in keys:
        mine = [r for r in rows if r["set"] == label and r["policy"] == policy]
        if not mine:
            continue
        fair = [r for r in mine if r["id"] in solvable]
        solved = [r for r in fair if r["ok"]]
        spaced = [r for r in fair if r["id"] in clear]
        spaced_ok = sum(r["ok"] for r in spaced) / max(len(spaced), 1)
        hits = sum(r["collides"] for r in mine if r["ok"])
        views = [r["views"] for r in mine]
        added = [r["duration"] - truth[r["id"]]["duration"] for r in solved]
        table.append(
            f"| {label} | {policy} | {len(fair)} | {len(solved) / max(len(fair), 1):.0%} "
            f"| {spaced_ok:.0%} of {len(spaced)} | {hits} | {np.mean(views):.2f} ({max(views)}) "
            f"| {np.mean(added) if added else 0:+.2f} | {np.median([r['plan_s'] for r in mine]):.2f} |"
        )
    return table


def views_target(families: dict[str, list[dict]]) -> str:
    """Issue 16's target for VIEWS, per family, against the figures of the tables above."""
    parts, met = [], True
    for name, rows in families.items():
        solvable = {r["id"] for r in rows if r["policy"] == "ground truth" and r["ok"]}
        mine = [r for r in rows if (r["set"], r["policy"]) == VIEWS]
        share = sum(r["ok"] for r in mine if r["id"] in solvable) / max(len(solvable), 1)
        hits = sum(r["collides"] for r in mine if r["ok"])
        met &= share >= TARGET and hits == 0
        parts.append(f"{name} {share:.0%}, {hits} collisions")
    return (
        f"Target (issue 16): {VIEWS[0]}, {VIEWS[1]}, solves ≥ {TARGET:.0%} of the transits the "
        f"ground truth solves, with no collision: {verdict(met)} ({'; '.join(parts)})."
    )


def cause_table(families: dict[str, list[dict]]) -> list[str]:
    """Per family, the failures of two fixed + wrist with views among the ground-truth-solvable
    problems, by cause, and how many of them had an end within a voxel of clutter."""
    counts: dict[str, dict[str, list[int]]] = {}
    for name, rows in families.items():
        truth = {r["id"]: r for r in rows if r["policy"] == "ground truth"}
        for r in rows:
            if (r["set"], r["policy"]) != VIEWS or r["ok"] or not truth[r["id"]]["ok"]:
                continue
            tally = counts.setdefault(r["why"], {}).setdefault(name, [0, 0])
            tally[0] += 1
            tally[1] += truth[r["id"]]["clearance"] < VOXEL
    names = list(families)
    table = [
        "| cause | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for why in sorted(counts, key=lambda w: -sum(n for n, _ in counts[w].values())):
        cells = [counts[why].get(n, [0, 0]) for n in names]
        table.append(
            f"| {why} | "
            + " | ".join(f"{n} ({close} within {VOXEL * 100:.0f} cm)" for n, close in cells)
            + " |"
        )
    return table


def detection(count: int) -> list[str]:
    """Hidden objects near CAD: seen by differencing, by the proximity rule."""
    cell0 = load_cell(CELLS / "ur5-drill-plate.yaml")
    robot = load_robot(cell0)
    cad = CollisionWorld.for_cell(robot, cell0, "drill-5")
    rng = np.random.default_rng(31)
    at_home = robot_meshes(cad, robot.home)
    table = [
        "| cameras | scenes | detected, CAD-depth differencing | detected, one-voxel proximity rule |",
        "|---|---|---|---|",
    ]
    found = {label: [0, 0] for label in ("all fixed", "two fixed")}
    for _ in range(count):
        hidden = [near_cad(rng, 0)]
        for label, fixed in (("all fixed", None), ("two fixed", FIXED_TWO)):
            cell = with_cameras(cell0.model_copy(update={"hidden": hidden}), fixed, False)
            observation = Observation.for_cell(cell)
            observation.integrate(
                *Scene(cell, at_home).capture_all(
                    cell.sensors, robot, robot.home, np.random.default_rng(int(rng.integers(1000)))
                )
            )
            model = observed_model(cell, observation, at_home, "optimistic")
            sensed = next(v.mask for v in model.voxels if v.name == "voxels:occupied")
            proximity = (observation.state == OCCUPIED) & ~ndimage.binary_dilation(
                cad_mask(cell, observation)
            )
            mesh = hidden[0].geometry.mesh().apply_transform(hidden[0].pose.matrix())
            near = ndimage.binary_dilation(_touched(mesh, observation))
            found[label][0] += bool((sensed & near).any())
            found[label][1] += bool((proximity & near).any())
    for label, (new, old) in found.items():
        table.append(f"| {label} | {count} | {new / count:.0%} | {old / count:.0%} |")
        print(table[-1], flush=True)
    return table


def _touched(mesh, observation: Observation) -> np.ndarray:
    """Voxels a mesh's surface passes through."""
    out = np.zeros(observation.shape, dtype=bool)
    points = np.vstack([mesh.vertices, mesh.sample(2000, seed=0)])
    ijk, inside = observation.index(points)
    out[tuple(ijk[inside].T)] = True
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=20, help="bench_observation scenes")
    parser.add_argument("--near-scenes", type=int, default=10, help="near-CAD clutter scenes")
    parser.add_argument("--detection-scenes", type=int, default=60)
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    parser.add_argument(
        "--history",
        action="store_true",
        help=f"also each conservative policy '{HISTORY}': views from home too, home and the "
        "task's approach known free; skips problems where either meets hidden clutter; implies "
        "--no-write",
    )
    args = parser.parse_args()
    args.no_write |= args.history
    detected = detection(args.detection_scenes)
    tables, families = {}, {}
    for name, near, count in (
        ("clutter in the way", False, args.scenes),
        ("clutter within 2 cm of CAD", True, args.near_scenes),
    ):
        began = time.perf_counter()
        families[name] = transit_rows(near, count, args.history)
        tables[name] = transit_table(families[name])
        print("\n".join(tables[name]), f"\n{time.perf_counter() - began:.0f} s", flush=True)
    causes = cause_table(families)
    print("\n".join(causes), flush=True)
    body = [
        "## Active views and CAD-depth differencing",
        "",
        stamp(SECTION, MODULES),
        "UR5 cell, transits between approach poses; the robot stands at the start and the",
        "cameras observe with it there. Camera sets: all five fixed cameras, two (front, top),",
        "two + the wrist camera (`cam-wrist`, on `tool0`), the wrist camera alone.",
        "Success counts the problems the ground-truth planner solves; collisions: every",
        "segment (view motions too) checked in the ground truth at 0.01 rad; added cycle:",
        "the plan's duration (views included) minus the ground-truth plan's. Views: at most",
        f"{VIEW_BUDGET} per problem ({WRIST_ONLY_BUDGET} with the wrist camera alone); a motion is given up",
        f"after {STALLED_PER_BLOCK} views that each revealed under {STALLED:.0%} of its unknown region.",
        "",
    ]
    for name, table in tables.items():
        body += [f"{name[0].upper()}{name[1:]}:", "", *table, ""]
    body += [views_target(families), ""]
    body += [
        "Why two fixed + wrist with views failed where the ground truth succeeded (the",
        "planner's last refusal; in brackets, problems with an end within a voxel of clutter):",
        "",
        *causes,
        "",
    ]
    body += [
        "Hidden objects within 2 cm of a CAD surface (table, riser, plate), robot at home:",
        "detected when an obstacle voxel lies on or beside the object.",
        "",
        *detected,
    ]
    if args.no_write:
        print("\n".join(body))
    else:
        write_section(SECTION, "\n".join(body))


if __name__ == "__main__":
    main()
