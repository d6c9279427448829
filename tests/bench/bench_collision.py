"""Collision checks per second for each example cell: single, batched, and an fcl baseline.

``CollisionWorld`` answers through its compiled checker (robots.statecheck); its numpy +
python-fcl route (``native=False``) runs beside it on the same configurations.

The baseline is the straightforward python-fcl use: pinocchio FK per configuration, every
robot body's transform set, a DynamicAABBTree manager of the robot against one of the
cell, and the allowed self-collision pairs one by one. It answers the same question on the
same geometry, so the ratio is like for like.

Run: .venv/bin/python tests/bench/bench_collision.py  (docs/benchmarks/collision.md);
--quick prints the observed-model table alone on a tenth of the configurations.
"""

from __future__ import annotations

import sys
import time

import fcl
import numpy as np
import pinocchio as pin
from report import COLLISION_CHECKER, stamp, verdict, write_section

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_cell
from robots.certify import certify
from robots.collision import CollisionWorld
from robots.kinematics import IKSolver, task_target
from robots.observation import Observation, observed_model
from robots.robot import load_robot
from robots.sensors import Scene, robot_meshes

SECTION = "collision"
MODULES = (
    *COLLISION_CHECKER,
    "robots/sensors.py",
    "robots/voxels.py",
    "robots/observation.py",
)
TARGET = 50_000  # configurations per second, batched
VOXEL_TARGET = 2.0  # an observed-model state check against a CAD-only one (issue 28, item 4)
BATCH = 20_000
SINGLE = 3_000
SEGMENTS = 60  # certificates per voxel world
# Observed models of the UR5 cell, the robot at home: (label, fixed cameras or None for all,
# spread of the configurations about home in rad: with two cameras the known-free space is
# little more than the arm's own voxels).
VOXEL_CASES = (("all fixed", None, 0.1), ("front + top", ("cam-front", "cam-top"), 0.02))


def samples(world: CollisionWorld, cell, kind: str, n: int) -> np.ndarray:
    robot, rng = world.robot, np.random.default_rng(0)
    if kind == "uniform":
        lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
        return rng.uniform(lo, hi, size=(n, robot.nq))
    solver = IKSolver(robot, world.tool)
    tasks = [t for t in cell.part.tasks if t.tool == world.tool][:10]
    centres = np.array([solver.solve(task_target(cell, t), seed=k)[0] for k, t in enumerate(tasks)])
    near = centres[rng.integers(len(centres), size=n)] + rng.normal(0, 0.15, size=(n, robot.nq))
    return np.clip(near, robot.lower, robot.upper)


class ManagerBaseline:
    """python-fcl managers, one configuration at a time."""

    def __init__(self, world: CollisionWorld):
        self.world, self.robot = world, world.robot
        self.data = self.robot.model.createData()
        self.moving = [b for b in world.robot_bodies if b.joint > 0]
        self.robot_manager = fcl.DynamicAABBTreeCollisionManager()
        self.robot_manager.registerObjects([b.obj for b in self.moving])
        self.robot_manager.setup()
        self.env_manager = fcl.DynamicAABBTreeCollisionManager()
        self.env_manager.registerObjects([b.obj for b in world.env_bodies])
        self.env_manager.setup()
        g = len(world.robot_bodies)
        self.self_pairs = [
            (world.robot_bodies[i], world.robot_bodies[j]) for i, j in world.pairs if j < g
        ]

    def is_valid(self, q: np.ndarray) -> bool:
        pin.forwardKinematics(self.robot.model, self.data, q)
        for b in self.moving:
            m = self.data.oMi[b.joint].homogeneous @ b.placement
            b.obj.setTransform(fcl.Transform(m[:3, :3], m[:3, 3]))
        for b in (b for b in self.world.robot_bodies if b.joint <= 0):
            b.obj.setTransform(fcl.Transform(b.placement[:3, :3], b.placement[:3, 3]))
        self.robot_manager.update()
        cdata = fcl.CollisionData()
        self.robot_manager.collide(self.env_manager, cdata, fcl.defaultCollisionCallback)
        if cdata.result.is_collision:
            return False
        request = fcl.CollisionRequest()
        return not any(
            fcl.collide(a.obj, b.obj, request, fcl.CollisionResult()) for a, b in self.self_pairs
        )


def rate(check, qs: np.ndarray) -> float:
    """Configurations per second of ``check(qs)``."""
    start = time.perf_counter()
    check(qs)
    return len(qs) / (time.perf_counter() - start)


