"""Robots come from the installed example-robot-data with their limits and SRDF."""

from __future__ import annotations

import numpy as np

from robots.robot import ACCELERATION_PER_VELOCITY, DATASHEET_ACCELERATION, robots_directory


def test_robots_directory_is_found_through_the_package() -> None:
    root = robots_directory()
    assert (root / "ur_description" / "urdf" / "ur5_robot.urdf").is_file()
    assert (root / "panda_description" / "srdf" / "panda.srdf").is_file()


def test_ur5_limits_follow_the_urdf_and_the_cell_scaling(ur5, ur5_cell) -> None:
    assert ur5.nq == 6 and ur5.joint_names[0] == "shoulder_pan_joint"
    assert np.allclose(ur5.upper, [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
    urdf_velocity = np.array([3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    assert np.allclose(ur5.velocity_limits, urdf_velocity * ur5_cell.robot.velocity_scaling)
    assert np.allclose(ur5.effort_limits, [150, 150, 150, 28, 28, 28])
    expected_acc = ACCELERATION_PER_VELOCITY * urdf_velocity * ur5_cell.robot.acceleration_scaling
    assert np.allclose(ur5.acceleration_limits, expected_acc)


def test_panda_keeps_seven_arm_joints_and_datasheet_accelerations(panda, panda_cell) -> None:
    assert panda.nq == 7 and not any("finger" in n for n in panda.joint_names)
    scale = panda_cell.robot.acceleration_scaling
    assert np.allclose(panda.acceleration_limits, np.array(DATASHEET_ACCELERATION["panda"]) * scale)


def test_srdf_disabled_pairs_are_read(panda) -> None:
    pairs = panda.disabled_link_pairs
    assert frozenset(("panda_link0", "panda_link1")) in pairs
    assert frozenset(("panda_hand", "panda_link7")) in pairs
    assert frozenset(("panda_link0", "panda_link7")) not in pairs


def test_base_pose_moves_the_whole_robot(ur5, ur5_cell) -> None:
    from robots.kinematics import frame_pose

    base_z = ur5_cell.robot.base.xyz[2]
    assert np.isclose(frame_pose(ur5, np.zeros(6), "base_link").translation[2], base_z)
    assert np.isclose(
        frame_pose(ur5, np.zeros(6), "tool0").translation[2], base_z - 0.005491, atol=1e-6
    )
