"""Diverse proposals: the k best orders of a part that are meaningfully different.

The best orders of a search differ mostly by a swap near the end, which an engineer cannot
tell apart, so proposals come from a pool — the sequencer's best orders and orders drawn
from the reward's step-by-step Boltzmann policy — taken best-first, each at normalised
Kendall distance ≥ `min_distance` from those already taken (the pool's most distant order
when none is far enough). Orders with the same return and the same summed features Φ count
as one: on a symmetric part they are mirror images the model cannot tell apart (four of them
were once `propose -k 4`'s whole answer), and a question between them teaches nothing.
Each proposal carries its return and, for a linear reward, the return split per feature
(w_f · Φ_f(τ), scaled features), which sums to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sequencing import rewards
from sequencing.features import PartFeatures
from sequencing.model import Model
from sequencing.rewards import LinearReward
from sequencing.rollout import order_features, sample_sequential
from sequencing.sequencer import sequence_part
from sequencing.tasks import TaskSet

POOL = 256  # orders drawn from the policy per request
MIN_DISTANCE = 0.1  # normalised Kendall distance: a tenth of the task pairs in another order


@dataclass(frozen=True)
class Proposal:
    order: np.ndarray  # task indices
    reward: float  # R(τ) under the model
    contributions: dict[str, float] | None  # linear rewards: w_f Φ_f(τ), summing to reward


def kendall_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Share of task pairs the two orders (permutations of one set) put the other way round."""
    n = len(a)
    if n < 2:
        return 0.0
    pos = np.empty(int(max(a.max(), b.max())) + 1, dtype=np.int64)
    pos[b] = np.arange(n)
    ranks = pos[a]
    discordant = int((ranks[:, None] > ranks[None, :])[np.triu_indices(n, 1)].sum())
    return discordant / (n * (n - 1) / 2)


def distinct_returns(values: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Indices of the orders to keep, one of each group with the same return and summed
    features (module doc), the first of each."""
    scale = max(1.0, float(np.abs(phi).max(initial=0.0)))
    key = np.round(np.column_stack([values, phi]) / scale, 9)
    _, first = np.unique(key, axis=0, return_index=True)
    return np.sort(first)


def returns(model: Model, part: PartFeatures, orders: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k,) returns of the orders and (k, F) their summed features Φ (model layout)."""
    pair, set_ = order_features(part, orders)
    totals = rewards.values(model.reward, pair, set_).sum(axis=-1)
    return totals, np.concatenate([pair, set_], axis=-1).sum(axis=1)


def propose(
    model: Model,
    taskset: TaskSet,
    k: int = 4,
    min_distance: float = MIN_DISTANCE,
    pool: int = POOL,
    seed: int = 0,
) -> list[Proposal]:
    """Up to k orders, best return first, pairwise at least `min_distance` apart (module doc)."""
    if k < 1:
        raise ValueError(f"k: must be ≥ 1, got {k}")
    if not 0.0 <= min_distance <= 1.0:
        raise ValueError(f"min_distance: must lie in [0, 1], got {min_distance}")
    part = model.compile(taskset)
    best = [o.order for o in sequence_part(model, taskset, top_k=4).orders]
    drawn, _ = sample_sequential(part, model.reward, pool, np.random.default_rng(seed))
    candidates = np.unique(np.concatenate([np.stack(best), drawn]), axis=0)
    values, phi = returns(model, part, candidates)
    kept = distinct_returns(values, phi)
    candidates, values, phi = candidates[kept], values[kept], phi[kept]
    chosen = diverse(candidates, np.argsort(-values, kind="stable"), k, min_distance)
    chosen.sort(key=lambda i: -values[i])  # a fallback (the most distant) may outrank later picks
    return [
        Proposal(candidates[i], float(values[i]), _contributions(model, phi[i])) for i in chosen
    ]


def diverse(orders: np.ndarray, ranked: np.ndarray, k: int, min_distance: float) -> list[int]:
    """Up to k indices into `orders`, taken in the priority order `ranked`, each at least
    `min_distance` from those taken (the most distant one where none is far enough)."""
    chosen = [int(ranked[0])]
    while len(chosen) < min(k, len(orders)):
        rest = [int(i) for i in ranked if i not in chosen]
        far = {i: min(kendall_distance(orders[i], orders[j]) for j in chosen) for i in rest}
        ok = [i for i in rest if far[i] >= min_distance]
        chosen.append(ok[0] if ok else max(rest, key=far.__getitem__))
    return chosen


def as_proposals(model: Model, part: PartFeatures, orders: np.ndarray) -> list[Proposal]:
    """The orders as proposals: each with its return and per-feature split under the reward."""
    values, phi = returns(model, part, orders)
    return [
        Proposal(o, float(v), _contributions(model, f))
        for o, v, f in zip(orders, values, phi, strict=True)
    ]


def _contributions(model: Model, phi: np.ndarray) -> dict[str, float] | None:
    if not isinstance(model.reward, LinearReward):
        return None
    weights = model.reward.as_numpy().weights
    return {n: float(w * x) for n, w, x in zip(model.spec.layout, weights, phi, strict=True)}
