"""Forward kinematics against pinocchio and the UR5's published DH model; IK round trips."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robots.kinematics import BatchFK, IKSolver, TaskTarget, frame_pose, pose_error, task_target

# Universal Robots' published standard DH parameters for the UR5 (metres, radians).
UR5_DH = [  # (a, alpha, d)
    (0.0, np.pi / 2, 0.089159),
    (-0.425, 0.0, 0.0),
    (-0.39225, 0.0, 0.0),
    (0.0, np.pi / 2, 0.10915),
    (0.0, -np.pi / 2, 0.09465),
    (0.0, 0.0, 0.0823),
]


def dh_flange_position(q: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    for (a, alpha, d), theta in zip(UR5_DH, q, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0, sa, ca, d],
                [0, 0, 0, 1],
            ]
        )
    return t[:3, 3]


def random_configurations(robot, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(
        np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi), size=(n, robot.nq)
    )


def test_fk_matches_pinocchio_frame_placement(ur5) -> None:
    data = ur5.model.createData()
    frame = ur5.tool_frames["drill-5"]
    for q in random_configurations(ur5, 50):
        pin.framesForwardKinematics(ur5.model, data, q)
        assert frame_pose(ur5, q, frame).isApprox(data.oMf[frame], 1e-12)


def test_fk_matches_ur5_published_dh_model(ur5, ur5_cell) -> None:
    """ROS's UR5 base_link is the DH base turned half a turn about z; tool0 is the DH flange."""
    base = np.array(ur5_cell.robot.base.xyz)
    turn = np.diag([-1.0, -1.0, 1.0])
    for q in random_configurations(ur5, 50, seed=1):
        urdf = frame_pose(ur5, q, "tool0").translation - base
        assert np.allclose(urdf, turn @ dh_flange_position(q), atol=1e-6)


def test_known_ur5_poses(ur5, ur5_cell) -> None:
    base = np.array(ur5_cell.robot.base.xyz)
    stretched = frame_pose(ur5, np.zeros(6), "tool0").translation - base
    assert np.allclose(stretched, [0.81725, 0.19145, -0.005491], atol=1e-6)
    upright = frame_pose(ur5, np.array([0, -np.pi / 2, 0, -np.pi / 2, 0, 0]), "tool0").translation
    assert np.allclose(upright - base, [0.0, 0.19145, 1.001059], atol=1e-6)


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_batched_fk_matches_pinocchio(request, robot_name: str) -> None:
    robot = request.getfixturevalue(robot_name)
    qs = random_configurations(robot, 200, seed=2)
    rot, pos = BatchFK(robot)(qs)
    data = robot.model.createData()
    for b, q in enumerate(qs):
        pin.forwardKinematics(robot.model, data, q)
        for j, m in enumerate(data.oMi):
            assert np.allclose(rot[b, j], m.rotation, atol=1e-12)
            assert np.allclose(pos[b, j], m.translation, atol=1e-12)


def _reachable_targets(robot, tool: str, n: int, fixed_yaw: bool, seed: int) -> list[TaskTarget]:
    """Targets from FK of random configurations: reachable by construction."""
    frame = robot.tool_frames[tool]
    targets = []
    for q in random_configurations(robot, n, seed=seed):
        pose = frame_pose(robot, q, frame)
        x = pose.rotation[:, 0].copy() if fixed_yaw else None
        targets.append(TaskTarget(pose.translation.copy(), pose.rotation[:, 2].copy(), x))
    return targets


@pytest.mark.parametrize(
    ("robot_name", "tool", "fixed_yaw"),
    [
        ("ur5", "drill-5", False),
        ("ur5", "drill-8", True),
        ("panda", "roller", False),
        ("panda", "pad", True),
    ],
)
def test_ik_round_trip_within_1mm_and_half_a_degree(request, robot_name, tool, fixed_yaw) -> None:
    robot = request.getfixturevalue(robot_name)
    solver = IKSolver(robot, tool)
    # 50 targets: every one is solved today (100 of 100 too); a solver solving 90 % fails
    targets = _reachable_targets(robot, tool, 50, fixed_yaw, seed=3)
    good = 0
    for k, target in enumerate(targets):
        solutions = solver.solve(target, seed=k)
        for q in solutions:
            assert robot.within_limits(q)
        if solutions:
            dp, da = pose_error(frame_pose(robot, solutions[0], robot.tool_frames[tool]), target)
            good += dp < 1e-3 and da < np.radians(0.5)
    assert good >= 0.95 * len(targets), f"{good}/{len(targets)} poses solved"


def test_ik_solutions_are_distinct_and_closest_first(ur5, ur5_cell) -> None:
    solver = IKSolver(ur5, "drill-5")
    target = task_target(ur5_cell, ur5_cell.part.tasks[0])
    solutions = solver.solve(target, reference=ur5.home)
    assert len(solutions) >= 2
    distances = [np.linalg.norm(q - ur5.home) for q in solutions]
    assert distances == sorted(distances)
    for a in range(len(solutions)):
        for b in range(a + 1, len(solutions)):
            assert np.max(np.abs(solutions[a] - solutions[b])) > solver.options.distinct


def test_task_pose_puts_the_tool_axis_into_the_surface(ur5, ur5_cell) -> None:
    task = ur5_cell.part.tasks[0]
    target = task_target(ur5_cell, task)
    q = IKSolver(ur5, task.tool).solve(target)[0]
    pose = frame_pose(ur5, q, ur5.tool_frames[task.tool])
    assert np.allclose(pose.rotation[:, 2], [0, 0, -1], atol=1e-4)  # drilling straight down
    assert np.allclose(pose.translation, np.add(ur5_cell.part.pose.xyz, task.position), atol=1e-4)


def test_unreachable_target_gives_no_solution(ur5) -> None:
    far = TaskTarget(np.array([3.0, 0.0, 0.8]), np.array([0.0, 0.0, -1.0]))
    assert IKSolver(ur5, "drill-5").solve(far) == []
