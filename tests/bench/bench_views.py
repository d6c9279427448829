"""Active views and CAD-depth differencing under partial observability.

Transit problems in the UR5 cell, one scene each (the generator of bench_observation.py):
clutter in the way (an object where the straight joint path meets it, two at random), and
clutter within 2 cm of a CAD surface (three objects on the table, the riser or the plate);
every object at least 4 cm (more than a voxel's diagonal) from the robot at both ends. The robot stands at the
start; the cameras (per camera set: two fixed, front and top, or all five, each with the
wrist camera) observe with it there. Per camera set: conservative, and conservative +
active views (the wrist camera looks where unseen space blocks the way), beside the
ground-truth planner (CAD and hidden objects exactly). Views are chosen from the planner's
own model only (`service.planning.activeviews`); every segment a plan has (view motions
included) is checked in the ground truth at 0.01 rad. The failures of conservative + views
are tallied by cause (the planner's last refusal).

Detection: hidden objects within 2 cm of a CAD surface, all fixed cameras, robot at home: a
scene counts as detected when an obstacle voxel of the model lies on or beside the object;
CAD-depth differencing (robots.observation) against the one-voxel proximity rule it
replaced (returns within a voxel of a CAD surface dropped).

Run: nice -n 10 .venv/bin/python tests/bench/bench_views.py [--problems N] [--quick]
(docs/benchmarks/views.md)
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_observation import (
    FIXED_TWO,
    VIEWS,
    in_the_way,
    policy_table,
    problems,
    run_problems,
    with_cameras,
)
from report import COLLISION_CHECKER, stamp, verdict, write_section
from scipy import ndimage

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import Obstacle, load_cell
from robots.collision import CollisionWorld
from robots.geometry import Box, Cylinder
from robots.observation import OCCUPIED, Observation, cad_mask, observed_model
from robots.robot import load_robot
from robots.sensors import Scene, robot_meshes
from service.planning.activeviews import STALLED, STALLED_PER_BLOCK, VIEW_BUDGET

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
TARGET = 0.90  # issue 28: share of the ground truth's solved transits VIEWS solves, 0 collisions
VIEW_SECONDS = 1.0  # issue 28: median seconds to plan a view
CAMERA_SETS = {"two fixed + wrist": (FIXED_TWO, True), "five fixed + wrist": (None, True)}
POLICIES = ("conservative", VIEWS)
# Near-CAD clutter: (x, y) ranges on a CAD top surface at height z (m).
SURFACES = (
    ("table", (0.15, 0.9), (-0.45, 0.45), 0.75),
    ("riser", (0.32, 0.68), (-0.14, 0.14), 0.80),
    ("plate", (0.34, 0.66), (-0.15, 0.15), 0.81),
)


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


def near_cad_clutter(robot, rng, qa, qb) -> list[Obstacle]:
    return [near_cad(rng, k) for k in range(3)]


def views_target(families: dict[str, list[dict]]) -> list[str]:
    """Issue 28's target for VIEWS, per camera set, from the rows of the tables above."""
    lines = []
    for label in CAMERA_SETS:
        parts, met = [], True
        view_s, view_cpu = [], []
        for name, rows in families.items():
            solvable = {r["id"] for r in rows if r["policy"] == "ground truth" and r["ok"]}
            mine = [r for r in rows if (r["set"], r["policy"]) == (label, VIEWS)]
            share = sum(r["ok"] and not r["collides"] for r in mine if r["id"] in solvable)
            share /= max(len(solvable), 1)
            hits = sum(r["collides"] for r in mine if r["ok"])
            view_s += [s for r in mine for s in r["view_s"]]
            view_cpu += [s for r in mine for s in r["view_cpu"]]
            met &= share >= TARGET and hits == 0
            parts.append(f"{name} {share:.0%}, {hits} collisions")
        median = float(np.median(view_s)) if view_s else float("nan")
        cpu = float(np.median(view_cpu)) if view_cpu else float("nan")
        met &= bool(view_s) and median <= VIEW_SECONDS
        lines.append(
            f"- {label}: {'; '.join(parts)}; a view planned in {median:.2f} s median "
            f"(of {len(view_s)}; {cpu:.2f} s of CPU time): {verdict(met)}."
        )
    return lines


