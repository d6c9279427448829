"""A camera on the robot, CAD-depth differencing, and views taken before moving into the unseen."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import yaml

from robots import EXAMPLE_CELLS as CELLS
from robots.cartesian import approach_path
from robots.cell import CellError, DepthSensor, Obstacle, load_cell
from robots.collision import CollisionWorld
from robots.geometry import Box
from robots.kinematics import IKSolver, frame_pose, task_target
from robots.motion import MotionOptions, densify, path_is_free
from robots.nbv import EXPLORE_STEP, BodySamples, Visibility, explore, look_at, tree_path
from robots.observation import UNKNOWN, Observation, observed_model
from robots.plots import plot_top_view
from robots.robot import load_robot
from robots.sensors import Scene, observe, robot_meshes, sensor_pose
from robots.validation import validate_plan
from service.learning.ordering import resolve_order
from service.planning.activeviews import ActiveViews
from service.planning.cellplan import CellPlan, PlanningError, PlanOptions, plan_transit_looking
from service.planning.planfile import plan_record
from service.planning.validated import plan_and_validate

WRIST = {
    "name": "cam-wrist",
    "type": "depth",
    "mount": {"link": "tool0", "pose": {"xyz": [0.0, -0.07, 0.03], "rpy": [-0.17, 0.0, 0.0]}},
    "fov_deg": [80.0, 60.0],
    "resolution": [96, 72],
    "range": [0.1, 1.5],
    "noise_std": 0.002,
}


def cell_file(tmp_path, sensors: list[dict]):
    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-a.yaml")
    data["sensors"] = sensors
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_mounted_camera_loads_and_rides_its_link(tmp_path, ur5) -> None:
    cell = load_cell(cell_file(tmp_path, [WRIST]))
    robot = load_robot(cell)
    camera = cell.sensors[0]
    q = ur5.home.copy()
    for delta in (0.0, 0.4):
        q[0] = ur5.home[0] + delta
        expected = frame_pose(robot, q, "tool0").homogeneous @ camera.mount.pose.matrix()
        np.testing.assert_allclose(sensor_pose(camera, robot, q), expected, atol=1e-12)
    moved = sensor_pose(camera, robot, q)[:3, 3] - sensor_pose(camera, robot, ur5.home)[:3, 3]
    assert np.linalg.norm(moved) > 0.1, "turning the base moves the wrist camera"


def test_a_sensor_needs_a_pose_or_a_mount_and_a_real_link(tmp_path) -> None:
    both = {**WRIST, "pose": {"xyz": [1, 0, 1]}}
    with pytest.raises(CellError, match=r"sensors\[0\].*exactly one of 'pose'.*'mount'"):
        load_cell(cell_file(tmp_path, [both]))
    neither = {k: v for k, v in WRIST.items() if k != "mount"}
    with pytest.raises(CellError, match=r"sensors\[0\].*exactly one of 'pose'"):
        load_cell(cell_file(tmp_path, [neither]))
    nowhere = {**WRIST, "mount": {"link": "elbow_of_nothing"}}
    cell = load_cell(cell_file(tmp_path, [nowhere]))
    with pytest.raises(CellError, match=r"sensors\[0\]\.mount\.link: no frame 'elbow_of_nothing'"):
        load_robot(cell)


def test_cad_alone_leaves_no_unexplained_return(ur5, ur5_cell, ur5_world) -> None:
    """Noisy depth of the CAD scene: every return is explained (within 5 σ of CAD's depth),
    so nothing but CAD is an obstacle."""
    cell = ur5_cell.model_copy(update={"hidden": []})
    for seed in range(3):
        observation = observe(cell, ur5_world, ur5.home, seed)
        assert observation.occupied_hits.sum() > 5_000
        assert observation.unexplained_hits.sum() == 0


def test_an_object_within_a_voxel_of_the_table_is_an_obstacle(ur5, ur5_cell, ur5_world) -> None:
    """A 1.5 cm high box lying on the table: every voxel it touches is beside the table's, so
    the one-voxel proximity rule dropped it; its returns stand out of the table's depth by
    more than the noise, so the model keeps them."""
    flat = Obstacle(
        name="spanner",
        geometry=Box(type="box", size=(0.12, 0.04, 0.015)),
        pose={"xyz": [0.3, -0.3, 0.7575]},
    )
    cell = ur5_cell.model_copy(update={"hidden": [flat]})
    observation = observe(cell, ur5_world, ur5.home, seed=1)
    model = observed_model(cell, observation, robot_meshes(ur5_world, ur5.home), "optimistic")
    sensed = next(v for v in model.voxels if v.name == "voxels:occupied")
    centres = observation.origin + (np.argwhere(sensed.mask) + 0.5) * observation.size
    near = np.all(np.abs(centres - [0.3, -0.3, 0.76]) < [0.08, 0.04, 0.03], axis=1)
    assert near.sum() >= 3, f"{near.sum()} obstacle voxels at the spanner"
    world = model.world(ur5, cell, "drill-5")
    assert any(v.name == "voxels:occupied" for v in world.voxels)


def test_fixed_and_mounted_views_fuse_into_one_observation(ur5, ur5_cell, ur5_world) -> None:
    camera = DepthSensor.model_validate(WRIST)
    cell = ur5_cell.model_copy(update={"sensors": [camera]})
    scene = Scene(cell, robot_meshes(ur5_world, ur5.home))
    observation = Observation.for_cell(cell)
    rng = np.random.default_rng(0)
    observation.integrate(*scene.capture_all(cell.sensors, ur5, ur5.home, rng, label="home"))
    seen_home = observation.free_hits > 0
    q = ur5.home.copy()
    q[0] += 0.6
    moved = scene.with_robot(robot_meshes(ur5_world, q))
    observation.integrate(*moved.capture_all(cell.sensors, ur5, q, rng, label="turned"))
    assert observation.views == ["cam-wrist@home", "cam-wrist@turned"]
    assert ((observation.free_hits > 0) & ~seen_home).sum() > 500, "the second view adds space"


def test_a_way_the_fixed_cameras_leave_unseen_is_looked_at_first(ur5, ur5_cell, ur5_world) -> None:
    """Three fixed cameras leave the arm's way from home to a hole unseen (the conservative
    model refuses the transit); with the wrist camera the robot looks first: view motions
    through known-free space, each ending at rest, then the transit, all free in the ground
    truth (hidden cable and clamp) and reported by the validation. (With two, front and
    top, the arm's own shadow at home leaves it no known-free move to look from.)"""
    fixed = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top", "cam-back")]
    cell = ur5_cell.model_copy(update={"sensors": [*fixed, DepthSensor.model_validate(WRIST)]})
    task = next(t for t in cell.part.tasks if t.id == "g000")
    goal = IKSolver(ur5, "drill-5").solve(task_target(cell, task))[0]
    goal = approach_path(ur5_world, goal, 0.05).path[0]
    options = PlanOptions(motion=MotionOptions(time_limit=0.5))
    at_home = robot_meshes(ur5_world, ur5.home)
    observation = observe(cell, ur5_world, ur5.home)
    views = ActiveViews(ur5, cell, observation, Scene(cell, at_home), at_home, options)
    ends = ("home", ur5.home), ("above:g000", goal)
    with pytest.raises(PlanningError, match="voxels:unknown"):
        plan_transit_looking(ur5, views.worlds, "drill-5", *ends, options)
    segments = plan_transit_looking(ur5, views.worlds, "drill-5", *ends, options, views)
    kinds = [s.segment.kind for s in segments]
    assert kinds == ["view"] * len(views.taken) + ["transit"] and views.taken, kinds
    assert views.taken[0].revealed_voxels > 0, views.taken
    assert observation.views[-1] == f"cam-wrist@{views.taken[-1].name}"
    truth = CollisionWorld.for_cell(ur5, cell, "drill-5", include_hidden=True)
    for s in segments:
        assert truth.valid_mask(densify(s.segment.trajectory.q, 0.01)).all()
    report = validate_plan(ur5, cell, [s.segment for s in segments])
    assert not report.collisions and not report.continuity_errors
    assert report.views == [v.name for v in views.taken]
    assert report.view_time == pytest.approx(sum(v.duration for v in views.taken))
    record = plan_record(CellPlan(cell.name, "p", ur5.name, ur5.joint_names, [], segments))
    assert [s["kind"] for s in record["segments"]].count("view") == len(views.taken)


def test_look_at_aims_the_mounted_camera(ur5, ur5_cell) -> None:
    camera = DepthSensor.model_validate(WRIST)
    target = np.array([0.45, 0.1, 0.9])
    q = look_at(ur5, camera, target, 0.45, ur5.home)
    assert q is not None and ur5.within_limits(q)
    pose = sensor_pose(camera, ur5, q)
    aimed = pose[:3, 3] + 0.45 * pose[:3, 2]
    assert np.linalg.norm(aimed - target) < 0.01


def test_a_view_facing_the_unknown_region_is_worth_more(ur5, ur5_cell, ur5_world) -> None:
    """All unseen: the wrist camera looking at a region expects to see some of it (less
    behind the unseen voxels its rays cross first), one looking away expects nothing; a
    region behind a solid wall is not seen at all."""
    camera = DepthSensor.model_validate(WRIST)
    cell = ur5_cell.model_copy(update={"sensors": [camera]})
    observation = Observation.for_cell(cell)
    everything = np.ones(observation.shape, dtype=bool)
    region = np.zeros(observation.shape, dtype=bool)
    lo = np.floor((np.array([0.4, -0.1, 0.9]) - observation.origin) / observation.size).astype(int)
    region[lo[0] : lo[0] + 5, lo[1] : lo[1] + 5, lo[2] : lo[2] + 5] = True
    samples = BodySamples(ur5_world)
    rng = np.random.default_rng(0)
    nothing = np.zeros(observation.shape, dtype=bool)
    visibility = Visibility(
        cell, ur5, observation, nothing, everything, nothing, [[region]], samples, rng
    )
    facing = look_at(ur5, camera, np.array([0.45, -0.05, 0.95]), 0.45, ur5.home)
    seen = visibility.chance(facing)
    assert seen.sum() > 1 and seen.max() <= 1.0
    assert 0 < visibility.score(seen) <= 1.0
    assert seen.min() < seen.max(), "voxels behind unseen ones are less likely seen"
    away = look_at(ur5, camera, np.array([0.45, -0.05, 0.95]) - [0, 0, 2.0], 0.45, ur5.home)
    assert away is None or visibility.chance(away).sum() < seen.sum()
    wall = np.zeros(observation.shape, dtype=bool)
    pose = sensor_pose(camera, ur5, facing)
    camera_voxel = np.floor((pose[:3, 3] - observation.origin) / observation.size).astype(int)
    ahead = camera_voxel + np.round(pose[:3, 2] * 0.15 / observation.size).astype(int)
    wall[tuple(slice(max(a - 6, 0), a + 7) for a in ahead)] = True  # a solid block before it
    walled = Visibility(cell, ur5, observation, wall, everything, nothing, [[region]], samples, rng)
    assert walled.chance(facing).sum() < 0.2 * seen.sum()
    # Beside a return fusion frees a voxel only for a ray through its very centre: a view
    # is not counted on to reveal one.
    beside = Visibility(
        cell, ur5, observation, nothing, everything, region, [[region]], samples, rng
    )
    assert beside.chance(facing).max() == 0.0


def test_the_view_taker_offers_a_world_per_tool_of_the_part(panda, panda_cell) -> None:
    """The cell plan solves IK for every tool the worlds list: after a view rebuilt them, the
    worlds must still list the part's tools (each built when first used)."""
    world = CollisionWorld.for_cell(panda, panda_cell, "roller")
    at_home = robot_meshes(world, panda.home)
    observation = observe(panda_cell, world, panda.home)
    views = ActiveViews(
        panda, panda_cell, observation, Scene(panda_cell, at_home), at_home, PlanOptions()
    )
    assert sorted(views.worlds) == ["pad", "roller"]
    assert views.worlds["pad"].tool == "pad"


def test_the_example_mold_cell_looks_before_it_moves(panda, panda_cell, tmp_path) -> None:
    """Issue 16 item 5: in the shipped Panda cell without its left camera the fixed cameras
    leave part of the way unseen (the arm's own shadow at home is unknown, not free), so its
    plan stops to look with the hand camera; the views are segments of the plan, checked in
    the ground truth with the rest, and the plan is valid there. (With all five fixed
    cameras make demo's nearest-neighbour plan of this cell has met no unseen way since the
    voxel tests of 2026-12-18; whether a plan meets one turns on the way the planner draws.)"""
    sensors = [s for s in panda_cell.sensors if s.name != "cam-left"]
    cell = panda_cell.model_copy(update={"sensors": sensors})
    run = plan_and_validate(panda, cell, resolve_order("nearest", cell.part))
    result, report = run.observed, run.validation
    assert result.views_taken, "the cameras leave the way seen: nothing to look at"
    kinds = [s.segment.kind for s in result.plan.segments]
    assert kinds.count("view") == len(result.views_taken) == len(report.views)
    assert report.valid and not report.collisions, report.to_json()
    assert report.view_time == pytest.approx(sum(v.duration for v in result.views_taken))
    assert result.summary()["view_time"] > 0
    segments = [s.segment for s in result.plan.segments]
    plot_top_view(panda, cell, segments, result.plan.order, tmp_path / "order.png")


def test_the_blocked_region_is_unseen_space_not_its_margin(ur5, ur5_cell, ur5_world) -> None:
    """With a safety margin the unknown obstacle field grows into known-free voxels; the
    region a view is chosen for (and its reveal measured on) holds only the unseen ones,
    all of them within the margin of the robot's bodies."""
    fixed = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top")]
    space = ur5_cell.unknown_space.model_copy(update={"margin": 0.04})
    cell = ur5_cell.model_copy(
        update={"sensors": [*fixed, DepthSensor.model_validate(WRIST)], "unknown_space": space}
    )
    at_home = robot_meshes(ur5_world, ur5.home)
    observation = observe(cell, ur5_world, ur5.home)
    views = ActiveViews(ur5, cell, observation, Scene(cell, at_home), at_home, PlanOptions())
    task = next(t for t in cell.part.tasks if t.id == "g000")
    goal = IKSolver(ur5, "drill-5").solve(task_target(cell, task))[0]
    configs = densify(np.array([ur5.home, goal]), 0.05)
    region = views.blocked_region("drill-5", configs)
    field = next(v.mask for v in views.model.voxels if v.name == "voxels:unknown")
    touched = views._samples["drill-5"].voxels(configs, observation, slack=3)
    assert not (region & ~touched).any(), "every voxel of the region is within the margin"
    assert region.any()
    assert np.all(observation.state[region] == UNKNOWN)
    assert (field & touched & (observation.state != UNKNOWN)).any(), "the margin is in the field"


def test_an_unseen_goal_is_looked_at_before_the_way_to_it(ur5, ur5_cell, ur5_world) -> None:
    """A way may go round what no camera has seen, a goal cannot: while unknown space alone
    refuses the goal, the first view is chosen for the goal's unseen voxels, not the way's
    (those the view taker is asked to look at first; where no view sees them well, it adds
    what widens known-free space, never the way's). (Three fixed cameras: with two, the
    arm's own shadow at home leaves it no move.)"""
    fixed = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top", "cam-back")]
    cell = ur5_cell.model_copy(update={"sensors": [*fixed, DepthSensor.model_validate(WRIST)]})
    at_home = robot_meshes(ur5_world, ur5.home)
    observation = observe(cell, ur5_world, ur5.home)
    options = PlanOptions(motion=MotionOptions(time_limit=0.5))
    asked: list[list[list[np.ndarray]]] = []

    class Recorded(ActiveViews):
        def _look(self, builder, ways, *args):
            asked.append(ways)
            return super()._look(builder, ways, *args)

    views = Recorded(ur5, cell, observation, Scene(cell, at_home), at_home, options)
    world = views.worlds["drill-5"]
    goals = []
    for task in cell.part.tasks:
        for q in IKSolver(ur5, "drill-5").solve(task_target(cell, task)):
            move = approach_path(ur5_world, q, 0.05)
            hits = world.collisions(move.path[0]) if move.ok else []
            if hits and all(c.b == "voxels:unknown" for c in hits):
                goals.append(move.path[0])
    assert goals, "three fixed cameras leave some approach pose unseen"
    goal = goals[0]
    region = views.blocked_region("drill-5", goal[None])
    way = views.blocked_region("drill-5", densify(np.array([ur5.home, goal]), 0.05))
    assert 0 < region.sum() < way.sum()
    with contextlib.suppress(PlanningError):
        plan_transit_looking(
            ur5, views.worlds, "drill-5", ("home", ur5.home), ("g", goal), options, views
        )
    assert views.taken and views.taken[0].region_voxels >= region.sum()
    (first,) = asked[0]  # one blocked motion, its one configuration: the goal
    assert len(first) == 1 and np.array_equal(first[0], goal[None])


def test_the_explored_tree_moves_only_through_free_space(ur5, ur5_cell, ur5_world) -> None:
    """Every node the tree reaches is free, every edge free at the motion's resolution and
    no longer than its step, and each node's way leads back to where the robot stands; in
    the conservative model of two fixed cameras, where the arm at home stands in its own
    shadow, it reaches fewer nodes than in the optimistic one."""
    fixed = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top")]
    cell = ur5_cell.model_copy(update={"sensors": fixed})
    at_home = robot_meshes(ur5_world, ur5.home)
    observation = observe(cell, ur5_world, ur5.home)
    shadowed = observed_model(cell, observation, at_home, "conservative")
    shadowed_nodes, _ = explore(
        shadowed.world(ur5, cell, "drill-5"), ur5.home, np.random.default_rng(0), 0.02, draws=100
    )
    world = observed_model(cell, observation, at_home, "optimistic").world(ur5, cell, "drill-5")
    nodes, parents = explore(world, ur5.home, np.random.default_rng(0), 0.02, draws=100)
    assert len(shadowed_nodes) < len(nodes) > 10
    assert np.array_equal(nodes[0], ur5.home) and parents[0] == -1
    assert world.valid_mask(nodes).all()
    for k in range(1, len(nodes)):
        edge = nodes[[parents[k], k]]
        assert np.max(np.abs(edge[1] - edge[0])) <= EXPLORE_STEP + 1e-9
        assert path_is_free(world, edge, 0.02)
    way = tree_path(nodes, parents, len(nodes) - 1)
    np.testing.assert_array_equal(way[0], ur5.home)
    np.testing.assert_array_equal(way[-1], nodes[-1])


def test_a_voxel_inside_a_link_is_the_links_and_hidden_by_it(ur5, ur5_cell, ur5_world) -> None:
    """The body's voxels hold the voxels wholly inside a link, not only those its surface
    passes; and no camera is expected to see a voxel the robot stands in."""
    samples = BodySamples(ur5_world)
    observation = Observation.for_cell(ur5_cell)
    k = next(i for i, b in enumerate(ur5_world.robot_bodies) if b.link == "upper_arm_link")
    rot, pos = ur5_world.body_poses(ur5.home)
    centre = rot[k] @ ur5_world.robot_bodies[k].mesh.centroid + pos[k]
    ijk = tuple(np.floor((centre - observation.origin) / observation.size).astype(int))
    assert samples.voxels(ur5.home, observation, slack=0)[ijk]
    region = np.zeros(observation.shape, dtype=bool)
    region[ijk] = True
    everything = np.ones(observation.shape, dtype=bool)
    nothing = np.zeros(observation.shape, dtype=bool)
    rng = np.random.default_rng(0)
    args = (ur5_cell, ur5, observation, nothing, everything, nothing, [[region]], samples, rng)
    assert Visibility(*args).chance(ur5.home).max() == 0.0
