"""Candidate features built from what the parts carry, for the automatic choice in training.

Every numeric attribute and every built-in geometric quantity that varies on some part
gives the quantity families (early/late, change from the last task, rank among the tasks
that may come next and among the frontier, first-task value); numeric attributes also give
the done-set and neighbour comparisons. Categorical attributes give same-as-last features,
and each tool an early/late feature (which tool group comes first).
Structure features come in where the parts support them: adjacency (neighbour, frontier,
done-neighbour share), edge weights, corner neighbours, rows and columns on grid-like parts,
joint-space travel where every part has a joint cost matrix.

Two quantities equal on every part (say an attribute `height` and the part-frame `@z`) are
one candidate: the attribute is kept.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sequencing.quantities import GEOMETRIC, GRID_QUANTITIES, is_grid, quantity
from sequencing.tasks import TaskSet

QUANTITY_FAMILIES = ("attr", "attr_change", "rank", "first", "value")
# Columns for the ranker alone (its band keys and trees), kept out of the step model's L1
# choice: offered there, value:<q> cut two shipped plates' cross-validated next-task accuracy
# to nearest neighbour's (tests/test_learning_cli.py).
RANKER_ONLY = ("value",)
ADJACENCY_FAMILIES = ("frontier_rank",)
ATTRIBUTE_FAMILIES = (
    "vs_done_mean",
    "vs_done_max",
    "vs_done_min",
    "vs_rest_mean",
    "vs_rest_max",
    "vs_rest_min",
)


def ranker_only(name: str) -> bool:
    """Whether a candidate feature is the ranker's alone (`RANKER_ONLY`)."""
    return name.partition(":")[0] in RANKER_ONLY


def _varies(values: np.ndarray) -> bool:
    finite = values[np.isfinite(values)]
    return finite.size > 1 and bool(np.ptp(finite) > 0)


def _same_everywhere(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return all(np.allclose(x, y, equal_nan=True) for x, y in zip(a, b, strict=True))


def candidate_quantities(tasksets: Sequence[TaskSet]) -> list[str]:
    """Quantities that vary on some part, attributes (sorted) first, duplicates dropped."""
    attributes = sorted({name for ts in tasksets for name in ts.attributes})
    kept: list[str] = []
    seen: list[list[np.ndarray]] = []
    for name in [*attributes, *GEOMETRIC]:
        if name in GRID_QUANTITIES:
            # named, not offered: offered on grid-like parts, the feature choice took them on
            # two shipped plates' 8 demos and cross-validated next-task accuracy fell from
            # 0.53 to 0.42, below nearest neighbour's 0.46 (tests/test_learning_cli.py)
            continue
        values = [quantity(ts, name) for ts in tasksets]
        if not any(_varies(v) for v in values):
            continue
        if any(_same_everywhere(values, other) for other in seen):
            continue
        kept.append(name)
        seen.append(values)
    return kept


def _structure(tasksets: Sequence[TaskSet]) -> list[str]:
    def some(test: Callable[[TaskSet], object]) -> bool:  # the test's truth value counts
        return any(test(ts) for ts in tasksets)

    names = ["travel", "dist_to_done", "dist_to_centroid", "axis_sweep"]
    if some(lambda ts: len(set(ts.tools)) > 1):
        names.append("tool_change")
    if some(lambda ts: len(set(ts.kinds)) > 1):
        names.append("kind_change")
    if some(lambda ts: _varies(ts.normals[:, 0]) or _varies(ts.normals[:, 1])):
        names.append("approach_change")
    if some(lambda ts: _varies(ts.positions[:, 2])):
        names.append("height_change")
    if some(lambda ts: ts.adjacency.any()):
        names += ["is_neighbour", "on_frontier", "nbr_done_frac"]
    if some(lambda ts: ts.edge_weight is not None and _varies(ts.edge_weight[ts.adjacency])):
        names += ["edge_weight", "edge_done_share"]
    if some(lambda ts: ts.corner_neighbours.any()):
        names += ["is_corner_neighbour", "corner_done_frac"]
    if some(lambda ts: is_grid(ts.positions, 1)):
        names.append("row_change")
    if some(lambda ts: is_grid(ts.positions, 0)):
        names.append("col_change")
    if all(ts.joint_cost is not None for ts in tasksets):
        names.append("joint_travel")
    return names


def candidate_features(tasksets: Sequence[TaskSet]) -> tuple[str, ...]:
    """Every candidate feature the parts support (see the module doc), in a fixed order."""
    if not tasksets:
        return ()
    adjacency = any(ts.adjacency.any() for ts in tasksets)
    names = _structure(tasksets)
    for q in candidate_quantities(tasksets):
        families = QUANTITY_FAMILIES + (ADJACENCY_FAMILIES if adjacency else ())
        if not q.startswith("@"):
            families += ATTRIBUTE_FAMILIES + (("nbr_mean",) if adjacency else ())
        names += [f"{family}:{q}" for family in families]
    if any(len(set(ts.tools)) > 1 for ts in tasksets):
        names += [f"tool_start:{q}" for q in candidate_quantities(tasksets)]
        names += [f"tool_early:{t}" for t in sorted({t for ts in tasksets for t in ts.tools})]
    categories = sorted({name for ts in tasksets for name in ts.categories})
    for name in categories:
        if any(len(set(ts.categories.get(name, ())) - {""}) > 1 for ts in tasksets):
            names.append(f"cat_change:{name}")
    return tuple(names)