def cause_table(families: dict[str, list[dict]]) -> list[str]:
    """Per camera set and family, the failures of VIEWS among the ground-truth-solvable
    problems, by cause."""
    columns = [(label, name) for label in CAMERA_SETS for name in families]
    counts: dict[str, dict[tuple[str, str], int]] = {}
    for name, rows in families.items():
        truth = {r["id"]: r for r in rows if r["policy"] == "ground truth"}
        for r in rows:
            if r["policy"] != VIEWS or r["ok"] or not truth[r["id"]]["ok"]:
                continue
            tally = counts.setdefault(r["why"], {})
            tally[(r["set"], name)] = tally.get((r["set"], name), 0) + 1
    table = [
        "| cause | " + " | ".join(f"{label}, {name}" for label, name in columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    for why in sorted(counts, key=lambda w: -sum(counts[w].values())):
        cells = [str(counts[why].get(c, 0)) for c in columns]
        table.append(f"| {why} | " + " | ".join(cells) + " |")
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
    parser.add_argument("--problems", type=int, default=5, help="transits per family")
    parser.add_argument("--detection-scenes", type=int, default=10)
    parser.add_argument(
        "--quick", action="store_true", help="3 problems a family, 5 detection scenes; no write"
    )
    parser.add_argument("--no-write", action="store_true", help="print, leave the docs be")
    args = parser.parse_args()
    if args.quick:
        args.problems, args.detection_scenes, args.no_write = 3, 5, True
    detected = detection(args.detection_scenes)
    tables, families = {}, {}
    for name, clutter, way, seed in (
        ("clutter in the way", in_the_way, True, 11),
        ("clutter within 2 cm of CAD", near_cad_clutter, False, 23),
    ):
        began = time.perf_counter()

        def family(robot, cell, clutter=clutter, way=way, seed=seed):
            return problems(robot, cell, args.problems, seed, clutter, way)

        families[name] = run_problems(family, CAMERA_SETS, POLICIES, log=f"{name}: ")
        tables[name] = policy_table(families[name])
        print("\n".join(tables[name]), f"\n{time.perf_counter() - began:.0f} s", flush=True)
    causes = cause_table(families)
    print("\n".join(causes), flush=True)
    body = [
        "## Active views and CAD-depth differencing",
        "",
        stamp(SECTION, MODULES),
        f"UR5 cell, {args.problems} transits between approach poses per family, one scene",
        "each, every hidden object at least 4 cm from the robot at both ends. The robot stands",
        "at the start and the cameras observe with it there: two fixed (front, top) or all",
        "five, each with the wrist camera (`cam-wrist`, on `tool0`). Solved: planned and free",
        "in the ground truth (every segment, view motions too, at 0.01 rad), as a share of the",
        "problems the ground-truth planner solves; added cycle: the plan's duration (views",
        f"included) minus the ground-truth plan's. Views: at most {VIEW_BUDGET} per problem; a",
        f"motion is given up after {STALLED_PER_BLOCK} views in a row that each revealed under "
        f"{STALLED:.0%} of every unseen region it was taken for. Views are chosen from the",
        "planner's own model. A view's planning time is wall time (the target's); its CPU time",
        "(the process's) is given beside it, the wall time on a loaded machine being mostly",
        "waiting.",
        "",
    ]
    for name, table in tables.items():
        body += [f"{name[0].upper()}{name[1:]}:", "", *table, ""]
    body += [
        f"Target (issue 28): conservative + views solves ≥ {TARGET:.0%} of what the ground "
        f"truth solves in both families, no collision, a view planned in ≤ {VIEW_SECONDS:g} s "
        "median:",
        "",
        *views_target(families),
        "",
    ]
    body += [
        "Why conservative + views failed where the ground truth succeeded (the planner's last",
        "refusal):",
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
