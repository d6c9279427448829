"""Synthetic parts for tests, benchmarks and example data: curved plates with hole grids.

Each plate has a random size (so per-part scaling matters), a rotated and jittered grid of
holes, a flange folded up by 20–70° (so normals and heights vary; `curvature` peaks at the
fold), hole diameters that fix the tool, some ream tasks, grid adjacency and optional random
precedence edges.
"""

from __future__ import annotations

import numpy as np

from sequencing.tasks import TaskSet

DIAMETERS_MM = (4.0, 6.0, 8.0)

# A plausible driller's hidden reward over the default features plus hole diameter, for the
# simulated demonstrator that the tests and benchmarks learn from.
HIDDEN_WEIGHTS: dict[str, float] = {
    "travel": -6.0,
    "tool_change": -2.0,
    "kind_change": -0.5,
    "approach_change": -1.0,
    "height_change": -1.0,
    "axis_sweep": 1.0,
    "nbr_done_frac": 1.0,
    "dist_to_done": -2.0,
    "attr:diameter": 1.5,
}


def random_plate(
    rng: np.random.Generator,
    rows: int,
    cols: int,
    part_id: str = "plate",
    precedence_edges: int = 0,
    size_range: tuple[float, float] = (0.2, 2.0),
    joint_cost: bool = False,
    tool_layout: str = "rows",
) -> TaskSet:
    """A rows × cols plate of holes; `precedence_edges` random acyclic precedence pairs.

    tool_layout "rows": each row of holes shares a diameter and kind (drill or ream) and one
    hole in ten differs, as on parts with hole patterns; "random": each hole draws its own,
    a harder case for grouping tasks by tool.
    """
    n = rows * cols
    length = rng.uniform(*size_range)
    width = length * rng.uniform(0.35, 0.65)
    r, c = np.divmod(np.arange(n), cols)
    u = (c + 0.5) / cols - 0.5 + rng.normal(0.0, 0.04 / cols, n)
    v = (r + 0.5) / rows - 0.5 + rng.normal(0.0, 0.04 / rows, n)
    x, y = u * length, v * width
    fold_at = rng.uniform(0.1, 0.3) * length
    fold = rng.uniform(np.radians(20), np.radians(70))
    beyond = x > fold_at
    x_local = np.where(beyond, fold_at + (x - fold_at) * np.cos(fold), x)
    z = np.where(beyond, (x - fold_at) * np.sin(fold), 0.0)
    normals = np.where(beyond[:, None], [-np.sin(fold), 0.0, np.cos(fold)], [0.0, 0.0, 1.0])
    angle = rng.uniform(0, np.pi)
    rot = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    positions = np.stack([x_local, y, z], axis=1) @ rot.T
    normals = normals @ rot.T
    curvature = np.exp(-(((x - fold_at) / (0.1 * length)) ** 2))
    if tool_layout == "rows":
        diameter = rng.choice(DIAMETERS_MM, size=rows)[r]
        ream = (rng.random(rows) < 0.25)[r]
        odd = rng.random(n) < 0.1
        diameter = np.where(odd, rng.choice(DIAMETERS_MM, size=n), diameter)
        ream = np.where(odd, rng.random(n) < 0.25, ream)
    elif tool_layout == "random":
        diameter = rng.choice(DIAMETERS_MM, size=n)
        ream = rng.random(n) < 0.25
    else:
        raise ValueError(f"tool_layout must be 'rows' or 'random', got {tool_layout!r}")
    kinds = np.where(ream, "ream", "drill")
    tools = [f"{k}-{d:g}mm" for k, d in zip(kinds, diameter, strict=True)]
    adjacency = (np.abs(r[:, None] - r[None, :]) + np.abs(c[:, None] - c[None, :])) == 1
    precedence = np.zeros((n, n), dtype=bool)
    rank = rng.permutation(n)
    for _ in range(precedence_edges):
        i, j = rng.choice(n, size=2, replace=False)
        first, then = (i, j) if rank[i] < rank[j] else (j, i)
        precedence[first, then] = True
    cost = None
    if joint_cost:
        delta = np.abs(positions[:, None, :] - positions[None, :, :])
        turn = np.arccos(np.clip(normals @ normals.T, -1, 1))
        cost = delta @ np.array([1.0, 1.5, 3.0]) + 0.2 * turn
    return TaskSet(
        part_id=part_id,
        ids=tuple(f"h{i:03d}" for i in range(n)),
        positions=positions,
        normals=normals,
        tools=tuple(tools),
        kinds=tuple(str(k) for k in kinds),
        adjacency=adjacency,
        precedence=precedence,
        attributes={"diameter": diameter, "curvature": curvature},
        joint_cost=cost,
    )
