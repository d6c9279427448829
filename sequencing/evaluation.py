"""How well a way of ordering reproduces demos on parts it was not trained on.

`cross_validate` holds out one group of parts at a time (the same folds as the feature
choice), trains on the rest, orders each held-out part and compares with its demos: next-task
accuracy (given the expert's prefix), position accuracy, Kendall τ, exact-order and
first-task rates. The learned model is refitted per fold with the features and the family
chosen on all parts (the choices are not repeated per fold, which makes the figure slightly
optimistic); nearest neighbour and the conditional logit on the same features run on the
same folds. Each fold refits the model the way it was fitted (`refit.update`: for chosen
features the step model at the chosen strength and one MaxEnt round, not a full MaxEnt run)
and fits its start model and ranker on the fold's parts (`foldfit`: `update` keeps them as
trained, having seen the held-out demos), so at most `max_folds` folds (default 5; parts
grouped round-robin above that) bound the cost; they run on the job's cores
(`threads.fold_map`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from sequencing.baselines import (
    conditional_logit_order,
    conditional_logit_scores,
    nearest_neighbour_order,
    nearest_neighbour_scores,
    train_conditional_logit,
)
from sequencing.foldfit import refit_decoders
from sequencing.metrics import (
    METRICS,
    exact_match,
    kendall_tau,
    next_task_hits,
    position_accuracy,
)
from sequencing.model import Model
from sequencing.refit import update
from sequencing.rewards import LinearReward
from sequencing.scoring import next_task_scores
from sequencing.selection import folds
from sequencing.sequencer import sequence_part
from sequencing.tasks import Demos, TaskSet, check_orders
from sequencing.threads import fold_map
from sequencing.trainconfig import TrainConfig
from sequencing.training import train

# What a method fitted on a fold gives: (predict order, next-task scores along demos).
Fitted = tuple[Callable[[TaskSet], np.ndarray], Callable[[TaskSet, np.ndarray], np.ndarray]]
Method = Callable[[Sequence[TaskSet], Demos], Fitted]  # fitted on (train parts, train demos)


def order_scores(predicted: np.ndarray, demo: np.ndarray) -> dict[str, float]:
    """Position accuracy, τ, exact match and first-task hit of one predicted order."""
    return {
        "position_accuracy": position_accuracy(predicted, demo),
        "kendall_tau": kendall_tau(predicted, demo),
        "exact": float(exact_match(predicted, demo)),
        "first_task": float(predicted[0] == demo[0]),
    }


def _learned(config: TrainConfig, trained: Model) -> Method:
    """The model's own fit on a fold: `update` repeats it on the model's features (a linear
    reward: the step model at the chosen strength, then the MaxEnt round), an MLP retrains."""

    def fit(parts: Sequence[TaskSet], demos: Demos) -> Fitted:
        if isinstance(trained.reward, LinearReward):
            model = update(trained, parts, demos, (), config)
            decoding = model.training.get("decoding")
            if decoding:  # update keeps them as trained: on every part, the held-out too
                model.training["decoding"] = refit_decoders(decoding, parts, demos)
        else:
            model = train(parts, demos, config)
        return (
            lambda ts: sequence_part(model, ts).orders[0].order,
            lambda ts, orders: next_task_scores(model, ts, orders),
        )

    return fit


def _nearest(parts: Sequence[TaskSet], demos: Demos) -> Fitted:
    return nearest_neighbour_order, nearest_neighbour_scores


def _logit(features: tuple[str, ...]) -> Method:
    def fit(parts: Sequence[TaskSet], demos: Demos) -> Fitted:
        model: Model = train_conditional_logit(parts, demos, features)
        return (
            lambda ts: conditional_logit_order(model, ts),
            lambda ts, orders: conditional_logit_scores(model, ts, orders),
        )

    return fit


def _score_fold(
    predict: Callable[[TaskSet], np.ndarray],
    scores: Callable[[TaskSet, np.ndarray], np.ndarray],
    held: Sequence[TaskSet],
    demos: Demos,
) -> tuple[list[dict[str, float]], int, int]:
    rows, hits, counted = [], 0, 0
    for ts in held:
        orders = check_orders(ts, demos[ts.part_id])
        predicted = predict(ts)
        rows += [order_scores(predicted, demo) for demo in orders]
        h, c = next_task_hits(scores(ts, orders), orders)
        hits, counted = hits + h, counted + c
    return rows, hits, counted


def cross_validate(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    model: Model,
    config: TrainConfig | None = None,
    max_folds: int = 5,
) -> dict[str, object] | None:
    """{"folds", "demos", "methods": {learned, nearest_neighbour, conditional_logit: mean
    held-out `METRICS`}} over the demos of every fold (module doc); None below two parts."""
    used = [ts for ts in tasksets if len(demos.get(ts.part_id, []))]
    if len(used) < 2:
        return None
    features = tuple(model.spec.names)
    config = config or TrainConfig()
    methods: dict[str, Method] = {
        "learned": _learned(replace(config, features=features), model),
        "nearest_neighbour": _nearest,
        "conditional_logit": _logit(features),
    }
    split = folds([ts.part_id for ts in used], max_folds)
    results: dict[str, dict[str, float]] = {}
    for name, method in methods.items():

        def fold(
            held_ids: list[str], method: Method = method
        ) -> tuple[list[dict[str, float]], int, int]:
            train_parts = [ts for ts in used if ts.part_id not in held_ids]
            held = [ts for ts in used if ts.part_id in held_ids]
            train_demos = {ts.part_id: demos[ts.part_id] for ts in train_parts}
            predict, scores = method(train_parts, train_demos)
            return _score_fold(predict, scores, held, demos)

        rows: list[dict[str, float]] = []
        hits, counted = 0, 0
        for fold_rows, h, c in fold_map(fold, split):  # the folds on the job's cores
            rows, hits, counted = rows + fold_rows, hits + h, counted + c
        summary = {key: float(np.mean([r[key] for r in rows])) for key in METRICS[1:]}
        results[name] = {"next_task_accuracy": hits / counted if counted else 1.0, **summary}
    return {"folds": len(split), "demos": len(rows), "methods": results}
