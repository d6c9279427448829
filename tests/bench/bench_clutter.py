"""Motion planning in clutter: cellseq's certified planner beside VAMP, the fastest published.

Problems: the stored set of tests/bench/clutterset.py: random shelf, cage, table, bin,
heavy-cage and narrow-shelf layouts (robots.examples.clutter) for the Panda and the UR5,
both ends grasp-like IK solutions inside the clutter. Only problems whose straight
joint-space segment is blocked count (the others are dropped, and counted). Each is planned by

* ``cellseq``: ``plan_motion`` with its defaults but a 10 s limit (certified motions,
  RRT-Connect with range 1 rad and its shortcuts, all inside the collision world's
  compiled checker, robots.statecheck);
* ``VAMP`` (where ``import vamp`` works; tests/bench/vampbuild/build.sh builds it): its
  RRT-Connect and simplifier with its defaults, on the same obstacles as its cuboids and
  capsules (tests/bench/vampclutter.py);
* ``baseline`` (with ``--baseline``): OMPL RRTConnect with its defaults, every state checked
  by pinocchio + coal, the same simplification.

Every returned path is re-checked by ``clutterset.Recheck``: pinocchio + coal on the URDF's
collision meshes at 0.001 rad joint steps, no code of the planner's collision world.

Run: .venv/bin/python tests/bench/bench_clutter.py [--quick] [--baseline]
     (--quick: 3 problems a robot and scene kind, printed, no section written);
     bench_clutter.py --regenerate [--want 24] makes the problem set again (slow: IK).
(docs/benchmarks/clutter.md)
"""

from __future__ import annotations

import argparse
import itertools
import os
import time
from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin
from clutterset import DENSE_STEP, WANT, Recheck, Stored, cell_of, generate, load, write
from ompl import base as ob
from ompl import geometric as og
from report import COLLISION_CHECKER, stamp, verdict, write_section
from vampclutter import VampScene, available

from robots.collision import CollisionWorld
from robots.examples.clutter import KINDS, ROBOTS, TOOL, scene
from robots.motion import MotionOptions, plan_motion, reseed, simplify_path
from robots.robot import Robot, load_robot

SECTION = "clutter"
MODULES = (*COLLISION_CHECKER, "robots/motion.py", "robots/examples/clutter.py")
TIME_LIMIT = 10.0
RESOLUTION = 0.02
QUICK = 3  # problems a robot and scene kind with --quick
# Issue 30's targets, over the problems whose straight segment is blocked.
MEDIAN_MS, P95_MS, SOLVED, HITS = 5.0, 50.0, 0.999, 0


def baseline(arm: Robot, oracle: pin.GeometryModel, start, goal, seed: int):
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
    return np.array([[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())])


