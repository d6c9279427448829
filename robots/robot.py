"""Robots: an example-robot-data arm or any URDF, in pinocchio, placed in the cell.

The model keeps only the joints the planner moves (grippers and other locked joints are
folded in with pinocchio's reduced model), carries the cell's tools as extra frames, and
exposes the limits every later stage uses. Acceleration limits are not in URDF; see
``acceleration_limits`` for the documented default.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import example_robot_data
import numpy as np
import pinocchio as pin

from robots.cell import Cell, CellError, RobotSpec, Tool

# What a cell may leave out for a known arm: where tools mount and which joints stay still.
ROBOT_DEFAULTS: dict[str, dict] = {
    "ur3": {"flange": "tool0", "locked_joints": {}},
    "ur5": {"flange": "tool0", "locked_joints": {}},
    "ur10": {"flange": "tool0", "locked_joints": {}},
    "xarm7": {"flange": "link_eef", "locked_joints": {}},
    "panda": {
        "flange": "panda_hand_tcp",
        "locked_joints": {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
    },
}

# Franka Emika datasheet joint acceleration limits (rad/s²).
DATASHEET_ACCELERATION = {"panda": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]}
# Default for arms without a datasheet figure: full speed reached in half a second.
ACCELERATION_PER_VELOCITY = 2.0


@dataclass
class Robot:
    """A fixed-base arm in world coordinates with its limits and collision geometry."""

    name: str
    model: pin.Model
    collision_model: pin.GeometryModel
    flange: str
    tool_frames: dict[str, int]
    home: np.ndarray
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    effort_limits: np.ndarray
    disabled_link_pairs: frozenset[frozenset[str]]
    urdf_path: Path
    srdf_path: Path | None

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def lower(self) -> np.ndarray:
        return self.model.lowerPositionLimit

    @property
    def upper(self) -> np.ndarray:
        return self.model.upperPositionLimit

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))


def robots_directory() -> Path:
    """The installed example-robot-data ``robots`` directory, found through the package."""
    return Path(example_robot_data.getModelPath("ur_description")).resolve()


def load_robot(cell: Cell) -> Robot:
    """Build the cell's robot: URDF + SRDF, locked joints removed, base placed, tools framed."""
    spec = cell.robot
    base_dir = Path(cell.source).parent if cell.source else Path.cwd()
    urdf, srdf, package_dirs = model_files(spec, base_dir)
    try:
        model, collision = pin.buildModelsFromUrdf(
            str(urdf), package_dirs=package_dirs, geometry_types=pin.GeometryType.COLLISION
        )[:2]
    except (ValueError, RuntimeError) as e:  # pinocchio's message names the server's path
        raise _robot_error(cell, "robot.urdf", f"{urdf.name} is not a usable URDF model") from e
    if model.nq == 0:
        raise _robot_error(cell, "robot.urdf", f"{urdf.name} has no moving joints")
    defaults = ROBOT_DEFAULTS.get(spec.model or "", {"flange": None, "locked_joints": {}})
    locked = spec.locked_joints if spec.locked_joints is not None else defaults["locked_joints"]
    model, collision = _lock_joints(model, collision, locked, cell)
    _override_limits(model, spec.joint_limits, cell)
    flange = spec.flange or defaults["flange"]
    if flange is None or not model.existFrame(flange):
        raise _robot_error(cell, "robot.flange", f"no frame {flange!r} in {urdf.name}")
    _place_base(model, collision, spec.base.se3())
    tool_frames = {t.name: _add_tool_frame(model, flange, t) for t in cell.tools}
    for i, sensor in enumerate(cell.sensors):
        if sensor.mount is not None and not model.existFrame(sensor.mount.link):
            field, link = f"sensors[{i}].mount.link", sensor.mount.link
            raise _robot_error(cell, field, f"no frame {link!r} in {urdf.name}")
    home = _home(spec, model, cell)
    return Robot(
        name=spec.model or urdf.stem,
        model=model,
        collision_model=collision,
        flange=flange,
        tool_frames=tool_frames,
        home=home,
        velocity_limits=model.velocityLimit * spec.velocity_scaling,
        acceleration_limits=_acceleration(spec, model, cell) * spec.acceleration_scaling,
        effort_limits=model.effortLimit.copy(),
        disabled_link_pairs=_srdf_disabled_pairs(srdf, cell) if srdf else frozenset(),
        urdf_path=urdf,
        srdf_path=srdf,
    )


