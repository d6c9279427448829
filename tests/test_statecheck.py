"""The compiled state checker against the python-fcl route of the same collision world."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from observedworlds import conservative_model

from robots.collision import CollisionWorld
from robots.examples.clutter import TOOL, problems, scene
from robots.motion import densify
from robots.robot import load_robot
from robots.statecheck import MARGIN


def _assert_same_or_safer(world, got: np.ndarray, expected: np.ndarray, qs: np.ndarray) -> None:
    """Free exactly where python-fcl finds no contact, except for states python-fcl finds
    free but nearer than MARGIN: those the compiled checker refuses, as it must."""
    assert not np.any(got & ~expected), "free where python-fcl finds a contact"
    for q in qs[~got & expected]:
        assert world.clearance(q).distance < MARGIN + 1e-9


def _configurations(robot, centres: np.ndarray, n_uniform: int, n_near: int, seed: int):
    """Uniform configurations and ones scattered around ``centres`` (close calls)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    near = centres[rng.integers(len(centres), size=n_near)]
    near = np.clip(near + rng.normal(0, 0.05, size=near.shape), robot.lower, robot.upper)
    return np.vstack([rng.uniform(lo, hi, size=(n_uniform, robot.nq)), near])


def _clutter(robot_name: str, kind: str, min_obstacles: int):
    for seed in itertools.count():
        cell = scene(robot_name, kind, seed)
        if len(cell.obstacles) >= min_obstacles:
            found = list(problems(robot_name, kind, seed, per_layout=3))
            if found:
                ends = np.array([q for p in found for q in (p.start, p.goal)])
                return cell, TOOL, ends


def _example(cell, tool: str):
    from robots.kinematics import IKSolver, task_target

    robot = load_robot(cell)
    solver = IKSolver(robot, tool)
    tasks = [t for t in cell.part.tasks if t.tool == tool][:6]
    ends = [s for k, t in enumerate(tasks) for s in solver.solve(task_target(cell, t), seed=k)[:1]]
    return cell, tool, np.array(ends)


@pytest.mark.parametrize(
    ("case", "n_uniform", "n_near"),
    [("panda-table", 3000, 2000), ("ur5-shelf", 2000, 1500), ("panda-cell", 1000, 1000)],
)
def test_agrees_with_python_fcl(request, case: str, n_uniform: int, n_near: int) -> None:
    """10,500 configurations over the three cases, every answer the same as python-fcl's
    (or on its safe side, within MARGIN of a contact)."""
    if case == "panda-table":
        cell, tool, ends = _clutter("panda", "table", 20)
    elif case == "ur5-shelf":
        cell, tool, ends = _clutter("ur5", "shelf", 15)
    else:
        cell, tool, ends = _example(request.getfixturevalue("panda_cell"), "roller")
    robot = load_robot(cell)
    fast = CollisionWorld.for_cell(robot, cell, tool, include_hidden=True)
    slow = CollisionWorld.for_cell(robot, cell, tool, include_hidden=True, native=False)
    assert fast.native is not None and slow.native is None
    qs = _configurations(robot, ends, n_uniform, n_near, seed=len(case))
    expected = slow.valid_mask(qs)
    assert 0.1 < expected.mean() < 0.95, "the sample should hold both answers in number"
    got = fast.valid_mask(qs)
    _assert_same_or_safer(slow, got, expected, qs)
    assert (got != expected).mean() < 0.002
    singles = np.array([fast.is_valid(q) for q in qs[:500]])
    assert np.array_equal(singles, got[:500])


def test_motions_agree_with_the_python_route() -> None:
    """A straight motion is free in C++ exactly when all its densified states are free."""
    cell, tool, ends = _clutter("panda", "shelf", 10)
    robot = load_robot(cell)
    fast = CollisionWorld.for_cell(robot, cell, tool)
    slow = CollisionWorld.for_cell(robot, cell, tool, native=False)
    rng = np.random.default_rng(3)
    outcomes = []
    for _ in range(150):
        a, b = ends[rng.integers(len(ends), size=2)]
        b = np.clip(b + rng.normal(0, 0.3, size=b.shape), robot.lower, robot.upper)
        path = np.array([a, (a + b) / 2 + rng.normal(0, 0.1, size=a.shape), b])
        path = np.clip(path, robot.lower, robot.upper)
        states = densify(path, 0.02)
        expected = bool(fast.valid_mask(states).all())  # same states as the python route's
        _assert_same_or_safer(slow, fast.valid_mask(states), slow.valid_mask(states), states)
        assert fast.native.path_free(path, 0.02, 8) == expected
        outcomes.append(expected)
    assert 0 < sum(outcomes) < len(outcomes)


