"""The compiled checker's time a state and a motion, CAD-only against observed models, with
the collision spheres (robots.spheres) before coal and without them, side by side.

Worlds: the shipped cells as the planner sees them (CAD), and the UR5 cell's conservative
observed model at home seen by all five fixed cameras or by the front and top ones (the
voxel fields of tests/bench/bench_collision.py). 'CAD only' is the observed world's bodies
without its voxel fields, on the same configurations. Each world is one compiled checker;
``use_spheres`` switches the prefilter off on the same object, so the two columns are the
same code, states and machine, the prefilter the only difference (their answers are
asserted equal). The voxel clearance cells (``use_cells``) fill on a world's first call of
the states: that call is timed apart. Motions: straight segments from a free state to another, densified at
the planner's 0.01 rad in one ``path_free`` call, and the segment certificate
(``robots.certify.certify``) of the same segments. The planner's workload: the states a cell
plan on the observed model sends its checkers, recorded (``Recorder``) and replayed once
each on fresh observed and CAD-only checkers (``planner_rows``).

Run: .venv/bin/python tests/bench/bench_checker.py  (docs/benchmarks/collision.md, section
checker); --quick: a tenth of the states, nothing written.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from bench_collision import VOXEL_CASES, per_state, plan_states, voxel_worlds
from report import COLLISION_CHECKER, stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots import motion
from robots.cell import load_cell
from robots.certify import certify
from robots.collision import CollisionWorld
from robots.motion import MotionOptions, densify
from robots.observation import observed_model
from robots.robot import load_robot
from robots.sensors import observe, robot_meshes

SECTION = "checker"
MODULES = (*COLLISION_CHECKER, "robots/spheres.py", "robots/voxels.py", "robots/observation.py")
TARGET = 2.0  # an observed-model state check against a CAD-only one (issue 28, item 4)
STATES = 20_000
MOTIONS = 200
CERTIFICATES = 40
REPEATS = 3
REPLAYS = 5  # fresh checkers a world for the planner's recorded states, alternating
PLANNED = ("ur5-drill-plate", "panda-layup-mold")  # cells planned on their observed model


class Recorder:
    """A compiled checker that keeps, in order, the states it is asked about: ``valid`` and
    ``valid_mask``'s, and of each ``path_free`` the states it checked (densified, coarse
    ones first, up to the first that collides). A bench shim, not the library's."""

    def __init__(self, checker, log: list[np.ndarray]):
        self._checker, self._log, self.plans = checker, log, 0

    def __getattr__(self, name: str):
        return getattr(self._checker, name)

    def valid(self, q):
        self._log.append(np.array(q, dtype=float)[None])
        return self._checker.valid(q)

    def valid_mask(self, qs):
        self._log.append(np.array(qs, dtype=float))
        return self._checker.valid_mask(qs)

    def path_free(self, path, resolution, coarse):
        free = self._checker.path_free(path, resolution, coarse)
        dense = densify(np.atleast_2d(path), resolution)
        first = np.zeros(len(dense), dtype=bool)
        first[::coarse] = True
        checked = np.concatenate([dense[first], dense[~first]])
        if not free:  # up to the first state that collides
            checked = checked[: int(np.argmin(self._checker.valid_mask(checked))) + 1]
        self._log.append(checked)
        return free

    def plan(self, *args):
        self.plans += 1
        return self._checker.plan(*args)


def both(world: CollisionWorld, measure) -> tuple[float, float]:
    """``measure()`` with the spheres, then without them (coal alone), on one checker."""
    checker = world.native
    assert checker is not None
    checker.use_spheres = True
    with_spheres = measure()
    checker.use_spheres = False
    try:
        coal_alone = measure()
    finally:
        checker.use_spheres = True
    return with_spheres, coal_alone


def motions(world: CollisionWorld, qs: np.ndarray, n: int, rng) -> list[tuple]:
    """``n`` straight segments between free states of ``qs``, 0.05-0.5 rad long."""
    free = qs[world.valid_mask(qs)]
    out = []
    for _ in range(n):
        a = free[rng.integers(len(free))]
        b = np.clip(a + rng.normal(0, 0.15, a.shape), world.robot.lower, world.robot.upper)
        out.append((a, b))
    return out


