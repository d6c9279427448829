"""The segment certificate: motion bounds that hold, and contacts between checked states."""

from __future__ import annotations

import numpy as np
import pytest

from robots.cell import Obstacle
from robots.certify import body_motion, certify
from robots.collision import CollisionWorld
from robots.geometry import Box
from robots.kinematics import frame_pose
from robots.motion import MotionOptions, densify, path_is_free, plan_motion

STEP = 0.04  # rad: the discrete check resolution in these tests


def test_reach_radii_bound_every_vertex_motion(ur5_world) -> None:
    """No vertex of any body moves farther than Σ r[g, j]·|Δq_j| along a straight segment."""
    world, rng = ur5_world, np.random.default_rng(3)
    lo, hi = np.maximum(world.robot.lower, -np.pi), np.minimum(world.robot.upper, np.pi)
    worst = 0.0
    for _ in range(200):
        a = rng.uniform(lo, hi)
        b = a + rng.normal(0.0, 0.1, world.robot.nq)
        ra, pa = world.body_poses(a)
        rb, pb = world.body_poses(b)
        bound = world.reach @ np.abs(b - a)
        for g, body in enumerate(world.robot_bodies):
            v = body.mesh.vertices
            moved = np.linalg.norm((v @ rb[g].T + pb[g]) - (v @ ra[g].T + pa[g]), axis=1).max()
            assert moved <= bound[g] + 1e-12, (body.name, moved, bound[g])
            worst = max(worst, moved / bound[g]) if bound[g] > 0 else worst
    assert worst > 0.3, "the bound is so loose it would make the certificate useless"


def test_configuration_bound_holds_and_is_tighter(ur5_world) -> None:
    """The bound from the ends' spans holds for every vertex and beats the global one."""
    world, rng = ur5_world, np.random.default_rng(4)
    lo, hi = np.maximum(world.robot.lower, -np.pi), np.minimum(world.robot.upper, np.pi)
    tighter = []
    for _ in range(200):
        a = rng.uniform(lo, hi)
        b = a + rng.normal(0.0, 0.2, world.robot.nq)
        (ra, rb), (pa, pb), _, spans = world.cheap_bounds(np.array([a, b]))
        bound = body_motion(world.reach, np.minimum(spans[0], spans[1]), a, b)
        for g, body in enumerate(world.robot_bodies):
            v = body.mesh.vertices
            moved = np.linalg.norm((v @ rb[g].T + pb[g]) - (v @ ra[g].T + pa[g]), axis=1).max()
            assert moved <= bound[g] + 1e-12, (body.name, moved, bound[g])
        tighter.append(np.sum(bound) / np.sum(world.reach @ np.abs(b - a)))
    assert np.mean(tighter) < 0.9


@pytest.fixture(scope="module")
def sheet_between_checks(ur5, ur5_cell):
    """A 2 mm sheet that the drill bit jumps over between two states one check step apart."""
    a = ur5.home.copy()
    b = a.copy()
    b[0] += STEP  # one check step: only the ends are checked
    tips = [frame_pose(ur5, q, "tcp:drill-5") for q in (a, b)]
    along = tips[1].translation - tips[0].translation
    assert np.linalg.norm(along) > 0.012
    middle = (tips[0].translation + tips[1].translation) / 2 - 0.01 * tips[0].rotation[:, 2]
    sheet = Obstacle(
        name="sheet",
        geometry=Box(type="box", size=(0.002, 0.01, 0.01)),
        pose={"xyz": tuple(middle), "rpy": (0.0, 0.0, float(np.arctan2(along[1], along[0])))},
    )
    cell = ur5_cell.model_copy(update={"obstacles": [*ur5_cell.obstacles, sheet]})
    world = CollisionWorld.for_cell(ur5, cell, "drill-5")
    assert world.is_valid(a) and world.is_valid(b)
    return world, a, b


def test_a_contact_between_checked_states_is_refused(sheet_between_checks) -> None:
    world, a, b = sheet_between_checks
    assert path_is_free(world, np.array([a, b]), STEP), "the discrete check misses the sheet"
    assert not world.valid_mask(np.linspace(a, b, 21)).all(), "the sheet is really in the way"
    assert not certify(world, a, b)


def test_the_direct_segment_through_a_sheet_is_not_taken(sheet_between_checks) -> None:
    world, a, b = sheet_between_checks
    result = plan_motion(world, a, b, MotionOptions(time_limit=5.0, resolution=STEP))
    assert result.ok and result.planner != "direct", result.describe()
    assert world.valid_mask(densify(result.path, 0.001)).all()


def test_a_free_segment_is_certified(ur5_world, ur5) -> None:
    goal = ur5.home + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.5])
    assert certify(ur5_world, ur5.home, goal)


def _bead_beside_the_bit(ur5, ur5_cell, gap: float):
    """A 1 mm bead ``gap`` from the drill where it passes at the middle of a 0.3 rad turn of
    the base (moved along the tool axis until python-fcl measures that gap), the compiled
    world and the python-fcl one, the ends."""
    from robots.geometry import Sphere

    a = ur5.home.copy()
    b = a + np.array([0.3, 0, 0, 0, 0, 0])
    tip = frame_pose(ur5, (a + b) / 2, "tcp:drill-5")
    offset = gap + 0.001
    for _ in range(4):
        centre = tip.translation + tip.rotation[:, 2] * offset
        bead = Obstacle(
            name="bead", geometry=Sphere(type="sphere", radius=0.001), pose={"xyz": tuple(centre)}
        )
        cell = ur5_cell.model_copy(update={"obstacles": [*ur5_cell.obstacles, bead]})
        slow = CollisionWorld.for_cell(ur5, cell, "drill-5", native=False)
        offset -= slow.clearance((a + b) / 2).distance - gap
    return CollisionWorld.for_cell(ur5, cell, "drill-5"), slow, a, b


@pytest.mark.parametrize("gap", [7.5e-5, 2e-3])
def test_a_certified_segment_keeps_the_state_checks_margin(ur5, ur5_cell, gap: float) -> None:
    """A segment passing 0.075 mm from an obstacle is free everywhere, yet nearer than the
    0.1 mm the compiled state check demands: both certificates refuse it (on a public
    benchmark one such path was certified); 2 mm from it, both certify it."""
    from robots.statecheck import MARGIN

    fast, slow, a, b = _bead_beside_the_bit(ur5, ur5_cell, gap)
    states = densify(np.array([a, b]), 0.0005)
    nearest = min(slow.clearance(q).distance for q in states)
    assert 0 < nearest <= gap + 1e-9 and slow.valid_mask(states).all()
    assert (nearest < MARGIN) == (gap < MARGIN) != fast.valid_mask(states).all()
    assert certify(fast, a, b) == certify(slow, a, b) == (gap > MARGIN)
