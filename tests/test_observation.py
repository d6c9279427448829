"""The partially observable obstacle model: what the cameras see, and planning with it."""

from __future__ import annotations

import fcl
import numpy as np
import pytest
import trimesh
from scipy import ndimage

from robots.bodies import environment_bodies
from robots.cartesian import approach_path
from robots.cell import Annotation, Obstacle
from robots.collision import CollisionWorld
from robots.geometry import Box, Cylinder, Pose, look_at_rpy
from robots.kinematics import frame_pose
from robots.motion import MotionOptions, densify
from robots.observation import (
    FREE,
    OCCUPIED,
    ROBOT_PAD,
    UNKNOWN,
    Observation,
    _rasterize,
    cad_mask,
    centre_only,
    observed_model,
    unseen,
)
from robots.reachability import reach_tasks, worlds_for
from robots.sensors import observe, robot_meshes
from service.planning.cellplan import PlanningError, PlanOptions, plan_transit


def camera(cell, name: str, eye, target):
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    pose = Pose(xyz=tuple(eye), rpy=tuple(look_at_rpy(eye, target)))
    return cell.sensors[0].model_copy(update={"name": name, "pose": pose})


def deep_inside(mesh, points: np.ndarray, depth: float = 1e-3) -> np.ndarray:
    """Inside by more than ``depth`` along every axis: a voxel centre lying on a face (the
    grid and the cell share round numbers) is not counted either way."""
    inside = np.ones(len(points), dtype=bool)
    for axis in range(3):
        for sign in (-1, 1):
            nudged = points.copy()
            nudged[:, axis] += sign * depth
            inside &= mesh.contains(nudged)
    return inside


def voxels_of(observation: Observation, obstacle: Obstacle) -> tuple[np.ndarray, ...]:
    """Indices of the voxels whose centres lie inside an obstacle."""
    idx = np.indices(observation.shape).reshape(3, -1).T
    centres = observation.origin + (idx + 0.5) * observation.size
    mesh = obstacle.geometry.mesh().apply_transform(obstacle.pose.matrix())
    return tuple(idx[mesh.contains(centres)].T)


@pytest.fixture(scope="module")
def observer(ur5, ur5_cell) -> CollisionWorld:
    return CollisionWorld.for_cell(ur5, ur5_cell, "drill-5")


def test_voxels_seen_free_are_free_in_the_truth(ur5, ur5_cell, panda, panda_cell) -> None:
    for robot, cell in ((ur5, ur5_cell), (panda, panda_cell)):
        world = CollisionWorld.for_cell(robot, cell, cell.part.tasks[0].tool)
        for seed in range(3):
            observation = observe(cell, world, robot.home, seed)
            free = np.argwhere(observation.state == FREE)
            centres = observation.origin + (free + 0.5) * observation.size
            assert len(free) > 0.5 * np.prod(observation.shape), "the cameras see most of the cell"
            for body in environment_bodies(cell, include_hidden=True):
                mesh = body.mesh.copy().apply_transform(body.placement)
                inside = deep_inside(mesh, centres)
                assert not inside.any(), (
                    f"{cell.name}: free voxels in {body.name}: {centres[inside][:3]}"
                )


def test_a_voxel_beside_a_return_is_free_only_where_a_ray_passed_its_centre(
    ur5, ur5_cell, observer
) -> None:
    """A voxel touching a return may straddle the surface: it is free only where a ray came
    within CENTRE_BAND of its centre before its return (whether any free centre then lies
    inside something real is the test above)."""
    observation = observe(ur5_cell, observer, ur5.home)
    beside = ndimage.binary_dilation(observation.occupied_hits > 0)
    freed = (observation.state == FREE) & beside
    assert freed.sum() > 100, "seen-through voxels beside surfaces are not all unknown"
    assert np.all(observation.centre_hits[freed] > 0)
    assert np.any(beside & (observation.free_hits > 0) & (observation.centre_hits == 0))
    assert np.all(observation.state[beside & (observation.centre_hits == 0)] != FREE)


