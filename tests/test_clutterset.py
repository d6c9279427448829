"""The clutter benchmark's own instruments: its dense re-check and its VAMP scene frame."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.examples.clutter import TOOL, scene
from robots.robot import load_robot

sys.path.insert(0, str(Path(__file__).parent / "bench"))
from clutterset import Recheck
from vampclutter import FRAMES


@pytest.mark.parametrize(("robot", "kind"), [("panda", "cage_heavy"), ("ur5", "narrow_shelf")])
def test_recheck_answers_as_one_coal_call_a_state(robot: str, kind: str, coal_oracle, coal_free):
    """The broad-phase pool the re-check loops with finds the same collisions as pinocchio's
    computeCollisions called state by state, on configurations half of which collide."""
    cell = scene(robot, kind, 2)
    arm = load_robot(cell)
    rng = np.random.default_rng(7)
    qs = rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi), (300, arm.nq))
    expected = ~coal_free(arm, coal_oracle(arm, cell, TOOL, False), qs)
    assert 0.2 < expected.mean() < 0.95
    assert np.array_equal(Recheck(arm, cell).colliding(qs), expected)


def test_recheck_finds_a_contact_between_sampled_states():
    """A segment whose ends are free but whose middle passes through a box collides."""
    cell = scene("ur5", "cage_heavy", 0)
    arm = load_robot(cell)
    check = Recheck(arm, cell)
    rng = np.random.default_rng(3)
    qs = rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi), (400, arm.nq))
    free = qs[~check.colliding(qs)]
    pairs = ((a, b) for a in free[:20] for b in free[:20])
    a, b = next((a, b) for a, b in pairs if check.colliding(np.linspace(a, b, 50)).any())
    assert not check.colliding(np.array([a, b])).any()
    assert check.path_collides(np.array([a, b]))


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_vamp_arm_stands_where_the_frame_says(robot: str):
    """VAMP's end-effector frame, moved back by FRAMES, is cellseq's flange up to one fixed
    offset in every configuration (its UR5 ends at its own gripper frame)."""
    vamp = pytest.importorskip("vamp")
    arm = load_robot(scene(robot, "table", 0))
    data = arm.model.createData()
    flange = arm.model.getFrameId(arm.flange)
    rng = np.random.default_rng(1)
    offsets = []
    for _ in range(20):
        q = rng.uniform(np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi))
        pin.framesForwardKinematics(arm.model, data, q)
        theirs = FRAMES[robot].inverse() * pin.SE3(
            np.asarray(getattr(vamp, robot).eefk(q.astype(np.float32)), dtype=float)
        )
        offsets.append((data.oMf[flange].inverse() * theirs).homogeneous)
    assert np.allclose(offsets, offsets[0], atol=1e-4)