def voxel_worlds(cameras: tuple[str, ...] | None):
    """The compiled and the python-fcl world of the UR5 cell's conservative observed model,
    the robot at home seen by ``cameras`` (all fixed ones: None), and the compiled world of
    the same bodies without the voxel fields (CAD only)."""
    cell = load_cell(CELLS / "ur5-drill-plate.yaml")
    sensors = [
        s for s in cell.sensors if s.mount is None and (cameras is None or s.name in cameras)
    ]
    cell = cell.model_copy(update={"sensors": sensors})
    robot = load_robot(cell)
    at_home = robot_meshes(CollisionWorld.for_cell(robot, cell, "drill-5"), robot.home)
    observation = Observation.for_cell(cell)
    observation.integrate(
        *Scene(cell, at_home).capture_all(sensors, robot, robot.home, np.random.default_rng(0))
    )
    model = observed_model(cell, observation, at_home, "conservative")
    fast, slow = (
        CollisionWorld(robot, "drill-5", model.bodies, cell, voxels=model.voxels, native=native)
        for native in (True, False)
    )
    return fast, slow, CollisionWorld(robot, "drill-5", model.bodies, cell)


def plan_states(robot) -> np.ndarray:
    """The states a cell plan checks: the UR5 plate's CAD plan (nearest order), its timed
    trajectories densified at the planner's 0.01 rad."""
    from robots.motion import densify
    from service.learning.ordering import resolve_order
    from service.planning.cellplan import plan_cell

    cell = load_cell(CELLS / "ur5-drill-plate.yaml")
    plan = plan_cell(robot, cell, resolve_order("nearest", cell.part))
    return np.vstack([densify(s.segment.trajectory.q, 0.01) for s in plan.segments])


def per_state(check, qs: np.ndarray, repeats: int = 5) -> float:
    """CPU seconds a configuration of ``check(qs)``, best of ``repeats``: the process's CPU
    time, which on a shared machine is what the work cost (wall-clock adds the wait for a
    core, and a ratio of two wall times swung by 10 % between runs)."""
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        check(qs)
        best = min(best, time.process_time() - start)
    return best / len(qs)


