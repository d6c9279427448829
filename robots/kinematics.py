"""Forward and inverse kinematics of the cell's robot.

Single configurations go through pinocchio. ``BatchFK`` evaluates the same
kinematic tree for thousands of configurations at once in numpy, because collision checking
of batches is bound by per-call Python overhead, not by arithmetic; tests hold it to
pinocchio's ``forwardKinematics``.

A task pose constrains five degrees of freedom: the TCP position, and the tool's z axis
pointing into the surface (along −normal). Rotation about the tool axis is free unless the
task gives ``x_axis``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.cell import Cell, Task
from robots.geometry import rotation_aligning_z
from robots.robot import Robot

# Batches smaller than this go through pinocchio: numpy's per-call cost dominates there.
PINOCCHIO_BELOW = 4
_AXES = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


@dataclass(frozen=True)
class TaskTarget:
    """A task pose in world coordinates: where the TCP goes and where the tool axis points."""

    position: np.ndarray
    axis: np.ndarray
    x_axis: np.ndarray | None = None


def task_target(cell: Cell, task: Task) -> TaskTarget:
    part = cell.require_part().pose.se3()
    x = None if task.x_axis is None else part.rotation @ np.asarray(task.x_axis)
    return TaskTarget(
        position=part.act(np.asarray(task.position)),
        axis=-(part.rotation @ np.asarray(task.normal)),
        x_axis=None if x is None else x / np.linalg.norm(x),
    )


def frame_pose(robot: Robot, q: np.ndarray, frame: int | str) -> pin.SE3:
    """World pose of a frame (a tool's TCP is ``robot.tool_frames[name]``)."""
    fid = robot.model.getFrameId(frame) if isinstance(frame, str) else frame
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[fid]


def pose_error(pose: pin.SE3, target: TaskTarget) -> tuple[float, float]:
    """Position error (m) and tool-axis error (rad; full rotation error when x is fixed)."""
    dp = float(np.linalg.norm(target.position - pose.translation))
    if target.x_axis is None:
        c = np.clip(np.dot(pose.rotation[:, 2], target.axis), -1.0, 1.0)
        return dp, float(np.arccos(c))
    return dp, float(np.linalg.norm(pin.log3(_target_rotation(target) @ pose.rotation.T)))


def _target_rotation(target: TaskTarget) -> np.ndarray:
    return rotation_aligning_z(target.axis, target.x_axis)


# ------------------------------------------------------------------------- batched FK


@dataclass(frozen=True)
class _JointStep:
    """One joint as constants: M(q) = placement · motion(q), motion a turn or slide on axis."""

    parent: int
    idx_q: int
    rotation: np.ndarray  # placement rotation R
    translation: np.ndarray  # placement translation
    r_k: np.ndarray  # R·K (K the axis' cross-product matrix), for Rodrigues' formula
    r_kk: np.ndarray  # R·K²
    slide: np.ndarray | None  # R·axis for prismatic joints, None for revolute


def _joint_steps(model: pin.Model) -> list[_JointStep]:
    steps = []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        kind = joint.shortname().removeprefix("JointModel")
        if kind in ("RX", "RY", "RZ", "PX", "PY", "PZ"):
            axis, revolute = _AXES[kind[1]], kind[0] == "R"
        elif kind in ("RevoluteUnaligned", "PrismaticUnaligned"):
            axis, revolute = np.asarray(joint.extract().axis, dtype=float), kind.startswith("R")
        else:
            raise ValueError(f"joint {model.names[j]!r}: type {kind} is not supported")
        m = model.jointPlacements[j]
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        steps.append(
            _JointStep(
                parent=int(model.parents[j]),
                idx_q=joint.idx_q,
                rotation=m.rotation.copy(),
                translation=m.translation.copy(),
                r_k=m.rotation @ k,
                r_kk=m.rotation @ k @ k,
                slide=None if revolute else m.rotation @ axis,
            )
        )
    return steps


class BatchFK:
    """The robot's kinematic tree as arrays, evaluated for many configurations at once."""

    def __init__(self, robot: Robot):
        self.model = robot.model
        self.data = robot.model.createData()
        self.steps = _joint_steps(robot.model)

    def __call__(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (B, njoints, 3, 3) and translations (B, njoints, 3) of all joints."""
        b = qs.shape[0]
        if b <= PINOCCHIO_BELOW:
            return self._pinocchio(qs)
        rot = np.empty((b, len(self.steps) + 1, 3, 3))
        pos = np.empty((b, len(self.steps) + 1, 3))
        rot[:, 0], pos[:, 0] = np.eye(3), 0.0
        for j, s in enumerate(self.steps, start=1):
            q = qs[:, s.idx_q]
            rp, tp = rot[:, s.parent], pos[:, s.parent]
            pos[:, j] = tp + rp @ s.translation
            if s.slide is None:
                sin, vers = np.sin(q)[:, None, None], (1 - np.cos(q))[:, None, None]
                rot[:, j] = rp @ (s.rotation + sin * s.r_k + vers * s.r_kk)
            else:
                rot[:, j] = rp @ s.rotation
                pos[:, j] += (rp @ s.slide) * q[:, None]
        return rot, pos

    def _pinocchio(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rot = np.empty((len(qs), self.model.njoints, 3, 3))
        pos = np.empty((len(qs), self.model.njoints, 3))
        for b, q in enumerate(qs):
            pin.forwardKinematics(self.model, self.data, q)
            for j, m in enumerate(self.data.oMi):
                rot[b, j], pos[b, j] = m.rotation, m.translation
        return rot, pos


# ---------------------------------------------------------------------------------- IK


@dataclass(frozen=True)
class IKOptions:
    seeds: int = 12
    max_iterations: int = 150
    position_tolerance: float = 1e-5
    angle_tolerance: float = 1e-4
    damping: float = 1e-3
    max_step: float = 0.5
    distinct: float = 1e-2
    max_solutions: int = 4
    limit_avoidance: float = 0.05  # gain of the null-space pull towards mid-range


class IKSolver:
    """Damped least squares from several seeds, clamped to the joint limits every step."""

    def __init__(self, robot: Robot, tool: str, options: IKOptions | None = None):
        self.robot = robot
        self.frame = robot.tool_frames[tool]
        self.options = options or IKOptions()
        self._data = robot.model.createData()
        o, lo, hi = self.options, robot.lower.copy(), robot.upper.copy()
        self._limits = lo, hi
        self._damping = o.damping**2 * np.eye(6)
        self._middle, self._half_squared = (lo + hi) / 2, ((hi - lo) / 2) ** 2

    def solve(
        self, target: TaskTarget, reference: np.ndarray | None = None, seed: int = 0
    ) -> list[np.ndarray]:
        """Distinct solutions found, closest to ``reference`` (default: home) first."""
        ref = self.robot.home if reference is None else reference
        rng = np.random.default_rng(seed)
        lo, hi = _sampling_box(self.robot)
        seeds = [ref, *rng.uniform(lo, hi, size=(self.options.seeds - 1, self.robot.nq))]
        found: list[np.ndarray] = []
        for q0 in seeds:
            q = self.descend(np.asarray(q0, dtype=float), target)
            if q is not None and all(np.max(np.abs(q - f)) > self.options.distinct for f in found):
                found.append(q)
                if len(found) >= self.options.max_solutions:
                    break
        return sorted(found, key=lambda q: float(np.linalg.norm(q - ref)))

    def descend(self, q: np.ndarray, target: TaskTarget) -> np.ndarray | None:
        """Damped least squares from ``q``; None when it does not converge.

        The step is Jᵀ(JJᵀ + λ²I)⁻¹e plus the null-space pull (I − J⁺J)g, written with one
        6×6 solve for both (J⁺J g = Jᵀ(JJᵀ + λ²I)⁻¹Jg): a call of the tracker's line is a few
        such iterations, and per-iteration overhead was the cost of IK. The pull is a
        gradient step on Σ((q - mid)/half-range)²: redundant joints drift away from their
        limits, so motions from this solution do not stall there.
        """
        o, model, data, frame = self.options, self.robot.model, self._data, self.frame
        lo, hi = self._limits
        goal = None if target.x_axis is None else _target_rotation(target)
        rhs, sqrt = np.empty((6, 2)), math.sqrt
        for _ in range(o.max_iterations):
            jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
            err = self._residual(data.oMf[frame], target, goal, jac)
            ep, ew = err[:3], err[3:]  # norm(x) is sqrt(x·x), without its checks
            if sqrt(ep.dot(ep)) < o.position_tolerance and sqrt(ew.dot(ew)) < o.angle_tolerance:
                return q
            pull = -o.limit_avoidance * (q - self._middle) / self._half_squared
            rhs[:, 0], rhs[:, 1] = err, jac @ pull
            y = np.linalg.solve(jac @ jac.T + self._damping, rhs)
            dq = jac.T @ (y[:, 0] - y[:, 1]) + pull
            step = np.abs(dq).max()
            if step > o.max_step:
                dq *= o.max_step / step
            q = np.minimum(np.maximum(q + dq, lo), hi)
        return None

    @staticmethod
    def _residual(
        pose: pin.SE3, target: TaskTarget, goal: np.ndarray | None, jac: np.ndarray
    ) -> np.ndarray:
        """The pose error (position, rotation); ``jac`` (the frame's, world-aligned at the
        frame) becomes the Jacobian of the constrained directions, in place. ``goal``: the
        target rotation where the task fixes the spin (``x_axis``)."""
        ep = target.position - pose.translation
        if goal is not None:
            return np.concatenate([ep, pin.log3(goal @ pose.rotation.T)])
        z, axis = pose.rotation[:, 2], target.axis
        (z0, z1, z2), (a0, a1, a2) = z.tolist(), axis.tolist()
        cross = np.array([z1 * a2 - z2 * a1, z2 * a0 - z0 * a2, z0 * a1 - z1 * a0])
        s, c = float(np.sqrt(cross @ cross)), float(z @ axis)
        if s < 1e-12:
            # Aligned, or exactly opposite: then any perpendicular axis turns it round.
            cross, s = (np.zeros(3), 1.0) if c > 0 else (pose.rotation[:, 0], 1.0)
        ew = np.arctan2(s, c) * cross / s
        jac[3:] -= z[:, None] * (z @ jac[3:])  # spin about the tool axis is free
        return np.concatenate([ep, ew])


def _sampling_box(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Seed range: the joint limits, but at most one turn each way for ±2π joints."""
    return np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
