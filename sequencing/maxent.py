"""MaxEnt inverse reinforcement learning (Ziebart 2008) across the demos of many parts.

P(τ | part) = exp(R_ψ(τ)) / Z_ψ(part), R_ψ(τ) the sum of step rewards. Training maximises the
mean log-likelihood per demo minus an L2 penalty with L-BFGS (float64). log Z is exact (soft
Held–Karp over the subset lattice) for parts with at most `exact_limit` schedulable tasks and
importance-sampled (`approx`) above it. Training runs in rounds; after each, the held-out demos'
log-likelihood decides early stopping, and importance samples are re-drawn from the current
reward. Expert preferences (`preferences`) add their Plackett–Luce log-likelihood over the
order returns under the same reward scaled by the judge's rationality, each factor worth
`preference_weight` demo steps (both chosen by cross-validation when not given); a part with
preferences and no demos needs no log Z.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from sequencing.approx import SampledPart, draw_samples, log_partition_is
from sequencing.candidates import candidate_features
from sequencing.decoding import PLAN, STEPS, step_order
from sequencing.errors import TrainingError
from sequencing.features import (
    BASE_FEATURES,
    FeatureSpec,
    PartFeatures,
    compile_part,
    quantity_of,
    split_name,
)
from sequencing.metrics import position_accuracy
from sequencing.model import Model
from sequencing.posterior import posterior_record
from sequencing.preferences import (
    DEFAULT_RATIONALITY,
    DEFAULT_WEIGHT,
    RATIONALITIES,
    Compared,
    Preference,
    WeightChoice,
    by_part,
    choose_weight,
    compare,
    comparisons_under,
    preference_log_likelihood,
    step_weights,
)
from sequencing.rewards import DTYPE, LinearReward, Reward, make_reward
from sequencing.rollout import advance, order_tensors, start, step_rewards
from sequencing.selection import Selection, select_features
from sequencing.sequencer import sequence_part
from sequencing.softdp import ExactPart, compile_exact, log_partition, next_task_values
from sequencing.tasks import Demos, TaskSet, check_orders


@dataclass(frozen=True)
class TrainConfig:
    """Training options.

    features None: build every candidate the parts support and choose among them
    (`selection`); a tuple names the features. holdout: share of the demos held out for
    early stopping (0: train on every demo). refit_rounds: MaxEnt rounds after an automatic
    choice, which starts from the step-model weights (more importance-sampled rounds
    lowered held-out accuracy on the rule benchmark). exact_limit None means 16 for the
    linear reward, 12 for the MLP, lower with many features (`limit`). preference_weight:
    worth of one preference factor in demo steps; judge_rationality: β of the judge's
    answers (1 = as rational as the demonstrator); None chooses each by cross-validation
    (`preferences.choose_weight`).
    """

    features: tuple[str, ...] | None = None
    reward: str = "linear"
    hidden: int = 16
    l2: float = 1e-3
    max_rounds: int = 30
    iters_per_round: int = 20
    patience: int = 2
    holdout: float = 0.0
    exact_limit: int | None = None
    is_samples: int = 512
    max_folds: int = 10
    refit_rounds: int = 1
    preference_weight: float | None = None
    judge_rationality: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.holdout < 1.0:
            raise TrainingError(f"holdout: must be in [0, 1), got {self.holdout}")
        if self.l2 < 0 or not np.isfinite(self.l2):
            raise TrainingError(f"l2: must be a finite number ≥ 0, got {self.l2}")
        if self.max_folds < 2:
            raise TrainingError(f"max_folds: must be ≥ 2, got {self.max_folds}")
        w = self.preference_weight
        if w is not None and not (np.isfinite(w) and w >= 0):
            raise TrainingError(f"preference_weight: must be a finite number ≥ 0, got {w}")
        b = self.judge_rationality
        if b is not None and not (np.isfinite(b) and b > 0):
            raise TrainingError(f"judge_rationality: must be a finite number > 0, got {b}")

    def rationality(self) -> float:
        """β when given, else the default a single choice falls back to."""
        return DEFAULT_RATIONALITY if self.judge_rationality is None else self.judge_rationality

    def rationalities(self) -> tuple[float, ...]:
        """The βs cross-validation chooses among: the given one, else RATIONALITIES."""
        return RATIONALITIES if self.judge_rationality is None else (self.judge_rationality,)

    def limit(self, features: int) -> int:
        """The exact limit for a reward over `features` features: `exact_limit`, else the
        largest N ≤ 16 (12 for the MLP) whose lattice pass, O(2^N N² F), costs at most what
        N = 16 with the 8 base features does."""
        if self.exact_limit is not None:
            return self.exact_limit
        top = 16 if self.reward == "linear" else 12
        budget = 2**16 * 16**2 * 8
        return max(n for n in range(2, top + 1) if 2**n * n * n * max(features, 1) <= budget)


@dataclass
class _Part:
    taskset: TaskSet
    features: PartFeatures
    exact: ExactPart | None
    train: tuple[torch.Tensor, torch.Tensor] | None
    val: tuple[torch.Tensor, torch.Tensor] | None
    train_orders: np.ndarray
    samples: SampledPart | None = None


def _split(demos: Demos, fraction: float, rng: np.random.Generator) -> tuple[Demos, Demos]:
    pairs = [(pid, i) for pid, orders in demos.items() for i in range(len(orders))]
    n_val = round(fraction * len(pairs)) if len(pairs) > 1 else 0
    held = {pairs[i] for i in rng.permutation(len(pairs))[:n_val]}
    train = {p: [o for i, o in enumerate(v) if (p, i) not in held] for p, v in demos.items()}
    val = {p: [o for i, o in enumerate(v) if (p, i) in held] for p, v in demos.items()}
    return train, val


def _log_z(reward: Reward, part: _Part) -> torch.Tensor:
    if part.exact is not None:
        return log_partition(reward, part.exact)
    assert part.samples is not None
    return log_partition_is(reward, part.samples)


def _mean_ll(reward: Reward, parts: list[_Part], which: str) -> tuple[torch.Tensor, int]:
    total = torch.zeros((), dtype=torch.float64)
    count = 0
    for part in parts:
        feats = part.train if which == "train" else part.val
        if feats is None:
            continue
        n = feats[0].shape[0]
        total = total + reward(*feats).sum() - n * _log_z(reward, part)
        count += n
    return total / max(count, 1), count


def _objective(
    reward: Reward, parts: list[_Part], compared: list[Compared], weight: float
) -> torch.Tensor:
    """Mean train log-likelihood per demo plus `weight` × the preference log-likelihood per
    demo (per preference factor when there are no demos)."""
    demo_ll, demos = _mean_ll(reward, parts, "train")
    if not compared:
        return demo_ll
    pref_ll, factors = preference_log_likelihood(reward, compared)
    if not demos:
        return pref_ll / factors
    return demo_ll + weight * pref_ll / demos


def _lbfgs_step(
    optimiser: torch.optim.LBFGS,
    reward: Reward,
    parts: list[_Part],
    compared: list[Compared],
    config: TrainConfig,
) -> float:
    """One L-BFGS call on −objective + l2·‖θ‖²; returns the starting loss."""
    weight = config.preference_weight or 0.0

    def closure() -> torch.Tensor:
        optimiser.zero_grad()
        penalty = sum((p**2).sum() for p in reward.parameters())
        loss = -_objective(reward, parts, compared, weight) + config.l2 * penalty
        loss.backward()
        return loss

    return float(optimiser.step(closure).detach())


def _prepare(
    tasksets: Sequence[TaskSet], train: Demos, val: Demos, spec: FeatureSpec, limit: int
) -> list[_Part]:
    by_id = {t.part_id: t for t in tasksets}
    unknown = sorted((set(train) | set(val)) - set(by_id))
    if unknown:
        raise TrainingError(f"demos for unknown parts {unknown}")
    parts = []
    for ts in tasksets:
        tr = check_orders(ts, train.get(ts.part_id, []))
        va = check_orders(ts, val.get(ts.part_id, []))
        if not len(tr) and not len(va):
            continue
        feats = compile_part(ts, spec)
        exact = compile_exact(feats) if feats.n_active <= limit else None
        train_f = order_tensors(feats, tr) if len(tr) else None
        val_f = order_tensors(feats, va) if len(va) else None
        parts.append(_Part(ts, feats, exact, train_f, val_f, tr))
    return parts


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


def _judged(
    tasksets: Sequence[TaskSet], demos: Demos, prefs: Sequence[Preference]
) -> tuple[list[TaskSet], dict[str, np.ndarray]]:
    """The parts with demos or preferences, and the demos stacked per demonstrated part."""
    shown = {pid for pid, orders in demos.items() if len(orders)}
    used = [ts for ts in tasksets if ts.part_id in shown | {p.part_id for p in prefs}]
    demonstrated = [ts for ts in used if ts.part_id in shown]
    return used, {ts.part_id: check_orders(ts, demos[ts.part_id]) for ts in demonstrated}


def _choose(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    prefs: Sequence[Preference],
    config: TrainConfig,
) -> tuple[FeatureSpec, Selection | None, WeightChoice | None]:
    """Features (named, or chosen on demos and preferences), the preference weight and the
    judge's rationality (chosen together unless the weight is given)."""
    used, stacked = _judged(tasksets, demos, prefs)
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
            selection = select_features(used, stacked, candidates, config.max_folds, comps, weight)
            spec = FeatureSpec(selection.features)
        return spec, selection, None
    candidates = candidate_features(used) if named is None else tuple(named)
    choice = choose_weight(
        used, stacked, prefs, candidates, named is None, config.max_folds, config.seed,
        rationalities=config.rationalities(),
    )  # fmt: skip
    if choice.selection is not None:
        spec = FeatureSpec(choice.selection.features)
    return spec, choice.selection, choice


