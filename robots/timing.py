"""Time-optimal parameterization of joint paths with TOPPRA.

Limits: joint velocity and acceleration (the robot's, already scaled by the cell's factors)
and joint torque (URDF efforts, through pinocchio's inverse dynamics). The path through the
waypoints is toppra's cubic spline over cumulative joint-space chord length; duplicate
waypoints are dropped first (the spline needs strictly increasing knots). toppra's
constant-acceleration parameterization keeps the limits between grid points too, where its
spline parameterizer overshoots them.

A ``Timer`` builds the constraints once for a robot and reuses one pinocchio data for the
inverse dynamics: a cell plan times some 80 paths, and toppra's constraint construction
(which formats its limits into strings) and a grid larger than the path needs were most of
the time. The grid grows with the waypoints, from ``MIN_GRID``: a chord-length spline through
few waypoints is smooth, and the dense check below refines the grid where it is not.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots.deferred import deferred
from robots.robot import Robot
from robots.trajectory import Trajectory

with deferred("matplotlib", "matplotlib.pyplot"):  # toppra's plots, which nothing here draws
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

ta.setup_logging("WARNING")

# Waypoints closer than this (rad, largest joint) are one waypoint.
DUPLICATE = 1e-7
# The limits toppra sees are this fraction of the real ones: its grid discretization may
# exceed them slightly between grid points, and the margin keeps dense samples within them.
# Where the samples still exceed a real limit, the grid is doubled and the path retimed, at
# most GRID_REFINEMENTS times.
LIMIT_MARGIN = 0.99
GRID_REFINEMENTS = 3
# Where the finest grid still exceeds a limit, the path is retimed under velocity and
# acceleration limits lowered by the excess, at most SLOWDOWNS times. A chord-length spline
# through uneven waypoints (a step of 2 mrad between steps of 0.5 rad, as a planner's
# shortcut leaves them by its goal) bends within one grid interval of any grid tried: the
# UR5 plate's observed plan had a transit home 26 % over the acceleration limit at 96105cb.
SLOWDOWNS = 3
# Grid points: GRID_PER_WAYPOINT per waypoint, within [MIN_GRID, MAX_GRID]. On the UR5
# plate's 75 paths a minimum of 50 instead of 300 lengthened the cycle by 0.01 %, and 4 a
# waypoint instead of 8 (its 11-waypoint approaches: 50 points, not 88) by 0.01 % more for a
# fifth less of TOPPRA's time (the nearest order's CAD plan; the grid still doubles wherever
# a sample exceeds a limit).
GRID_PER_WAYPOINT = 4
MIN_GRID, MAX_GRID = 50, 1000


class TimingError(RuntimeError):
    """TOPPRA found no feasible parameterization (a limit cannot be met on this path)."""


class Timer:
    """TOPPRA under one robot's limits (torque too unless ``torque=False``)."""

    def __init__(self, robot: Robot, torque: bool = True):
        self.robot, self.torque = robot, torque
        self._data = robot.model.createData()
        self._torque = [self._torque_constraint()] if torque else []
        self._constraints = self._slowed(1.0)

    def _slowed(self, scale: float) -> list[constraint.Constraint]:
        """The constraints with the velocity and acceleration limits times ``scale``."""
        robot, margin = self.robot, LIMIT_MARGIN * scale
        return [
            constraint.JointVelocityConstraint(_symmetric(robot.velocity_limits * margin)),
            constraint.JointAccelerationConstraint(
                _symmetric(robot.acceleration_limits * margin),
                constraint.DiscretizationType.Interpolation,
            ),
            *self._torque,
        ]

    def __call__(self, path: np.ndarray, dt: float = 0.004) -> Trajectory:
        """The fastest rest-to-rest trajectory along ``path``, sampled every ``dt`` s."""
        waypoints = _distinct(np.atleast_2d(np.asarray(path, dtype=float)))
        if len(waypoints) == 1:
            return Trajectory.still(waypoints[0])
        steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
        chord = np.concatenate([[0.0], np.cumsum(steps)])
        spline = ta.SplineInterpolator(chord / chord[-1], waypoints)
        size = int(np.clip(GRID_PER_WAYPOINT * len(waypoints), MIN_GRID, MAX_GRID))
        for refinement in range(GRID_REFINEMENTS + 1):
            if refinement:
                size *= 2  # the grid was too coarse for this path's curvature: refine, retime
            trajectory = self._solve(self._constraints, spline, size, dt)
            worst = self.worst_ratio(trajectory)
            if worst <= 1.0:
                return trajectory
        scale = 1.0
        for _ in range(SLOWDOWNS):  # the finest grid too: slower, by the excess
            scale /= worst
            trajectory = self._solve(self._slowed(scale), spline, size, dt)
            worst = self.worst_ratio(trajectory)
            if worst <= 1.0:
                break
        return trajectory

    def worst_ratio(self, traj: Trajectory) -> float:
        """The largest |value| / limit over the samples, for every limit the timing enforces."""
        robot = self.robot
        worst = max(
            float(np.max(np.abs(traj.qd) / robot.velocity_limits)),
            float(np.max(np.abs(traj.qdd) / robot.acceleration_limits)),
        )
        if self.torque:
            tau = np.array(
                [
                    pin.rnea(robot.model, self._data, q, v, a)
                    for q, v, a in zip(traj.q, traj.qd, traj.qdd, strict=True)
                ]
            )
            worst = max(worst, float(np.max(np.abs(tau) / robot.effort_limits)))
        return worst

    def _solve(
        self,
        constraints: list[constraint.Constraint],
        spline: ta.SplineInterpolator,
        size: int,
        dt: float,
    ) -> Trajectory:
        grid = np.linspace(0.0, 1.0, size)
        instance = algo.TOPPRA(constraints, spline, gridpoints=grid)
        _, sd, _ = instance.compute_parameterization(0.0, 0.0)
        if sd is None or not np.all(np.isfinite(sd)):
            raise TimingError("TOPPRA found no feasible parameterization for this path")
        return _const_accel_samples(spline, grid, sd, dt)

    def _torque_constraint(self) -> constraint.JointTorqueConstraint:
        model, data = self.robot.model, self._data

        def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return pin.rnea(model, data, q, qd, qdd)

        return constraint.JointTorqueConstraint(
            inverse_dynamics,
            _symmetric(self.robot.effort_limits * LIMIT_MARGIN),
            np.zeros(self.robot.nq),
            discretization_scheme=constraint.DiscretizationType.Interpolation,
        )


