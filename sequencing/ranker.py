"""A nonlinear ranker of the next task in context: gradient-boosted trees (LightGBM).

A linear step model weighs its features against each other the same way at every step; a
rule often does not ("the extremes first, the farthest of them next; then the nearest"),
which is an interaction between features and with how far the order has come. The ranker
scores each allowed candidate from the same columns as the step model (the candidate (S, l)
features and the history features) plus the share of tasks done, with LightGBM's LambdaRank
objective: each demo step is a query whose one relevant item is the task done. It is one of
the families the cross-validation chooses among (`families`); LightGBM is imported only here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sequencing.choices import Choices
from sequencing.decoding import Scorer

PARAMS: dict[str, Any] = {
    "objective": "lambdarank",
    "learning_rate": 0.1,
    "num_leaves": 15,
    "min_data_in_leaf": 5,
    "min_sum_hessian_in_leaf": 1e-3,
    "lambdarank_truncation_level": 3,
    "feature_fraction": 0.8,
    "bagging_fraction": 1.0,
    "num_threads": 1,
    "deterministic": True,
    "force_row_wise": True,
    "verbose": -1,
    "seed": 0,
}
ROUNDS = 80


def _rows(c: Choices) -> np.ndarray:
    return np.concatenate([c.x, c.progress[c.step_of][:, None]], axis=1)


def fit_ranker(data: Sequence[Choices], rounds: int = ROUNDS) -> str:
    """A LambdaRank booster over the steps of `data` (columns: theirs, then progress),
    returned as LightGBM's model text (what the model file keeps)."""
    import lightgbm

    used = [c for c in data if c.steps]
    x = np.concatenate([_rows(c) for c in used])
    y = np.concatenate([np.isin(np.arange(len(c.x)), c.chosen_rows).astype(float) for c in used])
    groups = np.concatenate([np.bincount(c.step_of, minlength=c.steps) for c in used])
    booster = lightgbm.train(PARAMS, lightgbm.Dataset(x, y, group=groups), num_boost_round=rounds)
    return str(booster.model_to_string())


def load_ranker(text: str) -> Any:
    """The booster of a model text (`fit_ranker`); ValueError when LightGBM cannot read it."""
    import lightgbm

    try:
        return lightgbm.Booster(model_str=text)
    except lightgbm.basic.LightGBMError as exc:
        raise ValueError(f"not a LightGBM model ({exc})") from exc


def ranker_scorer(booster: Any, n_active: int) -> Scorer:
    """Scores of every allowed candidate: the booster on its columns and the step's
    progress (t / n_active)."""

    def score(t: int, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
        out = np.full(ok.shape, -np.inf)
        rows = x[ok]
        if len(rows):
            progress = np.full((len(rows), 1), t / max(n_active, 1))
            # one thread: LightGBM's pool costs more than a step's few dozen rows (12 -> 2 ms)
            out[ok] = booster.predict(np.concatenate([rows, progress], axis=1), num_threads=1)
        return out

    return score