def train(
    tasksets: Sequence[TaskSet],
    demos: Demos,
    config: TrainConfig = TrainConfig(),
    validation: Demos | None = None,
    preferences: Sequence[Preference] = (),
    initial: Mapping[str, float] | None = None,
) -> Model:
    """Fit a reward to demos (part_id -> orders of task indices) and preferences of the parts.

    Features are `config.features`, or chosen among the candidates the parts support
    (`selection.select_features`, preferences included), whose step-model weights start the
    MaxEnt fit; with preferences alone (no demo anywhere) the base features. Held-out demos
    for early stopping are `validation` if given, else a random `config.holdout` share of
    `demos` (none by default). `initial`, weights of a linear reward over `config.features`,
    starts the fit there, for `config.max_rounds` rounds (`update`).
    """
    rng = np.random.default_rng(config.seed)
    if not any(len(v) for v in demos.values()) and not preferences:
        raise TrainingError("no training demos or preferences")
    known = {t.part_id for t in tasksets}
    unknown = sorted((set(demos) | {p.part_id for p in preferences}) - known)
    if unknown:
        raise TrainingError(f"demos or preferences for unknown parts {unknown}")
    spec, selection, weight_choice = _choose(tasksets, demos, preferences, config)
    if weight_choice is not None:
        config = replace(
            config,
            preference_weight=weight_choice.weight,
            judge_rationality=weight_choice.rationality,
        )
    if validation is None:
        demos, validation = _split(demos, config.holdout, rng)
    limit = config.limit(len(spec.names))
    parts = _prepare(tasksets, demos, validation, spec, limit)
    by_id = {t.part_id: t for t in tasksets}
    compared = [
        compare(by_id[pid], of_part, spec, config.rationality())
        for pid, of_part in by_part(preferences).items()
    ]
    if not any(p.train is not None for p in parts) and not compared:
        raise TrainingError("no training demos")
    reward = make_reward(
        config.reward, len(spec.pair_names), len(spec.set_names), config.hidden, config.seed
    )
    if selection is not None and isinstance(reward, LinearReward):
        reward.set_weights(torch.tensor([selection.weights[n] for n in spec.layout], dtype=DTYPE))
        config = replace(config, max_rounds=config.refit_rounds)
    elif initial is not None and isinstance(reward, LinearReward):
        reward.set_weights(torch.tensor([initial[n] for n in spec.layout], dtype=DTYPE))
    history = _fit(reward, parts, compared, config, rng)
    with torch.no_grad():
        train_ll, n_train = _mean_ll(reward, parts, "train")
        val_ll, n_val = _mean_ll(reward, parts, "val")
        pref_ll, n_factors = preference_log_likelihood(reward, compared)
    model = Model(spec=spec, reward=reward, exact_limit=limit, is_samples=config.is_samples)
    n_approx = sum(p.exact is None for p in parts)
    model.training = {
        "reward": config.reward,
        "l2": config.l2,
        "holdout": config.holdout,
        "rounds": len(history),
        "train_log_likelihood_per_demo": float(train_ll) if n_train else None,
        "validation_log_likelihood_per_demo": float(val_ll) if n_val else None,
        "estimator": {"exact_parts": len(parts) - n_approx, "importance_sampled_parts": n_approx},
        "selection": selection.summary() if selection is not None else None,
        "preferences": _preference_summary(preferences, n_factors, pref_ll, config, weight_choice),
        "history": history,
    }
    if isinstance(reward, LinearReward):
        fitted = {p.taskset.part_id: p.train_orders for p in parts if len(p.train_orders)}
        model.training["posterior"] = posterior_record(
            model, tasksets, fitted, preferences, config.preference_weight or 0.0,
            config.rationality(), config.l2,
        )  # fmt: skip
        steps = selection.weights if selection is not None else None
        strength = selection.strength if selection is not None else 0.0
        stacked = _judged(tasksets, demos, ())[1]
        model.training["decoding"] = choose_decoding(model, tasksets, stacked, steps, strength)
    model.data = {
        "train_demos": n_train,
        "validation_demos": n_val,
        "preferences": len(preferences),
        "parts": [_part_summary(p) for p in parts],
    }
    return model


