"""The bridge from part files (robots/) to sequencing's arrays."""

from __future__ import annotations

import numpy as np

from robots.cell import Part
from sequencing.tasks import TaskSet


def _relations(part: Part) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge adjacency, edge weights and corner adjacency, made symmetric (a pair listed on
    one side only counts for both; the cell checks say where two listings disagree)."""
    index = {t.id: i for i, t in enumerate(part.tasks)}
    n = len(part.tasks)
    edge = np.zeros((n, n), dtype=bool)
    weight = np.zeros((n, n))
    corner = np.zeros((n, n), dtype=bool)
    for j, t in enumerate(part.tasks):
        for nb in t.neighbors:
            k = index[nb.id]
            if nb.kind == "corner":
                corner[j, k] = corner[k, j] = True
            else:
                edge[j, k] = edge[k, j] = True
                weight[j, k] = weight[k, j] = nb.weight
    return edge, weight, corner & ~edge


def part_taskset(
    part: Part, joint_cost: np.ndarray | None = None, reachable: np.ndarray | None = None
) -> TaskSet:
    """A part's tasks as a TaskSet: neighbours made symmetric, ``after`` as precedence edges.

    Numeric attributes become sequencing attributes, NaN (missing: features over it off) at
    tasks that lack one; string attributes become categories ("" where missing). Edge
    weights and corner neighbours are passed on only where the part file gives them.
    """
    tasks = part.tasks
    index = {t.id: i for i, t in enumerate(tasks)}
    n = len(tasks)
    precedence = np.zeros((n, n), dtype=bool)
    for j, t in enumerate(tasks):
        for before in t.after:
            precedence[index[before], j] = True
    edge, weight, corner = _relations(part)
    names = sorted({name for t in tasks for name in t.attributes})
    numeric = [x for x in names if any(isinstance(t.attributes.get(x), float) for t in tasks)]
    labels = [x for x in names if x not in numeric]
    return TaskSet(
        part_id=part.id,
        ids=tuple(index),
        positions=np.array([t.position for t in tasks]),
        normals=np.array([t.normal for t in tasks]),
        tools=tuple(t.tool for t in tasks),
        kinds=tuple(t.kind for t in tasks),
        adjacency=edge,
        precedence=precedence,
        attributes={x: np.array([_number(t.attributes.get(x)) for t in tasks]) for x in numeric},
        categories={x: tuple(_label(t.attributes.get(x)) for t in tasks) for x in labels},
        joint_cost=joint_cost,
        reachable=reachable,
        edge_weight=weight if np.any(weight[edge] != 1.0) else None,
        corner_adjacency=corner if corner.any() else None,
    )


def _number(value: float | str | None) -> float:
    return value if isinstance(value, float) else np.nan


def _label(value: float | str | None) -> str:
    return value if isinstance(value, str) else ""
