"""VAMP 0.6.4 (the fastest published motion planner) on the clutter benchmark's scenes.

VAMP is a benchmark companion, built into the venv by tests/bench/vampbuild/build.sh; where it
is not installed, ``available()`` says why and the benchmark runs cellseq alone. Its Panda
and UR5 are its own sphere models of the same arms: the Panda's end-effector frame is
cellseq's ``panda_hand_tcp`` in the same world frame; its UR5 stands 0.9144 m up and turned
1.57 rad about z (its URDF's ``offset_joint``), so the scene is moved into its frame
(``UR5_FRAME``; the joint frames then agree to 1e-9 m: tests/test_clutterset.py). Boxes are
its cuboids (exact); cylinders (the cans) its capsules, which contain them. The floor is
lowered to just under the lowest sphere of its base: VAMP checks its base's spheres against
the scene, and the Panda's reaches 3 cm, the UR5's 8 cm, below the floor cellseq's arms stand
on (cellseq leaves base-fixed bodies out, robots.collision); the re-check has the real floor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.cell import Cell
from robots.geometry import Box, Cylinder

# cellseq's world point p is VAMP's UR5 world point R p + t (fitted on the joint frames).
UR5_FRAME = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 1.57), np.array([0.0, 0.0, 0.9144]))
FRAMES = {"panda": pin.SE3.Identity(), "ur5": UR5_FRAME}
FLOOR = "floor"  # robots.examples.clutter's floor, which every scene has


def available() -> str | None:
    """None where ``import vamp`` works, else why not."""
    try:
        import vamp  # noqa: F401
    except ImportError as e:
        return f"VAMP is not installed ({e}); tests/bench/vampbuild/build.sh builds it"
    return None


@dataclass
class VampResult:
    """One VAMP plan: its path (cellseq's joint order; None unsolved), its own timers and
    the wall-clock of the whole Python call (the environment is built beforehand)."""

    path: np.ndarray | None
    ends_valid: bool  # both ends collision-free by VAMP's own model
    planner_s: float  # RRT-Connect, by its timer
    simplify_s: float  # its simplifier, by its timer
    wall_s: float  # both calls from Python


class VampScene:
    """One robot in one cell's obstacles, as VAMP's environment."""

    def __init__(self, robot: str, cell: Cell) -> None:
        import vamp

        self.vamp = vamp
        self.robot = getattr(vamp, robot)
        self.env = vamp.Environment()
        frame = FRAMES[robot]
        spheres = self.robot.fk(np.zeros(self.robot.dimension(), np.float32))
        lowest = min(s.z - s.r for s in spheres)  # the base's, in VAMP's frame
        for o in cell.obstacles:
            placed = frame * o.pose.se3()
            if o.name == FLOOR:
                placed.translation[2] = min(
                    placed.translation[2], lowest - o.geometry.size[2] / 2 - 0.001
                )
            centre = placed.translation.tolist()
            euler = pin.rpy.matrixToRpy(placed.rotation).tolist()  # fixed-axis x, y, z
            if isinstance(o.geometry, Box):
                half = [s / 2 for s in o.geometry.size]
                self.env.add_cuboid(vamp.Cuboid(centre, euler, half))
            elif isinstance(o.geometry, Cylinder):
                g = o.geometry
                self.env.add_capsule(vamp.Cylinder(centre, euler, g.radius, g.length))
            else:
                raise ValueError(f"{cell.name}: obstacle {o.name}: no VAMP shape for it")
        self.settings = vamp.RRTCSettings()
        self.settings.range = vamp.ROBOT_RRT_RANGES[robot]
        self.settings.max_iterations = vamp.DEFAULT_ITERATIONS
        self.settings.max_samples = vamp.DEFAULT_ITERATIONS
        self.simplify = vamp.SimplifySettings()

    def plan(self, start: np.ndarray, goal: np.ndarray, seed: int) -> VampResult:
        """RRT-Connect then the simplifier, with VAMP's defaults and a seeded sampler."""
        a, b = start.astype(np.float32), goal.astype(np.float32)
        valid = bool(self.robot.validate(a, self.env) and self.robot.validate(b, self.env))
        if not valid:
            return VampResult(None, False, 0.0, 0.0, 0.0)
        rng = self.robot.xorshift()
        rng.skip(seed)  # a different stream per problem
        began = time.perf_counter()
        result = self.robot.rrtc(a, b, self.env, self.settings, rng)
        if not result.solved:
            return VampResult(
                None, True, result.nanoseconds / 1e9, 0.0, time.perf_counter() - began
            )
        simple = self.robot.simplify(result.path, self.env, self.simplify, rng)
        wall = time.perf_counter() - began
        path = np.asarray(simple.path.numpy(), dtype=float)
        return VampResult(path, True, result.nanoseconds / 1e9, simple.nanoseconds / 1e9, wall)