def test_fusion_counts_every_sample_in_the_grid(ur5, ur5_cell, observer) -> None:
    """Fusion samples each ray only about the grid's box: the counts are those of every
    half-voxel step of every ray up to half a voxel short of its return, or, where the return
    is on the robot, up to ROBOT_PAD short of the robot model's surface and over the last
    voxel's length before that every eighth of a voxel; a camera far off the grid (which
    sees the arm) and one inside it."""
    from robots.sensors import Scene

    far = camera(ur5_cell, "far", [2.5, 0.3, 2.4], [0.5, 0.0, 0.8])  # 2 m off the grid
    inside = camera(ur5_cell, "inside", [0.3, 0.1, 1.2], [0.5, 0.0, 0.75])
    scene = Scene(ur5_cell, robot_meshes(observer, ur5.home))
    arm = 0  # rays ending on the robot
    for image in scene.capture_all([far, inside], ur5, ur5.home, np.random.default_rng(0)):
        fused = Observation.for_cell(ur5_cell)
        fused.integrate(image)
        near, span = image.sensor.range
        robot = image.on_robot & (image.depth >= near)
        arm += int(robot.sum())
        reach = np.where(np.isfinite(image.depth), image.depth - fused.size / 2, span)
        reach = np.where(image.depth < near, 0.0, reach)
        reach = np.where(robot, image.robot_depth - ROBOT_PAD, reach)
        free = np.zeros(fused.shape, dtype=np.int32)
        samples = [
            image.origin + s * image.directions[s < reach]
            for s in np.arange(near, span, fused.size / 2)
        ]
        for k in range(8):
            s = reach - k * fused.size / 8
            ends = robot & (s >= near)
            samples.append(image.origin + s[ends, None] * image.directions[ends])
        for points in samples:
            ijk, within = fused.index(points)
            np.add.at(free, tuple(ijk[within].T), 1)
        assert free.sum() > 10_000
        assert np.array_equal(fused.free_hits, free), image.sensor.name
    assert arm > 50, "the cameras see the arm"


def test_hidden_obstacle_behind_the_part_is_unknown_to_a_camera_in_front(
    ur5, ur5_cell, observer
) -> None:
    """A tall part between the front camera and a box: the box stays unknown until a second
    camera looks from behind."""
    wall = Obstacle(
        name="tall-part",
        geometry=Box(type="box", size=(0.05, 0.4, 0.35)),
        pose={"xyz": [0.6, 0.0, 0.925]},
    )
    hidden = Obstacle(
        name="behind",
        geometry=Box(type="box", size=(0.08, 0.1, 0.1)),
        pose={"xyz": [0.5, 0.0, 0.8]},
    )
    front = camera(ur5_cell, "front", [1.4, 0.0, 1.0], [0.6, 0.0, 0.9])
    cell = ur5_cell.model_copy(
        update={"obstacles": [*ur5_cell.obstacles, wall], "hidden": [hidden], "sensors": [front]}
    )
    seen = observe(cell, observer, ur5.home)
    inside = voxels_of(seen, hidden)
    assert len(inside[0]) >= 4
    assert np.all(seen.state[inside] == UNKNOWN), "occluded voxels must stay unknown, not free"
    behind = camera(ur5_cell, "behind", [0.15, -0.45, 1.45], [0.45, 0.0, 0.86])
    both = observe(cell.model_copy(update={"sensors": [front, behind]}), observer, ur5.home)
    assert np.any(both.state[inside] == OCCUPIED) or np.any(
        both.state[_shell(inside, both)] == OCCUPIED
    )


def _shell(inside, observation):
    """The voxels around a set (returns land on an object's surface, not in its core)."""
    mask = np.zeros(observation.shape, bool)
    mask[inside] = True
    from scipy import ndimage

    return np.nonzero(ndimage.binary_dilation(mask) & ~mask)


