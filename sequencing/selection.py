"""Automatic feature choice: L1-regularised step choices, the strength by leave-one-part-out CV.

Over dozens of candidate features and one demo per part, a full MaxEnt fit per candidate
strength and fold would cost minutes. The choice is made on the per-step (conditional)
likelihood of the demos, Π_t softmax_a(w·φ(S_t, l_t, a))[a_t], the locally normalised model
whose step softmax is also MaxEnt's importance-sampling proposal: it is convex in w, so a
path of strengths from the largest useful one (all weights zero) down to a thousandth of it
is fitted with warm starts, each by L-BFGS-B on w = u − v, u, v ≥ 0 (the standard smooth
form of the lasso). Each feature's penalty is scaled by how much it varies among the
candidates of a step (its RMS deviation from the step mean), so that a first-task feature,
which varies at one step only, is not penalised as if it varied at all of them. Parts are
the folds (at most `max_folds`, parts grouped round-robin above that): the strongest penalty
whose held-out log-likelihood per step is within one standard error of the best wins (the
usual lasso rule), and the features it keeps on all parts are the model's features. MaxEnt
then refits their weights (`training.train`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
from threadpoolctl import threadpool_limits

from sequencing.candidates import ranker_only
from sequencing.choices import Choices, Evidence, heldout, nll_grad, step_choices
from sequencing.features import FeatureSpec, PartFeatures, compile_part
from sequencing.history import HISTORY_NAMES
from sequencing.tasks import TaskSet
from sequencing.threads import fold_map

PATH_LENGTH = 8  # strengths on the path, geometric from λ_max down to λ_max × PATH_SPAN
PATH_SPAN = 1e-3
MAX_DEMOS_PER_PART = 5
MAX_DEMOS = 20  # in all: with many parts fewer demos of each (at least one) enter the choice
MIN_SE_FOLDS = 5  # below this, the strength with the best mean (no one-standard-error rule)
RIDGE = 1e-4  # a little L2 keeps separable (noise-free) demos from diverging at small λ


def lambda_max(data: Evidence, scale: np.ndarray) -> float:
    """The smallest strength at which every weight is zero (the gradient at w = 0)."""
    grad = np.abs(nll_grad(data, np.zeros(len(scale)))[1])
    live = scale > 0
    return float((grad[live] / scale[live]).max()) if live.any() else 0.0


def fit_l1(data: Evidence, strength: float, scale: np.ndarray, start_w: np.ndarray) -> np.ndarray:
    """argmin_w nll(w) + strength·Σ scale_f |w_f| + RIDGE·‖w‖², from start_w. (scipy.optimize
    is imported here, for fits: ordering and asking import this module too, and it takes
    0.3-0.6 s to import.)"""
    from scipy.optimize import minimize

    f = len(scale)
    dead = scale <= 0  # constant within every step: no signal, kept at zero

    def objective(uv: np.ndarray) -> tuple[float, np.ndarray]:
        w = uv[:f] - uv[f:]
        loss, grad = nll_grad(data, w)
        loss += RIDGE * float(w @ w) + strength * float(scale @ (uv[:f] + uv[f:]))
        grad = grad + 2 * RIDGE * w
        return loss, np.concatenate([grad + strength * scale, -grad + strength * scale])

    uv0 = np.concatenate([np.maximum(start_w, 0), np.maximum(-start_w, 0)])
    bounds = [(0.0, 0.0) if dead[i % f] else (0.0, None) for i in range(2 * f)]
    # L-BFGS-B's and the products' BLAS calls are small: a second thread only waits (6 ms
    # a call on a loaded two-core machine, against microseconds on one thread).
    with threadpool_limits(limits=1, user_api="blas"):
        result = minimize(objective, uv0, jac=True, method="L-BFGS-B", bounds=bounds)
    w = result.x[:f] - result.x[f:]
    return np.where(np.abs(w) > 1e-8, w, 0.0)


def fit_path(
    data: Evidence, strengths: np.ndarray, scale: np.ndarray, start: np.ndarray | None = None
) -> np.ndarray:
    """(L, F) weights along the strength path, each fit warm-started from the last, or from
    `start` (L, F) where given: a fold's fit from the same strength's fit on all parts,
    which differs from it by one part's steps."""
    w = np.zeros(len(scale))
    out = []
    for i, strength in enumerate(strengths):
        w = fit_l1(data, float(strength), scale, w if start is None else start[i])
        out.append(w)
    return np.stack(out)


