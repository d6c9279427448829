"""TOPPRA timing: limits held when sampled at 1 kHz, robust to awkward waypoints."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from robots import timing
from robots.timing import time_parameterize


def awkward_path(robot, rng: np.random.Generator) -> np.ndarray:
    """A random walk with a duplicated waypoint and a nearly collinear one."""
    walk = robot.home + np.cumsum(rng.normal(0, 0.35, size=(5, robot.nq)), axis=0)
    walk = np.clip(walk, robot.lower + 0.1, robot.upper - 0.1)
    collinear = (walk[1] + walk[2]) / 2 + 1e-7
    return np.vstack([walk[:2], walk[1], collinear, walk[2:]])


def ratios(robot, traj) -> dict[str, float]:
    data = robot.model.createData()
    tau = np.array(
        [
            pin.rnea(robot.model, data, q, v, a)
            for q, v, a in zip(traj.q, traj.qd, traj.qdd, strict=True)
        ]
    )
    return {
        "velocity": float(np.max(np.abs(traj.qd) / robot.velocity_limits)),
        "acceleration": float(np.max(np.abs(traj.qdd) / robot.acceleration_limits)),
        "torque": float(np.max(np.abs(tau) / robot.effort_limits)),
    }


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_limits_hold_within_one_percent_at_1khz(request, robot_name: str) -> None:
    robot = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(11)
    worst = {"velocity": 0.0, "acceleration": 0.0, "torque": 0.0}
    for _ in range(12):
        traj = time_parameterize(robot, awkward_path(robot, rng), dt=0.001)
        assert np.all(np.diff(traj.t) <= 0.001 + 1e-12)
        for name, value in ratios(robot, traj).items():
            worst[name] = max(worst[name], value)
    assert all(v <= 1.01 for v in worst.values()), worst
    assert worst["velocity"] > 0.9 or worst["acceleration"] > 0.9, "some limit should be active"


def test_torque_limits_bind_when_efforts_are_low(ur5) -> None:
    weak = replace(ur5, effort_limits=ur5.effort_limits * 0.3)
    path = np.array([ur5.home, ur5.home + np.array([0.0, 1.0, -1.2, 0.4, 0.0, 0.0])])
    free = time_parameterize(weak, path, dt=0.001, torque=False)
    bound = time_parameterize(weak, path, dt=0.001, torque=True)
    assert ratios(weak, free)["torque"] > 1.02, (
        "the unconstrained trajectory must exceed the weak efforts"
    )
    assert ratios(weak, bound)["torque"] <= 1.01
    assert bound.duration > free.duration


def test_trajectory_passes_through_the_waypoints_at_rest_at_both_ends(ur5) -> None:
    path = awkward_path(ur5, np.random.default_rng(3))
    traj = time_parameterize(ur5, path, dt=0.001)
    assert np.allclose(traj.q[0], path[0]) and np.allclose(traj.q[-1], path[-1])
    assert np.allclose(traj.qd[0], 0, atol=1e-9) and np.allclose(traj.qd[-1], 0, atol=1e-9)
    for waypoint in path:
        assert np.min(np.max(np.abs(traj.q - waypoint), axis=1)) < 0.01


def test_a_single_distinct_waypoint_is_a_still_trajectory(ur5) -> None:
    traj = time_parameterize(ur5, np.array([ur5.home, ur5.home, ur5.home + 1e-9]))
    assert traj.duration == 0.0 and np.allclose(traj.q, ur5.home)


def test_samples_are_toppras_constant_acceleration_parameterization(ur5) -> None:
    """The array evaluation gives what toppra's own ParametrizeConstAccel gives."""
    import toppra as ta
    from toppra.parametrizer import ParametrizeConstAccel

    path = awkward_path(ur5, np.random.default_rng(5))
    waypoints = timing._distinct(path)
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    spline = ta.SplineInterpolator(chord / chord[-1], waypoints)
    grid = np.linspace(0.0, 1.0, 80)
    sd = np.sin(np.pi * grid) * (1.0 + 0.3 * np.cos(5 * grid))  # at rest at both ends
    ours = timing._const_accel_samples(spline, grid, sd, dt=0.001)
    theirs = ParametrizeConstAccel(spline, grid, sd)
    assert np.isclose(ours.duration, theirs.duration)
    for order, samples in enumerate((ours.q, ours.qd, ours.qdd)):
        assert np.allclose(samples, theirs(ours.t, order), atol=1e-9)