def test_policies_and_annotations_shape_the_planning_world(ur5, ur5_cell, observer) -> None:
    observation = observe(ur5_cell, observer, ur5.home)
    meshes = robot_meshes(observer, ur5.home)
    optimistic = observed_model(ur5_cell, observation, meshes, "optimistic")
    conservative = observed_model(ur5_cell, observation, meshes, "conservative")
    assert [v.name for v in optimistic.voxels] == ["voxels:occupied"]
    unknown = next(v for v in conservative.voxels if v.name == "voxels:unknown")
    assert unknown.count > 0
    every = np.argwhere(np.logical_or.reduce([v.mask for v in conservative.voxels]))
    lo = observation.origin + every.min(axis=0) * observation.size
    hi = observation.origin + (every.max(axis=0) + 1) * observation.size
    everything = Annotation(
        kind="free",
        name="all",
        geometry=Box(type="box", size=tuple(hi - lo)),
        pose={"xyz": list((lo + hi) / 2)},
    )
    q = ur5.home.copy()
    q[0] = -1.5  # swing towards the operator zone, which is where the wrist then is
    _, positions = observer.body_poses(q)
    wrist = next(k for k in range(len(positions)) if "wrist_3" in observer.body_name(k))
    keep_out = Annotation(
        kind="keep_out",
        name="operator",
        geometry=Box(type="box", size=(0.3, 0.3, 0.3)),
        pose={"xyz": [float(v) for v in positions[wrist]]},
    )
    guided = observed_model(ur5_cell, observation, meshes, "conservative", [everything, keep_out])
    assert all(v.count == 0 for v in guided.voxels), (
        "a region declared free clears unknown and sensed voxels"
    )
    assert "keep_out:operator" in [b.name for b in guided.bodies]
    world = guided.world(ur5, ur5_cell, "drill-5")
    assert any(c.b == "keep_out:operator" for c in world.collisions(q)) and not world.is_valid(q)
    assert not any(c.b == "keep_out:operator" for c in world.collisions(ur5.home))


def _distance_to(meshes) -> callable:
    """The distance from a point to the nearest of ``meshes`` (python-fcl)."""
    bodies = []
    for m in meshes:
        model = fcl.BVHModel()
        model.beginModel(len(m.vertices), len(m.faces))
        model.addSubModel(m.vertices, m.faces)
        model.endModel()
        bodies.append(fcl.CollisionObject(model, fcl.Transform()))

    def distance(point: np.ndarray) -> float:
        probe = fcl.CollisionObject(fcl.Sphere(1e-4), fcl.Transform(point))
        return min(
            fcl.distance(probe, b, fcl.DistanceRequest(), fcl.DistanceResult()) for b in bodies
        )

    return distance


def test_a_ray_that_ends_on_the_robot_clears_the_voxel_just_in_front_of_it(
    ur5, ur5_cell, observer
) -> None:
    """Fusion clears a ray up to the robot's surface as its own model places it: the voxels
    holding a point 2 mm in front of the robot along the rays whose return is on the robot
    have a free sample, but for a ray's corner clip under an eighth of a voxel (the view
    model expects a view to see there; half a voxel short of the return, as for other
    surfaces, left 17 % of them unknown: the arm's own shadow a voxel deep)."""
    from robots.sensors import Scene

    meshes = robot_meshes(observer, ur5.home)
    scene = Scene(ur5_cell, meshes)
    fixed = [s for s in ur5_cell.sensors if s.mount is None]
    images = scene.capture_all(fixed, ur5, ur5.home, np.random.default_rng(0))
    fused = Observation.for_cell(ur5_cell)
    fused.integrate(*images)
    points = np.vstack(
        [
            i.origin + (i.robot_depth[r] - 0.002)[:, None] * i.directions[r]
            for i in images
            for r in [i.on_robot & (i.depth >= i.sensor.range[0])]
        ]
    )
    assert len(points) > 500, "the fixed cameras see the arm"
    ijk, inside = fused.index(points)
    assert inside.sum() > 500
    seen = fused.free_hits[tuple(ijk[inside].T)] > 0
    assert seen.mean() > 0.995, f"{(~seen).sum()} of {len(seen)} voxels just in front unseen"


