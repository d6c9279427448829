"""Refitting a trained model to new demos and preferences: the quick update between an
expert's answers, which keeps the model's features instead of choosing them again.

An answer must count: an engineer who said "B over A" and then sees the refitted model still
prefer A has been ignored. Against many demos a preference factor worth a few demos barely
moves the weights (8 demos' worth among 180 moved the review page's 67 % for A to 68 %), so
the refit raises the preference weight, ×ESCALATION at a time up to one answer worth as much
as every demo (MAX_SHARE), while the refitted reward disagrees with an answer
(`preferences.honoured`), and keeps the least weight that honours the most answers: where
answers contradict each other, or the demos beyond that, some stay unmet.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from sequencing.errors import TrainingError
from sequencing.features import FeatureSpec
from sequencing.model import Model
from sequencing.preferences import (
    DEFAULT_WEIGHT,
    Preference,
    choose_weight,
    honoured,
    step_weights,
)
from sequencing.rewards import LinearReward
from sequencing.tasks import Demos, TaskSet
from sequencing.trainconfig import DEFAULT_CONFIG, TrainConfig
from sequencing.training import choose_decoding, judged, train

ESCALATION = 4.0  # the preference weight's step while answers are not honoured
MAX_SHARE = 1.0  # the largest weight: one preference factor worth this share of the demos


def update(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Demos,
    preferences: Sequence[Preference],
    config: TrainConfig = DEFAULT_CONFIG,
) -> Model:
    """The model refitted to demos and preferences with its features kept (`training.train`
    would choose them again).

    It repeats the fit that made the model, restricted to its features, so that without
    preferences it gives the model back: a model whose features were chosen is refitted on
    the step model at the chosen strength (an L1 fit whose other weights were zero has the
    same optimum on its features alone), then MaxEnt for `refit_rounds` rounds; a model of
    named features runs MaxEnt from its weights. The preference weight is cross-validated on
    those features (no feature choice: cheap), then raised while that honours more answers
    (module doc); a weight given in `config` is kept as given.
    """
    if not isinstance(model.reward, LinearReward):
        raise TrainingError("an update refits a linear reward; retrain an MLP with `train`")
    names = tuple(model.spec.names)
    chosen = (model.training or {}).get("selection")
    strength = float(chosen["strength"]) if chosen else 0.0
    used, stacked = judged(tasksets, demos, preferences)
    choice = None
    weight, beta = config.preference_weight, config.rationality()
    escalate = weight is None and bool(preferences)
    if weight is None and preferences and stacked:
        choice = choose_weight(
            used, stacked, preferences, names, False, config.max_folds, config.seed, strength,
            config.rationalities(),
        )  # fmt: skip
        weight, beta = choice.weight, choice.rationality
    weight = DEFAULT_WEIGHT if weight is None else weight
    config = replace(config, features=names, reward="linear", judge_rationality=beta)
    spec = FeatureSpec(names)
    cap = max(DEFAULT_WEIGHT, MAX_SHARE * sum(len(v) for v in stacked.values()))
    steps = chosen.get("weights") if chosen else None  # the feature choice's own weights
    fits: list[_Fit] = []
    while True:
        start = (
            step_weights(used, stacked, preferences, spec, strength, weight, beta, steps)
            if chosen and stacked
            else None
        )
        fitted = _fit(model, tasksets, demos, preferences, config, weight, start)
        fits.append(_Fit(weight, fitted, start, *honoured(used, preferences, spec, fitted.weights)))
        last = fits[-1]
        if not escalate or last.agreed == last.decidable or weight >= cap:
            break
        weight = min(cap, weight * ESCALATION)
    kept = max(fits, key=lambda f: (f.agreed, -f.weight))  # the least weight that honours most
    updated = kept.model
    record = updated.training["preferences"]
    if record:
        if choice is not None:
            record["weight_choice"] = choice.summary()
        record["honoured"] = {"factors": kept.agreed, "decidable": kept.decidable}
        record["escalation"] = [
            {"weight": f.weight, "honoured": f.agreed, "decidable": f.decidable} for f in fits
        ]
    updated.training["selection"] = chosen  # the choice the features came from
    updated.training["decoding"] = choose_decoding(updated, tasksets, stacked, kept.start, strength)
    return updated


@dataclass
class _Fit:
    weight: float
    model: Model
    start: Mapping[str, float] | None  # the step model's weights it started from
    agreed: int  # preference factors the refit honours
    decidable: int  # of those any weights could


def _fit(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Demos,
    preferences: Sequence[Preference],
    config: TrainConfig,
    weight: float,
    start: Mapping[str, float] | None,
) -> Model:
    """MaxEnt at this preference weight: `refit_rounds` from the step model's weights, or
    `max_rounds` from the model's own (named features)."""
    rounds = config.max_rounds if start is None else config.refit_rounds
    config = replace(config, preference_weight=weight, max_rounds=rounds)
    initial = model.weights if start is None else start
    return train(tasksets, demos, config, preferences=preferences, initial=initial)