def one_standard_error(fold_ll: np.ndarray) -> int:
    """The strongest penalty whose mean held-out log-likelihood is within one standard error
    of the best (the usual lasso rule: as sparse as the folds cannot tell apart from the
    best; with fewer than MIN_SE_FOLDS folds, the best). fold_ll (folds, strengths),
    strengths from strongest to weakest."""
    mean = fold_ll.mean(axis=0)
    best = int(np.argmax(mean))
    if len(fold_ll) < MIN_SE_FOLDS:  # too few folds to estimate the error: the best mean
        return best
    se = fold_ll[:, best].std(ddof=1) / np.sqrt(len(fold_ll))
    return int(np.flatnonzero(mean >= mean[best] - se)[0])


def folds(part_ids: Sequence[str], max_folds: int) -> list[list[str]]:
    """Leave-one-part-out folds; parts grouped round-robin when there are more than max."""
    k = min(len(part_ids), max_folds)
    return [list(part_ids[i::k]) for i in range(k)]


@dataclass
class Selection:
    """The outcome of the choice: features kept, the strength, and the CV record."""

    candidates: tuple[str, ...]
    features: tuple[str, ...]  # the chosen (S, l) features: the lattice's
    weights: dict[str, float]  # step-model weights of the kept features on all parts
    strength: float
    folds: list[list[str]]
    path: list[dict[str, float | None]] = field(default_factory=list)  # None: no CV
    history: tuple[str, ...] = ()  # the chosen history features (the step model's only)
    screened: tuple[str, ...] = ()  # (S, l) features live at the path's weakest strength
    # What the family choice reuses (not stored): every demo step over every candidate
    # column (`layout`), their penalty scales.
    data: dict[str, Choices] = field(default_factory=dict, repr=False)
    layout: tuple[str, ...] = ()
    scale: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def summary(self) -> dict[str, object]:
        return {
            "method": "L1 step-choice path, leave-one-part-out CV on per-step log-likelihood",
            "candidates": len(self.candidates),
            "chosen": len(self.features) + len(self.history),
            "strength": self.strength,
            "weights": self.weights,
            "history": list(self.history),
            "folds": len(self.folds),
            "path": self.path,
        }


# A training run's demo steps by (part, orders), each over the columns it was computed for:
# the feature choice computes every candidate column once, and the family folds, the
# posterior, the refits of the cross-validation and the preference weight's folds take the
# columns they need from it (a column does not depend on the others computed beside it).
_Cache = dict[
    tuple[int, str, tuple[int, ...], bytes], list[tuple[TaskSet, dict[str, int], Choices]]
]
_STEPS: ContextVar[_Cache | None] = ContextVar("demo_steps", default=None)


@contextmanager
def cached_steps() -> Iterator[None]:
    """Within it, `demo_choices` computes each part's demo steps once (see _STEPS); nested
    uses share the outermost cache, which is dropped on leaving it."""
    if _STEPS.get() is not None:
        yield
        return
    token = _STEPS.set({})
    try:
        yield
    finally:
        _STEPS.reset(token)


def _part_steps(
    ts: TaskSet,
    compiled: Callable[[], PartFeatures],
    orders: np.ndarray,
    spec: FeatureSpec,
    history: tuple[str, ...],
) -> Choices:
    """step_choices of the orders, from the cache where it holds their columns."""
    cache = _STEPS.get()
    if cache is None:
        return step_choices(ts.part_id, compiled(), orders, history)
    names = (*spec.layout, *history)
    entries = cache.setdefault((id(ts), orders.dtype.str, orders.shape, orders.tobytes()), [])
    for kept_ts, index, choices in entries:
        if kept_ts is ts and all(n in index for n in names):
            if len(names) == len(index) and all(index[n] == i for i, n in enumerate(names)):
                return choices
            return choices.columns(np.array([index[n] for n in names], dtype=np.int64))
    choices = step_choices(ts.part_id, compiled(), orders, history)
    entries.append((ts, {n: i for i, n in enumerate(names)}, choices))
    return choices