def voxel_table(quick: bool = False) -> tuple[list[str], list[float]]:
    """State checks and certificates in observed models: compiled against python-fcl, and the
    observed check's time against the CAD-only check of the same configurations."""
    table = [
        "| cameras | unknown voxels | configurations | free | compiled batched /s "
        "| CAD only /s | observed ÷ CAD (time) | numpy + python-fcl batched /s | ratio "
        "| certificates /s compiled | python-fcl | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    ratios = []
    batch = BATCH // 10 if quick else BATCH
    for label, cameras, spread in VOXEL_CASES:
        fast, slow, cad = voxel_worlds(cameras)
        robot, rng = fast.robot, np.random.default_rng(1)
        about_home = np.clip(
            robot.home + rng.normal(0, spread, (batch, robot.nq)), robot.lower, robot.upper
        )
        cases = [(f"N(home, {spread} rad)", about_home)]
        if cameras is None:
            cases.append(("the plate's plan states", plan_states(robot)[:batch]))
        for name, qs in cases:
            mask, exact = fast.valid_mask(qs), slow.valid_mask(qs)
            assert not np.any(mask & ~exact), "compiled checker free where python-fcl collides"
            observed, cad_only = per_state(fast.valid_mask, qs), per_state(cad.valid_mask, qs)
            ratios.append(observed / cad_only)
            numpy_fcl = 1 / per_state(slow.valid_mask, qs, repeats=1)
            ends = [b for b in qs[mask & exact]][: SEGMENTS // (6 if quick else 1)]
            start = qs[0] if name.startswith("the plate") else robot.home
            timed = {}
            for route, world in (("compiled", fast), ("python", slow)):
                began = time.perf_counter()
                verdicts = [certify(world, start, b) for b in ends]
                timed[route] = (len(ends) / (time.perf_counter() - began), verdicts)
            unknown = next(v.count for v in fast.voxels if v.name == "voxels:unknown")
            (cert_fast, _), (cert_slow, _) = timed["compiled"], timed["python"]
            table.append(
                f"| {label} | {unknown:,} | {name} | {mask.mean():.0%} | {1 / observed:,.0f} "
                f"| {1 / cad_only:,.0f} | {observed / cad_only:.2f}× | {numpy_fcl:,.0f} "
                f"| {1 / observed / numpy_fcl:.1f}× | {cert_fast:,.0f} | {cert_slow:,.0f} "
                f"| {cert_fast / cert_slow:.1f}× |"
            )
            print(table[-1], flush=True)
    return table, ratios


def target_line(rows: list[tuple]) -> str:
    """The batched-rate target against the slowest row."""
    name, _, kind, _, _, batched, *_ = min(rows, key=lambda r: r[5])
    return (
        f"Target ≥ {TARGET:,} /s batched: {verdict(batched >= TARGET)} "
        f"(slowest: {batched:,.0f} /s, {name}, {kind})."
    )


def main() -> None:
    if "--quick" in sys.argv:  # the observed-model table alone, smaller, nothing written
        voxel_table(quick=True)
        return
    rows = []
    for path in sorted(CELLS.glob("*.yaml")):
        cell = load_cell(path)
        robot = load_robot(cell)
        tool = cell.part.tasks[0].tool
        world = CollisionWorld.for_cell(robot, cell, tool)
        python_route = CollisionWorld.for_cell(robot, cell, tool, native=False)
        baseline = ManagerBaseline(world)
        for kind in ("uniform", "near tasks"):
            qs = samples(world, cell, kind, BATCH)
            mask = world.valid_mask(qs)
            reference = np.array([baseline.is_valid(q) for q in qs[:SINGLE]])
            assert (mask[:SINGLE] == reference).mean() > 0.995, "baseline and world disagree"
            exact = python_route.valid_mask(qs)
            assert not np.any(mask & ~exact), "compiled checker free where python-fcl collides"
            assert (mask != exact).mean() < 0.002, "compiled checker far more conservative"
            batched = max(rate(world.valid_mask, qs) for _ in range(3))
            numpy_fcl = max(rate(python_route.valid_mask, qs) for _ in range(3))
            single = rate(lambda qs: [world.is_valid(q) for q in qs], qs[:SINGLE])  # noqa: B023
            base = rate(lambda qs: [baseline.is_valid(q) for q in qs], qs[:SINGLE])  # noqa: B023
            rows.append(
                (
                    cell.name,
                    tool,
                    kind,
                    len(world.pairs),
                    mask.mean(),
                    batched,
                    single,
                    numpy_fcl,
                    base,
                )
            )
            print(
                f"{cell.name:18} {kind:10} batched {batched:7.0f}/s  single {single:6.0f}/s", end=""
            )
            print(f"  fcl managers {base:6.0f}/s")
    table = [
        "| cell | tool | configurations | pairs | free | batched /s | single /s "
        "| numpy + python-fcl batched /s | fcl managers /s | batched ÷ numpy route "
        "| batched ÷ managers | single ÷ managers |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, tool, kind, pairs, free, batched, single, numpy_fcl, base in rows:
        table.append(
            f"| {name} | {tool} | {kind} | {pairs} | {free:.0%} | {batched:,.0f} | {single:,.0f} "
            f"| {numpy_fcl:,.0f} | {base:,.0f} | {batched / numpy_fcl:.1f}× | {batched / base:.1f}× "
            f"| {single / base:.2f}× |"
        )
    voxel_rows, ratios = voxel_table()
    body = "\n".join(
        [
            "## Collision checking",
            "",
            stamp(SECTION, MODULES),
            f"Batched: `CollisionWorld.valid_mask` over {BATCH:,} configurations, best of 3.",
            "It answers through the compiled checker (robots.statecheck); 'numpy + python-fcl':",
            "the same world's own route (`native=False`: numpy broad phase, python-fcl narrow",
            "phase), same configurations, the same answers but for states within 0.1 mm of a",
            "contact, which the compiled checker refuses (its margin; asserted).",
            f"Single: `is_valid` one configuration at a time, {SINGLE:,} calls. fcl managers: the",
            "baseline in the script (pinocchio FK, fcl DynamicAABBTree robot-vs-cell manager,",
            "self pairs one by one), on the same configurations, run side by side.",
            "'near tasks': task IK solutions plus N(0, 0.15 rad) noise, where contacts are close",
            f"calls. Target: ≥ {TARGET:,} /s batched.",
            "",
            *table,
            "",
            target_line(rows),
            "",
            "Observed models (voxel fields): the UR5 cell's conservative model with the robot at",
            "home (unknown voxels are obstacles), seen by all five fixed cameras or by the front",
            f"and top ones; {BATCH:,} configurations about home, and (all fixed cameras) the",
            "states the UR5 plate's CAD plan checks (its timed trajectories at 0.01 rad), batched",
            "as above (python-fcl once). 'CAD only': the same world's bodies without the voxel",
            "fields, the same configurations; observed ÷ CAD is the time ratio a state (target",
            f"≤ {VOXEL_TARGET}×). State rates here are the process's CPU time (best of 5;",
            "python-fcl once), not wall-clock. Certificates: straight segments from home (from",
            f"the first plan state) to the first {SEGMENTS} configurations both routes find free",
            "(`robots.certify.certify`).",
            "",
            *voxel_rows,
            "",
            f"Target observed ÷ CAD ≤ {VOXEL_TARGET}×: {verdict(max(ratios) <= VOXEL_TARGET)} "
            f"(worst {max(ratios):.2f}×, best {min(ratios):.2f}×).",
        ]
    )
    write_section(SECTION, body)


if __name__ == "__main__":
    main()
