"""The order for a part: the exact optimum of the reward where the lattice fits, else beam.

Order invariance: the task list is first put in a canonical order (natural sort of the ids,
so ``h2`` before ``h10``), the search runs on that, and indices are mapped back. The answer
therefore never depends on the order tasks are listed in a part file; among exactly tied
orders the exact pass and the beam keep the one found first in canonical order, and the
returned list ranks equal rewards by shorter travel, then by the ids in natural order.

Exact where computable: the precedence-feasible lattice is enumerated when its set features
and per-layer reward tensors fit `EXACT_BYTES`; then the max-product Held–Karp pass gives the
optimum. Beyond it beam search runs and, for a linear reward, reports an upper bound on the
gap between its best order and the optimum (`gap_bound`).

A model trained to read its demos step by step (`decoding`) puts its step model's greedy
order first, the best whole orders after it; the gap is then that order's. On a part the
expert's answers are about, the best order they rank comes first (`answered`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sequencing import decoding as decodings
from sequencing.beam import BeamResult, ScoredOrder, beam_search, excluded, future_bound
from sequencing.features import PartFeatures, split_name
from sequencing.lattice import LatticeTooLarge
from sequencing.model import Model
from sequencing.rewards import LinearReward, values
from sequencing.rollout import order_features
from sequencing.softdp import best_order, compile_exact
from sequencing.start import start_task
from sequencing.tasks import TaskSet

EXACT_BYTES = 512 * 2**20  # memory the exact pass may use
TIE = 1e-9  # relative reward difference below which two orders are tied


@dataclass(frozen=True, eq=False)
class SequenceResult:
    orders: list[ScoredOrder]  # best first
    method: str  # "exact" (the optimum), "beam", or "steps" (the step model's greedy order)
    gap_bound: float | None  # optimum minus the first order's reward ≤ this (None: unknown)
    unreachable: tuple[str, ...]
    blocked: tuple[str, ...]


def _natural_key(task_id: str) -> list[object]:
    """Natural order, "h2" before "h10": the split's odd pieces are the runs of decimal
    digits, compared as numbers by their length without leading zeros, then their text (not
    int(), which refuses more than 4,300 digits; nor str.isdigit(), which passes "²")."""
    pieces = re.split(r"(\d+)", task_id)
    return [(len(p.lstrip("0")), p.lstrip("0")) if k % 2 else p for k, p in enumerate(pieces)]


def permuted(taskset: TaskSet, perm: np.ndarray) -> TaskSet:
    """The same part with its tasks listed in another order: new task i is old perm[i]."""
    grid = np.ix_(perm, perm)

    def square(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[grid]

    return replace(
        taskset,
        ids=tuple(taskset.ids[i] for i in perm),
        positions=taskset.positions[perm],
        normals=taskset.normals[perm],
        tools=tuple(taskset.tools[i] for i in perm),
        kinds=tuple(taskset.kinds[i] for i in perm),
        adjacency=taskset.adjacency[grid],
        precedence=taskset.precedence[grid],
        attributes={k: v[perm] for k, v in taskset.attributes.items()},
        categories={k: tuple(v[i] for i in perm) for k, v in taskset.categories.items()},
        joint_cost=square(taskset.joint_cost),
        reachable=None if taskset.reachable is None else taskset.reachable[perm],
        edge_weight=square(taskset.edge_weight),
        corner_adjacency=square(taskset.corner_adjacency),
    )


def canonical(taskset: TaskSet) -> tuple[TaskSet, np.ndarray]:
    """The TaskSet with its tasks in natural id order, and perm: canonical i is original
    perm[i]."""
    ids = taskset.ids  # the id itself breaks the ties of "h3", "h03" and "h٣"
    perm = np.array(sorted(range(taskset.n), key=lambda i: (_natural_key(ids[i]), ids[i])))
    return permuted(taskset, perm), perm


def _exact_sets(model: Model, taskset: TaskSet) -> int:
    """Largest lattice the exact pass may build for this part within EXACT_BYTES."""
    k = max(1, taskset.n)
    features = len(model.spec.set_names) + k  # set features and one (K, K) reward slice
    return max(1, EXACT_BYTES // (8 * k * features))


def _travel(taskset: TaskSet, order: np.ndarray) -> float:
    steps = np.diff(taskset.positions[order], axis=0)
    return float(np.linalg.norm(steps, axis=1).sum())


def _rank(taskset: TaskSet, orders: list[ScoredOrder]) -> list[ScoredOrder]:
    """Best reward first; ties (within TIE) by shorter travel, then by ids in natural order."""
    if not orders:
        return orders
    top = max(abs(o.score) for o in orders)
    quantum = TIE * max(1.0, top)

    def key(o: ScoredOrder) -> tuple[float, float, list[list[object]]]:
        return (
            -round(o.score / quantum),
            _travel(taskset, o.order),
            [_natural_key(t) for t in o.ids],
        )

    return sorted(orders, key=key)


def _gap_bound(model: Model, taskset: TaskSet, best: float) -> float | None:
    """Optimistic total reward minus `best`, for a linear reward (None otherwise).

    Pair terms and attr features: the beam's admissible look-ahead bound from the empty set
    after each possible first task; every other set feature: its largest weighted value at
    each step after the first (rank, share and distance features lie in [0, 1], the
    vs_* comparisons in [-1, 1]).
    """
    if not isinstance(model.reward, LinearReward):
        return None
    part = model.compile(taskset)
    first, rest = future_bound(model, part)
    per_step = 0.0
    for name, w in zip(model.spec.set_names, model.reward.as_numpy().w_set.tolist(), strict=True):
        base, _ = split_name(name)
        if base == "attr":
            continue
        low = -1.0 if base.startswith("vs_") else 0.0
        per_step += max(w * low, w)
    bound = float(np.max(first + rest)) + per_step * max(0, part.n_active - 1)
    return max(0.0, bound - best)


def sequence_part(
    model: Model,
    taskset: TaskSet,
    width: int = 32,
    top_k: int = 1,
    decoding: str | None = None,
) -> SequenceResult:
    """The best orders of a part under the model (module doc), best first.

    ``decoding``: "plan" (the best whole orders), "steps" or "ranker" (that family's order
    first, then the best whole orders; `decoding`); by default the model's own. A step
    family asked for one order searches no plan: its gap is then the reward's bound."""
    ordered, perm = canonical(taskset)
    part = model.compile(ordered)
    chosen = decoding or decodings.policy(model)
    if chosen in (decodings.STEPS, decodings.RANKER) and top_k == 1:
        return _steps_alone(model, ordered, perm, part, chosen)
    beam: BeamResult = beam_search(model, ordered, width=width, top_k=max(top_k, 4))
    found = list(beam.orders)
    try:
        ex = compile_exact(part, _exact_sets(model, ordered))
    except LatticeTooLarge:
        ex = None
    optimum = None
    if ex is not None:
        order, optimum = best_order(model.reward, ex)
        found = [ScoredOrder(order, tuple(ordered.ids[j] for j in order), optimum)] + [
            o for o in found if not np.array_equal(o.order, order)
        ]
    method = "exact" if ex is not None else "beam"
    ranked = _rank(ordered, found)
    if chosen in (decodings.STEPS, decodings.RANKER):
        greedy = _step_first(model, ordered, part, chosen)
        ranked = [greedy] + [o for o in ranked if not np.array_equal(o.order, greedy.order)]
        method = chosen
    else:
        kept = _answered(model, ordered, part)
        if kept is not None:  # the engineer's choice first (`answered`)
            ranked = [kept] + [o for o in ranked if not np.array_equal(o.order, kept.order)]
    back = [ScoredOrder(perm[o.order], o.ids, o.score) for o in ranked[:top_k]]
    first = back[0].score if back else 0.0
    gap: float | None
    if method == "exact":
        gap = 0.0
    elif optimum is not None:  # the steps' order where the optimum is known
        gap = max(optimum - first, 0.0)
    else:
        gap = _gap_bound(model, ordered, first)
    return SequenceResult(
        orders=back,
        method=method,
        gap_bound=gap,
        unreachable=beam.unreachable,
        blocked=beam.blocked,
    )


