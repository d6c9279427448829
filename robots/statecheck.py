"""The compiled state checker (robots/native/statecheck.cpp) built from a collision world's
joints, bodies and pairs.

It answers the same question as the world's python-fcl route, whether a configuration
collides, without a Python call per state or per pair: forward kinematics, world-aligned
boxes and coal's narrow phase in one C++ call per state, per batch or per straight motion.
That is the planner's inner loop, and the segment certificate with the hull and mesh
distances it needs runs there too; voxel fields as well (the same grid lookups and the same
boundary surface as robots.voxels; a mesh body's triangles tested against the voxels the
grid says they cover; fields on one grid, the occupied and the unknown voxels, tested as
their union: whether a state collides does not ask which it meets), and per link that few
joints move (the UR5's links up to the second wrist, which five move) cells of those joints
proven clear of the voxels once (a cell of more than three at the second state in it:
neighbouring states seldom share so narrow a cell), with the margin grown by how far the
link moves within the cell, so that states there need no triangle; a cell not clear keeps
the triangle that last hit in it, tried first, and once a state there needs the triangles,
the list of those that could come within the margin anywhere in the cell (the state tests
those, not the tree). The tests that found the latest
colliding states' voxel hits (eight) are tried before anything else, each on its own link's
pose, before the robot is posed; then the link that hit before the others (a batch or a
motion's states mostly collide where one before did).
Robot links with collision spheres (robots.spheres: their union holds the link) try them
first: a pair they keep clear of needs no coal call, an occupied voxel at a centre inside the
link is a collision; a primitive body (the tool's cylinders) whose every nearby voxel lies
apart from it along a separating axis needs no coal call against the voxels' surface.
Contact names and clearances stay in python-fcl.
tests/test_statecheck.py holds both routes to the same answers.
"""

from __future__ import annotations

from collections.abc import Sequence

import coal  # noqa: F401  loads libcoal.so, which the extension links against (see setup.py)
import fcl
import numpy as np
import pinocchio as pin
import trimesh
from scipy import ndimage

from robots._statecheck import Checker
from robots._statecheck import inside_mesh as _inside_mesh
from robots.bodies import Body
from robots.certify import MARGIN, MIN_STEP, SLACK, joint_axis
from robots.spheres import mesh_spheres
from robots.voxels import VoxelField

# MARGIN (robots.certify's, imported above), m: bodies nearer than this are in collision for
# the compiled checker, and a certified segment keeps it everywhere. coal's boolean test
# missed a 25 µm contact (a cylinder grazing a mesh) that its own distance and python-fcl
# report; 0.1 mm keeps its answers on the safe side of python-fcl's
# (tests/test_statecheck.py: never free where python-fcl finds a contact).
_NO_VERTICES = np.zeros((0, 3))
_NO_FACES = np.zeros((0, 3), dtype=np.int32)


def build(
    model: pin.Model,
    nq: int,
    robot_bodies: Sequence[Body],
    env_bodies: Sequence[Body],
    pairs: np.ndarray,
    reach: np.ndarray,
    revolute_q: np.ndarray,
    q_joint: np.ndarray,
    voxels: Sequence[VoxelField] = (),
    voxel_clear: float = 0.0,
) -> Checker:
    """A checker of ``pairs`` (indices into robot bodies, then environment bodies, in the
    order to check them) and of every moving robot body against each voxel field, for a
    robot of pinocchio ``model``. Its certificate takes the
    world's ``reach`` radii and per coordinate whether it turns and which joint moves it,
    with robots.certify's slack and shortest step, and ``voxel_clear`` as a body's distance
    bound to voxels where none lies that near its box (with ``voxel_distances``')."""
    checker = Checker(nq, MARGIN)
    for j in range(1, model.njoints):
        axis, revolute = joint_axis(model, j)
        m = model.jointPlacements[j]
        checker.add_joint(
            int(model.parents[j]), model.joints[j].idx_q, revolute, m.rotation, m.translation, axis
        )
    for i, body in enumerate(robot_bodies):
        _add(checker, max(body.joint, 0), body)
        found = mesh_spheres(body.mesh) if _takes_spheres(body) else None
        if found is not None:
            checker.set_spheres(i, *found)
    for body in env_bodies:
        _add(checker, -1, body)
    checker.set_pairs(np.asarray(pairs, dtype=np.int32).reshape(-1, 2))
    checker.set_certificate(reach, revolute_q, np.asarray(q_joint, dtype=np.int32), SLACK, MIN_STEP)
    for field in voxels:
        checker.add_voxels(
            field.mask,
            field.origin,
            field.size,
            field.vertices,
            field.faces,
            field.anchors.astype(np.int32),
            voxel_distances(field.mask, field.size),
            voxel_clear,
        )
    return checker