def _timed(call: Callable):
    """``call()``, its wall-clock and its CPU seconds (the machine is shared: CPU time is
    what the work cost, wall-clock what a caller waited)."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = call()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def selected(robot: str, quick: bool) -> tuple[list[Stored], dict[str, int]]:
    """The problems that count, and per kind how many were dropped as straight-free."""
    kept: list[Stored] = []
    dropped = dict.fromkeys(KINDS, 0)
    for p in load(robot):
        if not p.blocked:
            dropped[p.kind] += 1
        elif not quick or sum(q.kind == p.kind for q in kept) < QUICK:
            kept.append(p)
    return kept, dropped


def by_layout(problems: list[Stored]) -> Iterator[tuple[str, int, list[Stored]]]:
    key = lambda p: (p.kind, p.layout)  # noqa: E731
    for (kind, layout), group in itertools.groupby(sorted(problems, key=key), key=key):
        yield kind, layout, list(group)


def run(quick: bool, with_baseline: bool) -> tuple[list[dict], dict]:
    rows: list[dict] = []
    dropped = {}
    with_vamp = available() is None
    for robot in ROBOTS:
        problems, dropped[robot] = selected(robot, quick)
        arm = load_robot(scene(robot, KINDS[0], 0))  # the arm and tool are every scene's
        for kind, layout, group in by_layout(problems):
            cell = cell_of(robot, group[0])
            world = CollisionWorld.for_cell(arm, cell, TOOL)
            check = Recheck(arm, cell)
            theirs = VampScene(robot, cell) if with_vamp else None
            if theirs is not None:  # its first call in a scene pays for setting it up
                theirs.plan(group[0].start, group[0].goal, 0)
            for k, p in enumerate(group):
                ends = check.colliding(np.array([p.start, p.goal]))
                blocked = check.path_collides(np.array([p.start, p.goal]))
                if ends.any() or not blocked:
                    raise SystemExit(
                        f"{robot} {kind} {layout}: the stored problem {k} is not "
                        "one (its ends collide or its segment is free)"
                    )
                seed = 1 + layout * 10 + k
                base = {"robot": robot, "kind": kind}
                options = MotionOptions(time_limit=TIME_LIMIT, seed=seed)
                r, wall, cpu = _timed(lambda: plan_motion(world, p.start, p.goal, options))  # noqa: B023
                rows.append(_row("cellseq", base, check, arm, r.path if r.ok else None, wall, cpu))
                if theirs is not None:
                    v, wall, cpu = _timed(lambda: theirs.plan(p.start, p.goal, seed))  # noqa: B023
                    rows.append(_row("VAMP", base, check, arm, v.path, v.wall_s, cpu))
                    rows[-1].update(own=v.planner_s + v.simplify_s, ends_valid=v.ends_valid)
                if with_baseline:
                    out, wall, cpu = _timed(
                        lambda: baseline(arm, check.model, p.start, p.goal, seed)  # noqa: B023
                    )
                    rows.append(_row("baseline", base, check, arm, out, wall, cpu))
            print(f"{robot} {kind} layout {layout}: {len(group)} problems", flush=True)
    return rows, dropped


def _row(name: str, base: dict, check: Recheck, arm: Robot, path, wall: float, cpu: float):
    row = {"planner": name, **base, "ok": path is not None, "s": wall, "cpu": cpu}
    if path is not None:
        row["hit"] = check.path_collides(path)
        row["outside"] = not all(arm.within_limits(q) for q in path)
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


def groups() -> list[tuple[str, str]]:
    return [("all", "all"), *((r, "all") for r in ROBOTS), *itertools.product(ROBOTS, KINDS)]


def rows_of(rows: list[dict], planner: str, robot: str, kind: str) -> list[dict]:
    return [
        r
        for r in rows
        if r["planner"] == planner and robot in ("all", r["robot"]) and kind in ("all", r["kind"])
    ]


def figures(g: list[dict], key: str = "s") -> dict:
    """A group's figures: share solved within the limit, wall and CPU ms, re-check hits.
    Times leave out the problems VAMP could not take (ends in collision by its model)."""
    timed = [r for r in g if r.get("ends_valid", True)] or g
    ms = np.array([r[key] for r in timed]) * 1000
    cpu = np.array([r["cpu"] for r in timed]) * 1000
    ok = [r for r in g if r["ok"]]
    return {
        "n": len(g),
        "solved": sum(r["ok"] and r["s"] <= TIME_LIMIT for r in g) / len(g),
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
        "cpu_median": float(np.median(cpu)),
        "cpu_p95": float(np.percentile(cpu, 95)),
        "hits": sum(r["hit"] for r in ok),
        "outside": sum(r["outside"] for r in ok),
        "length": float(np.mean([r["length"] for r in ok])) if ok else float("nan"),
    }


def target_checks(f: dict) -> list[tuple[str, bool, str]]:
    """Issue 30's targets, each against its figure."""
    return [
        (f"median ≤ {MEDIAN_MS:g} ms", f["median"] <= MEDIAN_MS, f"{f['median']:.1f} ms"),
        (f"p95 ≤ {P95_MS:g} ms", f["p95"] <= P95_MS, f"{f['p95']:.0f} ms"),
        (f"≥ {SOLVED:.1%} solved ≤ 10 s", f["solved"] >= SOLVED, f"{f['solved']:.1%}"),
        (f"{HITS} colliding", f["hits"] <= HITS, f"{f['hits']}"),
    ]


def short_verdict(f: dict) -> str:
    missed = [name for name, ok, _ in target_checks(f) if not ok]
    return verdict(not missed) + (f" ({', '.join(missed)})" if missed else "")


