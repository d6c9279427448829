"""Generated part families for the rule benchmark, unlike the shipped plates and molds.

- `layup_mold`: composite layup molds: a grid of drape regions with a ragged outline on a
  random doubly curved surface, each region carrying curvature, area fraction, shape
  complexity, height, corner-neighbour count and its ply-book grid index; region adjacency,
  pad or roller by curvature, and a few "drape the steeper region first" precedences.
- `fastener_panel`: a curved skin panel with holes in irregular clusters (rows, arcs, double
  rows, scatters), one diameter (so one drill) per cluster, tooling holes that come before the
  rest of their cluster, and the stack thickness as hole depth.

Sizes and scales are random per part (0.4–3 m), so per-part scaling matters.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from sequencing.tasks import TaskSet

SIZE_RANGE = (0.4, 3.0)
DIAMETERS_MM = (3.2, 4.0, 4.8, 6.4)


def _connected(keep: np.ndarray) -> bool:
    """Whether the kept cells of a grid form one 4-connected piece."""
    cells = list(zip(*np.nonzero(keep), strict=True))
    seen, queue = {cells[0]}, deque([cells[0]])
    while queue:
        r, c = queue.popleft()
        for nb in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            inside = 0 <= nb[0] < keep.shape[0] and 0 <= nb[1] < keep.shape[1]
            if inside and keep[nb] and nb not in seen:
                seen.add(nb)
                queue.append(nb)
    return len(seen) == len(cells)


def _ragged_grid(rng: np.random.Generator, n: int) -> np.ndarray:
    """A rows × cols mask of exactly n cells: a grid with outline cells nibbled away."""
    aspect = rng.uniform(0.5, 1.0)
    cols = int(np.ceil(np.sqrt(1.3 * n / aspect)))
    rows = max(2, int(np.ceil(1.3 * n / cols)))
    keep = np.ones((rows, cols), dtype=bool)
    padded_count = lambda m: np.pad(m, 1).astype(int)  # noqa: E731
    while keep.sum() > n:
        p = padded_count(keep)
        kept_nbrs = p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:]
        outline = np.flatnonzero(keep & (kept_nbrs <= 3))
        cell = np.unravel_index(rng.choice(outline), keep.shape)
        keep[cell] = False
        if not _connected(keep):
            keep[cell] = True
    return keep


def _surface(
    rng: np.random.Generator, length: float, width: float
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """A random mold surface z(x, y): a dome, saddle or ridge plus 1–3 local bumps or pockets."""
    height = rng.uniform(0.05, 0.25) * length
    shape = rng.integers(3)
    bumps = [
        (rng.uniform(-0.4, 0.4) * length, rng.uniform(-0.4, 0.4) * width,
         rng.uniform(0.08, 0.2) * length, rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 0.4) * height)
        for _ in range(rng.integers(1, 4))
    ]  # fmt: skip

    def z(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        u, v = 2 * x / length, 2 * y / width
        base = (1 - 0.5 * (u**2 + v**2), 0.5 + 0.25 * (u**2 - v**2), np.exp(-((v / 0.5) ** 2)))
        out = height * base[shape]
        for bx, by, r, h in bumps:
            out = out + h * np.exp(-((x - bx) ** 2 + (y - by) ** 2) / r**2)
        return out

    return z


def layup_mold(
    rng: np.random.Generator, part_id: str = "mold-gen", n_range: tuple[int, int] = (12, 60)
) -> TaskSet:
    """A layup mold of n_range regions (module docstring); attributes in SI units or counts."""
    n = int(rng.integers(n_range[0], n_range[1] + 1))
    keep = _ragged_grid(rng, n)
    rows, cols = keep.shape
    length = rng.uniform(*SIZE_RANGE)
    width = length * rows / cols * rng.uniform(0.8, 1.2)
    r, c = np.nonzero(keep)
    px, py = length / cols, width / rows
    x = (c + 0.5) * px - length / 2 + rng.normal(0, 0.08 * px, n)
    y = (r + 0.5) * py - width / 2 + rng.normal(0, 0.08 * py, n)
    z_of = _surface(rng, length, width)
    h = 1e-3 * length
    z = z_of(x, y)
    zx, zy = (
        (z_of(x + h, y) - z_of(x - h, y)) / (2 * h),
        (z_of(x, y + h) - z_of(x, y - h)) / (2 * h),
    )
    zxx = (z_of(x + h, y) - 2 * z + z_of(x - h, y)) / h**2
    zyy = (z_of(x, y + h) - 2 * z + z_of(x, y - h)) / h**2
    slope2 = 1 + zx**2 + zy**2
    curvature = np.abs(zxx + zyy) / (2 * slope2**1.5) * rng.uniform(0.85, 1.15, n)
    normals = np.stack([-zx, -zy, np.ones(n)], axis=1) / np.sqrt(slope2)[:, None]

    grid = -np.ones(keep.shape, dtype=int)
    grid[r, c] = np.arange(n)
    padded = np.pad(grid, 1, constant_values=-1)
    adjacency = np.zeros((n, n), dtype=bool)
    corner_nbrs = np.zeros(n)
    for i, (ri, ci) in enumerate(zip(r + 1, c + 1, strict=True)):
        for j in padded[[ri - 1, ri + 1, ri, ri], [ci, ci, ci - 1, ci + 1]]:
            if j >= 0:
                adjacency[i, j] = adjacency[j, i] = True
        corner_nbrs[i] = (
            padded[[ri - 1, ri - 1, ri + 1, ri + 1], [ci - 1, ci + 1, ci - 1, ci + 1]] >= 0
        ).sum()

    area = px * py * np.sqrt(slope2) * rng.uniform(0.8, 1.2, n)
    outline = 4 - adjacency.sum(axis=1)
    complexity = np.clip(
        0.4 * curvature / curvature.max() + 0.15 * outline + rng.uniform(0, 0.2, n), 0, 1
    )
    tools = np.where(curvature > np.quantile(curvature, rng.uniform(0.5, 0.75)), "pad", "roller")
    precedence = np.zeros((n, n), dtype=bool)
    pairs = np.argwhere(np.triu(adjacency))
    for i, j in pairs[rng.choice(len(pairs), size=rng.integers(0, 4), replace=False)]:
        first, then = (i, j) if curvature[i] > curvature[j] else (j, i)
        precedence[first, then] = True
    return TaskSet(
        part_id=part_id,
        ids=tuple(f"r{k:02d}" for k in range(n)),
        positions=np.stack([x, y, z], axis=1),
        normals=normals,
        tools=tuple(str(t) for t in tools),
        kinds=("drape",) * n,
        adjacency=adjacency,
        precedence=precedence,
        attributes={
            "curvature": curvature,
            "area_fraction": area / area.sum(),
            "complexity": complexity,
            "height": z,
            "corner_neighbours": corner_nbrs,
            "grid_index": (r * cols + c).astype(float),
        },
    )


def _cluster(rng: np.random.Generator, count: int, pitch: float) -> np.ndarray:
    """(count, 2) hole offsets in one pattern: a row, a double row, an arc or a scatter."""
    pattern = rng.integers(4)
    k = np.arange(count)
    if pattern == 0:
        local = np.stack([k * pitch, np.zeros(count)], axis=1)
    elif pattern == 1:
        local = np.stack([(k // 2) * pitch, (k % 2) * pitch], axis=1)
    elif pattern == 2:
        radius = pitch * count / rng.uniform(1.5, 3.0)
        angle = k * pitch / radius
        local = np.stack([radius * np.sin(angle), radius * (1 - np.cos(angle))], axis=1)
    else:
        local = np.zeros((0, 2))
        while len(local) < count:  # dart throwing: no two holes closer than one pitch
            cand = rng.uniform(0, pitch * np.sqrt(2.5 * count), 2)
            if len(local) == 0 or np.linalg.norm(local - cand, axis=1).min() >= pitch:
                local = np.vstack([local, cand])
    turn = rng.uniform(0, np.pi)
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    local = local - local.mean(axis=0)
    return local @ rot.T + rng.normal(0, 0.03 * pitch, local.shape)


def _place_clusters(
    rng: np.random.Generator,
    counts: np.ndarray,
    diameters: np.ndarray,
    length: float,
    width: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) hole positions and (n,) the cluster of each: clusters of `counts` holes, drawn
    at scale (fastener pitch 4-6 diameters on a 0.5 m panel), clear of each other where the
    panel has room."""
    pieces, labels = [], []
    placed: list[tuple[np.ndarray, float]] = []  # (centre, radius) of the clusters so far
    for ci, count in enumerate(counts):
        pitch = rng.uniform(4, 6) * diameters[ci] * 1e-3 * length / 0.5
        local = _cluster(rng, int(count), pitch)
        reach = np.linalg.norm(local, axis=1).max() + pitch
        for _ in range(200):
            centre = rng.uniform([-0.5 * length, -0.5 * width], [0.5 * length, 0.5 * width])
            if all(np.linalg.norm(centre - c) > reach + r for c, r in placed):
                break
        placed.append((centre, reach))
        pieces.append(centre + local)
        labels += [ci] * int(count)
    return np.vstack(pieces), np.array(labels)