def voxel_distances(mask: np.ndarray, size: float) -> np.ndarray:
    """Per voxel of a field, a lower bound on the distance from any point of it to the
    field's obstacle voxels (``mask``): the centre distance to the obstacle voxels grown by
    one voxel along every axis (3×3×3), times the pitch, is the distance of the two cubes
    (scipy's exact Euclidean transform); 0 in or next to them. The compiled checker settles
    a body whose bounding ball stays beyond it with one lookup, and the certificate bounds
    its distance to the voxels with it. Rounded down by 1 µm to float32."""
    grown = ndimage.binary_dilation(mask, structure=np.ones((3, 3, 3), dtype=bool))
    distances = ndimage.distance_transform_edt(~grown) * size
    return np.maximum(distances - 1e-6, 0.0).astype(np.float32)


def inside_mesh(m: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Whether points lie inside a closed mesh: a winding number other than 0 along most of
    three fixed rays, each ray against every triangle (the compiled checker's own test of a
    body holding voxels). Not trimesh's test: its Embree ray loop dropped crossings (points
    4 cm deep in the UR5 forearm came out outside) and it re-casts unclear points in a
    direction drawn from OS entropy. Not the parity of crossings: a point inside two
    overlapping shells of one mesh crosses an even number of faces."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return _inside_mesh(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, np.int32), points)


def _add(checker: Checker, joint: int, body: Body) -> None:
    kind, params, vertices, faces = _shape(body)
    hull_vertices, hull_faces = _NO_VERTICES, _NO_FACES
    if kind == "mesh":  # the hull python-fcl's Convex was made of
        hull = body.mesh.convex_hull
        hull_vertices, hull_faces = np.asarray(hull.vertices), np.asarray(hull.faces, np.int32)
    p = body.placement
    checker.add_body(
        joint,
        p[:3, :3],
        p[:3, 3],
        body.center,
        body.half,
        kind,
        params,
        vertices,
        faces,
        hull_vertices,
        hull_faces,
        body.convex_exact,
    )


def _takes_spheres(body: Body) -> bool:
    """Whether the body's shape is its mesh exactly (a mesh or a box), so that spheres made
    to hold the mesh hold the shape coal tests (a round primitive's mesh lies inside it)."""
    return isinstance(body.geometry, fcl.BVHModel | fcl.Box)


def _shape(body: Body) -> tuple[str, list[float], np.ndarray, np.ndarray]:
    """The body's python-fcl geometry as the extension takes it: meshes from the same
    triangles python-fcl was given (``body.mesh``)."""
    g = body.geometry
    if isinstance(g, fcl.Box):
        return "box", [float(v) for v in g.side], _NO_VERTICES, _NO_FACES
    if isinstance(g, fcl.Sphere):
        return "sphere", [float(g.radius)], _NO_VERTICES, _NO_FACES
    if isinstance(g, fcl.Cylinder):
        return "cylinder", [float(g.radius), float(g.lz)], _NO_VERTICES, _NO_FACES
    if isinstance(g, fcl.Capsule):
        return "capsule", [float(g.radius), float(g.lz)], _NO_VERTICES, _NO_FACES
    if isinstance(g, fcl.BVHModel):
        mesh = body.mesh
        return "mesh", [], np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32)
    raise ValueError(f"body {body.name!r}: {type(g).__name__} has no compiled counterpart")
