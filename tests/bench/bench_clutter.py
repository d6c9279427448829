"""Motion planning in clutter: cellseq's certified planner beside a plain OMPL + coal baseline.

Problems: random layouts of shelf, cage, table and bin scenes (robots.examples.clutter) for the Panda
and the UR5, both ends grasp-like IK solutions inside the clutter, each checked valid. Each
problem is planned by

* ``cellseq``: ``plan_motion`` with its defaults (certified motions, range 1 rad), on the
  collision world's compiled checker (robots.statecheck);
* ``baseline``: OMPL RRTConnect with its own defaults (range, discrete motion checks at the
  same 0.02 rad), every state checked by pinocchio + coal, the same simplification;

with a 10 s limit each. Every returned path is re-checked densely: at 0.001 rad by
cellseq's world and at ``COAL_STEP`` by pinocchio + coal (the independent checker).

Run: .venv/bin/python tests/bench/bench_clutter.py [--problems N]  (N is split evenly over
the 2 robots × 4 scenes; --problems 64 takes a few minutes)  (docs/benchmarks/clutter.md)
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from ompl import base as ob
from ompl import geometric as og
from report import COLLISION_CHECKER, stamp, verdict, write_section

from robots.collision import CollisionWorld
from robots.examples.clutter import KINDS, ROBOTS, TOOL, problems, scene
from robots.motion import MotionOptions, densify, plan_motion, reseed, simplify_path
from robots.robot import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from coaloracle import build_coal_oracle, oracle_free

SECTION = "clutter"
MODULES = (
    *COLLISION_CHECKER,
    "robots/motion.py",
    "robots/examples/clutter.py",
)
TIME_LIMIT = 10.0
DENSE_STEP = 0.001  # rad: cellseq's world re-check
COAL_STEP = 0.005  # rad: the coal re-check (200 µs a state; 0.001 rad would take an hour)
RESOLUTION = 0.02


def baseline(arm, oracle, start: np.ndarray, goal: np.ndarray, seed: int):
    """OMPL RRTConnect, defaults, discrete motion checks, coal validity: the path or None."""
    n = arm.nq
    data, gdata = arm.model.createData(), oracle.createData()

    def valid(state) -> bool:
        q = np.fromiter((state[i] for i in range(n)), dtype=float, count=n)
        return not pin.computeCollisions(arm.model, data, oracle, gdata, q, True)

    reseed(seed)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(arm.lower[i]))
        bounds.setHigh(i, float(arm.upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(valid)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(RESOLUTION / space.getMaximumExtent())
    a, b = space.allocState(), space.allocState()
    for i in range(n):
        a[i], b[i] = float(start[i]), float(goal[i])
    setup.setStartAndGoalStates(a, b)
    setup.setPlanner(og.RRTConnect(info))
    setup.solve(TIME_LIMIT)
    if not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    simplify_path(setup.getPathSimplifier(), path, 0.5)
    out = np.array([[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())])
    return out


def _timed(call):
    """``call()``, its wall-clock and its CPU seconds (the machine is shared: CPU time is
    what the work cost, wall-clock what a caller waited)."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = call()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def run(count: int) -> list[dict]:
    per_group = max(1, count // (len(ROBOTS) * len(KINDS)))
    rows = []
    for robot, kind in itertools.product(ROBOTS, KINDS):
        done = 0
        for layout in itertools.count():
            if done >= per_group:
                break
            found = list(problems(robot, kind, layout))[: per_group - done]
            if not found:
                continue
            cell = found[0].cell
            arm = load_robot(cell)
            world = CollisionWorld.for_cell(arm, cell, TOOL)
            record = CollisionWorld.for_cell(arm, cell, TOOL, native=False)  # the re-check
            oracle = build_coal_oracle(arm, cell, TOOL, False)
            for k, p in enumerate(found):
                seed = 1 + layout * 10 + k
                options = MotionOptions(time_limit=TIME_LIMIT, seed=seed)
                r, *ours = _timed(lambda: plan_motion(world, p.start, p.goal, options))  # noqa: B023
                theirs = _timed(lambda: baseline(arm, oracle, p.start, p.goal, seed))  # noqa: B023
                for name, (path, seconds, cpu) in (
                    ("cellseq", (r.path if r.ok else None, *ours)),
                    ("baseline", theirs),
                ):
                    rows.append(_row(name, robot, kind, record, arm, oracle, path, seconds))
                    rows[-1]["cpu"] = cpu
                    rows[-1]["direct"] = name == "cellseq" and r.planner == "direct"
                    print(
                        f"  {name} {robot} {kind} {seconds:.2f} s ok={path is not None}", flush=True
                    )
                done += 1
            print(f"{robot} {kind}: {done} problems", flush=True)
    return rows


def _row(name, robot, kind, world, arm, oracle, path, seconds) -> dict:
    row = {"planner": name, "robot": robot, "kind": kind, "ok": path is not None, "s": seconds}
    if path is not None:
        row["hit"] = not world.valid_mask(densify(path, DENSE_STEP)).all()
        row["coal_hit"] = not oracle_free(arm, oracle, densify(path, COAL_STEP)).all()
        row["length"] = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    return row


def state_check_us(count: int = 2000) -> dict[str, tuple[float, float]]:
    """Single and batched state checks (µs) for the Panda in a table scene of 20 obstacles,
    through the compiled checker and through the world's numpy + python-fcl route."""
    for seed in itertools.count():
        cell = scene("panda", "table", seed)
        if len(cell.obstacles) >= 20:
            break
    arm = load_robot(cell)
    rng = np.random.default_rng(0)
    qs = rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi), (count, arm.nq))
    out = {}
    for name, native in (("compiled", True), ("numpy + python-fcl", False)):
        world = CollisionWorld.for_cell(arm, cell, TOOL, native=native)
        single = batched = np.inf
        for _ in range(3):  # best of 3: the machine is shared
            began = time.perf_counter()
            for q in qs:
                world.is_valid(q)
            single = min(single, (time.perf_counter() - began) / count * 1e6)
            began = time.perf_counter()
            world.valid_mask(qs)
            batched = min(batched, (time.perf_counter() - began) / count * 1e6)
        out[name] = (single, batched)
    return out


