"""The collision world against an independent oracle, and what it reports."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robots.broadphase import obb_overlap
from robots.cell import Obstacle
from robots.collision import CollisionWorld
from robots.geometry import Box
from robots.kinematics import IKSolver, task_target
from robots.reachability import reach_tasks, worlds_for


def samples(robot, cell, tool: str, n_uniform: int, n_near: int, seed: int) -> np.ndarray:
    """Uniform configurations plus perturbed task solutions, where contacts are close calls."""
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    uniform = rng.uniform(lo, hi, size=(n_uniform, robot.nq))
    solver = IKSolver(robot, tool)
    tasks = [t for t in cell.part.tasks if t.tool == tool]
    centres = [
        s for k, t in enumerate(tasks[:8]) for s in solver.solve(task_target(cell, t), seed=k)[:1]
    ]
    near = np.array(centres)[rng.integers(len(centres), size=n_near)]
    near = np.clip(near + rng.normal(0, 0.08, size=near.shape), robot.lower, robot.upper)
    return np.vstack([uniform, near])


@pytest.mark.parametrize(
    ("robot_name", "tool", "hidden"),
    [("ur5", "drill-5", False), ("ur5", "drill-8", True), ("panda", "roller", True)],
)
def test_agrees_with_pinocchio_coal_oracle(
    request, coal_oracle, robot_name: str, tool: str, hidden: bool
) -> None:
    robot = request.getfixturevalue(robot_name)
    cell = request.getfixturevalue(f"{robot_name}_cell")
    world = CollisionWorld.for_cell(robot, cell, tool, include_hidden=hidden)
    gm = coal_oracle(robot, cell, tool, hidden)
    assert pair_names(world) == {
        frozenset((gm.geometryObjects[cp.first].name, gm.geometryObjects[cp.second].name))
        for cp in gm.collisionPairs
    }
    qs = samples(robot, cell, tool, 1000, 600, seed=7)
    ours = world.valid_mask(qs)
    data, gdata = robot.model.createData(), gm.createData()
    theirs = np.array(
        [not pin.computeCollisions(robot.model, data, gm, gdata, q, True) for q in qs]
    )
    assert 0.1 < ours.mean() < 0.9, "the sample must hold both free and colliding configurations"
    for q in qs[ours != theirs]:
        pin.computeDistances(robot.model, data, gm, gdata, q)
        closest = min(r.min_distance for r in gdata.distanceResults)
        assert abs(closest) < 1e-3, f"disagreement at {q} with clearance {closest:.4f} m"
    assert (ours != theirs).mean() < 0.01


def pair_names(world: CollisionWorld) -> set[frozenset[str]]:
    names = [b.name for b in world.robot_bodies] + [b.name for b in world.env_bodies]
    return {frozenset((names[i], names[j])) for i, j in world.pairs}


def test_batched_mask_equals_one_by_one(ur5, ur5_cell, ur5_world) -> None:
    qs = samples(ur5, ur5_cell, "drill-5", 300, 300, seed=1)
    mask = ur5_world.valid_mask(qs)
    assert mask.tolist() == [ur5_world.is_valid(q) for q in qs]


def test_colliding_pair_is_named(ur5, ur5_world) -> None:
    q = ur5.home.copy()
    q[1] = 0.6  # shoulder lift down: the upper arm swings into the table
    assert not ur5_world.is_valid(q)
    names = {(c.a, c.b) for c in ur5_world.collisions(q)}
    assert any(b == "table" for _, b in names), names


def test_clearance_matches_coal_distance(ur5, ur5_cell, ur5_world, coal_oracle) -> None:
    gm = coal_oracle(ur5, ur5_cell, "drill-5", False)
    data, gdata = ur5.model.createData(), gm.createData()
    rng = np.random.default_rng(3)
    checked = 0
    for q in ur5.home + rng.normal(0, 0.3, size=(60, 6)):
        if not ur5_world.is_valid(q):
            continue
        pin.computeDistances(ur5.model, data, gm, gdata, q)
        expected = min(r.min_distance for r in gdata.distanceResults)
        assert ur5_world.clearance(q).distance == pytest.approx(expected, abs=2e-4)
        checked += 1
    assert checked >= 20


def test_colliding_ik_solutions_are_rejected(ur5, ur5_cell) -> None:
    """A box over one hole: its IK solutions are found, but all collide, so it is unreachable."""
    task = ur5_cell.part.tasks[0]
    p = np.add(ur5_cell.part.pose.xyz, task.position)
    cover = Obstacle(
        name="cover",
        geometry=Box(type="box", size=(0.05, 0.05, 0.05)),
        pose={"xyz": [p[0], p[1], p[2] + 0.1]},
    )
    cell = ur5_cell.model_copy(update={"obstacles": [*ur5_cell.obstacles, cover]})
    reach = {r.task: r for r in reach_tasks(ur5, cell, worlds_for(ur5, cell))}
    blocked = reach[task.id]
    assert not blocked.reachable and blocked.rejected
    assert all(any("cover" in (c.a, c.b) for c in contacts) for contacts in blocked.rejected)
    assert sum(r.reachable for r in reach.values()) >= len(reach) - 3


def test_obb_overlap_against_sampled_points() -> None:
    """Boxes whose sampled points interpenetrate must be reported as overlapping."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        ra, rb = (pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)) for _ in range(2))
        ha, hb = rng.uniform(0.05, 0.3, 3), rng.uniform(0.05, 0.3, 3)
        ca, cb = np.zeros(3), rng.uniform(-0.5, 0.5, 3)
        pts = cb + (rng.uniform(-1, 1, (4000, 3)) * hb) @ rb.T
        inside = np.all(np.abs((pts - ca) @ ra) <= ha, axis=1).any()
        overlap = obb_overlap(ca[None], ra[None], ha[None], cb[None], rb[None], hb[None])[0]
        assert overlap or not inside


def test_clearance_can_skip_the_designed_tool_contact(ur5, ur5_cell, ur5_world) -> None:
    task = ur5_cell.part.tasks[0]
    q = IKSolver(ur5, task.tool).solve(task_target(ur5_cell, task))[0]
    tip = ur5_world.clearance(q)
    assert tip.distance == pytest.approx(0.002, abs=2e-4) and tip.b.startswith("part:")
    rest = ur5_world.clearance(q, skip=ur5_world.tool_part_pairs())
    assert rest.distance > tip.distance and not (
        rest.a.startswith("tool:") and rest.b.startswith("part:")
    )