def table(rows: list[dict], dropped: dict, planner: str) -> list[str]:
    out = [
        "| robot | scene | blocked (kept) | straight free (dropped) | solved ≤ 10 s "
        "| median ms | p95 ms | max ms | CPU median ms | CPU p95 ms | colliding on re-check "
        "| outside joint limits | mean length rad | targets |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for robot, kind in groups():
        g = rows_of(rows, planner, robot, kind)
        if not g:
            continue
        free = sum(
            n
            for r, d in dropped.items()
            for k, n in d.items()
            if robot in ("all", r) and kind in ("all", k)
        )
        f = figures(g)
        out.append(
            f"| {robot} | {kind} | {f['n']} | {free} | {f['solved']:.1%} | {f['median']:.1f} "
            f"| {f['p95']:.0f} | {f['max']:.0f} | {f['cpu_median']:.1f} | {f['cpu_p95']:.0f} "
            f"| {f['hits']} | {f['outside']} | {f['length']:.2f} | {short_verdict(f)} |"
        )
    return out


def side_by_side(rows: list[dict]) -> list[str]:
    """cellseq next to VAMP as ratios (cellseq's time over VAMP's). Times on the problems
    whose ends VAMP's model finds free (the others it cannot take: unsolved, no time)."""
    out = [
        "| robot | scene | problems | ends free by VAMP's model | solved ≤ 10 s: cellseq "
        "| VAMP | median ms: cellseq | VAMP, own timers | VAMP, Python call | ratio (own) "
        "| ratio (call) | p95 ms: cellseq | VAMP, own | ratio (own) "
        "| colliding on re-check: cellseq | VAMP |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for robot, kind in groups():
        ours, theirs = rows_of(rows, "cellseq", robot, kind), rows_of(rows, "VAMP", robot, kind)
        if not theirs:
            continue
        both = [(a, b) for a, b in zip(ours, theirs, strict=True) if b["ends_valid"]]
        solved = figures(ours)["solved"], figures(theirs)["solved"]
        hits = figures(ours)["hits"], figures(theirs)["hits"]
        if not both:
            out.append(
                f"| {robot} | {kind} | {len(ours)} | 0 | {solved[0]:.1%} | {solved[1]:.1%} "
                f"| | | | | | | | | {hits[0]} | {hits[1]} |"
            )
            continue
        a = figures([a for a, _ in both])
        own, call = figures([b for _, b in both], "own"), figures([b for _, b in both])
        out.append(
            f"| {robot} | {kind} | {len(ours)} | {len(both)} | {solved[0]:.1%} | {solved[1]:.1%} "
            f"| {a['median']:.1f} | {own['median']:.2f} | {call['median']:.2f} "
            f"| {a['median'] / own['median']:.0f}× | {a['median'] / call['median']:.1f}× "
            f"| {a['p95']:.0f} | {own['p95']:.2f} | {a['p95'] / own['p95']:.0f}× "
            f"| {hits[0]} | {hits[1]} |"
        )
    return out


def targets(rows: list[dict]) -> str:
    f = figures(rows_of(rows, "cellseq", "all", "all"))
    return (
        "Targets (issue 30), cellseq over all blocked problems, wall-clock: "
        + "; ".join(f"{t}: {verdict(ok)} ({v})" for t, ok, v in target_checks(f))
        + "."
    )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="3 problems a group; print only")
    parser.add_argument("--baseline", action="store_true", help="also plain OMPL + coal")
    parser.add_argument("--regenerate", action="store_true", help="make the problem set again")
    parser.add_argument(
        "--want", type=int, default=WANT, help="with --regenerate: blocked problems per group"
    )
    args = parser.parse_args()
    if args.regenerate:
        for robot in ROBOTS:
            print(write(robot, generate(robot, args.want), args.want))
        return
    load_before = os.getloadavg()[1]
    rows, dropped = run(args.quick, args.baseline)
    load_after = os.getloadavg()[1]
    states = 200 if args.quick else 2000
    checks = state_check_us(states)
    why_not = available()
    planners = ["cellseq", *(["VAMP"] if why_not is None else []), *(["baseline"] * args.baseline)]
    tables = {p: table(rows, dropped, p) for p in planners}
    pair = side_by_side(rows)
    (single, batched), (py_single, py_batched) = checks["compiled"], checks["numpy + python-fcl"]
    body = [
        "## Motion planning in clutter",
        "",
        stamp(SECTION, MODULES),
        "Problems: the stored set (`tests/bench/data/clutter-*.json`, made by",
        "`tests/bench/clutterset.py` from `robots.examples.clutter`): random layouts of six",
        "scene kinds — shelf, cage, table, bin, `cage_heavy` (a cage barred every 8-12 cm on",
        "every side but for a window in front) and `narrow_shelf` (cubbies 22-28 cm wide and",
        "22-26 cm high) — for the Panda and the UR5, 4 problems a layout, layout after layout",
        f"until {WANT} a robot and kind have a blocked straight segment; both ends grasp-like",
        "IK solutions among the objects, checked collision-free. Only problems whose straight",
        "joint-space segment is blocked (it collides on the dense re-check) count; the others",
        "are dropped and counted ('straight free'). 'cellseq' is `plan_motion` with its",
        "defaults and a 10 s limit (certified motions; RRT-Connect, range 1 rad, nine",
        "samples in ten within 1 rad of the start-goal range, and its shortcuts inside the",
        "compiled checker); times are per problem, end checks, search, simplification and",
        "certificate included: wall-clock first, then the process's CPU time, which on a",
        "shared machine is what the work cost where wall-clock includes waiting for a core.",
        f"Every returned path is re-checked with states {DENSE_STEP} rad apart by pinocchio +",
        "coal on the URDF's collision meshes, the tool and the obstacles (no code of the",
        "planner's collision world): 'colliding on re-check' counts paths with a colliding",
        "state; 'outside joint limits' paths leaving cellseq's URDF limits. Length: the path's",
        "joint-space length. Targets (issue 30), each group: median ≤ 5 ms, p95 ≤ 50 ms,",
        "≥ 99.9 % solved within 10 s, 0 colliding.",
        f"Machine shared with other work: 5-minute load average {load_before:.1f} before the",
        f"run, {load_after:.1f} after it.",
        "",
        "cellseq:",
        "",
        *tables["cellseq"],
        "",
    ]
    if why_not is None:
        body += [
            "VAMP 0.6.4 (built by `tests/bench/vampbuild/build.sh`) on the same problems: its",
            "RRT-Connect (its range for the robot, its iteration limit) and its simplifier",
            "with their defaults, a seeded sampler, on the same obstacles as its cuboids",
            "(boxes: exact) and capsules (the cans: containing them), its floor lowered under",
            "its base spheres (`tests/bench/vampclutter.py`). Its own sphere models of the",
            "arms; the UR5's gripper is its Robotiq, not the bench's box gripper. Times by",
            "its own timers (planner + simplifier) and of the whole Python call (after one",
            "warm-up call a scene); a problem whose ends its model finds in collision is",
            "unsolved. Its paths get the same re-check. Ratios are cellseq's time over",
            "VAMP's.",
            "",
            *pair,
            "",
            "VAMP alone (times of the Python call, on the problems whose ends its model finds",
            "free):",
            "",
            *tables["VAMP"],
            "",
        ]
    else:
        body += [f"VAMP: not run here: {why_not}.", ""]
    if args.baseline:
        body += [
            "Baseline: OMPL's RRTConnect with its default range and discrete motion checks",
            "every 0.02 rad, each state checked by pinocchio + coal, simplified as cellseq:",
            "",
            *tables["baseline"],
            "",
        ]
    body += [
        f"State check, Panda among 20 obstacles ({states:,} random configurations, best of 3):",
        "",
        "| route | single µs (`is_valid`) | batched µs per configuration (`valid_mask`) |",
        "|---|---|---|",
        f"| compiled (robots.statecheck) | {single:.1f} | {batched:.1f} |",
        f"| numpy + python-fcl (`native=False`) | {py_single:.1f} | {py_batched:.1f} |",
        f"| ratio | {py_single / single:.1f}× | {py_batched / batched:.1f}× |",
        "",
        targets(rows),
    ]
    print("\n".join(body))
    if not args.quick:
        write_section(SECTION, "\n".join(body))


if __name__ == "__main__":
    main()