def row(label: str, world: CollisionWorld, qs: np.ndarray, cad: CollisionWorld | None, rng):
    """One table row's figures: µs a state (spheres, coal alone), CAD only's, µs a motion,
    ms a certificate; the mask."""
    checker = world.native
    began = time.process_time()
    mask = checker.valid_mask(qs)  # the first call: the voxel cells filled as it goes
    first = (time.process_time() - began) / len(qs)
    checker.use_spheres = False
    assert np.array_equal(mask, checker.valid_mask(qs)), "the spheres changed an answer"
    checker.use_spheres = True
    checker.use_cells = False
    assert np.array_equal(mask, checker.valid_mask(qs)), "the voxel cells changed an answer"
    checker.use_cells = True
    state = both(world, lambda: per_state(world.valid_mask, qs, REPEATS))
    cad_state = (
        both(cad, lambda: per_state(cad.valid_mask, qs, REPEATS)) if cad is not None else None
    )
    segments = motions(world, qs, MOTIONS, rng)
    paths = [np.array(s) for s in segments]
    motion = both(
        world,
        lambda: per_state(lambda ps: [checker.path_free(p, 0.01, 8) for p in ps], paths, REPEATS),
    )
    ends = segments[:CERTIFICATES]
    cert = both(world, lambda: per_state(lambda ss: [certify(world, a, b) for a, b in ss], ends, 1))
    return {
        "label": label,
        "free": mask.mean(),
        "first": first,
        "state": state,
        "cad": cad_state,
        "motion": motion,
        "cert": cert,
    }


def cad_rows(n: int) -> list[dict]:
    out = []
    for path in sorted(CELLS.glob("*.yaml")):
        cell = load_cell(path)
        robot = load_robot(cell)
        world = CollisionWorld.for_cell(robot, cell, cell.part.tasks[0].tool)
        rng = np.random.default_rng(0)
        lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
        uniform = rng.uniform(lo, hi, size=(n, robot.nq))
        about = np.clip(robot.home + rng.normal(0, 0.3, (n, robot.nq)), robot.lower, robot.upper)
        for name, qs in (("uniform", uniform), ("N(home, 0.3 rad)", about)):
            out.append(row(f"{cell.name}, CAD, {name}", world, qs, None, rng))
            print(_line(out[-1]), flush=True)
    return out


def observed_rows(n: int) -> list[dict]:
    out = []
    for label, cameras, spread in VOXEL_CASES:
        fast, _, cad = voxel_worlds(cameras)
        robot, rng = fast.robot, np.random.default_rng(1)
        about = np.clip(robot.home + rng.normal(0, spread, (n, robot.nq)), robot.lower, robot.upper)
        cases = [(f"N(home, {spread} rad)", about)]
        if cameras is None:
            cases.append(("the plate's plan states", plan_states(robot)[:n]))
        for name, qs in cases:
            out.append(row(f"ur5-drill-plate observed, {label}, {name}", fast, qs, cad, rng))
            print(_line(out[-1]), flush=True)
    return out


