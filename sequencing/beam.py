"""Beam search for good orders on a (learned) reward, and the exact best order for small N.

Beam states are partial orders (S, l), expanded together as one (B, N) array per step. Partial
orders that reach the same state (S, l) have the same future, so only the best of them is
kept (as in the DP); at the last step they are not merged, so the top k orders returned are
distinct complete orders. Unreachable tasks, and tasks after them in precedence, are skipped
and reported, never scheduled.

Candidates are ranked by reward so far plus, for a linear reward, an optimistic bound on the
reward still to come (`_FutureBound`). Without it the beam favours prefixes that take the
cheap moves first and leave the expensive ones (a lone task of another tool) for later. A
quarter of the beam is reserved for the best partial order of each distinct first task: the
optimum often starts where the first moves look poor, and without the reserve the beam soon
holds orders from a few starts only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sequencing.features import PartFeatures, SetState
from sequencing.model import Model
from sequencing.rewards import LinearReward
from sequencing.rollout import advance, start, step_rewards
from sequencing.softdp import best_order, compile_exact, path_value
from sequencing.tasks import TaskSet

LOOKAHEAD = 4  # best neighbours searched per task by the ranking bound
WINDOW = 8  # tasks per window of the DP refinement
MAX_PASSES = 4  # refinement passes at most


@dataclass(frozen=True, eq=False)
class ScoredOrder:
    order: np.ndarray  # task indices
    ids: tuple[str, ...]
    score: float  # total reward


@dataclass(frozen=True, eq=False)
class BeamResult:
    orders: list[ScoredOrder]  # best first
    unreachable: tuple[str, ...]  # ids the reachability mask excludes
    blocked: tuple[str, ...]  # reachable ids that must follow an unreachable one


def excluded(taskset: TaskSet, active: np.ndarray) -> tuple[tuple[str, ...], tuple[str, ...]]:
    reach = np.ones(taskset.n, dtype=bool) if taskset.reachable is None else taskset.reachable
    unreachable = tuple(taskset.ids[i] for i in np.flatnonzero(~reach))
    blocked = tuple(taskset.ids[i] for i in np.flatnonzero(reach & ~active))
    return unreachable, blocked


def _state_keys(done: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """A 64-bit hash of each done set (Zobrist: xor of per-task random codes)."""
    return np.bitwise_xor.reduce(np.where(done, codes, np.uint64(0)), axis=1)


@dataclass(frozen=True)
class _Neighbours:
    """Each task's `LOOKAHEAD` best neighbours under the symmetrised pair reward max(r, rᵀ).

    Among the neighbours still to do, the last listed one bounds every unlisted one, so the
    bound stays valid when all listed neighbours are done.
    """

    partners: np.ndarray  # (N, K) task indices, best first
    values: np.ndarray  # (N, K) their symmetrised pair rewards

    @classmethod
    def of(cls, pair_reward: np.ndarray) -> _Neighbours:
        table = np.maximum(pair_reward, pair_reward.T)
        np.fill_diagonal(table, -np.inf)
        k = max(1, min(LOOKAHEAD, len(table) - 1))
        partners = np.argsort(-table, axis=1, kind="stable")[:, :k]
        return cls(partners, np.take_along_axis(table, partners, axis=1))

    def best_two(self, todo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, N) best and second-best neighbour values among the tasks to do."""
        first = np.full(todo.shape, -np.inf)
        second = np.full(todo.shape, -np.inf)
        for k in range(self.partners.shape[1]):  # K ≤ LOOKAHEAD passes over (B, N)
            value = np.where(todo[:, self.partners[:, k]], self.values[None, :, k], -np.inf)
            second = np.maximum(second, np.minimum(first, value))
            first = np.maximum(first, value)
        fallback = self.values[None, :, -1]
        first = np.where(np.isneginf(first), fallback, first)
        second = np.where(np.isneginf(second), fallback, second)
        return np.where(todo, first, 0.0), np.where(todo, second, 0.0)


def _smallest_other(values: np.ndarray, todo: np.ndarray) -> np.ndarray:
    """(B, N): for each a, the smallest value over the other tasks to do (N ≥ 2; 0 if none)."""
    masked = np.where(todo, values, np.inf)
    low = np.sort(np.partition(masked, 1, axis=1)[:, :2], axis=1)
    other = np.where(masked == low[:, :1], low[:, 1:2], low[:, :1])
    return np.where(np.isfinite(other), other, 0.0)