def test_bad_arguments_are_value_errors(ur5_world: CollisionWorld) -> None:
    with pytest.raises(ValueError, match="nq"):
        ur5_world.native.valid(np.zeros(3))
    with pytest.raises(ValueError, match="resolution"):
        ur5_world.native.path_free(np.zeros((2, 6)), 0.0, 8)


def test_certificates_agree_with_the_python_route() -> None:
    """The C++ certificate (coal distances) and robots.certify's own (python-fcl) reach the
    same verdicts, and every segment it certifies is free at 0.001 rad by python-fcl."""
    from robots.certify import certify

    cell, tool, ends = _clutter("ur5", "shelf", 15)
    robot = load_robot(cell)
    fast = CollisionWorld.for_cell(robot, cell, tool)
    slow = CollisionWorld.for_cell(robot, cell, tool, native=False)
    rng = np.random.default_rng(5)
    verdicts = []
    while len(verdicts) < 120:
        a = np.clip(
            ends[rng.integers(len(ends))] + rng.normal(0, 0.05, robot.nq), robot.lower, robot.upper
        )
        b = np.clip(a + rng.normal(0, 0.15, robot.nq), robot.lower, robot.upper)
        if not (slow.is_valid(a) and slow.is_valid(b)):
            continue
        ours = certify(fast, a, b)
        verdicts.append((ours, certify(slow, a, b)))
        if ours:
            assert slow.valid_mask(densify(np.array([a, b]), 0.001)).all()
    same = sum(x == y for x, y in verdicts)
    assert same >= 0.97 * len(verdicts), verdicts
    assert 0 < sum(x for x, _ in verdicts) < len(verdicts)


def test_a_cylinder_grazing_the_mold_is_a_collision(panda_cell) -> None:
    """The pad's cylinder 25 µm into the mold: python-fcl and coal's distance see it, coal's
    boolean test alone did not; the margin catches it."""
    q = [1.7985842401791596, 1.0543244479996032, -0.8401764166410551, -2.7331195477048387]
    q += [2.8973, 2.6622744283928452, 0.5988457611718595]
    robot = load_robot(panda_cell)
    fast = CollisionWorld.for_cell(robot, panda_cell, "pad")
    slow = CollisionWorld.for_cell(robot, panda_cell, "pad", native=False)
    assert not slow.is_valid(np.array(q)) and not fast.is_valid(np.array(q))


def test_an_end_within_the_margin_is_in_collision_naming_the_closest_pair(ur5, ur5_cell):
    """Bisect towards the table until python-fcl's clearance is below the margin: a free
    state for python-fcl, an end in collision for the planner, naming the nearest pair."""
    from robots.motion import MotionOptions, MotionStatus, plan_motion

    fast = CollisionWorld.for_cell(ur5, ur5_cell, "drill-5")
    slow = CollisionWorld.for_cell(ur5, ur5_cell, "drill-5", native=False)
    free, hit = ur5.home.copy(), np.array([0.0, 0.3, 0.0, -1.571, -1.571, 0.0])
    assert slow.is_valid(free) and not slow.is_valid(hit)
    for _ in range(40):
        mid = (free + hit) / 2
        free, hit = (mid, hit) if slow.is_valid(mid) else (free, mid)
    assert slow.clearance(free).distance < MARGIN and not fast.is_valid(free)
    result = plan_motion(fast, free, ur5.home, MotionOptions())
    assert result.status is MotionStatus.START_IN_COLLISION
    near = slow.clearance(free)
    assert f"{near.a} <-> {near.b}" in result.describe()


def _observed_worlds(ur5, ur5_cell, cameras: tuple[str, ...] | None):
    """The compiled and the python-fcl world of the UR5 cell's conservative model, the robot
    at home and observed by ``cameras`` (all fixed ones: None): tens of thousands of unknown
    voxels around the arm's own shadow, with two cameras."""
    cell, model = conservative_model(ur5, ur5_cell, cameras)
    fast = CollisionWorld(ur5, "drill-5", model.bodies, cell, voxels=model.voxels)
    slow = CollisionWorld(ur5, "drill-5", model.bodies, cell, voxels=model.voxels, native=False)
    return fast, slow