def time_parameterize(
    robot: Robot, path: np.ndarray, dt: float = 0.004, torque: bool = True
) -> Trajectory:
    """The fastest rest-to-rest trajectory along ``path`` under the robot's limits (one path;
    a caller timing many keeps a ``Timer``)."""
    return Timer(robot, torque)(path, dt)


def _const_accel_samples(
    spline: ta.SplineInterpolator, grid: np.ndarray, sd: np.ndarray, dt: float
) -> Trajectory:
    """Samples every ``dt`` of the path under toppra's constant-acceleration parameterization
    (toppra.parametrizer.ParametrizeConstAccel's formulas, evaluated as arrays: its own loop
    over the samples in Python cost more than the solve): per grid interval the path
    acceleration u that takes sd² from one end to the other, the time from the mean speed."""
    ds = np.diff(grid)
    u = 0.5 * np.diff(sd**2) / ds
    knots = np.concatenate([[0.0], np.cumsum(2 * ds / (sd[:-1] + sd[1:]))])
    duration = float(knots[-1])
    t = np.append(np.arange(0.0, duration, dt), duration)
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(u) - 1)
    tau = t - knots[k]
    s = grid[k] + tau * sd[k] + 0.5 * tau**2 * u[k]
    v = (sd[k] + tau * u[k])[:, None]
    dq = spline(s, 1)
    return Trajectory(t, spline(s), dq * v, spline(s, 2) * v**2 + dq * u[k][:, None])


def _distinct(waypoints: np.ndarray) -> np.ndarray:
    keep = [0]
    for k in range(1, len(waypoints)):
        if np.max(np.abs(waypoints[k] - waypoints[keep[-1]])) > DUPLICATE:
            keep.append(k)
    return waypoints[keep]


def _symmetric(limit: np.ndarray) -> np.ndarray:
    return np.column_stack([-limit, limit])