@dataclass(frozen=True)
class _FutureBound:
    """An optimistic bound on the reward of the rest of the order, for a linear reward.

    Pair terms: after the child that does a, the path from a visits each remaining task once,
    the interior ones with two distinct path neighbours and the final one with one. Its pair
    reward is half the sum over tasks of their incident edges, so on the symmetrised reward
    it is at most (T - b2(a) - min over x ≠ a of b2(x)) / 2, where b1 ≥ b2 are each task's
    two best neighbour values among the tasks to do and T sums b1 + b2 over them. This sees
    that the tasks at the ends of a row make good endpoints and that a lone task of another
    tool is both entered and left with a change.
    Set terms: attr features by the rearrangement inequality; the other set features have
    bounds that are the same for every state of a depth, so they do not change the ranking
    and are left out.
    """

    near: _Neighbours
    attrs: list[tuple[float, np.ndarray]]  # (|weight|, sign(weight) * value) per attr feature
    depth: int  # steps of a complete order

    @classmethod
    def of(cls, part: PartFeatures, reward: LinearReward) -> _FutureBound:
        weights = reward.as_numpy()
        set_weights = weights.w_set
        attr_cols = [i for i, n in enumerate(part.spec.set_names) if n.startswith("attr:")]
        attrs = [
            (abs(float(set_weights[i])), np.sign(set_weights[i]) * part.attr_set[:, j])
            for j, i in enumerate(attr_cols)
        ]
        pair_reward = part.pair @ weights.w_pair
        return cls(near=_Neighbours.of(pair_reward), attrs=attrs, depth=part.n_active)

    def _pair_bound(self, todo: np.ndarray) -> np.ndarray:
        first, second = self.near.best_two(todo)
        total = (first + second).sum(axis=1, keepdims=True)
        return 0.5 * (total - second - _smallest_other(second, todo))

    def _attr_bound(self, todo: np.ndarray, weight: float, value: np.ndarray) -> np.ndarray:
        """Rearrangement bound on an attr feature: best values in the earliest slots.

        After the child does a, the remaining tasks fill slots whose remaining-fraction
        weights q decrease with time; Σ value·q is largest with values sorted the same way.
        """
        b, n = todo.shape
        left = int(todo[0].sum())
        order = np.argsort(np.where(todo, -value, np.inf), axis=1, kind="stable")[:, :left]
        u = value[order]  # (B, R) descending
        start = self.depth - left + 1
        slots = (self.depth - 1 - (start + np.arange(left - 1))) / max(self.depth - 1, 1)
        early = np.concatenate([u[:, :-1] * slots, np.zeros((b, 1))], axis=1)
        late = np.concatenate([np.zeros((b, 1)), u[:, 1:] * slots], axis=1)
        before = np.cumsum(early, axis=1) - early
        after = late.sum(axis=1, keepdims=True) - np.cumsum(late, axis=1)
        out = np.zeros((b, n))
        np.put_along_axis(out, order, weight * (before + after), axis=1)
        return out

    def children(self, todo: np.ndarray) -> np.ndarray:
        """(B, N) bound for the child that does task a next, from parents' tasks to do."""
        if todo[0].sum() <= 1:
            return np.zeros(todo.shape)
        bound = self._pair_bound(todo)
        for weight, value in self.attrs:
            bound = bound + self._attr_bound(todo, weight, value)
        return bound


def future_bound(model: Model, part: PartFeatures) -> tuple[np.ndarray, np.ndarray]:
    """(N,) first-step rewards (-inf where a task may not start) and (N,) the look-ahead
    bound on the pair and attr terms of the rest of the order after each first task; for a
    linear reward."""
    assert isinstance(model.reward, LinearReward)
    roll = start(part, 1)
    bound = _FutureBound.of(part, model.reward)
    rest = bound.children(part.active[None, :] & ~roll.sets.done)
    return step_rewards(part, model.reward, roll)[0], rest[0]