@pytest.mark.parametrize(
    ("cameras", "spread", "differ"),
    [(None, 0.1, 0.002), (("cam-front", "cam-top"), 0.01, 0.05)],
)
def test_voxel_worlds_agree_with_python_fcl(
    ur5, ur5_cell, cameras, spread: float, differ: float
) -> None:
    """With voxel fields the compiled checker (triangles against the voxel grid) is never
    free where python-fcl (the mesh against the voxels' surface) finds a contact; it refuses
    only states within √3·MARGIN of one (each voxel grown by the margin along every axis);
    and the robot's start, whose own voxels are the only known-free space about it, is free.
    With two cameras the free states hug that space (0.01 rad about home), so more of them
    are close calls."""
    fast, slow = _observed_worlds(ur5, ur5_cell, cameras)
    assert fast.native is not None and fast.voxels
    assert fast.is_valid(ur5.home) and slow.is_valid(ur5.home)
    rng = np.random.default_rng(7)
    near = np.clip(ur5.home + rng.normal(0, spread, (2500, ur5.nq)), ur5.lower, ur5.upper)
    qs = np.vstack([_configurations(ur5, ur5.home[None], 500, 0, seed=7), near])
    expected = slow.valid_mask(qs)
    assert 0.05 < expected.mean() < 0.95, "the sample should hold both answers in number"
    got = fast.valid_mask(qs)
    assert not np.any(got & ~expected), "free where python-fcl finds a contact"
    for q in qs[~got & expected]:
        assert slow.clearance(q).distance < np.sqrt(3) * MARGIN + 1e-9
    assert (got != expected).mean() < differ


def test_voxel_certificates_agree_with_the_python_route(ur5, ur5_cell) -> None:
    """Segments about the start among unseen voxels: the compiled certificate and python-fcl's
    reach the same verdicts, and every segment it certifies is free at 0.001 rad."""
    from robots.certify import certify

    fast, slow = _observed_worlds(ur5, ur5_cell, None)
    rng = np.random.default_rng(11)
    verdicts = []
    while len(verdicts) < 40:
        b = np.clip(ur5.home + rng.normal(0, 0.1, ur5.nq), ur5.lower, ur5.upper)
        if not (fast.is_valid(b) and slow.is_valid(b)):
            continue
        ours = certify(fast, ur5.home, b)
        verdicts.append((ours, certify(slow, ur5.home, b)))
        if ours:
            assert slow.valid_mask(densify(np.array([ur5.home, b]), 0.001)).all()
    assert sum(x == y for x, y in verdicts) >= 0.95 * len(verdicts), verdicts
    assert 0 < sum(x for x, _ in verdicts) < len(verdicts)


def test_a_voxel_wholly_inside_a_link_is_a_collision(ur5, ur5_cell) -> None:
    """A 1 cm obstacle voxel deep inside the forearm at home (a bolt the arm would swallow):
    its surface meets no voxel and no point of it is in one, yet both routes refuse the
    state; moved 10 cm off the arm, both accept it."""
    from robots.bodies import environment_bodies
    from robots.sensors import robot_meshes
    from robots.voxels import VoxelField

    cad = CollisionWorld.for_cell(ur5, ur5_cell, "drill-5")
    forearm = next(
        m
        for m, b in zip(robot_meshes(cad, ur5.home), cad.robot_bodies, strict=True)
        if b.link == "forearm_link"
    )
    rng = np.random.default_rng(0)
    points = rng.uniform(*forearm.bounds, (4000, 3))
    points = points[forearm.contains(points)]
    surface = forearm.sample(20000, seed=1)
    depth = np.array([np.min(np.linalg.norm(surface - p, axis=1)) for p in points[:300]])
    deep = points[np.argmax(depth)]
    assert depth.max() > 0.02, "the forearm should hold a 1 cm voxel with room to spare"
    for offset, valid in ((np.zeros(3), False), (np.array([0.0, 0.0, 0.1]), True)):
        voxel = VoxelField("voxels:bolt", np.ones((1, 1, 1), bool), deep + offset - 0.005, 0.01)
        for native in (True, False):
            world = CollisionWorld(
                ur5, "drill-5", environment_bodies(ur5_cell), ur5_cell, [voxel], native
            )
            assert world.is_valid(ur5.home) is valid, (native, offset)


