"""Training: a reward fitted to demos and expert preferences, and the record of how.

`train` chooses the features (named, or among the candidates the parts support:
`selection`), the preference weight and the judge's rationality (cross-validated when not
given: `preferences.choose_weight`), fits MaxEnt IRL from the step model's weights
(`fitting`), and keeps with the model what it chose and measured: the log-likelihoods, the
Laplace posterior of a linear reward (`posterior`) and the decoding that reproduces the demos
better (`choose_decoding`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from sequencing.candidates import candidate_features
from sequencing.decoding import PLAN, STEPS, step_order
from sequencing.errors import TrainingError
from sequencing.families import FamilyChoice, choose_family
from sequencing.features import BASE_FEATURES, FeatureSpec, quantity_of, split_name
from sequencing.fitting import (
    FitPart,
    fit,
    mean_log_likelihood,
    part_summary,
    prepare_parts,
    split_holdout,
)
from sequencing.metrics import position_accuracy
from sequencing.model import Model
from sequencing.posterior import posterior_record
from sequencing.preferences import (
    Compared,
    Preference,
    WeightChoice,
    choose_weight,
    compare,
    comparisons_under,
    preference_log_likelihood,
    step_weights,
)
from sequencing.rewards import LinearReward, LinearWeights, Reward
from sequencing.selection import Selection, cached_steps, select_features
from sequencing.sequencer import sequence_part
from sequencing.tasks import Demos, TaskSet, check_orders
from sequencing.trainconfig import DEFAULT_CONFIG, TrainConfig


def _named_quantities_exist(spec: FeatureSpec, tasksets: Sequence[TaskSet]) -> None:
    """A named attribute that no training part carries is a typo, not a missing value."""
    have = {name for ts in tasksets for name in ts.attributes}
    cats = {name for ts in tasksets for name in ts.categories}
    for name in spec.names:
        q = quantity_of(name)
        if q is not None and not q.startswith("@") and q not in have:
            raise TrainingError(
                f"feature {name!r}: no training part has attribute {q!r} (they have {sorted(have)})"
            )
        base, arg = split_name(name)
        if base == "cat_change" and arg not in cats:
            raise TrainingError(f"feature {name!r}: no training part has category {arg!r}")


def judged(
    tasksets: Sequence[TaskSet], demos: Demos, prefs: Sequence[Preference]
) -> tuple[list[TaskSet], dict[str, np.ndarray]]:
    """The parts with demos or preferences, and the demos stacked per demonstrated part."""
    shown = {pid for pid, orders in demos.items() if len(orders)}
    used = [ts for ts in tasksets if ts.part_id in shown | {p.part_id for p in prefs}]
    demonstrated = [ts for ts in used if ts.part_id in shown]
    return used, {ts.part_id: check_orders(ts, demos[ts.part_id]) for ts in demonstrated}


Progress = Callable[[str, int, int], None]


def _spec_of(selection: Selection) -> FeatureSpec:
    """The lattice's features of a choice; `travel` when it kept history features only."""
    return FeatureSpec(selection.features or ("travel",))


def _choose(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    prefs: Sequence[Preference],
    config: TrainConfig,
    progress: Progress | None = None,
) -> tuple[FeatureSpec, Selection | None, WeightChoice | None]:
    """Features (named, or chosen on demos and preferences), the preference weight and the
    judge's rationality (chosen together unless the weight is given)."""
    used, stacked = judged(tasksets, demos, prefs)
    named = config.features
    if named is None and not stacked:  # preferences alone: too little to choose among many
        named = BASE_FEATURES
    if named is not None:
        spec = FeatureSpec(tuple(named))
        _named_quantities_exist(spec, tasksets)
    if not prefs or not stacked or config.preference_weight is not None:
        selection = None
        if named is None:
            candidates = candidate_features(used)
            comps = None
            if prefs and config.preference_weight:
                comps = comparisons_under(
                    used, prefs, FeatureSpec(candidates), config.rationality()
                )
            weight = config.preference_weight or 0.0
            selection = select_features(
                used, stacked, candidates, config.max_folds, comps, weight, progress=progress
            )
            spec = _spec_of(selection)
        return spec, selection, None
    candidates = candidate_features(used) if named is None else tuple(named)
    choice = choose_weight(
        used, stacked, prefs, candidates, named is None, config.max_folds, config.seed,
        rationalities=config.rationalities(),
    )  # fmt: skip
    if choice.selection is not None:
        spec = _spec_of(choice.selection)
    return spec, choice.selection, choice