def _steps_alone(
    model: Model, ordered: TaskSet, perm: np.ndarray, part: PartFeatures, how: str
) -> SequenceResult:
    """A step family's order alone (top_k 1): no plan searched for orders after it, so its
    gap is the linear reward's bound (`_gap_bound`), not the distance to an optimum."""
    first = _step_first(model, ordered, part, how)
    unreachable, blocked = excluded(ordered, part.active)
    return SequenceResult(
        orders=[ScoredOrder(perm[first.order], first.ids, first.score)],
        method=how,
        gap_bound=_gap_bound(model, ordered, first.score),
        unreachable=unreachable,
        blocked=blocked,
    )


def _answered(model: Model, taskset: TaskSet, part: PartFeatures) -> ScoredOrder | None:
    """The part's best answered order (`answered`), scored by the model's reward, or None."""
    from sequencing.answered import answered_order

    order = answered_order(model.training.get("decoding"), taskset)
    if order is None:
        return None
    score = float(values(model.reward, *order_features(part, order[None])).sum())
    return ScoredOrder(order, tuple(taskset.ids[j] for j in order), score)


def _step_first(model: Model, taskset: TaskSet, part: PartFeatures, how: str) -> ScoredOrder:
    """The step model's (or the ranker's) order, from the start model's first task where
    there is one, scored by the model's reward like the others; on a part answers are about,
    the best order they rank (`answered`)."""
    kept = _answered(model, taskset, part)
    if kept is not None:
        return kept
    record = model.training.get("decoding") or {}
    first = start_task(record.get("start"), taskset)
    if how == decodings.RANKER:
        if not record.get("ranker"):
            raise ValueError("decoding 'ranker': the model has no ranker")
        order = _ranker_order(record, taskset, first)
    else:
        weights = record.get("step_weights")
        if not weights:
            raise ValueError("decoding 'steps': the model has no step model (named features)")
        order = decodings.step_order(model, part, weights, first=first)
    score = float(values(model.reward, *order_features(part, order[None])).sum())
    return ScoredOrder(order, tuple(taskset.ids[j] for j in order), score)


def _ranker_order(decoding: dict[str, Any], taskset: TaskSet, first: int | None) -> np.ndarray:
    """The ranker's order (`ranker`) over the candidate columns it was fitted on, with the
    correction a refit fitted on the answers (`correction`) where there is one."""
    from sequencing.correction import Correction, RankerColumns

    columns = RankerColumns.of(decoding["ranker"])
    correction = Correction.read(decoding.get("ranker_correction"))
    return columns.order(columns.compile(taskset), correction, first)