def test_beside_sensed_clutter_only_a_ray_through_a_voxels_centre_frees_it(
    ur5, ur5_cell, observer
) -> None:
    """`centre_only` is what fusion leaves unknown for all the rays through it: the voxels
    beside a sensed box that rays passed, but not through their centres, are centre-only and
    unseen; those beside the table's own (explained) returns that rays passed are neither."""
    box = Obstacle(
        name="box", geometry=Box(type="box", size=(0.06, 0.06, 0.06)), pose={"xyz": [0.6, 0.2, 1.1]}
    )
    cell = ur5_cell.model_copy(update={"hidden": [box]})
    observation = observe(cell, observer, ur5.home)
    cad = cad_mask(cell, observation)
    only = centre_only(observation, cad)
    gone = unseen(cell, observation, robot_meshes(observer, ur5.home))
    sensed = ndimage.binary_dilation(observation.unexplained_hits > 0)
    passed = (observation.free_hits > 0) & (observation.centre_hits == 0)
    beside_box = sensed & passed & (observation.occupied_hits == 0)
    assert beside_box.sum() > 5
    assert only[beside_box].all() and gone[beside_box].all()
    table = ndimage.binary_dilation(observation.occupied_hits > 0) & cad & ~sensed & passed
    assert table.sum() > 100
    assert not only[table].any() and not gone[table].any()


def test_only_the_robots_own_volume_is_known_free(ur5, ur5_cell, observer) -> None:
    """A 1 cm cube 2-4 cm from the robot's body at its observation pose, in its shadow from
    the front and top cameras (neither sees it): its voxel stays unknown, so an obstacle to
    the conservative model, and no configuration near the start that meets the cube in the
    truth is valid in the model; the start itself is. (The robot's volume grown by two
    voxels was once cleared: the cube stood in "free" space there.)"""
    two = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top")]
    cell = ur5_cell.model_copy(update={"hidden": [], "sensors": two})
    meshes = robot_meshes(observer, ur5.home)
    distance = _distance_to(meshes)
    empty = observe(cell, observer, ur5.home)
    own = _rasterize(meshes, empty, exact=True)  # the voxels the robot touches
    near = (empty.state == UNKNOWN) & ~own & ndimage.binary_dilation(own, iterations=2)
    rng = np.random.default_rng(0)
    qs = ur5.home + rng.uniform(-0.2, 0.2, (3000, len(ur5.home)))
    qs = qs[observer.valid_mask(qs)]
    for ijk in np.argwhere(near):
        centre = empty.origin + (ijk + 0.5) * empty.size
        if centre[2] < 0.85 or not 0.02 <= distance(centre) <= 0.04:
            continue  # by the table (CAD's layer, never an unknown obstacle) or not 2-4 cm
        cube = Obstacle(
            name="in-the-shadow",
            geometry=Box(type="box", size=(0.01, 0.01, 0.01)),
            pose={"xyz": [float(v) for v in centre]},
        )
        hidden = cell.model_copy(update={"hidden": [cube]})
        seen = observe(hidden, observer, ur5.home)
        if seen.state[tuple(ijk)] != UNKNOWN or seen.unexplained_hits.any():
            continue  # a ray grazed it: not hidden
        truth = CollisionWorld.for_cell(ur5, hidden, "drill-5", include_hidden=True)
        meeting = qs[~truth.valid_mask(qs)]
        if len(meeting):
            break
    else:
        pytest.fail("no voxel of the robot's shadow 2-4 cm from it to hide a cube in")
    model = observed_model(hidden, seen, meshes, "conservative")
    unknown = next(v for v in model.voxels if v.name == "voxels:unknown")
    assert unknown.contains(centre[None])[0], "unseen space beside the robot is not free"
    world = model.world(ur5, hidden, "drill-5")
    assert world.is_valid(ur5.home), "the robot's own volume at the start is known free"
    assert not world.valid_mask(meeting).any(), (
        f"{int(world.valid_mask(meeting).sum())} of {len(meeting)} configurations meeting the "
        "unseen cube are valid in the conservative model"
    )


