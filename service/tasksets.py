"""The bridge from part files (robots/) to sequencing's arrays."""

from __future__ import annotations

import numpy as np

from robots.cell import Part
from sequencing.tasks import TaskSet


def part_taskset(
    part: Part, joint_cost: np.ndarray | None = None, reachable: np.ndarray | None = None
) -> TaskSet:
    """A part's tasks as a TaskSet: adjacency made symmetric, ``after`` as precedence edges.

    Only attributes every task carries become sequencing attributes: a feature over a value
    some tasks lack has no meaning.
    """
    tasks = part.tasks
    index = {t.id: i for i, t in enumerate(tasks)}
    n = len(tasks)
    adjacency = np.zeros((n, n), dtype=bool)
    precedence = np.zeros((n, n), dtype=bool)
    for j, t in enumerate(tasks):
        for other in t.neighbors:
            adjacency[j, index[other]] = adjacency[index[other], j] = True
        for before in t.after:
            precedence[index[before], j] = True
    shared = set.intersection(*(set(t.attributes) for t in tasks))
    return TaskSet(
        part_id=part.id,
        ids=tuple(index),
        positions=np.array([t.position for t in tasks]),
        normals=np.array([t.normal for t in tasks]),
        tools=tuple(t.tool for t in tasks),
        kinds=tuple(t.kind for t in tasks),
        adjacency=adjacency,
        precedence=precedence,
        attributes={name: np.array([t.attributes[name] for t in tasks]) for name in sorted(shared)},
        joint_cost=joint_cost,
        reachable=reachable,
    )