def train(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    config: TrainConfig = DEFAULT_CONFIG,
    validation: Demos | None = None,
    preferences: Sequence[Preference] = (),
    initial: Mapping[str, float] | None = None,
    progress: Progress | None = None,
) -> Model:
    """Fit a reward to demos (part_id -> orders of task indices) and preferences of the parts.

    Features are `config.features`, or chosen among the candidates the parts support
    (`selection.select_features`, preferences included, history features for the step
    model), and the model family by leave-one-part-out CV (`families.choose_family`): the
    plan is MaxEnt from the step model's (S, l) weights, the step model and the ranker keep
    the step fit (MaxEnt runs for them too when there are preferences, which the reward
    carries). With preferences alone (no demo anywhere) the base features. Held-out demos
    for early stopping are `validation` if given, else a random `config.holdout` share of
    `demos` (none by default). `initial`, weights of a linear reward over `config.features`,
    starts the fit there, for `config.max_rounds` rounds (`refit.update`). `progress`, if
    given, is called as progress(stage, done, total) while training runs (stages "L1 path",
    "fold", "MaxEnt"). Each part's demo steps are computed once (`selection.cached_steps`).
    """
    with cached_steps():
        return _train(tasksets, demos, config, validation, preferences, initial, progress)


def _train(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    config: TrainConfig,
    validation: Demos | None,
    preferences: Sequence[Preference],
    initial: Mapping[str, float] | None,
    progress: Progress | None,
) -> Model:
    rng = np.random.default_rng(config.seed)
    _check_parts(tasksets, demos, preferences)
    spec, selection, choice = _choose(tasksets, demos, preferences, config, progress)
    family = None
    if selection is not None and selection.folds:
        _, stacked = judged(tasksets, demos, preferences)
        family = choose_family(tasksets, stacked, selection, progress)
    if choice is not None:
        config = replace(
            config, preference_weight=choice.weight, judge_rationality=choice.rationality
        )
    if validation is None:
        demos, validation = split_holdout(demos, config.holdout, rng)
    limit = config.limit(len(spec.names))
    parts = prepare_parts(tasksets, demos, validation, spec, limit)
    compared = compare(tasksets, preferences, spec, config.rationality())
    if not any(len(p.train_orders) for p in parts) and not compared:
        raise TrainingError("no training demos")
    # MaxEnt for the plan, for preferences (which the reward carries) and for an MLP; a step
    # or ranker family keeps the step fit's (S, l) weights, in numpy (no torch)
    maxent = family is None or family.policy == PLAN or bool(compared) or config.reward != "linear"
    fitted = _module(spec, config) if maxent else None
    n_pair, n_set = len(spec.pair_names), len(spec.set_names)
    reward = fitted if fitted is not None else LinearWeights(n_pair, n_set)
    if isinstance(reward, LinearReward):
        plan = family.plan_weights if family is not None else None
        config = _start(reward, spec, config, selection, initial, plan)
    history: list[dict[str, float | None]] = []
    if fitted is not None:
        if progress is not None:
            progress("MaxEnt", 0, 1)
        history = fit(fitted, parts, compared, config, rng)
        if progress is not None:
            progress("MaxEnt", 1, 1)
    model = Model(spec=spec, reward=reward, exact_limit=limit, is_samples=config.is_samples)
    _record(model, fitted, parts, compared, history, preferences, config, selection, choice)
    if isinstance(reward, LinearReward):
        _record_linear(model, tasksets, parts, preferences, config, selection, family)
    return model


def _check_parts(
    tasksets: Sequence[TaskSet], demos: Demos, preferences: Sequence[Preference]
) -> None:
    """Something to learn from, and only on the parts given."""
    if not any(len(v) for v in demos.values()) and not preferences:
        raise TrainingError("no training demos or preferences")
    known = {t.part_id for t in tasksets}
    unknown = sorted((set(demos) | {p.part_id for p in preferences}) - known)
    if unknown:
        raise TrainingError(f"demos or preferences for unknown parts {unknown}")


def _module(spec: FeatureSpec, config: TrainConfig) -> Reward:
    """The reward as the torch module MaxEnt fits (`trainable`, which imports torch)."""
    from sequencing.trainable import make_reward

    return make_reward(
        config.reward, len(spec.pair_names), len(spec.set_names), config.hidden, config.seed
    )


def _start(
    reward: LinearReward,
    spec: FeatureSpec,
    config: TrainConfig,
    selection: Selection | None,
    initial: Mapping[str, float] | None,
    plan: Mapping[str, float] | None = None,
) -> TrainConfig:
    """Start a linear reward at the family choice's plan weights (the step model's (S, l)
    part), else the feature choice's step-model weights, else `initial`; the config to fit
    with: after a choice, `refit_rounds` rounds."""
    start = plan if plan is not None else selection.weights if selection is not None else initial
    if start is not None:
        reward.set_weights(np.array([start.get(n, 0.0) for n in spec.layout]))
    return config if selection is None else replace(config, max_rounds=config.refit_rounds)