@pytest.mark.parametrize("voxels", [False, True])
def test_clearances_are_python_fcls(ur5, ur5_cell, voxels: bool) -> None:
    """The compiled checker's clearance per configuration (coal) is python-fcl's (the
    validation's figure, the tool-part pairs aside) within 1 µm, and 0 where it collides;
    in an observed model too, voxel fields measured."""
    if voxels:
        fast, slow = _observed_worlds(ur5, ur5_cell, None)
        spread = 0.1
    else:
        fast = CollisionWorld.for_cell(ur5, ur5_cell, "drill-5", include_hidden=True)
        slow = CollisionWorld.for_cell(ur5, ur5_cell, "drill-5", True, native=False)
        spread = 0.6
    rng = np.random.default_rng(5)
    qs = np.clip(ur5.home + rng.normal(0, spread, (150, ur5.nq)), ur5.lower, ur5.upper)
    skip = fast.tool_part_pairs()
    got = fast.clearances(qs, skip)
    expected = np.array([slow.clearance(q, skip).distance for q in qs])
    free = fast.valid_mask(qs)
    assert 0.2 < free.mean() < 1.0, "the sample should hold both answers"
    assert np.all(got[~free] == 0.0)
    assert np.allclose(got[free], expected[free], atol=1e-6), np.abs(got - expected)[free].max()
    assert np.array_equal(slow.clearances(qs, skip), expected)


def test_voxel_distances_bound_the_distance_to_the_voxels_from_below() -> None:
    """For points anywhere (outside the grid too), the bound of the voxel holding them (or
    the nearest voxel) never exceeds their distance to the nearest obstacle cube, and comes
    within a voxel diagonal of it."""
    from robots.statecheck import voxel_distances

    rng = np.random.default_rng(4)
    mask = rng.random((9, 7, 6)) < 0.03
    size, origin = 0.02, np.array([0.1, -0.2, 0.3])
    bound = voxel_distances(mask, size)
    lo = origin + np.argwhere(mask) * size  # the obstacle cubes' min corners
    points = origin + rng.uniform(-0.05, np.array(mask.shape) * size + 0.05, size=(3000, 3))
    gaps = np.maximum(np.maximum(lo[None] - points[:, None], points[:, None] - lo[None] - size), 0)
    true = np.linalg.norm(gaps, axis=2).min(axis=1)
    cell = np.clip(np.floor((points - origin) / size).astype(int), 0, np.array(mask.shape) - 1)
    got = bound[tuple(cell.T)]
    assert np.all(got <= true)
    inside = np.all((points >= origin) & (points < origin + np.array(mask.shape) * size), axis=1)
    assert np.all(true[inside] - got[inside] <= np.sqrt(3) * size + 1e-9)


def _observed_model(robot, cell, cameras: tuple[str, ...] | None, policy: str):
    """tests/observedworlds.py's model of what ``cameras`` see, the robot at home, under
    ``policy`` (that module builds the conservative one alone)."""
    if policy == "conservative":
        return conservative_model(robot, cell, cameras)
    from robots.observation import Observation, observed_model
    from robots.sensors import Scene, robot_meshes

    sensors = [
        s for s in cell.sensors if s.mount is None and (cameras is None or s.name in cameras)
    ]
    seen = cell.model_copy(update={"sensors": sensors})
    at_home = robot_meshes(CollisionWorld.for_cell(robot, seen, "drill-5"), robot.home)
    observation = Observation.for_cell(seen)
    rng = np.random.default_rng(0)
    observation.integrate(*Scene(seen, at_home).capture_all(sensors, robot, robot.home, rng))
    return seen, observed_model(seen, observation, at_home, policy)