def part_steps(
    ts: TaskSet, orders: np.ndarray, spec: FeatureSpec, history: tuple[str, ...] = ()
) -> Choices:
    """Every demo step of one part's orders (D, K) under `spec` (then the `history`
    features): `choices.step_choices`, computed once within `cached_steps`."""
    compiled = partial(compile_part, ts, spec)  # only where the cache lacks the steps
    return _part_steps(ts, compiled, np.ascontiguousarray(orders), spec, history)


def consensus_demos(orders: np.ndarray, n: int) -> np.ndarray:
    """The ``n`` of a part's demo orders nearest the others: the least mean Spearman
    footrule distance (how far each task's position moves) to the part's demos, ties in
    stored order. Where demonstrators' habits differ (the shipped molds: three of every four
    demos one person's, the fourth another's), a step model fitted to all of them blends the
    habits into orders neither person makes, and one fitted to the first few follows
    whoever happens to be stored first; the consensus is the habit most of the demos share,
    and a demo spoiled by slips sits far from it too."""
    d = len(orders)
    if n >= d:
        return orders
    return orders[np.sort(np.argsort(_footrule_to_all(orders), kind="stable")[:n])]


def _footrule_to_all(orders: np.ndarray) -> np.ndarray:
    """Per demo, the summed footrule distance to every demo of the part, in O(D log D · K)
    from each task's sorted positions (a part may hold thousands of demos: the pairwise
    D × D × K array would not fit)."""
    positions = np.argsort(orders, axis=1)  # (D, K): where each task came
    ranks = np.argsort(np.argsort(positions, axis=0, kind="stable"), axis=0)
    upto = np.take_along_axis(np.cumsum(np.sort(positions, axis=0), axis=0), ranks, axis=0)
    below = upto - positions  # per task, the sum of the positions sorted before this one
    above = positions.sum(axis=0) - upto  # and of those sorted after it
    after = len(orders) - 1 - ranks
    return (positions * ranks - below + above - positions * after).sum(axis=1)


