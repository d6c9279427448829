"""Time-optimal parameterization of joint paths with TOPPRA.

Limits: joint velocity and acceleration (the robot's, already scaled by the cell's factors)
and joint torque (URDF efforts, through pinocchio's inverse dynamics). The path through the
waypoints is toppra's cubic spline over cumulative joint-space chord length; duplicate
waypoints are dropped first (the spline needs strictly increasing knots). toppra's
constant-acceleration parameterizer keeps the limits between grid points too, where its
spline parameterizer overshoots them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

from robots.robot import Robot
from robots.trajectory import Trajectory

ta.setup_logging("WARNING")

# Waypoints closer than this (rad, largest joint) are one waypoint.
DUPLICATE = 1e-7
# The limits toppra sees are this fraction of the real ones: its grid discretization may
# exceed them slightly between grid points, and the margin keeps dense samples within them.
# Where the samples still exceed a real limit, the grid is doubled and the path retimed, at
# most GRID_REFINEMENTS times.
LIMIT_MARGIN = 0.99
GRID_REFINEMENTS = 3


class TimingError(RuntimeError):
    """TOPPRA found no feasible parameterization (a limit cannot be met on this path)."""


def time_parameterize(
    robot: Robot, path: np.ndarray, dt: float = 0.004, torque: bool = True
) -> Trajectory:
    """The fastest rest-to-rest trajectory along ``path`` under the robot's limits."""
    waypoints = _distinct(np.atleast_2d(np.asarray(path, dtype=float)))
    if len(waypoints) == 1:
        return Trajectory.still(waypoints[0])
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    spline = ta.SplineInterpolator(chord / chord[-1], waypoints)
    constraints = [
        constraint.JointVelocityConstraint(_symmetric(robot.velocity_limits * LIMIT_MARGIN)),
        constraint.JointAccelerationConstraint(
            _symmetric(robot.acceleration_limits * LIMIT_MARGIN),
            constraint.DiscretizationType.Interpolation,
        ),
    ]
    if torque:
        constraints.append(_torque_constraint(robot))
    size = _grid_size(waypoints)
    for _ in range(GRID_REFINEMENTS + 1):
        trajectory = _solve(constraints, spline, size, dt)
        if _worst_ratio(robot, trajectory, torque) <= 1.0:
            break
        size *= 2  # the grid was too coarse for this path's curvature: refine, retime
    return trajectory


def _solve(constraints, spline, size: int, dt: float) -> Trajectory:
    grid = np.linspace(0.0, 1.0, size)
    instance = algo.TOPPRA(
        constraints, spline, gridpoints=grid, parametrizer="ParametrizeConstAccel"
    )
    timed = instance.compute_trajectory(0.0, 0.0)
    if timed is None:
        raise TimingError("TOPPRA found no feasible parameterization for this path")
    duration = float(timed.duration)
    t = np.append(np.arange(0.0, duration, dt), duration)
    return Trajectory(t, timed(t), timed(t, 1), timed(t, 2))


def _worst_ratio(robot: Robot, traj: Trajectory, torque: bool) -> float:
    """The largest |value| / limit over the samples, for every limit the timing enforces."""
    worst = max(
        float(np.max(np.abs(traj.qd) / robot.velocity_limits)),
        float(np.max(np.abs(traj.qdd) / robot.acceleration_limits)),
    )
    if torque:
        data = robot.model.createData()
        tau = np.array(
            [
                pin.rnea(robot.model, data, q, v, a)
                for q, v, a in zip(traj.q, traj.qd, traj.qdd, strict=True)
            ]
        )
        worst = max(worst, float(np.max(np.abs(tau) / robot.effort_limits)))
    return worst


def _distinct(waypoints: np.ndarray) -> np.ndarray:
    keep = [0]
    for k in range(1, len(waypoints)):
        if np.max(np.abs(waypoints[k] - waypoints[keep[-1]])) > DUPLICATE:
            keep.append(k)
    return waypoints[keep]


def _grid_size(waypoints: np.ndarray) -> int:
    """Enough grid points for every spline piece to be sampled several times."""
    return int(np.clip(8 * len(waypoints), 300, 1000))


def _symmetric(limit: np.ndarray) -> np.ndarray:
    return np.column_stack([-limit, limit])


def _torque_constraint(robot: Robot) -> constraint.JointTorqueConstraint:
    model, data = robot.model, robot.model.createData()

    def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return pin.rnea(model, data, q, qd, qdd)

    return constraint.JointTorqueConstraint(
        inverse_dynamics,
        _symmetric(robot.effort_limits * LIMIT_MARGIN),
        np.zeros(robot.nq),
        discretization_scheme=constraint.DiscretizationType.Interpolation,
    )