def planned_states(name: str) -> tuple[list, dict, dict]:
    """The states a cell plan on the cell's conservative observed model (nearest order, no
    views: ``service.planning.observed.plan_observed`` with ``view_budget=0``) sends its
    checkers, per tool in the order sent, the search in OMPL's RRT-Connect (Python callbacks
    per state and per motion, which the recorder sees; the compiled RRT-Connect checks the
    same kind of states inside one C++ call). With the fresh-world makers of each tool:
    observed (bodies and voxel fields) and CAD only (the same bodies)."""
    from service.learning.ordering import resolve_order
    from service.planning.cellplan import PlanOptions, plan_cell

    cell = load_cell(CELLS / f"{name}.yaml")
    robot = load_robot(cell)
    tools = sorted({t.tool for t in cell.part.tasks})
    observer = CollisionWorld.for_cell(robot, cell, tools[0])
    at_home = robot_meshes(observer, robot.home)
    model = observed_model(cell, observe(cell, observer, robot.home, 0), at_home, "conservative")
    worlds, logs = {}, {}
    for tool in tools:
        worlds[tool] = model.world(robot, cell, tool)
        logs[tool] = []
        worlds[tool].native = Recorder(worlds[tool].native, logs[tool])
    options = PlanOptions(motion=MotionOptions.from_planning(cell.planning))
    native, motion._plan_native = motion._plan_native, motion._plan_with_ompl
    try:
        plan_cell(robot, cell, resolve_order("nearest", cell.part), options, worlds)
    finally:
        motion._plan_native = native
    assert all(w.native.plans == 0 for w in worlds.values()), "a search the recorder missed"
    makers = {
        "observed": {t: (lambda t=t: model.world(robot, cell, t)) for t in tools},
        "CAD only": {t: (lambda t=t: CollisionWorld(robot, t, model.bodies, cell)) for t in tools},
    }
    calls = [(t, qs) for t in tools for qs in logs[t]]
    return calls, makers, {"voxels": sum(v.count for v in model.voxels)}


def replay(calls: list, makers: dict) -> float:
    """CPU seconds of the recorded calls, in order, on fresh worlds (voxel cells empty):
    one state by ``valid``, more by ``valid_mask``."""
    checkers = {t: make().native for t, make in makers.items()}
    start = time.process_time()
    for tool, qs in calls:
        if len(qs) == 1:
            checkers[tool].valid(qs[0])
        else:
            checkers[tool].valid_mask(qs)
    return time.process_time() - start


def planner_rows() -> list[dict]:
    """Per planned cell: the recorded states replayed once each on fresh observed and CAD
    checkers, ``REPLAYS`` times alternating; the answers asserted the same as recorded."""
    out = []
    for name in PLANNED:
        calls, makers, info = planned_states(name)
        n = sum(len(qs) for _, qs in calls)
        times: dict[str, list[float]] = {"observed": [], "CAD only": []}
        for _ in range(REPLAYS):
            for kind in times:
                times[kind].append(replay(calls, makers[kind]))
        ratios = sorted(o / c for o, c in zip(times["observed"], times["CAD only"], strict=True))
        out.append(
            {
                "label": f"{name} observed (conservative, from home), its plan's states",
                "states": n,
                "calls": len(calls),
                "voxels": info["voxels"],
                "observed": float(np.median(times["observed"])) / n,
                "cad": float(np.median(times["CAD only"])) / n,
                "ratio": float(np.median(ratios)),
                "range": (ratios[0], ratios[-1]),
            }
        )
        print(_planner_line(out[-1]), flush=True)
    return out


def _planner_line(r: dict) -> str:
    lo, hi = r["range"]
    return (
        f"| {r['label']} | {r['voxels']:,} | {r['calls']:,} | {r['states']:,} "
        f"| {r['observed'] * 1e6:.2f} | {r['cad'] * 1e6:.2f} | {r['ratio']:.2f}× "
        f"| {lo:.2f}-{hi:.2f}× |"
    )


def _line(r: dict) -> str:
    (s, s0), (m, m0), (c, c0) = r["state"], r["motion"], r["cert"]
    cad = ""
    if r["cad"] is not None:
        (k, k0) = r["cad"]
        cad = (
            f" | {k * 1e6:.1f} | {k0 * 1e6:.1f} | {s / k:.2f}× | {s0 / k0:.2f}×"
            f" | {r['first'] * 1e6:.1f} | {r['first'] / k:.2f}×"
        )
    else:
        cad = " | | | | | | "
    return (
        f"| {r['label']} | {r['free']:.0%} | {s * 1e6:.1f} | {s0 * 1e6:.1f} | {s0 / s:.1f}×"
        f"{cad} | {m * 1e6:.0f} | {m0 * 1e6:.0f} | {m0 / m:.1f}× | {c * 1e3:.2f} | {c0 * 1e3:.2f} |"
    )


