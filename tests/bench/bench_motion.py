"""Motion planning and timing per segment, and the end-to-end plan of a 24-task part.

Segments: random task-to-task transits between the approach poses (standoff 5 cm above the
task) of the example cells' parts, with the same tool, in the CAD world and in the
ground-truth world (hidden obstacles known, so more clutter). Every start and goal is
collision-free, so every segment is expected to have a solution.

Run: .venv/bin/python tests/bench/bench_motion.py  (docs/benchmarks/motion.md)
"""

from __future__ import annotations

import time

import numpy as np
from report import COLLISION_CHECKER, stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots.cartesian import approach_path
from robots.cell import load_cell
from robots.motion import MotionOptions, plan_motion
from robots.reachability import reach_tasks, worlds_for
from robots.robot import load_robot
from robots.timing import time_parameterize
from robots.validation import validate_plan
from service.learning.ordering import resolve_order
from service.planning.cellplan import plan_cell

SECTION = "motion"
MODULES = (
    *COLLISION_CHECKER,
    "robots/motion.py",
    "robots/timing.py",
    "robots/cartesian.py",
    "robots/kinematics.py",
    "robots/reachability.py",
    "robots/validation.py",
    "service/planning/cellplan.py",
)
SEGMENTS_PER_WORLD = 60
PLAN_MS, TOPPRA_MS, END_TO_END_S = 10.0, 15.0, 10.0  # targets


def approach_starts(robot, cell, worlds) -> dict[str, list[np.ndarray]]:
    """Per tool, the configurations 5 cm above each task where transits begin and end."""
    out: dict[str, list[np.ndarray]] = {}
    for reach in reach_tasks(robot, cell, worlds):
        for q in reach.solutions:
            move = approach_path(worlds[reach.tool], q, 0.05)
            if move.ok:
                out.setdefault(reach.tool, []).append(move.path[0])
                break
    return out


def segment_rows(options: MotionOptions) -> list[dict]:
    rows = []
    rng = np.random.default_rng(0)
    for path in sorted(CELLS.glob("*.yaml")):
        cell = load_cell(path)
        robot = load_robot(cell)
        for world_name, hidden in (("CAD", False), ("truth", True)):
            worlds = worlds_for(robot, cell, include_hidden=hidden)
            starts = approach_starts(robot, cell, worlds)
            for _ in range(SEGMENTS_PER_WORLD):
                tool = rng.choice(sorted(starts))
                a, b = rng.choice(len(starts[tool]), size=2, replace=False)
                qa, qb = starts[tool][a], starts[tool][b]
                began = time.perf_counter()
                result = plan_motion(worlds[tool], qa, qb, options)
                plan_s = time.perf_counter() - began
                timing_s = None
                if result.ok:
                    began = time.perf_counter()
                    time_parameterize(robot, result.path)
                    timing_s = time.perf_counter() - began
                rows.append(
                    {
                        "cell": cell.name,
                        "world": world_name,
                        "ok": result.ok,
                        "planner": result.planner,
                        "plan": plan_s,
                        "timing": timing_s,
                    }
                )
    return rows


def end_to_end() -> list[tuple[str, int, float, float, bool]]:
    out = []
    for path in sorted(CELLS.glob("*.yaml")):
        cell = load_cell(path)
        began = time.perf_counter()
        robot = load_robot(cell)
        order = resolve_order("nearest", cell.part)
        worlds = worlds_for(robot, cell, include_hidden=True)
        plan = plan_cell(robot, cell, order, worlds=worlds)
        planned = time.perf_counter() - began
        report = validate_plan(robot, cell, [s.segment for s in plan.segments])
        out.append((cell.name, len(order), planned, time.perf_counter() - began, report.valid))
    return out


def stats(values: list[float]) -> str:
    ms = np.array(values) * 1000
    return f"{np.median(ms):.1f} | {np.percentile(ms, 95):.1f} | {ms.max():.1f}"