def update(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Demos,
    preferences: Sequence[Preference],
    config: TrainConfig = TrainConfig(),
) -> Model:
    """The model refitted to demos and preferences with its features kept: the quick update
    between an expert's answers (`train` also re-chooses the features).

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
    used, stacked = _judged(tasksets, demos, preferences)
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
    features). The held-out effect is measured in docs/benchmarks.md ("Rule demonstrators").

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


def _preference_summary(
    prefs: Sequence[Preference],
    factors: int,
    log_likelihood: torch.Tensor,
    config: TrainConfig,
    choice: WeightChoice | None,
) -> dict[str, object] | None:
    if not prefs:
        return None
    return {
        "count": len(prefs),
        "factors": factors,
        "weight": config.preference_weight,
        "rationality": config.rationality(),
        "weight_choice": choice.summary() if choice is not None else None,
        "train_log_likelihood_per_factor": float(log_likelihood) / max(factors, 1),
    }


def _fit(
    reward: Reward,
    parts: list[_Part],
    compared: list[Compared],
    config: TrainConfig,
    rng: np.random.Generator,
) -> list[dict[str, float | None]]:
    """Rounds of L-BFGS with early stopping on the held-out demos; leaves the best parameters.

    Importance samples are re-drawn from the current reward at the start of each round, and
    the optimiser restarted, since the objective changes with them.
    """
    approximate = [p for p in parts if p.exact is None]
    best_state, best_val, stale = copy.deepcopy(reward.state_dict()), -np.inf, 0
    history: list[dict[str, float | None]] = []
    optimiser = None
    for _ in range(config.max_rounds):
        for part in approximate:
            part.samples = draw_samples(
                part.features, reward, config.is_samples, rng, part.train_orders
            )
        if optimiser is None or approximate:
            optimiser = torch.optim.LBFGS(
                reward.parameters(),
                max_iter=config.iters_per_round,
                history_size=20,
                line_search_fn="strong_wolfe",
                tolerance_grad=1e-10,
                tolerance_change=1e-13,
            )
        loss = _lbfgs_step(optimiser, reward, parts, compared, config)
        with torch.no_grad():
            val_ll, n_val = _mean_ll(reward, parts, "val")
        history.append({"loss": loss, "validation_ll": float(val_ll) if n_val else None})
        if n_val and float(val_ll) > best_val + 1e-9:
            best_state, best_val, stale = copy.deepcopy(reward.state_dict()), float(val_ll), 0
        elif n_val:
            stale += 1
            if stale >= config.patience:
                break
        if not n_val and len(history) > 1 and abs(history[-2]["loss"] - loss) < 1e-10:
            break
    if best_val > -np.inf:
        reward.load_state_dict(best_state)
    return history


def _part_summary(part: _Part) -> dict[str, object]:
    return {
        "part_id": part.taskset.part_id,
        "tasks": part.taskset.n,
        "schedulable": part.features.n_active,
        "train_demos": 0 if part.train is None else int(part.train[0].shape[0]),
        "validation_demos": 0 if part.val is None else int(part.val[0].shape[0]),
        "estimator": "exact" if part.exact is not None else "importance_sampling",
    }


def log_likelihood(
    model: Model, taskset: TaskSet, orders: Sequence[np.ndarray], seed: int = 0
) -> np.ndarray:
    """Log-likelihood of each demo under the model (importance-sampled log Z above the limit)."""
    part = model.compile(taskset)
    stacked = check_orders(taskset, orders)
    if not len(stacked):
        return np.zeros(0)
    feats = order_tensors(part, stacked)
    with torch.no_grad():
        if part.n_active <= model.exact_limit:
            log_z = log_partition(model.reward, compile_exact(part))
        else:
            samples = draw_samples(
                part, model.reward, model.is_samples, np.random.default_rng(seed)
            )
            log_z = log_partition_is(model.reward, samples)
        return (model.reward(*feats).sum(dim=-1) - log_z).numpy()


def next_task_scores(model: Model, taskset: TaskSet, orders: Sequence[np.ndarray]) -> np.ndarray:
    """(D, K, N) scores of each candidate next task along each demo's prefixes (-inf: not allowed).

    Within the exact limit these are the MaxEnt soft Q-values (reward now plus soft value of
    the rest); above it, the immediate reward alone.
    """
    part = model.compile(taskset)
    stacked = check_orders(taskset, orders)
    if part.n_active <= model.exact_limit:
        return next_task_values(model.reward, compile_exact(part), stacked)
    return step_scores_along(part, model.reward, stacked)


def step_scores_along(part: PartFeatures, reward: Reward, orders: np.ndarray) -> np.ndarray:
    """(D, K, N) immediate rewards of every allowed next task along the given orders."""
    d, k_max = orders.shape
    roll, rows, out = start(part, d), np.arange(d), np.empty((d, k_max, part.n))
    for t in range(k_max):
        out[:, t] = step_rewards(part, reward, roll)
        roll = advance(part, roll, rows, orders[:, t], np.zeros(d))
    return out
