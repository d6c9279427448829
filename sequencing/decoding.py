"""How the demonstrator chose: planning the whole order, or one next task at a time.

The same demos admit several readings. MaxEnt IRL reads a demo as a plan, near-optimal for
the summed reward over (S, l) features, and the sequencer searches for the best whole order
(`PLAN`). Many people and their rules choose step by step instead (the nearest hole next,
the highest region on the frontier, along the row and back), and such an order is not the
best whole order of any simple return. The step readings score each allowed next task in
the context of the order so far, history features included (`history`): a conditional logit
over the features (`STEPS`, the feature choice's own step model) or a gradient-boosted
ranker of the candidates (`RANKER`, `ranker`). They are decoded by beam search over full
histories (`decode`: no two histories are merged, since history features see more than
(S, l)); at width 1 that is the greedy order, each step's most likely next task. The first
task may come from the start model (`start`).

Training chooses the reading by leave-one-part-out cross-validation (`families`); the model
carries the choice, which `policy` reads and the sequencer follows.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from sequencing.choices import candidate_rows
from sequencing.features import PartFeatures
from sequencing.history import HISTORY_NAMES, History
from sequencing.rollout import advance, start
from sequencing.softdp import logsumexp

PLAN, STEPS, RANKER = "plan", "steps", "ranker"
POLICIES = (PLAN, STEPS, RANKER)
# (step, (M, N, F) candidate features, (M, N) allowed) -> (M, N) scores, higher preferred.
Scorer = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


def policy(model: Any) -> str:
    """The model's decoding: the one training chose where its parameters are there, else
    "plan"."""
    chosen = (model.training or {}).get("decoding") or {}
    if chosen.get("policy") == STEPS and chosen.get("step_weights"):
        return STEPS
    if chosen.get("policy") == RANKER and chosen.get("ranker"):
        return RANKER
    return PLAN


def split_weights(weights: Mapping[str, float]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """A step model's (S, l) feature names and history names, each in its canonical order."""
    history = tuple(n for n in HISTORY_NAMES if n in weights)
    return tuple(n for n in weights if n not in history), history


def linear_scorer(w: np.ndarray) -> Scorer:
    return lambda _t, x, _ok: x @ w


def decode(
    part: PartFeatures,
    history: tuple[str, ...],
    scorer: Scorer,
    width: int = 1,
    first: int | None = None,
) -> np.ndarray:
    """The most likely order under a step scorer, by beam search over full histories.

    Each order's score is the sum of its steps' log-softmax over the allowed tasks; `width`
    orders are kept per step (1: greedy, ties to the lowest task index, so the caller's task
    order breaks them). `first` forces the first task where it may come first.
    """
    roll, hist = start(part, 1), History.empty(1)
    n = part.n
    for t in range(part.n_active):
        x, ok = candidate_rows(part, roll, hist, history)
        scores = np.where(ok, scorer(t, x, ok), -np.inf)
        if t == 0 and first is not None and ok[0, first]:
            scores = np.where(np.arange(n) == first, 0.0, -np.inf)[None]
        logp = scores - logsumexp(scores, axis=1)[:, None]
        total = (roll.score[:, None] + logp).ravel()
        flat = np.argsort(-total, kind="stable")[:width]
        flat = flat[np.isfinite(total[flat])]
        rows, tasks = flat // n, flat % n
        hist = hist.extend(rows, tasks, part.positions)
        roll = advance(part, roll, rows, tasks, logp[rows, tasks])
    return roll.orders[int(np.argmax(roll.score))]


def step_order(
    model: Any, part: PartFeatures, weights: Mapping[str, float], width: int = 1,
    first: int | None = None,
) -> np.ndarray:  # fmt: skip
    """The step model's order on a part the model compiled (`decode`); `weights` over the
    model's features and any history features, plus the part's offset where a refit fitted
    one on answers about it (`offsets`)."""
    from sequencing.offsets import offset_weights

    _, history = split_weights(weights)
    weights = offset_weights((model.training or {}).get("decoding"), part, weights)
    w = np.array([weights.get(n, 0.0) for n in (*part.spec.layout, *history)])
    return decode(part, history, linear_scorer(w), width, first)