def _diverse(starts: np.ndarray, width: int) -> np.ndarray:
    """Indices (in rank order) of the candidates to keep: the best candidate of each of up to
    width // 4 distinct first tasks, then the best of the rest up to width."""
    _, first_of_start = np.unique(starts, return_index=True)
    reserved = np.sort(first_of_start)[: width // 4]
    rest = np.setdiff1d(np.arange(len(starts)), reserved, assume_unique=True)
    return np.sort(np.concatenate([reserved, rest[: width - len(reserved)]]))


def beam_search(
    model: Model, taskset: TaskSet, width: int = 32, top_k: int = 1, window: int = WINDOW
) -> BeamResult:
    """The top_k orders found by a beam of the given width, best first, with total rewards.

    The best order is then improved by `refine` with the given window (0: no refinement);
    the others are the next distinct orders of the final beam.
    """
    if width < 1 or top_k < 1:
        raise ValueError(f"width and top_k must be ≥ 1, got width={width}, top_k={top_k}")
    part = model.compile(taskset)
    codes = np.random.default_rng(0).integers(0, 2**63, size=(2, part.n), dtype=np.uint64)
    bound = _FutureBound.of(part, model.reward) if isinstance(model.reward, LinearReward) else None
    roll = start(part, 1)
    for step in range(part.n_active):
        gain = step_rewards(part, model.reward, roll)
        total = roll.score[:, None] + gain
        rank = total
        if bound is not None:
            rank = total + bound.children(part.active & ~roll.sets.done)
        rows, tasks = np.nonzero(np.isfinite(total))
        order = np.argsort(-rank[rows, tasks], kind="stable")
        rows, tasks = rows[order], tasks[order]
        if step < part.n_active - 1:
            keys = _state_keys(roll.sets.done, codes[0])[rows] ^ codes[0][tasks] ^ codes[1][tasks]
            _, first = np.unique(keys, return_index=True)
            distinct = np.sort(first)
            starts = roll.orders[rows[distinct], 0] if step else tasks[distinct]
            keep = distinct[_diverse(starts, width)]
        else:
            keep = np.arange(min(len(rows), max(width, top_k)))
        rows, tasks = rows[keep], tasks[keep]
        roll = advance(part, roll, rows, tasks, gain[rows, tasks])
    ranked_rows = np.argsort(-roll.score, kind="stable")
    best, best_score = roll.orders[ranked_rows[0]], float(roll.score[ranked_rows[0]])
    if window > 1 and len(best) > 1:
        best, best_score = refine(model, part, best, best_score, window)
    found = {tuple(best.tolist()): best_score}
    for i in ranked_rows[1:]:
        if len(found) == top_k:
            break
        found.setdefault(tuple(roll.orders[i].tolist()), float(roll.score[i]))
    ranked = sorted(found.items(), key=lambda kv: -kv[1])
    unreachable, blocked = excluded(taskset, part.active)
    return BeamResult(
        orders=[
            ScoredOrder(np.array(o, dtype=np.int64), tuple(taskset.ids[j] for j in o), s)
            for o, s in ranked
        ],
        unreachable=unreachable,
        blocked=blocked,
    )


def refine(
    model: Model, part: PartFeatures, order: np.ndarray, score: float, window: int = WINDOW
) -> tuple[np.ndarray, float]:
    """Improve an order by exact DP over sliding windows of `window` consecutive tasks.

    Each window is re-ordered optimally given the tasks before it (their done set and the
    last of them) and the task after it: a Held–Karp over 2^window sets. Windows overlap by
    half. After the first pass only windows near a changed one are solved again, until none
    improves (at most MAX_PASSES passes).
    """
    order = order.copy()
    k_max = len(order)
    stride = max(1, window // 2)
    starts = np.arange(0, max(1, k_max - window + stride), stride)
    dirty = np.ones(len(starts), dtype=bool)
    # the done set before each window start: a SetState depends on the set alone, so it
    # stays valid until a re-ordered window straddles that start (kept across passes)
    before: dict[int, SetState] = {0: part.empty(1)}
    for _ in range(MAX_PASSES):
        changed = np.zeros(len(starts), dtype=bool)
        for i in np.flatnonzero(dirty):
            s = int(starts[i])
            stop = min(s + window, k_max)
            known = max(k for k in before if k <= s)
            base = before[known]
            for task in order[known:s]:
                base = base.extend(np.zeros(1, dtype=np.int64), np.array([task]), part)
            before[s] = base
            tasks = np.zeros(part.n, dtype=bool)
            tasks[order[s:stop]] = True
            ex = compile_exact(
                part,
                base=base,
                tasks=tasks,
                prev=int(order[s - 1]) if s else -1,
                next_=int(order[stop]) if stop < k_max else -1,
            )
            best, value = best_order(model.reward, ex)
            gain = value - path_value(model.reward, ex, order[s:stop])
            if gain > 1e-9 * max(1.0, abs(score)):
                order[s:stop] = best
                score += gain
                changed[i] = True
                before = {k: v for k, v in before.items() if not s < k < stop}
        if not changed.any():
            break
        near = np.abs(starts[:, None] - starts[None, changed]) <= window
        dirty = near.any(axis=1)
    return order, score


def exact_best(model: Model, taskset: TaskSet) -> ScoredOrder:
    """The optimal order by max-product Held–Karp (small N: the lattice has 2^N sets)."""
    order, score = best_order(model.reward, compile_exact(model.compile(taskset)))
    return ScoredOrder(order, tuple(taskset.ids[j] for j in order), score)
