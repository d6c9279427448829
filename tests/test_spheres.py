"""Collision spheres (robots/spheres/*.json): they hold every link of the shipped robots, and
the compiled checker's prefilter built on them never calls a state free that coal, asked
alone, calls colliding (random states in the shipped cells, clutter scenes and observed
models)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from observedworlds import conservative_model

from robots import EXAMPLE_CELLS
from robots.bodies import robot_bodies
from robots.cell import load_cell
from robots.collision import CollisionWorld
from robots.examples.clutter import KINDS, TOOL, scene
from robots.robot import load_robot
from robots.spheres import mesh_spheres
from robots.statecheck import inside_mesh

CELLS = {"panda": "panda-layup-mold.yaml", "ur5": "ur5-drill-plate.yaml"}


@pytest.fixture(scope="module", params=sorted(CELLS))
def robot(request):
    return load_robot(load_cell(EXAMPLE_CELLS / CELLS[request.param]))


def test_every_link_has_spheres_that_hold_it(robot) -> None:
    """Each link of the shipped robots (meshes and boxes) finds its spheres, and points the
    generator never saw — the mesh's vertices, points on its surface and inside it — all
    lie in one of them."""
    rng = np.random.default_rng(12)
    for body in robot_bodies(robot):
        found = mesh_spheres(body.mesh)
        assert found is not None, f"{body.name}: no spheres (python -m robots.examples.spheres)"
        spheres, centre_inside = found
        mesh = body.mesh
        surface = mesh.sample(4000, seed=3)
        box = rng.uniform(*mesh.bounds, size=(8000, 3))
        points = np.vstack([mesh.vertices, surface, box[inside_mesh(mesh, box)]])
        depth = np.linalg.norm(points[:, None] - spheres[None, :, :3], axis=2) - spheres[:, 3]
        assert np.all(depth.min(axis=1) <= 1e-9), f"{body.name}: a point outside its spheres"
        assert np.array_equal(centre_inside, inside_mesh(mesh, spheres[:, :3])), body.name


def _worlds(cell, tool, voxels=None):
    """The compiled world of ``cell`` with its spheres, and the same checker's answers with
    coal alone (spheres off)."""
    robot = load_robot(cell)
    world = CollisionWorld.for_cell(robot, cell, tool)
    if voxels is not None:
        world = CollisionWorld(robot, tool, world.env_bodies, cell, voxels=voxels)
    return world


def _agree(world: CollisionWorld, qs: np.ndarray) -> np.ndarray:
    """The answers with and without the spheres, which must be the same; returns them."""
    checker = world.native
    assert checker is not None and checker.use_spheres
    with_spheres = checker.valid_mask(qs)
    checker.use_spheres = False
    try:
        coal_alone = checker.valid_mask(qs)
    finally:
        checker.use_spheres = True
    assert not np.any(with_spheres & ~coal_alone), "free by the spheres where coal collides"
    assert np.array_equal(with_spheres, coal_alone)
    return with_spheres


def _states(robot, seed: int, n: int, about=None, spread: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if about is None:
        lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
        return rng.uniform(lo, hi, size=(n, robot.nq))
    near = about + rng.normal(0, spread, size=(n, robot.nq))
    return np.clip(near, robot.lower, robot.upper)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    robot_name=st.sampled_from(sorted(CELLS)),
    seed=st.integers(0, 2**16),
    spread=st.sampled_from([0.05, 0.3, None]),
)
def test_spheres_never_free_where_coal_collides_in_the_shipped_cells(
    robot_name: str, seed: int, spread: float | None
) -> None:
    """Random states (uniform, and close calls about home) in the shipped cells."""
    world = _cached_world(robot_name)
    about = None if spread is None else world.robot.home
    _agree(world, _states(world.robot, seed, 400, about, spread or 0.0))


_WORLDS: dict = {}


def _cached_world(key, make=None) -> CollisionWorld:
    if key not in _WORLDS:
        if make is None:
            cell = load_cell(EXAMPLE_CELLS / CELLS[key])
            make = lambda: _worlds(cell, cell.part.tasks[0].tool)  # noqa: E731
        _WORLDS[key] = make()
    return _WORLDS[key]


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    robot_name=st.sampled_from(["panda", "ur5"]),
    kind=st.sampled_from(KINDS),
    layout=st.integers(0, 3),
    seed=st.integers(0, 2**16),
)
def test_spheres_never_free_where_coal_collides_in_clutter(
    robot_name: str, kind: str, layout: int, seed: int
) -> None:
    """Random states in the clutter scenes (shelves, cages, tables, bins)."""
    cell = scene(robot_name, kind, layout)
    world = _cached_world((robot_name, kind, layout), lambda: _worlds(cell, TOOL))
    qs = np.vstack(
        [
            _states(world.robot, seed, 300),
            _states(world.robot, seed + 1, 300, world.robot.home, 0.4),
        ]
    )
    _agree(world, qs)


def test_spheres_settle_most_pairs_and_voxels_in_an_observed_model(ur5, ur5_cell) -> None:
    """In the UR5 cell's conservative observed model (all fixed cameras and two of them):
    the same answers with and without the spheres, both answers in number."""
    for cameras in (None, ("cam-front", "cam-top")):
        cell, model = conservative_model(ur5, ur5_cell, cameras)
        world = CollisionWorld(ur5, "drill-5", model.bodies, cell, voxels=model.voxels)
        spread = 0.1 if cameras is None else 0.02
        free = _agree(world, _states(ur5, 9, 3000, ur5.home, spread))
        assert 0.0 < free.mean() < 1.0


def test_a_mesh_they_were_not_made_for_has_none_and_bad_spheres_are_refused(ur5) -> None:
    """A mesh of no shipped link finds no spheres (coal alone checks it); spheres that are
    not (S, 4) with positive radii, or not on a robot body, are a ValueError."""
    import trimesh

    assert mesh_spheres(trimesh.creation.icosphere(2, 0.05)) is None
    world = CollisionWorld.for_cell(ur5, load_cell(EXAMPLE_CELLS / CELLS["ur5"]), "drill-5")
    checker = world.native
    with pytest.raises(ValueError, match="spheres must be"):
        checker.set_spheres(1, np.zeros((2, 3)), np.zeros(2, dtype=bool))
    with pytest.raises(ValueError, match="radii"):
        checker.set_spheres(1, np.zeros((1, 4)), np.zeros(1, dtype=bool))
    with pytest.raises(ValueError, match="robot body"):
        checker.set_spheres(checker.n_bodies - 1, np.ones((1, 4)), np.zeros(1, dtype=bool))
