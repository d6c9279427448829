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
(``robots.certify.certify``) of the same segments.

Run: .venv/bin/python tests/bench/bench_checker.py  (docs/benchmarks/collision.md, section
checker); --quick: a tenth of the states, nothing written.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from bench_collision import VOXEL_CASES, plan_states, voxel_worlds
from report import COLLISION_CHECKER, stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_cell
from robots.certify import certify
from robots.collision import CollisionWorld
from robots.robot import load_robot

SECTION = "checker"
MODULES = (*COLLISION_CHECKER, "robots/spheres.py", "robots/voxels.py", "robots/observation.py")
TARGET = 2.0  # an observed-model state check against a CAD-only one (issue 28, item 4)
STATES = 20_000
MOTIONS = 200
CERTIFICATES = 40
REPEATS = 3


def per_call(check, items, repeats: int = REPEATS) -> float:
    """CPU seconds an item of ``check(items)``, best of ``repeats``: the process's CPU time,
    which on the shared machine is what the work cost (wall-clock adds the wait for a core)."""
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        check(items)
        best = min(best, time.process_time() - start)
    return best / len(items)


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
    state = both(world, lambda: per_call(world.valid_mask, qs))
    cad_state = both(cad, lambda: per_call(cad.valid_mask, qs)) if cad is not None else None
    segments = motions(world, qs, MOTIONS, rng)
    paths = [np.array(s) for s in segments]
    motion = both(
        world, lambda: per_call(lambda ps: [checker.path_free(p, 0.01, 8) for p in ps], paths)
    )
    ends = segments[:CERTIFICATES]
    cert = both(world, lambda: per_call(lambda ss: [certify(world, a, b) for a, b in ss], ends, 1))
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
    observed = [r for r in rows if r["cad"] is not None]
    ratios = [r["state"][0] / r["cad"][0] for r in observed]
    before = [r["state"][1] / r["cad"][1] for r in observed]
    firsts = [r["first"] / r["cad"][0] for r in observed]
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
            f"Target observed ÷ CAD ≤ {TARGET}× (time a state, spheres on in both): "
            f"{verdict(max(ratios) <= TARGET)} (worst {max(ratios):.2f}×, best {min(ratios):.2f}×; "
            f"coal alone: worst {max(before):.2f}×; first call: worst {max(firsts):.2f}×).",
        ]
    )
    write_section(SECTION, body, area="collision")


if __name__ == "__main__":
    main()