def _record(
    model: Model,
    fitted: Reward | None,
    parts: list[FitPart],
    compared: list[Compared],
    history: list[dict[str, float | None]],
    preferences: Sequence[Preference],
    config: TrainConfig,
    selection: Selection | None,
    choice: WeightChoice | None,
) -> None:
    """Keep with the model how it was fitted and what the fit reached (`Model.training`;
    `fitted`, the module MaxEnt fitted, None where it did not run), and what it was fitted
    on (`Model.data`)."""
    n_train = sum(len(p.train_orders) for p in parts)
    n_val = sum(len(p.val_orders) for p in parts)
    train_ll = val_ll = pref_ll = None  # no MaxEnt fit (a step family won): not the model's
    n_factors = 0
    if fitted is not None:
        import torch

        with torch.no_grad():
            train_ll = float(mean_log_likelihood(fitted, parts, "train")[0])
            val_ll = float(mean_log_likelihood(fitted, parts, "val")[0])
            total, n_factors = preference_log_likelihood(fitted, compared)
            pref_ll = float(total)
    n_approx = sum(not p.is_exact for p in parts)
    model.training = {
        "reward": config.reward,
        "l2": config.l2,
        "holdout": config.holdout,
        "rounds": len(history),
        "train_log_likelihood_per_demo": train_ll if n_train and history else None,
        "validation_log_likelihood_per_demo": val_ll if n_val and history else None,
        "estimator": {"exact_parts": len(parts) - n_approx, "importance_sampled_parts": n_approx},
        "selection": selection.summary() if selection is not None else None,
        "preferences": _preference_summary(preferences, n_factors, pref_ll, config, choice),
        "history": history,
    }
    model.data = {
        "train_demos": n_train,
        "validation_demos": n_val,
        "preferences": len(preferences),
        "parts": [part_summary(p) for p in parts],
    }


def _record_linear(
    model: Model,
    tasksets: Sequence[TaskSet],
    parts: list[FitPart],
    preferences: Sequence[Preference],
    config: TrainConfig,
    selection: Selection | None,
    family: FamilyChoice | None = None,
) -> None:
    """What a linear reward keeps besides: its posterior, for active questions (where
    `config.posteriors`), and the decoding that reproduces the demos it was fitted to better
    (the family choice where it ran, else `choose_decoding`)."""
    fitted = {p.taskset.part_id: p.train_orders for p in parts if len(p.train_orders)}
    if config.posteriors:
        model.training["posterior"] = posterior_record(
            model, tasksets, fitted, preferences, config.preference_weight or 0.0,
            config.rationality(), config.l2,
        )  # fmt: skip
    if family is not None:
        model.training["decoding"] = family.record()
        return
    steps = selection.weights if selection is not None else None
    strength = selection.strength if selection is not None else 0.0
    model.training["decoding"] = choose_decoding(model, tasksets, fitted, steps, strength)


def _preference_summary(
    prefs: Sequence[Preference],
    factors: int,
    log_likelihood: float | None,
    config: TrainConfig,
    choice: WeightChoice | None,
) -> dict[str, object] | None:
    """The preferences' share of the training record (None without preferences, with
    which MaxEnt runs and `log_likelihood` is its)."""
    if not prefs or log_likelihood is None:
        return None
    return {
        "count": len(prefs),
        "factors": factors,
        "weight": config.preference_weight,
        "rationality": config.rationality(),
        "weight_choice": choice.summary() if choice is not None else None,
        "train_log_likelihood_per_factor": log_likelihood / max(factors, 1),
    }


def choose_decoding(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Mapping[str, np.ndarray],
    weights: Mapping[str, float] | None,
    strength: float = 0.0,
) -> dict[str, object]:
    """The decoding (`decoding`) that reproduces the demos better, with the figures.

    Each demonstrated part is decoded both ways, and the way whose orders agree with the
    demos at more positions is kept: the step model refitted without that part (leave one
    part out; a convex fit at the chosen strength, cheap), the plan with the model as trained
    (a MaxEnt refit per part would cost a training run each). The plan has seen every demo,
    the steps have not, so the steps must win against that head start. "plan" on a tie, with
    fewer than two demonstrated parts, and for a model without a step model (named
    features). The held-out effect is measured in docs/benchmarks/rules.md.

    ``demos``: the demos stacked per part; ``weights``: the step model's, at L1 ``strength``.
    """
    shown = [ts for ts in tasksets if ts.part_id in demos and len(demos[ts.part_id])]
    if not weights or len(shown) < 2:
        return {"policy": PLAN, "step_weights": dict(weights or {}) or None, "demo_accuracy": None}
    plan, steps = [], []
    for ts in shown:
        others = [o for o in shown if o is not ts]
        rest = {o.part_id: demos[o.part_id] for o in others}
        fold = step_weights(others, rest, (), model.spec, strength, 0.0, start=weights)
        planned = sequence_part(model, ts, decoding=PLAN).orders[0].order
        greedy = step_order(model, model.compile(ts), fold)
        plan += [position_accuracy(planned, d) for d in demos[ts.part_id]]
        steps += [position_accuracy(greedy, d) for d in demos[ts.part_id]]
    accuracy = {PLAN: float(np.mean(plan)), STEPS: float(np.mean(steps))}
    chosen = STEPS if accuracy[STEPS] > accuracy[PLAN] else PLAN
    return {"policy": chosen, "step_weights": dict(weights), "demo_accuracy": accuracy}