def test_unseen_space_against_cad_is_an_obstacle(ur5, ur5_cell, observer) -> None:
    """A 1 cm cube on the table where neither the front nor the top camera sees (the arm's
    shadow): its voxel touches the table's and stays unknown, and the conservative model
    counts it (until 2026-12-23 unknown voxels against CAD were free, the cube with them);
    a voxel against the table that rays passed beside CAD's own returns is not counted."""
    two = [s for s in ur5_cell.sensors if s.name in ("cam-front", "cam-top")]
    cell = ur5_cell.model_copy(update={"hidden": [], "sensors": two})
    meshes = robot_meshes(observer, ur5.home)
    empty = observe(cell, observer, ur5.home)
    own = _rasterize(meshes, empty, exact=True)
    table_layer = np.zeros(empty.shape, dtype=bool)
    table_layer[:, :, 0] = True  # the grid starts on the table top (z 0.75)
    for ijk in np.argwhere(table_layer & (empty.state == UNKNOWN) & ~own)[::7]:
        centre = empty.origin + (ijk + 0.5) * empty.size
        cube = Obstacle(
            name="on-the-table",
            geometry=Box(type="box", size=(0.01, 0.01, 0.01)),
            pose={"xyz": [float(centre[0]), float(centre[1]), 0.755]},
        )
        hidden = cell.model_copy(update={"hidden": [cube]})
        seen = observe(hidden, observer, ur5.home)
        if seen.state[tuple(ijk)] == UNKNOWN and not seen.unexplained_hits.any():
            break
    else:
        pytest.fail("no unseen voxel on the table to hide a cube in")
    model = observed_model(hidden, seen, meshes, "conservative")
    unknown = next(v for v in model.voxels if v.name == "voxels:unknown")
    assert unknown.contains(np.array([[centre[0], centre[1], 0.755]]))[0]
    passed = table_layer & (seen.free_hits > 0) & (seen.state != OCCUPIED)
    assert passed.any() and not (unknown.mask & passed).any(), "rays passed them: seen"


def test_cell_file_annotations_load(tmp_path) -> None:
    import yaml

    from robots import EXAMPLE_CELLS as CELLS
    from robots.cell import load_cell

    data = yaml.safe_load((CELLS / "ur5-drill-plate.yaml").read_text())
    data["part"]["file"] = str(CELLS / "parts" / "plates" / "plate-a.yaml")
    data["annotations"] = [
        {
            "kind": "keep_out",
            "name": "door",
            "geometry": {"type": "box", "size": [0.4, 0.1, 1.0]},
            "pose": {"xyz": [0.0, 0.7, 1.2]},
        },
        {"kind": "free", "name": "door", "geometry": {"type": "sphere", "radius": 0.1}},
    ]
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    from robots.cell import CellError

    with pytest.raises(CellError, match=r"annotations\[1\].name: duplicate annotation name 'door'"):
        load_cell(path)


def clutter_in_the_way(robot, rng: np.random.Generator, problems, count: int) -> list[Obstacle]:
    """Boxes and cylinders around the middle of the flange's path for some of the problems,
    where a blind plan would go."""
    out = []
    for k in range(count):
        qa, qb = problems[rng.integers(len(problems))]
        centre = frame_pose(robot, (qa + qb) / 2, "tool0").translation + rng.uniform(-0.03, 0.03, 3)
        if rng.random() < 0.5:
            geometry = Box(type="box", size=tuple(rng.uniform(0.03, 0.06, 3)))
        else:
            geometry = Cylinder(
                type="cylinder",
                radius=float(rng.uniform(0.01, 0.025)),
                length=float(rng.uniform(0.05, 0.12)),
            )
        pose = {"xyz": list(centre), "rpy": list(rng.uniform(-1, 1, 3))}
        out.append(Obstacle(name=f"clutter-{k}", geometry=geometry, pose=pose))
    return out