def model_files(spec: RobotSpec, base_dir: Path) -> tuple[Path, Path | None, list[str]]:
    """The robot's URDF, SRDF (or None) and the folders its package:// paths resolve in."""
    if spec.model is not None:
        loader = example_robot_data.robots_loader.ROBOTS[spec.model]
        root = Path(example_robot_data.getModelPath(loader.path))
        urdf = root / loader.path / loader.urdf_subpath / loader.urdf_filename
        srdf = (
            root / loader.path / loader.srdf_subpath / loader.srdf_filename
            if loader.srdf_filename
            else None
        )
        # URDF meshes are package://example-robot-data/robots/...: the share dir resolves them.
        return urdf.resolve(), srdf.resolve() if srdf else None, [str((root / "../..").resolve())]
    assert spec.urdf is not None  # RobotSpec: exactly one of model and urdf
    urdf = (base_dir / spec.urdf).resolve()
    srdf = (base_dir / spec.srdf).resolve() if spec.srdf else None
    return urdf, srdf, [str((base_dir / d).resolve()) for d in spec.package_dirs]


def _lock_joints(
    model: pin.Model, collision: pin.GeometryModel, locked: dict[str, float], cell: Cell
):
    if not locked:
        return model, collision
    q = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        if not model.existJointName(name):
            raise _robot_error(cell, f"robot.locked_joints.{name}", "no such joint")
        jid = model.getJointId(name)
        i = model.joints[jid].idx_q
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        if not lo <= value <= hi:
            field = f"robot.locked_joints.{name}"
            message = f"{value:g} is outside the joint's limits [{lo:g}, {hi:g}]"
            raise _robot_error(cell, field, message)
        q[i] = value
        ids.append(jid)
    reduced, (geom,) = pin.buildReducedModel(model, [collision], ids, q)
    return reduced, geom


def _override_limits(model: pin.Model, limits: dict, cell: Cell) -> None:
    """Narrow the position limits of moving joints as the cell says; never widen them."""
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for name, limit in limits.items():
        field = f"robot.joint_limits.{name}"
        if not model.existJointName(name):
            raise _robot_error(cell, field, "no such moving joint (locked joints have none)")
        i = model.joints[model.getJointId(name)].idx_q
        lo = lower[i] if limit.lower is None else limit.lower
        hi = upper[i] if limit.upper is None else limit.upper
        if lo < lower[i] or hi > upper[i] or lo >= hi:
            urdf = f"[{lower[i]:g}, {upper[i]:g}]"
            raise _robot_error(cell, field, f"[{lo:g}, {hi:g}] must lie within the URDF's {urdf}")
        lower[i], upper[i] = lo, hi
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper


def _place_base(model: pin.Model, collision: pin.GeometryModel, base: pin.SE3) -> None:
    """Move everything hanging off the universe joint by the cell's base pose."""
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for f in model.frames:
        if f.parentJoint == 0 and f.name != "universe":
            f.placement = base * f.placement
    for g in collision.geometryObjects:
        if g.parentJoint == 0:
            g.placement = base * g.placement


def _add_tool_frame(model: pin.Model, flange: str, tool: Tool) -> int:
    parent = model.frames[model.getFrameId(flange)]
    frame = pin.Frame(
        f"tcp:{tool.name}",
        parent.parentJoint,
        model.getFrameId(flange),
        parent.placement * tool.tcp.se3(),
        pin.FrameType.OP_FRAME,
    )
    return model.addFrame(frame)


def _home(spec: RobotSpec, model: pin.Model, cell: Cell) -> np.ndarray:
    if spec.home is None:
        return np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit)
    home = np.asarray(spec.home, dtype=float)
    if home.shape != (model.nq,):
        raise _robot_error(cell, "robot.home", f"expected {model.nq} joint values, got {home.size}")
    if np.any(home < model.lowerPositionLimit) or np.any(home > model.upperPositionLimit):
        raise _robot_error(cell, "robot.home", "outside the joint position limits")
    return home


def _acceleration(spec: RobotSpec, model: pin.Model, cell: Cell) -> np.ndarray:
    """Explicit cell limits, else the datasheet, else ACCELERATION_PER_VELOCITY × velocity."""
    if spec.acceleration_limits is not None:
        acc = np.asarray(spec.acceleration_limits, dtype=float)
        if acc.shape != (model.nv,):
            raise _robot_error(
                cell, "robot.acceleration_limits", f"expected {model.nv} values, got {acc.size}"
            )
        return acc
    if spec.model in DATASHEET_ACCELERATION:
        return np.asarray(DATASHEET_ACCELERATION[spec.model], dtype=float)
    return ACCELERATION_PER_VELOCITY * model.velocityLimit


def _srdf_disabled_pairs(srdf: Path, cell: Cell) -> frozenset[frozenset[str]]:
    try:
        root = ET.parse(srdf).getroot()
    except ET.ParseError as e:
        raise _robot_error(cell, "robot.srdf", f"{srdf.name} is not XML: {e}") from e
    links = ((e.get("link1"), e.get("link2")) for e in root.iter("disable_collisions"))
    return frozenset(frozenset((a, b)) for a, b in links if a is not None and b is not None)


def _robot_error(cell: Cell, field: str, message: str) -> CellError:
    return CellError([cell.issue(field, message)])