def demo_choices(
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    spec: FeatureSpec,
    history: tuple[str, ...] = (),
) -> dict[str, Choices]:
    """The demos' steps under `spec` (and the `history` features after its columns), keyed
    by part (by part#demo for a single part: its demos are then the folds); at most
    MAX_DEMOS_PER_PART demos of a part, fewer where MAX_DEMOS would be exceeded (the cost
    of every fit of the choice is linear in the steps), those nearest the part's others
    (`consensus_demos`). Within `cached_steps` each part's steps are computed once."""
    shown = [ts for ts in tasksets if len(demos.get(ts.part_id, ()))]
    per_part = max(1, min(MAX_DEMOS_PER_PART, MAX_DEMOS // max(len(shown), 1)))
    data = {}
    for ts in shown:
        compiled = partial(compile_part, ts, spec)  # only where the cache lacks the steps
        orders = np.ascontiguousarray(consensus_demos(demos[ts.part_id], per_part))
        if len(shown) > 1:
            data[ts.part_id] = _part_steps(ts, compiled, orders, spec, history)
        else:
            for j in range(len(orders)):
                one = orders[j : j + 1]
                data[f"{ts.part_id}#{j}"] = _part_steps(ts, compiled, one, spec, history)
    return data


def select_features(
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    candidates: tuple[str, ...],
    max_folds: int = 10,
    comparisons: Mapping[str, Sequence[Choices]] | None = None,
    weight: float = 0.0,
    history: tuple[str, ...] = HISTORY_NAMES,
    progress: Callable[[str, int, int], None] | None = None,
) -> Selection:
    """Choose among `candidates` on the demos (part id -> (D, K) orders), see module doc.

    At most `MAX_DEMOS_PER_PART` demos of a part (`consensus_demos`; fewer with many parts,
    `MAX_DEMOS` in all) enter the choice: with many
    demos per part the per-step data is plentiful and its cost is linear in them. With a
    single demonstrated part the folds are its demos. `comparisons` (part id -> preference
    factors under the candidates, `preferences.comparison_choices`), `weight` their worth in
    demo steps, enter every fit (a part's with its fold; parts with preferences only always
    train); the strength is judged on held-out demo steps. The `history` features
    (`history`) are candidates too, for the step model only; preferences do not see them
    (their columns are zero in a comparison). `progress(stage, done, total)` is called
    after each path fitted ("L1 path": the all-parts path, then each fold's).
    """
    spec = FeatureSpec(candidates)
    compared = {
        pid: [_padded(c, len(history)) for c in cs] for pid, cs in (comparisons or {}).items()
    } if weight else {}  # fmt: skip
    data = demo_choices(tasksets, demos, spec, history)

    def evidence(keys: Sequence[str]) -> Evidence:
        held_parts = set(data) - set(keys)
        comps = [c for pid, cs in compared.items() if pid not in held_parts for c in cs]
        return Evidence([data[k] for k in keys], comps, weight)

    every = evidence(list(data))
    # the ranker's own columns stay out of the path: a zero scale keeps a weight at zero
    scale = np.where([ranker_only(n) for n in spec.layout + history], 0.0, every.scale())
    top = lambda_max(every, scale)
    strengths = top * np.geomspace(1.0, PATH_SPAN, PATH_LENGTH)
    split = folds(list(data), max_folds) if len(data) > 1 else []
    fold_ll = np.zeros((len(split), PATH_LENGTH))  # per fold: log-likelihood per step
    hits = np.zeros(PATH_LENGTH)
    steps = 0
    full = fit_path(every, strengths, scale)
    if progress is not None:
        progress("L1 path", 1, len(split) + 1)

    def fold_path(held: list[str]) -> np.ndarray:
        return fit_path(evidence([k for k in data if k not in held]), strengths, scale, full)

    def done(f: int) -> None:
        if progress is not None:
            progress("L1 path", f + 2, len(split) + 1)

    # the folds on the job's cores (`threads.fold_map`), each from the path on all parts
    paths = fold_map(fold_path, split, done)
    for f, (held, path) in enumerate(zip(split, paths, strict=True)):
        test = [data[pid] for pid in held]
        for i, w in enumerate(path):
            total, counted, correct = heldout(test, w)
            fold_ll[f, i] = total / max(counted, 1)
            hits[i] += correct
        steps += sum(c.steps for c in test)
    best = one_standard_error(fold_ll) if split else PATH_LENGTH - 1
    ll = fold_ll.mean(axis=0) if split else np.full(PATH_LENGTH, np.nan)  # one part: no CV
    while best < PATH_LENGTH - 1 and not full[best].any():
        best += 1  # nothing beat the uniform choice: keep the least-penalised features
    layout = spec.layout + history
    kept = [i for i in range(len(layout)) if full[best, i] != 0]
    history_kept = tuple(layout[i] for i in kept if i >= len(spec.layout))
    records = [
        {
            "strength": float(s),
            "cv_log_likelihood_per_step": float(ll[i]) if steps else None,
            "cv_next_task_accuracy": float(hits[i] / steps) if steps else None,
            "features": int((full[i] != 0).sum()),
        }
        for i, s in enumerate(strengths)
    ]
    return Selection(
        candidates=candidates,
        features=tuple(layout[i] for i in kept if i < len(spec.layout)),
        weights={layout[i]: float(full[best, i]) for i in kept},
        strength=float(strengths[best]),
        folds=split,
        path=records,
        history=history_kept,
        screened=tuple(layout[i] for i in np.flatnonzero(full[-1]) if i < len(spec.layout)),
        data=data,
        layout=layout,
        scale=scale,
    )


def _padded(c: Choices, extra: int) -> Choices:
    """A comparison's rows with `extra` zero columns (the history features it lacks)."""
    if not extra:
        return c
    return replace(c, x=np.concatenate([c.x, np.zeros((len(c.x), extra))], axis=1))