def test_conservative_plans_never_meet_hidden_clutter(ur5, ur5_cell, observer) -> None:
    """≥ 100 transits in cells with hidden clutter placed in their way, seen by the cell's
    cameras: the conservative model's plans are free in the ground truth, while the same
    problems planned blind (CAD alone) collide (planned blind until one does). The
    optimistic policy's collision rate is measured in tests/bench/bench_observation.py."""
    rng = np.random.default_rng(5)
    starts = []
    for reach in reach_tasks(ur5, ur5_cell, worlds_for(ur5, ur5_cell)):
        if reach.tool == "drill-5" and reach.solutions:
            move = approach_path(observer, reach.solutions[0], 0.05)
            if move.ok:
                starts.append(move.path[0])
    planned = {"conservative": 0, "cad": 0}
    collided = {"conservative": 0, "cad": 0}
    options = PlanOptions(motion=MotionOptions(time_limit=0.5))
    meshes = robot_meshes(observer, ur5.home)
    for _ in range(26):
        problems = [
            tuple(starts[i] for i in rng.choice(len(starts), size=2, replace=False))
            for _ in range(10)
        ]
        cell = ur5_cell.model_copy(update={"hidden": clutter_in_the_way(ur5, rng, problems[:2], 1)})
        truth = CollisionWorld.for_cell(ur5, cell, "drill-5", include_hidden=True)
        observation = observe(cell, observer, ur5.home, seed=int(rng.integers(1000)))
        worlds = {
            "conservative": observed_model(cell, observation, meshes, "conservative").world(
                ur5, cell, "drill-5"
            ),
            "cad": observer,
        }
        for qa, qb in problems:
            if not (truth.is_valid(qa) and truth.is_valid(qb)):
                continue
            for policy, world in worlds.items():
                if policy == "cad" and collided["cad"]:
                    continue  # one blind plan meeting the clutter is all the claim needs
                try:  # as a cell plan plans a transit: OMPL, TOPPRA, the timed curve re-checked
                    transit = plan_transit(
                        ur5, {"drill-5": world}, "drill-5", ("a", qa), ("b", qb), options
                    )
                except PlanningError:
                    continue
                planned[policy] += 1
                trajectory = transit.segment.trajectory
                collided[policy] += not truth.valid_mask(densify(trajectory.q, 0.01)).all()
    assert planned["conservative"] >= 100, planned
    assert collided["conservative"] == 0, collided
    assert collided["cad"] > 0, f"the clutter must be in the way: {collided} of {planned}"


def test_the_inside_test_agrees_with_the_geometry_and_draws_nothing():
    """Points in and about a box and a sphere, some on the box's symmetry planes (where one
    ray runs along faces and edges): inside exactly where the geometry says, the same on
    every call (trimesh's own test re-casts such points in a random direction)."""
    from robots.statecheck import inside_mesh

    box = trimesh.creation.box((0.2, 0.1, 0.3))
    grid = np.stack(np.meshgrid(*[np.linspace(-0.2, 0.2, 9)] * 3, indexing="ij"), -1).reshape(-1, 3)
    truth = np.all(np.abs(grid) < [0.1, 0.05, 0.15], axis=1)
    on_face = np.any(np.isclose(np.abs(grid), [0.1, 0.05, 0.15]), axis=1)
    assert np.array_equal(inside_mesh(box, grid)[~on_face], truth[~on_face])
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    points = np.random.default_rng(0).uniform(-0.15, 0.15, (500, 3))
    radius = np.linalg.norm(points, axis=1)
    clear = np.abs(radius - 0.1) > 0.005  # off the faceted surface
    assert np.array_equal(inside_mesh(sphere, points)[clear], (radius < 0.1)[clear])
    assert all(np.array_equal(inside_mesh(box, grid), inside_mesh(box, grid)) for _ in range(3))


def test_a_point_inside_two_overlapping_shells_is_inside():
    """One mesh of two 6 cm boxes overlapping by 4 cm (closed, a volume by trimesh's test,
    like URDF meshes made of overlapping parts): points in the overlap cross an even number
    of faces, so a parity test calls them outside; the winding number does not."""
    from robots.statecheck import inside_mesh

    a = trimesh.creation.box((0.06, 0.06, 0.06))
    b = trimesh.creation.box((0.06, 0.06, 0.06)).apply_translation([0.02, 0.0, 0.0])
    both = trimesh.util.concatenate([a, b])
    points = np.random.default_rng(1).uniform([-0.04, -0.04, -0.04], [0.06, 0.04, 0.04], (800, 3))
    in_a = np.all(np.abs(points) < 0.03, axis=1)
    in_b = np.all(np.abs(points - [0.02, 0.0, 0.0]) < 0.03, axis=1)
    near = np.minimum(
        np.min(np.abs(np.abs(points) - 0.03), axis=1),
        np.min(np.abs(np.abs(points - [0.02, 0.0, 0.0]) - 0.03), axis=1),
    )
    clear = near > 1e-3
    assert (in_a & in_b & clear).sum() > 50
    assert np.array_equal(inside_mesh(both, points)[clear], (in_a | in_b)[clear])