def fastener_panel(
    rng: np.random.Generator, part_id: str = "panel-gen", n_range: tuple[int, int] = (12, 60)
) -> TaskSet:
    """A fastener panel of n_range holes (module docstring); diameter and depth in mm."""
    n = int(rng.integers(n_range[0], n_range[1] + 1))
    length = rng.uniform(*SIZE_RANGE)
    width = length * rng.uniform(0.3, 0.8)
    n_clusters = int(rng.integers(3, min(7, n // 3) + 1))
    counts = 3 + rng.multinomial(n - 3 * n_clusters, np.ones(n_clusters) / n_clusters)
    diameters = rng.choice(DIAMETERS_MM, size=n_clusters)
    diameters[:2] = rng.choice(DIAMETERS_MM, size=2, replace=False)
    xy, cluster = _place_clusters(rng, counts, diameters, length, width)
    radius = rng.uniform(1.5, 4.0) * width
    z = radius - np.sqrt(radius**2 - xy[:, 1] ** 2)
    normals = np.stack([np.zeros(n), -xy[:, 1], radius - z], axis=1) / radius
    diameter = diameters[cluster]

    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    np.fill_diagonal(dist, np.inf)
    same = cluster[:, None] == cluster[None]
    pitch_of = np.array([dist[i][same[i]].min() for i in range(n)])
    adjacency = same & (dist < 1.6 * np.maximum(pitch_of[:, None], pitch_of[None]))
    for ci in range(n_clusters):  # each cluster touches its nearest other cluster once
        inside = cluster == ci
        sub = np.where(inside[:, None] & ~inside[None], dist, np.inf)
        i, j = np.unravel_index(np.argmin(sub), sub.shape)
        adjacency[i, j] = adjacency[j, i] = True

    kinds = np.full(n, "drill", dtype=object)
    precedence = np.zeros((n, n), dtype=bool)
    for ci in rng.choice(n_clusters, size=rng.integers(1, 3), replace=False):
        members = np.flatnonzero(cluster == ci)
        tooling = members[rng.integers(len(members))]
        kinds[tooling] = "tooling"
        precedence[tooling, members[members != tooling]] = True
    depth = 2.0 + 3.0 * (xy[:, 0] / length + 0.5) + rng.choice([0.0, 1.6, 3.2], n_clusters)[cluster]
    return TaskSet(
        part_id=part_id,
        ids=tuple(f"h{k:02d}" for k in range(n)),
        positions=np.column_stack([xy, z]),
        normals=normals,
        tools=tuple(f"drill-{d:g}" for d in diameter),
        kinds=tuple(str(k) for k in kinds),
        adjacency=adjacency,
        precedence=precedence,
        attributes={"diameter": diameter, "depth": depth},
    )