def targets(rows: list[dict], e2e: list[tuple[str, int, float, float, bool]]) -> str:
    """RRTConnect's targets (its segments) and the end-to-end one, each against its figure."""
    ok = [r for r in rows if r["ok"]]
    median = float(np.median([r["plan"] for r in rows])) * 1000
    toppra = max((r["timing"] for r in ok), default=float("inf")) * 1000
    slowest = max(total for *_, total, _ in e2e)
    checks = [
        (f"RRTConnect median ≤ {PLAN_MS:g} ms", median <= PLAN_MS, f"{median:.1f} ms"),
        ("100 % success", len(ok) == len(rows), f"{len(ok) / len(rows):.0%}"),
        (f"TOPPRA ≤ {TOPPRA_MS:g} ms a segment", toppra <= TOPPRA_MS, f"max {toppra:.1f} ms"),
        (
            f"end to end ≤ {END_TO_END_S:g} s",
            slowest <= END_TO_END_S,
            f"slowest plan + validation {slowest:.2f} s",
        ),
    ]
    return "Targets: " + "; ".join(f"{t}: {verdict(c)} ({f})" for t, c, f in checks) + "."


def main() -> None:
    table = [
        "| planner | cell | world | segments | success | direct "
        "| plan ms median | p95 | max | TOPPRA ms median | p95 | max |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rrt: list[dict] = []
    for planner in ("RRTConnect", "PRM", "BITstar"):
        rows = segment_rows(MotionOptions(planner=planner, time_limit=1.0))
        groups = [("all", "all", rows)]
        if planner == "RRTConnect":
            rrt = rows
            groups += [
                (c, w, [r for r in rows if r["cell"] == c and r["world"] == w])
                for c in sorted({r["cell"] for r in rows})
                for w in ("CAD", "truth")
            ]
        for cell, world, group in groups:
            ok = [r for r in group if r["ok"]]
            direct = sum(r["planner"] == "direct" for r in group)
            table.append(
                f"| {planner} | {cell} | {world} | {len(group)} | {len(ok) / len(group):.0%} "
                f"| {direct / len(group):.0%} "
                f"| {stats([r['plan'] for r in group])} | {stats([r['timing'] for r in ok])} |"
            )
            print(table[-1])
    e2e = ["| cell | tasks | plan s | plan + validation s | valid |", "|---|---|---|---|---|"]
    whole = end_to_end()
    for name, n, planned, total, valid in whole:
        e2e.append(f"| {name} | {n} | {planned:.2f} | {total:.2f} | {'yes' if valid else 'no'} |")
        print(e2e[-1])
    body = "\n".join(
        [
            "## Motion planning, timing, end to end",
            "",
            stamp(SECTION, MODULES),
            f"{SEGMENTS_PER_WORLD} random same-tool task-to-task transits per cell and world,",
            "between the approach poses 5 cm above the tasks; 'truth' plans with the hidden",
            "obstacles known.",
            "'direct': the straight joint-space segment was free and no planner ran. Planning time",
            "includes start/goal checks and simplification; TOPPRA time includes the torque",
            "constraint (pinocchio RNEA). Time limit 1 s per segment; the asymptotically optimal",
            "planners (PRM, BIT*) use all of it whenever the direct segment is blocked.",
            f"Targets: RRTConnect median ≤ {PLAN_MS:g} ms and 100 % success; TOPPRA ≤ "
            f"{TOPPRA_MS:g} ms.",
            "",
            *table,
            "",
            "End to end: load, nearest-neighbour order, IK, approaches, transits, timing (planned",
            "on the ground-truth world so the plan can be valid), then validation at 1 ms. Target",
            f"≤ {END_TO_END_S:g} s for a 24-task part.",
            "",
            *e2e,
            "",
            targets(rrt, whole),
        ]
    )
    write_section(SECTION, body)


if __name__ == "__main__":
    main()
