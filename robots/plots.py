"""PNG plots of a plan: joint profiles over time, and a top view of the cell with the tool path."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
from scipy.spatial import ConvexHull

from robots.cell import Cell, Obstacle
from robots.observation import UNKNOWN, Observation, ObservedModel
from robots.robot import Robot
from robots.validation import Segment

KIND_COLOURS = {
    "transit": "tab:blue",
    "approach": "tab:green",
    "retreat": "tab:olive",
    "tool_change": "tab:gray",
    "view": "tab:cyan",  # a stop to look (service/planning/activeviews.py)
}


def plot_joints(robot: Robot, segments: list[Segment], path: Path) -> Path:
    """Positions and velocities of every joint over the plan; velocity limits dashed."""
    fig = Figure(figsize=(11, 6.5))
    ax_q, ax_v = fig.subplots(2, 1, sharex=True)
    offset = 0.0
    colours = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for seg in segments:
        tr = seg.trajectory
        for j in range(robot.nq):
            c = colours[j % len(colours)]
            ax_q.plot(offset + tr.t, tr.q[:, j], color=c, lw=1)
            ax_v.plot(offset + tr.t, tr.qd[:, j], color=c, lw=1)
        offset += tr.duration
    for j, name in enumerate(robot.joint_names):
        c = colours[j % len(colours)]
        ax_q.plot([], [], color=c, label=name)
        ax_v.axhline(robot.velocity_limits[j], color=c, ls="--", lw=0.6)
        ax_v.axhline(-robot.velocity_limits[j], color=c, ls="--", lw=0.6)
    ax_q.set_ylabel("position (rad)")
    ax_v.set_ylabel("velocity (rad/s)")
    ax_v.set_xlabel("time (s)")
    ax_q.legend(fontsize=7, ncol=4, loc="upper right")
    ax_q.set_title("joint profiles (velocity limits dashed)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def plot_top_view(
    robot: Robot, cell: Cell, segments: list[Segment], order: list[str], path: Path
) -> Path:
    """The cell from above: obstacles (hidden ones dashed red), the part, the TCP path, and
    the tasks numbered in the order they are done."""
    fig = Figure(figsize=(8, 7))
    ax = fig.subplots()
    for obstacle in cell.obstacles:
        _outline(ax, obstacle, (0, 1), "0.35", "-", face="0.85")
    for obstacle in cell.hidden:
        _outline(ax, obstacle, (0, 1), "tab:red", "--", label=f"hidden: {obstacle.name}")
    _outline(ax, _part_outline(cell), (0, 1), "tab:brown", "-", face="wheat")
    data = robot.model.createData()
    for seg in segments:
        frame = robot.tool_frames[seg.tool]
        points = []
        for q in seg.trajectory.q[::3]:
            pin.framesForwardKinematics(robot.model, data, q)
            points.append(data.oMf[frame].translation[:2].copy())
        xy = np.array(points)
        ax.plot(xy[:, 0], xy[:, 1], color=KIND_COLOURS[seg.kind], lw=0.8, alpha=0.8)
    part = cell.require_part()
    tasks = {t.id: t for t in part.tasks}
    placement = part.pose.se3()
    for k, task_id in enumerate(order, start=1):
        p = placement.act(np.asarray(tasks[task_id].position))
        ax.plot(p[0], p[1], "o", color="black", ms=3)
        ax.annotate(str(k), p[:2], textcoords="offset points", xytext=(3, 3), fontsize=7)
    for kind, colour in KIND_COLOURS.items():
        ax.plot([], [], color=colour, label=kind)
    ax.plot(*robot.model.jointPlacements[1].translation[:2], "k^", ms=9, label=f"{robot.name} base")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{cell.name}: tool path and task order ({len(order)} tasks)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def plot_observation(
    cell: Cell, observation: Observation, model: ObservedModel, path: Path
) -> Path:
    """The planner's voxel model beside the ground truth, from above and from the side."""
    fig = Figure(figsize=(12, 9))
    axes = fig.subplots(2, 2)
    lo = observation.origin
    hi = lo + np.array(observation.shape) * observation.size
    state = observation.state
    sensed = next(
        (v.mask for v in model.voxels if v.name == "voxels:occupied"), np.zeros(state.shape, bool)
    )
    views = (("top", 2, (0, 1), "x (m)", "y (m)"), ("side", 1, (0, 2), "x (m)", "z (m)"))
    for row, (label, axis, (a, b), xl, yl) in enumerate(views):
        extent = (lo[a], hi[a], lo[b], hi[b])
        unknown = (state == UNKNOWN).mean(axis=axis).T  # share of the column never seen
        blocked = sensed.any(axis=axis).T
        picture = np.zeros((*unknown.shape, 4))
        picture[..., :3] = 0.35
        picture[..., 3] = 0.9 * unknown
        picture[blocked] = (0.85, 0.1, 0.1, 0.9)
        ax = axes[row, 0]
        ax.imshow(picture, origin="lower", extent=extent, interpolation="nearest")
        for o in cell.obstacles:
            _outline(ax, o, (a, b), "0.2", "-")
        unseen = "an obstacle" if model.policy == "conservative" else "free"
        title = f"observed, {label}: red = sensed obstacle, grey = share unseen ({unseen})"
        ax.set_title(title, fontsize=9)
        ax = axes[row, 1]
        for o in cell.obstacles:
            _outline(ax, o, (a, b), "0.2", "-")
        for o in cell.hidden:
            _outline(ax, o, (a, b), "tab:red", "--")
        part = _part_outline(cell)
        _outline(axes[row, 0], part, (a, b), "tab:brown", "-")
        _outline(ax, part, (a, b), "tab:brown", "-")
        ax.set_title(f"ground truth, {label} (hidden obstacles dashed red)", fontsize=9)
        for ax in axes[row]:
            ax.set_xlim(lo[a], hi[a])
            ax.set_ylim(lo[b], hi[b])
            ax.set_aspect("equal")
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
    fig.suptitle(
        f"{cell.name}: {len(observation.views)} views ({', '.join(observation.views)})", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _outline(
    ax,
    obstacle: Obstacle,
    axes: tuple[int, int],
    edge: str,
    style: str,
    face: str = "none",
    label: str | None = None,
) -> None:
    """The convex hull of the shape's vertices projected on the plane of ``axes``."""
    mesh = obstacle.geometry.mesh()
    m = obstacle.pose.matrix()
    pts = (mesh.vertices @ m[:3, :3].T + m[:3, 3])[:, list(axes)]
    hull = pts[ConvexHull(pts).vertices]
    ax.add_patch(
        Polygon(hull, closed=True, edgecolor=edge, facecolor=face, ls=style, lw=1, label=label)
    )


def _part_outline(cell: Cell) -> Obstacle:
    """The part, to draw as an obstacle is drawn (a loaded cell's part has its geometry)."""
    part = cell.require_part()
    if part.geometry is None:
        raise ValueError(f"part {part.id!r} has no geometry to draw")
    return Obstacle(name=part.id, geometry=part.geometry, pose=part.pose)
