"""Softmax choices: the conditional-logit core that demo steps and preferences share.

A demo step is a choice of the next task among the allowed ones, scored w·φ(S_t, l_t, a); a
preference factor is a choice of an order among compared ones, scored w·Φ(τ) with
Φ = Σ_t φ_t (`preferences`). Both are rows of one flattened matrix with a softmax per step,
so one matrix-vector product scores all of them, and `Evidence` weighs the two kinds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from sequencing.features import PartFeatures
from sequencing.history import History, history_features
from sequencing.rollout import Rollout, advance, start, step_features


@dataclass(frozen=True)
class Choices:
    """The steps of one part's demos that had a choice: every candidate's features.

    x holds the allowed candidates only, flattened: rows step_of[i] belong to step i's
    softmax, so one matrix-vector product scores every candidate of every step.
    """

    part_id: str
    x: np.ndarray  # (C, F) features of the allowed candidates, φ in FeatureSpec layout
    step_of: np.ndarray  # (C,) the step each candidate row belongs to (steps contiguous)
    chosen_rows: np.ndarray  # (T,) row of the task done at each step
    steps: int
    starts: np.ndarray  # (T,) first row of each step
    progress: np.ndarray  # (T,) share of the part's tasks done before each step
    first: np.ndarray  # (T,) bool: the order's first step

    @classmethod
    def stack(
        cls,
        part_id: str,
        blocks: Sequence[np.ndarray],
        chosen: Sequence[int],
        features: int,
        progress: Sequence[float] = (),
    ) -> Choices:
        """One step per block (its candidates' rows); `chosen` the row within each block;
        `progress` each step's share of tasks done (0 for every step when not given)."""
        sizes = np.array([len(b) for b in blocks], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        given = len(progress) > 0
        done = np.asarray(progress, dtype=np.float64) if given else np.zeros(len(blocks))
        return cls(
            part_id=part_id,
            x=np.concatenate(blocks) if blocks else np.zeros((0, features)),
            step_of=np.repeat(np.arange(len(blocks)), sizes),
            chosen_rows=starts[: len(blocks)] + np.asarray(chosen, dtype=np.int64),
            steps=len(blocks),
            starts=starts if len(blocks) else np.zeros(0, np.int64),
            progress=done,
            first=(done == 0) & given,
        )

    def columns(self, keep: np.ndarray) -> Choices:
        """The same steps over the feature columns `keep` (indices)."""
        return replace(self, x=self.x[:, keep])

    @cached_property
    def chosen_sum(self) -> np.ndarray:
        """(F,) the features of the tasks done, summed: every gradient's constant term."""
        return self.x[self.chosen_rows].sum(axis=0)


def candidate_rows(
    part: PartFeatures, roll: Rollout, hist: History, history: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """(M, N, F) features of every next task, pair then set then history columns, and the
    (M, N) mask of the tasks that may come next."""
    pair, set_ = step_features(part, roll)
    ok = part.allowed(roll.sets)
    if not history:
        return np.concatenate([pair, set_], axis=-1), ok
    hist_x = history_features(part, hist, ok, history, roll.sets.done)
    return np.concatenate([pair, set_, hist_x], axis=-1), ok


def step_choices(
    part_id: str, part: PartFeatures, orders: np.ndarray, history: tuple[str, ...] = ()
) -> Choices:
    """Features of every allowed next task along the demos (the spec's, then the `history`
    features), steps with one option dropped."""
    d, k_max = orders.shape
    roll, rows, hist = start(part, d), np.arange(d), History.empty(d)
    blocks, chosen_rows, progress = [], [], []
    for t in range(k_max):
        x, ok = candidate_rows(part, roll, hist, history)
        for j in np.flatnonzero(ok.sum(axis=1) > 1):
            cands = np.flatnonzero(ok[j])
            blocks.append(x[j, cands])
            chosen_rows.append(int(np.searchsorted(cands, orders[j, t])))
            progress.append(t / max(part.n_active, 1))
        hist = hist.extend(rows, orders[:, t], part.positions)
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    features = part.pair.shape[-1] + len(part.spec.set_names) + len(history)
    return Choices.stack(part_id, blocks, chosen_rows, features, progress)


def _step_log_softmax(c: Choices, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per candidate row: log-probability within its step, and the probability."""
    logits = c.x @ w
    starts = c.starts
    shifted = logits - np.maximum.reduceat(logits, starts)[c.step_of]
    exp = np.exp(shifted)
    logp = shifted - np.log(np.add.reduceat(exp, starts))[c.step_of]
    return logp, np.exp(logp)


def _summed_nll_grad(data: Sequence[Choices], w: np.ndarray) -> tuple[float, np.ndarray]:
    """Summed negative log-likelihood of the choices and its gradient: E_p[φ] − φ(chosen)."""
    loss, grad = 0.0, np.zeros(len(w))
    for c in data:
        if not c.steps:
            continue
        logp, p = _step_log_softmax(c, w)
        loss -= float(logp[c.chosen_rows].sum())
        grad += p @ c.x - c.chosen_sum
    return loss, grad


@dataclass(frozen=True)
class Evidence:
    """Demo steps and preference factors; one factor counts as `weight` demo steps.

    The loss is per demo step (per weighted factor when there are no demos), so strengths
    and ridge keep their meaning whatever the mix.
    """

    steps: Sequence[Choices]
    comparisons: Sequence[Choices] = ()
    weight: float = 0.0

    def count(self) -> float:
        n = sum(c.steps for c in self.steps)
        return float(n) if n else max(1.0, self.weight * sum(c.steps for c in self.comparisons))

    def scale(self) -> np.ndarray:
        """`penalty_scale` with each comparison row counted `weight` times, as in the loss:
        a comparison's Φ sums a whole order's steps, so counted once a row would move the
        L1 penalties (and every weight) however little the preferences are worth."""
        alone = not any(c.steps for c in self.steps)  # preferences alone set the scale
        worth = 1.0 if alone else self.weight
        counts = [1.0] * len(self.steps) + [worth] * len(self.comparisons)
        return penalty_scale([*self.steps, *self.comparisons], counts)


def nll_grad(evidence: Evidence, w: np.ndarray) -> tuple[float, np.ndarray]:
    """Negative log-likelihood per demo step and its gradient."""
    loss, grad = _summed_nll_grad(evidence.steps, w)
    if evidence.weight and evidence.comparisons:
        extra, extra_grad = _summed_nll_grad(evidence.comparisons, w)
        loss, grad = loss + evidence.weight * extra, grad + evidence.weight * extra_grad
    return loss / evidence.count(), grad / evidence.count()


def penalty_scale(data: Sequence[Choices], counts: Sequence[float] | None = None) -> np.ndarray:
    """(F,) RMS deviation of each feature from its step mean over the allowed candidates,
    the rows of data[i] counted counts[i] times (default once)."""
    sq = np.zeros(data[0].x.shape[1])
    count = 0.0
    for c, times in zip(data, counts or [1.0] * len(data), strict=True):
        if not c.steps:
            continue
        size = np.bincount(c.step_of, minlength=c.steps)[:, None]
        mean = np.stack(
            [np.bincount(c.step_of, weights=col, minlength=c.steps) for col in c.x.T], axis=1
        )
        sq += times * ((c.x - (mean / size)[c.step_of]) ** 2).sum(axis=0)
        count += times * len(c.x)
    return np.sqrt(sq / max(count, 1))


def heldout(data: Sequence[Choices], w: np.ndarray) -> tuple[float, int, int]:
    """(summed log-likelihood, steps, correct next-task predictions) of weights on data."""
    ll, steps, hits = 0.0, 0, 0
    for c in data:
        if not c.steps:
            continue
        logp, _ = _step_log_softmax(c, w)
        ll += float(logp[c.chosen_rows].sum())
        best = np.maximum.reduceat(logp, c.starts)
        hits += int((logp[c.chosen_rows] >= best - 1e-12).sum())
        steps += c.steps
    return ll, steps, hits


def fisher(data: Sequence[Choices], w: np.ndarray) -> np.ndarray:
    """(F, F) Hessian of the summed negative log-likelihood: Σ_steps Cov_p(x)."""
    f = len(w)
    out = np.zeros((f, f))
    for c in data:
        if not c.steps:
            continue
        _, p = _step_log_softmax(c, w)
        mean = np.stack(
            [np.bincount(c.step_of, weights=p * col, minlength=c.steps) for col in c.x.T], axis=1
        )
        out += (c.x * p[:, None]).T @ c.x - mean.T @ mean
    return out