@pytest.mark.parametrize(
    ("policy", "cameras"),
    [("conservative", None), ("conservative", ("cam-front", "cam-top")), ("optimistic", None)],
)
def test_voxel_cells_keep_every_answer(ur5, ur5_cell, policy: str, cameras) -> None:
    """The voxel clearance cells, their triangle lists and the tests that hit last
    (``use_cells``), and the spheres and the primitives' separating axes (``use_spheres``),
    change no answer: on random configurations about home and across the joint range, states
    and straight motions, in the conservative and the optimistic model, the checker with them
    answers as with them all off (the cells filled in between), and the cells were used."""
    seen, model = _observed_model(ur5, ur5_cell, cameras, policy)
    world = CollisionWorld(ur5, "drill-5", model.bodies, seen, voxels=model.voxels)
    checker = world.native
    assert checker is not None and world.voxels
    rng = np.random.default_rng(3)
    qs = np.vstack(
        [_configurations(ur5, ur5.home[None], 1500, 0, seed=3)]
        + [
            np.clip(ur5.home + rng.normal(0, s, (1500, ur5.nq)), ur5.lower, ur5.upper)
            for s in (0.005, 0.02, 0.1, 0.4)
        ]
    )
    paths = [np.array([qs[i], qs[i + 1]]) for i in range(0, 600, 2)]
    answers = {}
    for use in (True, False, True):
        checker.use_cells = checker.use_spheres = use
        states = checker.valid_mask(qs)
        motions = [checker.path_free(p, 0.01, 8) for p in paths]
        answers.setdefault(use, []).append((states, motions))
    (on, motions_on), (off, motions_off), (again, motions_again) = (
        answers[True][0],
        answers[False][0],
        answers[True][1],
    )
    assert np.array_equal(on, off) and np.array_equal(again, off)
    assert motions_on == motions_off == motions_again
    assert 0.02 < off.mean() < 0.98, "the sample should hold both answers in number"
    assert checker.cell_count > 0, "the cells were not used"


def test_a_sphere_tool_among_voxels_keeps_every_answer(ur5, ur5_cell) -> None:
    """A tool of a sphere and a box beside a scatter of voxels: the separating axes that
    spare a primitive coal's test of the voxels' surface (``use_spheres``) change no answer,
    on states that bring the sphere near the voxels, and the compiled checker is never free
    where python-fcl finds a contact. (Tools are boxes, cylinders, spheres or meshes; the
    drill's cylinders are tested above.)"""
    from robots.bodies import environment_bodies
    from robots.cell import PlacedShape
    from robots.geometry import Box, Pose, Sphere
    from robots.voxels import VoxelField

    shapes = [
        PlacedShape(geometry=Sphere(type="sphere", radius=0.035), pose=Pose(xyz=[0, 0, 0.05])),
        PlacedShape(geometry=Box(type="box", size=[0.02, 0.03, 0.04]), pose=Pose(xyz=[0, 0, 0.11])),
    ]
    tools = [
        t.model_copy(update={"shapes": shapes}) if t.name == "drill-5" else t
        for t in ur5_cell.tools
    ]
    cell = ur5_cell.model_copy(update={"tools": tools})
    cad = CollisionWorld.for_cell(ur5, cell, "drill-5")
    sphere = next(i for i, b in enumerate(cad.robot_bodies) if b.name == "drill-5[0]")
    centre = cad.body_poses(ur5.home)[1][sphere]
    rng = np.random.default_rng(9)
    mask = rng.random((8, 8, 8)) < 0.04  # 1 cm voxels from 3 mm beside the sphere on
    field = VoxelField("voxels:scatter", mask, centre + np.array([0.038, -0.04, -0.04]), 0.01)
    fast, slow = (
        CollisionWorld(ur5, "drill-5", environment_bodies(cell), cell, [field], native)
        for native in (True, False)
    )
    checker = fast.native
    assert checker is not None
    qs = np.clip(ur5.home + rng.normal(0, 0.03, (3000, ur5.nq)), ur5.lower, ur5.upper)
    on = checker.valid_mask(qs)
    checker.use_spheres = False
    off = checker.valid_mask(qs)
    checker.use_spheres = True
    assert np.array_equal(on, off)
    expected = slow.valid_mask(qs)
    assert not np.any(on & ~expected), "free where python-fcl finds a contact"
    assert 0.1 < on.mean() < 0.9, "the sample should hold both answers in number"
    pad = 0.035 + 2 * MARGIN  # the sphere's box, grown by more than the margin
    centres = np.array([fast.body_poses(q)[1][sphere] for q in qs])
    near = np.array([field.any_within(c - pad, c + pad) for c in centres])
    assert (near & on).sum() > 100 and (near & ~on).sum() > 100, "the sphere seldom near"
