"""What the planner may know of the cell: CAD geometry exactly, the rest only as sensed.

Depth images (simulated ones: robots.sensors) are fused into per-voxel evidence. Along
every ray the voxels before the first return are free (sampled every half voxel, up to half
a voxel short of the return); the voxel of the return is occupied, unless the return is on
the robot (self-filtering: it occludes, but is no obstacle), and then the ray is free up to
the robot's surface as its own model places it, the last voxel's length sampled finely: the
voxel just in front of the arm is seen, as the view model (robots.nbv) expects. Views fuse
by counting: a voxel any view saw occupied is occupied; one any view saw through is free,
unless it touches an occupied one (it may straddle that surface) and no ray passed its very
centre; the rest is unknown.

Each return is also compared with the depth the CAD model predicts along its ray: one that
differs by more than the sensor noise allows (EXPLAINED_SIGMAS standard deviations) is
unexplained, something CAD lacks, however close to a CAD surface it lies. The planning
obstacles are then: voxels with unexplained returns (the CAD bodies stay exact, as bodies),
and when the policy is conservative the unseen voxels (`unseen`: unknown, those against
CAD surfaces too, but not the voxels the robot's own geometry touches at the observation
pose (`robot_cleared`: its surface passes through them or their centre lies inside it,
found exactly; it is there, so nothing else is, and its start stays valid), nor annotated
free regions), all grown by the safety margin. No voxel beyond the robot's
body is cleared: the rest of its shadow is unknown like any other unseen space, an obstacle
to the conservative policy until a camera sees it. Annotated keep-out zones and sketched
obstacles join the CAD bodies.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh
from scipy import ndimage

from robots.bodies import Body, bvh, env_body, environment_bodies
from robots.cell import Annotation, Cell, DepthSensor
from robots.collision import CollisionWorld
from robots.robot import Robot
from robots.statecheck import inside_mesh
from robots.voxels import VoxelField

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
# A return within this many noise standard deviations of the CAD-predicted depth is CAD's
# own surface: at 5 σ a noise-only return is called unexplained about once in two million
# rays, while anything standing 5 σ (1 cm at 2 mm noise) off a CAD surface is seen.
EXPLAINED_SIGMAS = 5.0
FUSE_CHUNK = 1 << 19  # ray samples fused at once (bounds the arrays, 12 MB of points)
EXPLAINED_FLOOR = 1e-3  # m: a noiseless camera still differs from CAD by float rounding
# A free ray sample this close to a voxel's centre (per axis, in voxels) lies within 0.22
# voxel (4.3 mm at 2 cm) of it: a voxel beside a return is then free, its centre inside
# something real only if a surface passes that near it unseen. Without this the rule "beside
# a return: unknown" grew every sensed object by a voxel and hid goals 2-4 cm from clutter
# for good (bench_views); 16 clutter scenes, all cameras: no free centre inside anything.
CENTRE_BAND = 0.125
# m: a voxel the robot's surface comes this near is one it touches (`robot_cleared`). The
# compiled checker counts contact within its margin (robots.statecheck.MARGIN, 0.1 mm), and
# a cylinder's or sphere's mesh lies inside the shape by up to 0.5 % of its radius: without
# this, a start whose surface happened to pass within 0.1 mm of an unseen voxel was in
# collision with it, and could not move at all.
ROBOT_PAD = 5e-4
END_SAMPLES = 8  # samples over the last voxel's length of a ray that ends on the robot


def sample_steps(near: float, far: float, size: float) -> np.ndarray:
    """The distances along a camera ray that fusion samples (every half voxel over the
    sensor's range): one ray model, fusion's and the view model's (robots.nbv)."""
    return np.arange(near, far, size / 2)


@dataclass(frozen=True)
class DepthImage:
    """One depth view as a camera returns it, per pixel ray: the depth of its first return
    (noise included; inf where none lies within range), whether that return is on the robot,
    the depth CAD predicts along the ray (inf where it predicts nothing), and the depth the
    robot's own model predicts there at the configuration it was captured at (its
    kinematics, known like CAD; inf where the ray misses the robot)."""

    sensor: DepthSensor
    origin: np.ndarray  # (3,): the camera's optical centre
    directions: np.ndarray  # (N, 3) unit
    depth: np.ndarray  # (N,)
    on_robot: np.ndarray  # (N,) bool
    expected: np.ndarray  # (N,)
    robot_depth: np.ndarray  # (N,)
    label: str = ""  # the stop the view was taken at, for its name


@dataclass
class Observation:
    """Evidence per voxel, fused over every view so far."""

    origin: np.ndarray
    size: float
    shape: tuple[int, int, int]
    free_hits: np.ndarray = field(init=False)
    occupied_hits: np.ndarray = field(init=False)
    unexplained_hits: np.ndarray = field(init=False)  # returns CAD's depth does not predict
    centre_hits: np.ndarray = field(init=False)  # free ray samples at a voxel's very centre
    views: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.free_hits = np.zeros(self.shape, dtype=np.int32)
        self.occupied_hits = np.zeros(self.shape, dtype=np.int32)
        self.unexplained_hits = np.zeros(self.shape, dtype=np.int32)
        self.centre_hits = np.zeros(self.shape, dtype=np.int32)

    @classmethod
    def for_cell(cls, cell: Cell) -> Observation:
        space = cell.unknown_space
        lo, hi = _bounds(cell)
        nx, ny, nz = (int(n) for n in np.ceil((hi - lo) / space.voxel_size))
        return cls(origin=lo, size=space.voxel_size, shape=(nx, ny, nz))

    @property
    def state(self) -> np.ndarray:
        """Occupied where any return landed; free where rays passed and no return landed in or
        beside the voxel (a voxel beside a return may straddle the surface), or beside one
        where a ray passed its centre; else unknown."""
        occupied = self.occupied_hits > 0
        out = np.full(self.shape, UNKNOWN, dtype=np.uint8)
        out[(self.free_hits > 0) & ~ndimage.binary_dilation(occupied)] = FREE
        out[self.centre_hits > 0] = FREE
        out[occupied] = OCCUPIED
        return out

    def index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Voxel indices of world points, and which points fall inside the grid."""
        ijk = np.floor((points - self.origin) / self.size).astype(int)
        inside = np.all((ijk >= 0) & (ijk < np.array(self.shape)), axis=1)
        return ijk, inside

    def integrate(self, *images: DepthImage) -> None:
        """Fuse depth images, one view each."""
        for image in images:
            self._fuse(image)

    def _fuse(self, image: DepthImage) -> None:
        """Count one image's free samples and returns (module docstring) into the grid."""
        sensor = image.sensor
        origin, directions, depth = image.origin, image.directions.reshape(-1, 3), image.depth
        near, far = sensor.range
        hit = np.isfinite(depth) & (depth >= near)
        too_close = np.isfinite(depth) & (depth < near)  # no reading at all, like a real camera
        reach = np.where(hit, depth - self.size / 2, np.where(too_close, 0.0, far)).reshape(-1)
        # A ray that ends on the robot ends on a surface its own model knows: free up to it.
        on_robot = hit & image.on_robot & np.isfinite(image.robot_depth)
        reach[on_robot] = image.robot_depth[on_robot] - ROBOT_PAD
        steps = sample_steps(near, far, self.size)
        # Per ray the samples (steps) before its reach, only those about the grid: a camera
        # a metre off it would sample as much outside as in.
        first, last = self._within(origin, directions, steps)
        last = np.minimum(last, np.searchsorted(steps, reach, side="left"))  # those s < reach
        counts = np.maximum(last - first, 0)
        ray = np.repeat(np.arange(len(directions)), counts)
        begins = np.cumsum(counts) - counts  # each ray's first sample among all
        step = np.arange(int(counts.sum())) + np.repeat(first - begins, counts)
        free, centres = [], []
        for a in range(0, len(ray), FUSE_CHUNK):
            chunk = slice(a, a + FUSE_CHUNK)
            flat, central = self._sampled(origin, directions, steps[step[chunk]], ray[chunk])
            free.append(flat)
            centres.append(flat[central])
        # Its last voxel's length before the robot's surface finely: the voxel just in front
        # of the robot is cleared wherever the ray crosses it (half-voxel steps skip a short
        # crossing), as the view model (robots.nbv) expects of a ray reaching the robot.
        ends = np.flatnonzero(on_robot)
        back = reach[ends, None] - np.arange(END_SAMPLES) * (self.size / END_SAMPLES)
        keep = back >= near
        flat, central = self._sampled(
            origin, directions, back[keep], np.repeat(ends, END_SAMPLES)[keep.ravel()]
        )
        free.append(flat)
        centres.append(flat[central])
        self._add(self.free_hits, free)
        self._add(self.centre_hits, centres)
        occupied = hit & ~image.on_robot
        points = origin + depth[occupied, None] * directions[occupied]
        self._add(self.occupied_hits, [self._flat(points)[0]])
        tolerance = max(EXPLAINED_SIGMAS * sensor.noise_std, EXPLAINED_FLOOR)
        with np.errstate(invalid="ignore"):  # inf - inf: neither sees anything
            unexplained = occupied & ~(np.abs(depth - image.expected) <= tolerance)
        points = origin + depth[unexplained, None] * directions[unexplained]
        self._add(self.unexplained_hits, [self._flat(points)[0]])
        self.views.append(f"{sensor.name}@{image.label}" if image.label else sensor.name)

    def _within(
        self, origin: np.ndarray, directions: np.ndarray, steps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per ray, the first and one past the last index of ``steps`` (distances along it)
        whose sample may lie in the grid: the ray's span through the grid's box, a step wider
        at each end (which samples lie inside is `_flat`'s to say)."""
        lo, hi = self.origin, self.origin + np.array(self.shape) * self.size
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lo - origin) / directions, (hi - origin) / directions
        inside = (origin >= lo) & (origin <= hi)  # an axis the ray runs parallel to
        a = np.where(directions == 0, np.where(inside, -np.inf, np.inf), a)
        b = np.where(directions == 0, np.where(inside, np.inf, -np.inf), b)
        enter = np.minimum(a, b).max(axis=1)
        leave = np.maximum(a, b).min(axis=1)
        step = steps[1] - steps[0] if len(steps) > 1 else self.size
        first = np.searchsorted(steps, enter - step, side="left")
        last = np.searchsorted(steps, leave + step, side="right")
        return first, np.where(leave >= enter, last, first)

    def _sampled(
        self, origin: np.ndarray, directions: np.ndarray, distances: np.ndarray, ray: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """`_flat` of the points ``distances`` along the rays ``ray`` (indices into
        ``directions``), an axis at a time (the same arithmetic: the same voxels, faster on
        the million samples of an image than rows of three)."""
        flat = np.zeros(len(ray), dtype=np.int64)
        inside = np.ones(len(ray), dtype=bool)
        central = np.ones(len(ray), dtype=bool)
        for axis, n in enumerate(self.shape):
            point = origin[axis] + distances * directions[ray, axis]
            scaled = (point - self.origin[axis]) / self.size
            inside &= (scaled >= 0) & (scaled < n)
            cell = np.floor(scaled)
            central &= np.abs(scaled - cell - 0.5) < CENTRE_BAND
            flat = flat * n + cell.astype(np.int64)
        return flat[inside], central[inside]

    def _flat(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat voxel indices of the points inside the grid, and which of those lie near
        their voxel's centre (within CENTRE_BAND per axis)."""
        scaled = (points - self.origin) / self.size  # as ``index``: 0 <= x < n iff its floor is
        scaled = scaled[((scaled >= 0) & (scaled < self.shape)).all(axis=1)]
        ijk = np.floor(scaled)
        central = (np.abs(scaled - ijk - 0.5) < CENTRE_BAND).all(axis=1)
        return np.ravel_multi_index(tuple(ijk.astype(int).T), self.shape), central

    def _add(self, counts: np.ndarray, flats: list[np.ndarray]) -> None:
        """Add one count per flat index to ``counts``."""
        if flats:
            added = np.bincount(np.concatenate(flats), minlength=counts.size)
            counts += added.reshape(self.shape).astype(counts.dtype)


@dataclass(frozen=True)
class ObservedModel:
    """The planner's view: exact bodies plus voxel obstacles."""

    bodies: list[Body]
    voxels: list[VoxelField]
    policy: str

    def world(self, robot: Robot, cell: Cell, tool: str) -> CollisionWorld:
        return CollisionWorld(robot, tool, self.bodies, cell, voxels=self.voxels)


def observed_model(
    cell: Cell,
    observation: Observation,
    robot_at_observation: list[trimesh.Trimesh],
    policy: str | None = None,
    annotations: list[Annotation] | None = None,
    unknown: np.ndarray | None = None,
) -> ObservedModel:
    """CAD bodies, annotations, and the voxels the policy turns into obstacles.
    ``robot_at_observation``: the robot's meshes where it stood for the views, and wherever
    else it is known to have been since (nothing moves in the cell): its volume is free.
    ``unknown``: `unseen` of the same arguments where the caller has it already."""
    policy = policy or cell.unknown_space.policy
    annotations = cell.annotations if annotations is None else annotations
    bodies = environment_bodies(cell)
    declared = _rasterize([_placed_mesh(a) for a in annotations if a.kind == "free"], observation)
    grow = int(np.ceil(cell.unknown_space.margin / observation.size))
    beside_cad = ndimage.binary_dilation(cad_mask(cell, observation, bodies))
    fields = []
    kinds = [("voxels:occupied", (observation.unexplained_hits > 0) & ~declared)]
    if policy == "conservative":
        if unknown is None:
            unknown = unseen(cell, observation, robot_at_observation, annotations, bodies)
        kinds.append(("voxels:unknown", unknown))
    for name, mask in kinds:
        if grow:
            mask = mask | (ndimage.binary_dilation(mask, iterations=grow) & ~beside_cad)
        fields.append(VoxelField(name, mask, observation.origin, observation.size))
    bodies += [
        env_body(f"{a.kind}:{a.name}", a.geometry, a.pose.matrix())
        for a in annotations
        if a.kind != "free"
    ]
    return ObservedModel(bodies, fields, policy)


def unseen(
    cell: Cell,
    observation: Observation,
    robot_at_observation: list[trimesh.Trimesh],
    annotations: list[Annotation] | None = None,
    bodies: list[Body] | None = None,
) -> np.ndarray:
    """The voxels nothing the planner knows clears: no ray passed them (or only beside a
    return and not through their centre), the robot's own volume did not fill them
    (`robot_cleared`), no annotation declares them free, and they are not wholly inside CAD.
    The conservative policy's unknown obstacles, before the safety margin grows them; what a
    view is chosen to reveal. Voxels against a CAD surface count too (until 2026-12-23 they
    did not, as if rays could never carve them: those a ray passed beside CAD's explained
    returns are seen, `centre_only`; the rest, a table top in the arm's shadow, are as
    unseen as any space). Inside a voxel whose CAD surface a camera saw, what stands less
    than ``EXPLAINED_SIGMAS`` noise deviations (1 cm at 2 mm) off it is not told from CAD.
    ``bodies``: the cell's environment bodies where the caller has them (`cad_mask`)."""
    annotations = cell.annotations if annotations is None else annotations
    cad_voxels = cad_mask(cell, observation, bodies)
    # Seen-through voxels are unknown only for touching a return (see Observation.state);
    # beside returns that CAD explains, and no other, they are free.
    seen_beside_cad = (observation.free_hits > 0) & ~centre_only(observation, cad_voxels)
    inside_cad = ndimage.binary_erosion(cad_voxels, border_value=1)
    declared = _rasterize([_placed_mesh(a) for a in annotations if a.kind == "free"], observation)
    cleared = robot_cleared(robot_at_observation, observation) | declared
    return (observation.state == UNKNOWN) & ~inside_cad & ~cleared & ~seen_beside_cad


def centre_only(observation: Observation, cad_voxels: np.ndarray) -> np.ndarray:
    """The voxels a ray's free sample does not reveal: beside a return (they may straddle its
    surface) but for those within two voxels of CAD (``cad_voxels``) and beside no
    unexplained return (CAD's own surfaces, which the model holds exactly). Only a ray
    through their very centre (CENTRE_BAND) frees them, and pixel rays seldom pass so near:
    what a view is expected to reveal (robots.nbv) leaves them out, as fusion does."""
    explained = ndimage.binary_dilation(cad_voxels, iterations=2) & ~ndimage.binary_dilation(
        observation.unexplained_hits > 0
    )
    return ndimage.binary_dilation(observation.occupied_hits > 0) & ~explained


_CAD_MASKS: dict[tuple, np.ndarray] = {}
_ROBOT_MASKS: dict[tuple, np.ndarray] = {}


def robot_cleared(meshes: list[trimesh.Trimesh], observation: Observation) -> np.ndarray:
    """The voxels the robot's own geometry touches at its observation pose, exactly (surface
    through them or within ``ROBOT_PAD`` of them, or centre inside, `_rasterize` with
    ``exact``): it is there, so nothing else is. No voxel beyond its body: unseen space a
    millimetre off it stays unknown (computed once per pose and grid; every view rebuilds
    the model)."""
    key = (
        tuple(observation.origin.tolist()),
        observation.size,
        observation.shape,
        _mesh_key(*meshes),
    )
    if key not in _ROBOT_MASKS:
        if len(_ROBOT_MASKS) >= 8:
            _ROBOT_MASKS.pop(next(iter(_ROBOT_MASKS)))
        _ROBOT_MASKS[key] = _rasterize(meshes, observation, exact=True)
    return _ROBOT_MASKS[key]


def cad_mask(cell: Cell, observation: Observation, bodies: list[Body] | None = None) -> np.ndarray:
    """The voxels CAD bodies touch, computed once per cell geometry and grid (a model is
    rebuilt after every view; the CAD does not move). ``bodies``: the cell's environment
    bodies where the caller has them (building them builds their collision geometry)."""
    bodies = environment_bodies(cell) if bodies is None else bodies
    key = (
        tuple(observation.origin.tolist()),
        observation.size,
        observation.shape,
        tuple((b.name, _mesh_key(b.mesh), b.placement.tobytes()) for b in bodies),
    )
    if key not in _CAD_MASKS:
        if len(_CAD_MASKS) >= 8:
            _CAD_MASKS.pop(next(iter(_CAD_MASKS)))
        cad = [b.mesh.copy().apply_transform(b.placement) for b in bodies]
        _CAD_MASKS[key] = _rasterize(cad, observation)
    return _CAD_MASKS[key]


def _mesh_key(*meshes: trimesh.Trimesh) -> str:
    """A digest of meshes' vertices and faces: a cache key (trimesh's own identifier hash
    computes the meshes' moments, 2 ms a body, and every view's rebuild asks)."""
    digest = hashlib.sha1()
    for m in meshes:
        digest.update(m.vertices.tobytes())
        digest.update(m.faces.tobytes())
    return digest.hexdigest()


def _placed_mesh(a: Annotation) -> trimesh.Trimesh:
    return a.geometry.mesh().apply_transform(a.pose.matrix())


def _rasterize(
    meshes: list[trimesh.Trimesh], observation: Observation, exact: bool = False
) -> np.ndarray:
    """Voxels a (watertight) mesh touches: its surface passes through them, or their centre
    lies inside it. Thin shapes (a 1 cm plate in 2 cm voxels) are caught by the surface.
    The surface is found by sampling it (about 36 points per voxel face's area), which can
    miss a voxel the surface only grazes, and "inside" by a ray test, which a ray along a
    mesh's edge can fool at grid-aligned centres. With ``exact`` every voxel beside one found
    is tested against the mesh's triangles as a box (python-fcl, within ``ROBOT_PAD``), so
    none is missed, and a voxel the surface's voxels enclose is inside also where most of
    three ray tests a hair from its centre say so (`_enclosed`; one test alone missed one in
    the UR5's forearm). Every inside test is `robots.statecheck.inside_mesh` (winding numbers
    along three fixed rays, the compiled checker's own test)."""
    out = np.zeros(observation.shape, dtype=bool)
    shape = np.array(observation.shape)
    spacing = observation.size / 3
    for m in meshes:
        surface = np.zeros(observation.shape, dtype=bool)
        count = int(np.ceil(m.area / spacing**2))
        points = np.vstack(
            [
                m.vertices,
                trimesh.sample.sample_surface(m, 4 * count, seed=0)[0],
            ]
        )
        ijk, inside = observation.index(points)
        surface[tuple(ijk[inside].T)] = True
        lo = np.clip(
            np.floor((m.bounds[0] - observation.origin) / observation.size).astype(int), 0, shape
        )
        hi = np.clip(
            np.ceil((m.bounds[1] - observation.origin) / observation.size).astype(int), 0, shape
        )
        out |= surface
        if np.any(hi <= lo):
            continue
        if exact:
            surface |= _grazed(m, surface, observation, ROBOT_PAD)
            out |= surface | _enclosed(m, surface, observation)
        ijk = np.stack(
            np.meshgrid(*(np.arange(a, b) for a, b in zip(lo, hi, strict=True)), indexing="ij"), -1
        )
        ijk = ijk.reshape(-1, 3)
        centres = observation.origin + (ijk + 0.5) * observation.size
        inside = inside_mesh(m, centres)
        out[tuple(ijk[inside].T)] = True
    return out


def _enclosed(m: trimesh.Trimesh, surface: np.ndarray, observation: Observation) -> np.ndarray:
    """Voxels the surface's voxels enclose (face-connected: a way out crosses the surface)
    whose centre lies inside the mesh by the vote of three points a hair apart."""
    holes = np.argwhere(ndimage.binary_fill_holes(surface) & ~surface)
    out = np.zeros_like(surface)
    if not len(holes):
        return out
    centres = observation.origin + (holes + 0.5) * observation.size
    nudge = (
        1e-4
        * observation.size
        * np.array([[0.0, 0.0, 0.0], [0.31, 0.53, 0.79], [-0.61, 0.37, -0.7]])
    )
    votes = sum(inside_mesh(m, centres + d).astype(int) for d in nudge)
    out[tuple(holes[votes >= 2].T)] = True
    return out


def _grazed(
    m: trimesh.Trimesh, touched: np.ndarray, observation: Observation, pad: float
) -> np.ndarray:
    """Voxels next to ``touched`` (26-neighbours) that the mesh's surface passes through or
    comes within ``pad`` of: a surface is connected, so a voxel sampling missed is beside one
    it found."""
    shape = np.array(observation.shape)
    lo = np.clip(np.floor((m.bounds[0] - pad - observation.origin) / observation.size), 0, shape)
    hi = np.clip(np.ceil((m.bounds[1] + pad - observation.origin) / observation.size), 0, shape)
    lo, hi = lo.astype(int), hi.astype(int)
    shell = ndimage.binary_dilation(touched, structure=np.ones((3, 3, 3), dtype=bool))
    box = np.zeros_like(touched)
    box[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = True
    candidates = np.argwhere(shell & ~touched & box)
    out = np.zeros_like(touched)
    if not len(candidates):
        return out
    mesh = fcl.CollisionObject(bvh(m), fcl.Transform())
    side = observation.size + 2 * pad
    cube = fcl.Box(side, side, side)
    request = fcl.CollisionRequest()
    for ijk in candidates:
        centre = observation.origin + (ijk + 0.5) * observation.size
        voxel = fcl.CollisionObject(cube, fcl.Transform(centre))
        if fcl.collide(voxel, mesh, request, fcl.CollisionResult()):
            out[tuple(ijk)] = True
    return out


def _bounds(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    b = cell.unknown_space.bounds
    if b is None:
        raise ValueError(f"{cell.name}: unknown_space.bounds is needed to model sensed space")
    return np.asarray(b.min, dtype=float), np.asarray(b.max, dtype=float)