def main() -> None:
    quick = "--quick" in sys.argv
    n = STATES // 10 if quick else STATES
    load = os.getloadavg()
    rows = cad_rows(n) + observed_rows(n)
    planned = planner_rows()
    observed = [r for r in rows if r["cad"] is not None]
    ratios = [r["state"][0] / r["cad"][0] for r in observed]
    before = [r["state"][1] / r["cad"][1] for r in observed]
    firsts = [r["first"] / r["cad"][0] for r in observed]
    worst = max(r["ratio"] for r in planned)
    if quick:
        return
    load_after = os.getloadavg()
    body = "\n".join(
        [
            "## The compiled checker: collision spheres, CAD and observed worlds",
            "",
            stamp(SECTION, MODULES),
            f"Load average (1 min) {load[0]:.1f} at the start, {load_after[0]:.1f} at the end.",
            "Times are the process's CPU time (best of repeats), not wall-clock: the machine is",
            "shared, and CPU time is what the work cost.",
            f"States: {n:,} a row, `valid_mask` in one call, best of {REPEATS}; 'spheres': the",
            "collision spheres tried before coal (robots.spheres), 'coal alone': the same checker",
            "with `use_spheres` off (same answers, asserted). 'CAD only': the observed world's",
            "bodies without its voxel fields, same states; 'first call': the observed world's",
            "first `valid_mask` of the row's states, its voxel clearance cells (robots/native:",
            "a link's clearance of the voxels proven over a cell of the joints that move it)",
            "filled as it goes (a cell of more than three joints at its second state: the",
            "second call's), the best of the repeats after it reusing them (`use_cells` off:",
            f"same answers, asserted). Motions: {MOTIONS} straight segments between",
            "free states (N(0, 0.15 rad) steps), each densified at 0.01 rad in one `path_free`",
            f"call; certificates: the first {CERTIFICATES} of them (`robots.certify.certify`).",
            "",
            "| states | free | µs a state, spheres | coal alone | gain | CAD only, spheres "
            "| coal alone | observed ÷ CAD, spheres | coal alone | first call µs "
            "| first ÷ CAD | µs a motion, spheres "
            "| coal alone | gain | ms a certificate, spheres | coal alone |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            *(_line(r) for r in rows),
            "",
            "These rows check the same states again and again (best of the repeats): the",
            "voxel clearance cells then serve largely as a memo of the states, which favours the",
            "observed world; the 'first call' column is the same states' first pass.",
            "",
            "### The planner's workload",
            "",
            "The row that says what a planner pays: the states a cell plan on the cell's",
            "conservative observed model (every camera of the cell from home, as `cellseq plan`;",
            "no views; nearest order; the search in OMPL's RRT-Connect, so that every state it checks",
            "passes through Python) sends its checkers, recorded in order by a shim in this",
            "script (`valid` and `valid_mask`'s states; of each `path_free` the states it",
            "checked: densified, coarse ones first, up to the first that collides), then",
            "replayed once each, in order, on fresh checkers (voxel cells empty): the observed",
            "world's (bodies and voxel fields) and its CAD only's (the same bodies), CPU time",
            f"of the whole sequence, {REPLAYS} replays a world alternating; the median ratio",
            "and the range of the replays' ratios. Certificates are not in it (state checks only).",
            "",
            "| planned cell | obstacle voxels | calls | states | observed µs a state "
            "| CAD only µs a state | observed ÷ CAD (median) | range |",
            "|---|---|---|---|---|---|---|---|",
            *(_planner_line(r) for r in planned),
            "",
            f"Target observed ÷ CAD ≤ {TARGET}× on the planner's workload (worst cell): "
            f"{verdict(worst <= TARGET)} ({worst:.2f}×). On the repeated states above "
            f"(memo-favoured, spheres on in both): worst {max(ratios):.2f}×, best "
            f"{min(ratios):.2f}×; coal alone: worst {max(before):.2f}×; first call: worst "
            f"{max(firsts):.2f}×.",
        ]
    )
    write_section(SECTION, body, area="collision")


if __name__ == "__main__":
    main()
