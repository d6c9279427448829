"""Refitting a trained model to new demos and preferences: the quick update between an
expert's answers, which keeps the model's features instead of choosing them again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from sequencing.errors import TrainingError
from sequencing.features import FeatureSpec
from sequencing.model import Model
from sequencing.preferences import DEFAULT_WEIGHT, Preference, choose_weight, step_weights
from sequencing.rewards import LinearReward
from sequencing.tasks import Demos, TaskSet
from sequencing.trainconfig import DEFAULT_CONFIG, TrainConfig
from sequencing.training import choose_decoding, judged, train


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
    those features (no feature choice: cheap).
    """
    if not isinstance(model.reward, LinearReward):
        raise TrainingError("an update refits a linear reward; retrain an MLP with `train`")
    names = tuple(model.spec.names)
    chosen = (model.training or {}).get("selection")
    strength = float(chosen["strength"]) if chosen else 0.0
    used, stacked = judged(tasksets, demos, preferences)
    choice = None
    weight, beta = config.preference_weight, config.rationality()
    if weight is None and preferences and stacked:
        choice = choose_weight(
            used, stacked, preferences, names, False, config.max_folds, config.seed, strength,
            config.rationalities(),
        )  # fmt: skip
        weight, beta = choice.weight, choice.rationality
    weight = DEFAULT_WEIGHT if weight is None else weight
    if chosen and stacked:
        spec = FeatureSpec(names)
        start = step_weights(
            used, stacked, preferences, spec, strength, weight, beta, chosen.get("weights")
        )
        rounds = config.refit_rounds
    else:
        start, rounds = model.weights, config.max_rounds
    config = replace(
        config, features=names, reward="linear", preference_weight=weight,
        judge_rationality=beta, max_rounds=rounds,
    )  # fmt: skip
    updated = train(tasksets, demos, config, preferences=preferences, initial=start)
    if choice is not None and updated.training["preferences"]:
        updated.training["preferences"]["weight_choice"] = choice.summary()
    updated.training["selection"] = chosen  # the choice the features came from
    steps = start if chosen and stacked else None
    updated.training["decoding"] = choose_decoding(updated, tasksets, stacked, steps, strength)
    return updated