def test_one_timer_gives_each_path_what_a_fresh_one_gives(ur5) -> None:
    rng = np.random.default_rng(8)
    paths = [awkward_path(ur5, rng) for _ in range(3)]
    timer = timing.Timer(ur5)
    for path in paths + paths[:1]:
        reused, fresh = timer(path, dt=0.002), time_parameterize(ur5, path, dt=0.002)
        assert np.array_equal(reused.t, fresh.t) and np.array_equal(reused.qdd, fresh.qdd)


# A transit home of the UR5 plate's observed plan at 96105cb (rounded): the planner's last
# waypoint 6 mrad from home after steps of 0.4-0.9 rad, a 2 mrad step in the middle. The
# chord-length spline bends within one interval of every grid tried; the doubled grids left
# the acceleration 1.6 % over the limit (26 % on the plan's densified retime of it).
UNEVEN_TRANSIT = [
    [-0.3089, -1.5019, 1.8691, -1.9381, -1.5708, 0.0],
    [-0.483, -1.6135, 1.873, -1.7745, -1.4909, -0.3564],
    [-0.6867, -1.745, 1.8771, -1.5819, -1.3979, -0.7717],
    [-0.6962, -1.7515, 1.8772, -1.5724, -1.3937, -0.7905],
    [-0.6968, -1.7527, 1.8769, -1.5706, -1.3939, -0.7901],
    [-0.6162, -1.9645, 1.8389, -1.3116, -1.4607, -0.5435],
    [-0.0035, -1.9025, 1.8992, -1.5667, -1.5709, -0.0014],
    [0.0, -1.9, 1.9, -1.571, -1.571, 0.0],
]


def test_limits_hold_on_a_path_whose_spline_bends_between_grid_points(ur5) -> None:
    traj = time_parameterize(ur5, np.array(UNEVEN_TRANSIT))
    assert all(r <= 1.0 + 1e-9 for r in ratios(ur5, traj).values()), ratios(ur5, traj)


def test_timing_loads_matplotlib_only_when_toppra_plots() -> None:
    """toppra imports pyplot for its plots; importing the timing must not load matplotlib, and
    toppra's plots (and every other importer) still get the real pyplot."""
    script = (
        "import sys, robots.timing\n"
        "assert not any(m.split('.')[0] == 'matplotlib' for m in sys.modules), 'loaded'\n"
        "import toppra.algorithm.algorithm as algorithm\n"
        "plot = algorithm.plt.plot\n"
        "import matplotlib.pyplot as plt\n"
        "assert plot is plt.plot and type(plt) is type(sys), type(plt)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_a_timed_motion_reversed_is_the_reversed_path_timed(ur5) -> None:
    """What a cell plan's retreat relies on (its approach reversed in time, not timed again):
    under symmetric limits, with torques that a velocity's sign does not change, the reversal
    keeps every limit ratio, and TOPPRA's own timing of the reversed path is as fast within its
    grid's discretization (here 1.4e-4 of the duration; the plate's straight lines: 1e-11 s)."""
    path = awkward_path(ur5, np.random.default_rng(11))
    forward = time_parameterize(ur5, path, dt=0.001)
    back = forward.reversed()
    assert back.t[0] == 0.0 and np.all(np.diff(back.t) > 0) and back.duration == forward.duration
    assert np.array_equal(back.q[0], forward.q[-1]) and np.array_equal(back.q[-1], forward.q[0])
    assert np.allclose(back.qd[[0, -1]], 0.0, atol=1e-9)
    assert ratios(ur5, back) == pytest.approx(ratios(ur5, forward), rel=1e-9)
    retimed = time_parameterize(ur5, path[::-1], dt=0.001)
    assert back.duration == pytest.approx(retimed.duration, rel=1e-3)