def table(rows: list[dict]) -> list[str]:
    out = [
        "| planner | robot | scene | problems | solved ≤ 1 s | ≤ 2 s | ≤ 10 s | direct "
        "| median ms | p95 ms | max ms | CPU: ≤ 2 s | median ms | p95 ms | max ms "
        "| dense re-check hits | coal hits | mean length rad |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = [("all", "all"), *itertools.product(ROBOTS, KINDS)]
    for planner in ("cellseq", "baseline"):
        for robot, kind in groups:
            g = [
                r
                for r in rows
                if r["planner"] == planner
                and robot in ("all", r["robot"])
                and kind in ("all", r["kind"])
            ]
            if not g:
                continue
            ok = [r for r in g if r["ok"]]
            ms = np.array([r["s"] for r in g]) * 1000
            cpu = np.array([r["cpu"] for r in g]) * 1000
            cpu2 = sum(r["ok"] and r["cpu"] <= 2.0 for r in g)
            within = sum(r["ok"] and r["s"] <= 1.0 for r in g)
            within2 = sum(r["ok"] and r["s"] <= 2.0 for r in g)
            out.append(
                f"| {planner} | {robot} | {kind} | {len(g)} | {within / len(g):.1%} "
                f"| {within2 / len(g):.1%} | {len(ok) / len(g):.1%} | {sum(r.get('direct', False) for r in g) / len(g):.0%} "
                f"| {np.median(ms):.0f} | {np.percentile(ms, 95):.0f} | {ms.max():.0f} "
                f"| {cpu2 / len(g):.1%} | {np.median(cpu):.0f} | {np.percentile(cpu, 95):.0f} "
                f"| {cpu.max():.0f} "
                f"| {sum(r['hit'] for r in ok)} | {sum(r['coal_hit'] for r in ok)} "
                f"| {np.mean([r['length'] for r in ok]) if ok else float('nan'):.2f} |"
            )
    return out


def targets(rows: list[dict], single_us: float) -> str:
    """Issue 12's targets for cellseq over all problems, each against its figure."""
    mine = [r for r in rows if r["planner"] == "cellseq"]
    ms = np.array([r["s"] for r in mine]) * 1000
    within = sum(r["ok"] and r["s"] <= 2.0 for r in mine) / len(mine)
    hits = sum(r["hit"] + r["coal_hit"] for r in mine if r["ok"])
    median, p95 = np.median(ms), np.percentile(ms, 95)
    checks = [
        ("≥ 99.5 % solved within 2 s", within >= 0.995, f"{within:.1%}"),
        ("median ≤ 20 ms", median <= 20, f"{median:.0f} ms"),
        ("p95 ≤ 300 ms", p95 <= 300, f"{p95:.0f} ms"),
        ("0 re-check hits", hits == 0, f"{hits}"),
        ("a state check ≤ 20 µs", single_us <= 20, f"{single_us:.1f} µs single"),
    ]
    return (
        "Targets (issue 12), cellseq, wall-clock: "
        + "; ".join(f"{t}: {verdict(ok)} ({f})" for t, ok, f in checks)
        + "."
    )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--problems", type=int, default=512)
    count = parser.parse_args().problems
    load_before = os.getloadavg()[1]
    rows = run(count)
    lines = table(rows)
    load_after = os.getloadavg()[1]
    checks = state_check_us()
    print("\n".join(lines))
    print(checks)
    (single, batched), (py_single, py_batched) = checks["compiled"], checks["numpy + python-fcl"]
    body = "\n".join(
        [
            "## Motion planning in clutter",
            "",
            stamp(SECTION, MODULES),
            "Random shelf, cage, table and bin layouts (`robots.examples.clutter`) for the Panda and the",
            "UR5; both ends of every problem are grasp-like IK solutions among the objects,",
            "checked collision-free (IK's joint values turned by whole turns into [-π, π) where",
            "the limits allow: the same poses, and no pair of ends a turn apart that no path",
            "joins). 'cellseq' is `plan_motion` with its defaults (certified motions on the",
            "compiled checker, RRTConnect range 1 rad); 'baseline' is OMPL's RRTConnect with its default",
            "range and discrete motion checks every 0.02 rad, each state checked by pinocchio +",
            "coal, simplified the same way. Time limit 10 s; times are per problem, including",
            "simplification (and, for cellseq, the end checks and the certificate): wall-clock",
            "first, then the process's CPU time ('CPU:'), which on a shared machine is what the",
            "work cost where wall-clock includes waiting for a core.",
            f"Every returned path is re-checked at {DENSE_STEP} rad by the world's python-fcl route",
            f"('dense re-check hits': paths with a colliding state) and at {COAL_STEP} rad by",
            "pinocchio + coal ('coal hits'). Length: the path's joint-space length.",
            "Targets (issue 12): ≥ 99.5 % solved within 2 s, median ≤ 20 ms, p95 ≤ 300 ms per",
            "problem, 0 re-check hits; a state check ≤ 20 µs.",
            f"5-minute load average {load_before:.1f} before the run, {load_after:.1f} after it.",
            "",
            *lines,
            "",
            "State check, Panda among 20 obstacles (2,000 random configurations, best of 3):",
            "",
            "| route | single µs (`is_valid`) | batched µs per configuration (`valid_mask`) |",
            "|---|---|---|",
            f"| compiled (robots.statecheck) | {single:.1f} | {batched:.1f} |",
            f"| numpy + python-fcl (`native=False`) | {py_single:.1f} | {py_batched:.1f} |",
            f"| ratio | {py_single / single:.1f}× | {py_batched / batched:.1f}× |",
            "",
            targets(rows, single),
        ]
    )
    write_section(SECTION, body)


if __name__ == "__main__":
    main()
