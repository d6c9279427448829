"""Refitting a trained model to new demos and preferences: the quick update between an
expert's answers, which keeps the model's features and family instead of choosing them again.

An answer must count: an engineer who said "B over A" and then sees the refitted model still
prefer A has been ignored. Against many demos a preference factor worth a few demos barely
moves the weights (8 demos' worth among 180 moved the review page's 67 % for A to 68 %), so
the refit raises the preference weight, ×ESCALATION at a time up to one answer worth as much
as every demo step (MAX_SHARE), while the refitted weights disagree with an answer
(`preferences.honoured`), and keeps the least weight that honours the most answers: where
answers contradict each other, or the demos beyond that, some stay unmet. (The cap was once
counted in demos, not demo steps: on six demos of 16-60 tasks an answer could never be
worth more than 8 of their 186 steps.)

The escalation runs on the step model, the convex surrogate the feature choice fits (demo
steps and answers computed once, each weight's fit started from the last's), so each step
costs a fraction of a second; for a model that plans, MaxEnt refits the reward once, at the
weight kept, and is raised further only where it honours fewer answers than the surrogate
did. (Each step of the escalation used to be a MaxEnt training run of its own, with the demo
steps recomputed for each, and a cross-validated weight of 0 was "raised" ×4 for ever.) A
step or ranker family's reward is the surrogate's fit at the weight kept, as training leaves
those families' reward (no MaxEnt: their orders do not come from it; it scores the plan's
proposals), which makes their refit a few seconds, not a training run.

What the family choice made (`families`) is kept: the decoding policy, the start model and
the ranker as trained (answers compare whole orders, not first tasks or next-task ranks),
and the step model's weights, history features included, are refitted on the demos and the
answers at the least weight that honours the most of them for the step model. The ranker's
candidate scores get a linear correction fitted on the answers, per part answered
(`correction`), stored with
its posterior, which the sequencer adds where it decodes the ranker. The step model
scores an answer's orders as it decodes them, by its likelihood ℓ_w(τ) at the step where
the orders part (the first step left out where the start model picks it:
`preferences.OrderSteps`): scored by summed features
w·Φ, as the plan is, an answer was "honoured" by weights on features that are the same for
every candidate of a step (or on the first step the start model overrides), and the decoded
order stayed where it was. Its Laplace posterior is stored for the next question
(`posterior.step_posterior_record`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sequencing import correction
from sequencing.answered import answered_record
from sequencing.choices import Choices, Evidence
from sequencing.correction import fingerprint
from sequencing.decoding import PLAN, decode, linear_scorer, split_weights
from sequencing.errors import TrainingError
from sequencing.features import FeatureSpec, compile_part
from sequencing.model import Model
from sequencing.offsets import PartOffset, own_steps, shared_record
from sequencing.posterior import posterior_record
from sequencing.preferences import (
    DEFAULT_WEIGHT,
    Preference,
    by_part,
    choose_weight,
    honoured,
    order_returns_features,
    raised,
    step_comparisons,
)
from sequencing.rewards import LinearReward
from sequencing.selection import demo_choices, fit_l1
from sequencing.start import start_task
from sequencing.tasks import Demos, TaskSet
from sequencing.trainconfig import DEFAULT_CONFIG, TrainConfig
from sequencing.training import judged, train

MAX_SHARE = 1.0  # the largest weight: one preference factor worth this share of the demos


def update(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Demos,
    preferences: Sequence[Preference],
    config: TrainConfig = DEFAULT_CONFIG,
) -> Model:
    """The model refitted to demos and preferences with its features and family kept
    (`training.train` would choose them again).

    Without preferences it gives the model back: the reward is the step model's (S, l) fit
    at the chosen strength (an L1 fit whose other weights were zero has the same optimum on
    its features alone), then MaxEnt for `refit_rounds` rounds where training ran it; a model
    of named features runs MaxEnt from its weights. The preference weight is cross-validated
    on those features (no feature choice: cheap), then raised while that honours more answers
    (module doc); a weight given in `config` is kept as given. Without
    `config.posteriors` the refit leaves out what only the next question reads (the
    posteriors, and without answers the ranker's zero correction): the same orders.
    """
    if not isinstance(model.reward, LinearReward):
        raise TrainingError("an update refits a linear reward; retrain an MLP with `train`")
    trained = model.training or {}
    chosen = trained.get("selection")
    decoding = dict(trained.get("decoding") or {})
    strength = float(chosen["strength"]) if chosen else 0.0
    names = tuple(model.spec.names)
    used, stacked = judged(tasksets, demos, preferences)
    choice = None
    weight, beta = config.preference_weight, config.rationality()
    escalate = weight is None and bool(preferences)
    if weight is None and preferences and stacked:
        choice = choose_weight(
            used, stacked, preferences, names, False, config.max_folds, config.seed, strength,
            config.rationalities(), model.weights,
        )  # fmt: skip
        weight, beta = choice.weight, choice.rationality
    weight = DEFAULT_WEIGHT if weight is None else weight
    steps = decoding.get("step_weights") or (chosen or {}).get("weights")
    # the step model's answers are factors over one step's logits, not over whole orders'
    # summed features (where the β chosen above lives): as rational as a demonstrator's step
    # unless a β is given
    data = _Surrogate.of(
        model, used, stacked, preferences, (beta, config.rationality()), strength, steps
    )
    # the step fit's weight is in demo steps, MaxEnt's in demos (`fitting`), so the step
    # model's cap is every demo step, the plan's (which MaxEnt starts from) every demo
    steps_cap = max(DEFAULT_WEIGHT, MAX_SHARE * data.demo_steps())
    cap = max(DEFAULT_WEIGHT, MAX_SHARE * sum(len(v) for v in stacked.values()))
    fits, offsets = data.escalate(
        weight, (steps_cap if data.stepped else cap) if escalate else weight
    )
    # each model its least weight that honours the most answers: the plan's for MaxEnt, the
    # step model's for the decoding (the two honour an answer at different weights)
    planned = [f for f in fits if f.weight <= cap] or fits[:1]
    kept = max(planned, key=lambda f: (f.agreed, -f.weight))
    kept_steps = max(fits, key=lambda f: (f.step_agreed, -f.weight))
    config = replace(config, features=names, reward="linear", judge_rationality=beta)
    updated, tried = _maxent(model, used, demos, preferences, config, kept, cap, escalate, chosen)
    record = updated.training["preferences"]
    if record:
        if choice is not None:
            record["weight_choice"] = choice.summary()
        record["honoured"] = {"factors": tried[-1].agreed, "decidable": tried[-1].decidable}
        record["escalation"] = [f.summary() for f in fits + [t for t in tried if t not in fits]]
    updated.training["selection"] = chosen  # the choice the features came from
    updated.training["decoding"] = _decoding(
        decoding, kept_steps, steps, data, offsets, config.posteriors
    )
    # the order each answered part is shown (`answered`), unless answers are worth nothing
    if preferences and config.preference_weight != 0:
        updated.training["decoding"]["answered"] = answered_record(tasksets, preferences)
    # without answers the correction is zero, the ranker's own orders: only a question reads
    # its posterior
    if decoding.get("ranker") and (preferences or config.posteriors):
        fitted = correction.refit(
            decoding, tasksets, stacked, preferences, beta, None if escalate else weight,
            data.picked,
        )  # fmt: skip
        updated.training["decoding"]["ranker_correction"] = fitted.record()
    return updated


@dataclass
class _Fit:
    weight: float
    agreed: int  # preference factors the fit honours
    decidable: int  # of those any weights could
    plan: dict[str, float]  # the (S, l) weights the reward starts from
    steps: dict[str, float] | None  # the step model's, history features included
    fit: str  # "step model" (the surrogate) or "MaxEnt"
    step_agreed: int = 0  # the same of the step model, each answered part's offset added
    step_decidable: int = 0

    def met(self) -> int:
        return self.agreed + self.step_agreed

    def summary(self) -> dict[str, object]:
        out: dict[str, object] = {
            "weight": self.weight,
            "fit": self.fit,
            "honoured": self.agreed,
            "decidable": self.decidable,
        }
        if self.steps is not None:
            out["step_model"] = {"honoured": self.step_agreed, "decidable": self.step_decidable}
        return out


@dataclass(frozen=True)
class _Kept:
    """A part's offset kept by the escalation: δ, its weight, its answers' factors met."""

    delta: np.ndarray
    weight: float
    met: int
    decidable: int


@dataclass
class _Surrogate:
    """The step model's evidence, computed once an update: demo steps and preference factors
    over the model's (S, l) features then the step model's history features."""

    layout: tuple[str, ...]  # the (S, l) features' φ layout
    history: tuple[str, ...]
    demos: list[Choices]
    comparisons: list[Choices]  # the plan's: softmax factors over summed features
    strength: float
    plan_start: np.ndarray  # the reward's weights over layout
    steps: np.ndarray  # the step model's shared weights over layout + history, on the demos
    beta: float  # the judge's rationality over one step's logits (the offsets' answers)
    offsets: list[PartOffset]  # each answered part's, over the step model's likelihood ℓ
    stepped: bool  # the model has a step model
    picked: tuple[str, ...]  # the parts whose first task the start model picks

    @classmethod
    def of(
        cls,
        model: Model,
        tasksets: Sequence[TaskSet],
        demos: dict[str, np.ndarray],
        prefs: Sequence[Preference],
        beta: tuple[float, float],
        strength: float,
        steps: Mapping[str, float] | None,
    ) -> _Surrogate:
        """`beta`: the judge's rationality over summed features (the plan's comparisons),
        then over one step's logits (the step model's answers)."""
        spec = model.spec
        history = split_weights(steps)[1] if steps else ()
        names = (*spec.layout, *history)
        start_w = np.array([(steps or {}).get(n, 0.0) for n in names])
        record = ((model.training or {}).get("decoding") or {}).get("start")
        picked = {ts.part_id for ts in tasksets if start_task(record, ts) is not None}
        shown = list(demo_choices(tasksets, demos, spec, history).values())
        shared = _shared_steps(shown, strength, start_w) if steps else start_w
        return cls(
            layout=spec.layout,
            history=history,
            demos=shown,
            comparisons=_comparisons(tasksets, prefs, spec, beta[0]),
            strength=strength,
            plan_start=np.array([model.weights[n] for n in spec.layout]),
            steps=shared,
            beta=beta[1],
            offsets=_part_offsets(tasksets, shown, prefs, spec, history, shared, beta[1], record)
            if steps
            else [],
            stepped=bool(steps),
            picked=tuple(sorted(picked)),
        )

    def escalate(self, weight: float, cap: float) -> tuple[list[_Fit], list[_Kept]]:
        """Fits at `weight`, raised (module doc) while answers are unmet, up to `cap`; and
        each answered part's offset at the least weight that honours the most of its
        answers (0 where the shared weights already honour them all: `offsets`)."""
        fits: list[_Fit] = []
        plan_w = self.plan_start
        zero = [np.zeros(len(o.active)) for o in self.offsets]
        kept = [_Kept(d, 0.0, *o.agreement(d)) for o, d in zip(self.offsets, zero, strict=True)]
        deltas = zero
        steps = dict(zip((*self.layout, *self.history), self.steps.tolist(), strict=True))
        while True:
            plan_w = self._fit(weight, plan_w, len(self.layout))
            plan = dict(zip(self.layout, plan_w.tolist(), strict=True))
            fit = _Fit(weight, *_agreement(self.comparisons, plan_w, len(self.layout)), plan,
                       steps if self.stepped else None, "step model")  # fmt: skip
            for i, o in enumerate(self.offsets):
                if kept[i].met < kept[i].decidable:  # a part whose answers are all met rests
                    deltas[i] = o.fit(weight, deltas[i])
                    now = _Kept(deltas[i], weight, *o.agreement(deltas[i]))
                    kept[i] = now if now.met > kept[i].met else kept[i]
                fit.step_agreed += kept[i].met
                fit.step_decidable += kept[i].decidable
            fits.append(fit)
            if fit.met() == fit.decidable + fit.step_decidable or weight >= cap:
                return fits, kept
            weight = raised(weight, cap)

    def demo_steps(self) -> int:
        return sum(c.steps for c in self.demos)

    def _fit(self, weight: float, start_w: np.ndarray, columns: int) -> np.ndarray:
        """The plan's (S, l) weights: the step softmax on the demos, answers over summed
        features (what MaxEnt's plan scores an order by)."""
        keep = np.arange(columns)
        comps = [c.columns(keep) for c in self.comparisons] if weight else []
        evidence = Evidence([c.columns(keep) for c in self.demos], comps, weight)
        if not evidence.count() or not any(c.steps for c in [*evidence.steps, *comps]):
            return start_w
        return fit_l1(evidence, self.strength, evidence.scale(), start_w)


def _shared_steps(demos: Sequence[Choices], strength: float, start: np.ndarray) -> np.ndarray:
    """The step model's shared weights: the L1 fit on the demos' steps alone, at the feature
    choice's strength and penalty scale, from the trained weights (answers move only the
    offsets of the parts they are about: `offsets`)."""
    evidence = Evidence(list(demos))
    if not any(c.steps for c in demos):
        return start
    return fit_l1(evidence, strength, evidence.scale(), start)


def _part_offsets(
    tasksets: Sequence[TaskSet],
    demos: Sequence[Choices],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    history: tuple[str, ...],
    w: np.ndarray,
    beta: float,
    start: Mapping[str, Any] | None,
) -> list[PartOffset]:
    """Each answered part's offset data (`offsets`): its demos' steps and the step model's
    own order of it under the shared weights `w` (decoded as the sequencer decodes it:
    canonical task order, the start model's first task) over w's active columns, and its
    answers scored where their orders part."""
    from sequencing.sequencer import canonical

    by_id = {ts.part_id: ts for ts in tasksets}
    active = np.flatnonzero(w)
    shared = np.asarray(shared_record(demos, [""] * len(w), w, beta)["precision"], dtype=float)
    out = []
    for part_id, of_part in by_part(prefs).items():
        ts = by_id[part_id]
        ordered, _ = canonical(ts)
        part = compile_part(ordered, spec)
        first = start_task(start, ordered)
        own = decode(part, history, linear_scorer(w), 1, first)
        shown = [c for c in demos if c.part_id.partition("#")[0] == part_id]
        prior = [c.columns(active) for c in [*shown, own_steps(part_id, part, own, history)]]
        picked = [part_id] if first is not None else []
        answers = step_comparisons([ts], of_part, spec, history, beta, picked)
        out.append(
            PartOffset(
                part_id,
                fingerprint(part),
                active,
                w[active],
                tuple(prior),
                shared,
                tuple(answers),
                len(w),
            )
        )
    return out


def _maxent(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: Demos,
    prefs: Sequence[Preference],
    config: TrainConfig,
    kept: _Fit,
    cap: float,
    escalate: bool,
    chosen: Mapping[str, Any] | None,
) -> tuple[Model, list[_Fit]]:
    """The reward refitted by MaxEnt at the kept weight, from the surrogate's (S, l) weights
    (a model of named features: from its own, for `max_rounds`), and raised while it honours
    fewer answers than the surrogate did; (the model, its fits)."""
    if chosen and (model.training.get("decoding") or {}).get("policy") != PLAN:
        evidence = (*judged(tasksets, demos, prefs), list(prefs))
        return _given_back(model, evidence, config, kept), [kept]  # no MaxEnt
    target, _ = honoured(tasksets, prefs, model.spec, kept.plan)
    # without answers MaxEnt starts where training started it (the family's plan weights):
    # the same fit, the model given back
    trained_start = (model.training.get("decoding") or {}).get("plan_weights")
    initial: Mapping[str, float] = model.weights
    if chosen:
        initial = trained_start if trained_start and not prefs else kept.plan
    rounds = config.refit_rounds if chosen else config.max_rounds
    # answers accumulate: the weight the last refit needed is where this one starts
    previous = float(((model.training or {}).get("preferences") or {}).get("weight") or 0.0)
    weight, tried = min(cap, max(kept.weight, previous)) if escalate else kept.weight, []
    while True:
        fitted = train(
            tasksets,
            demos,
            replace(config, preference_weight=weight, max_rounds=rounds),
            preferences=prefs,
            initial=initial,
        )
        agreed, decidable = honoured(tasksets, prefs, model.spec, fitted.weights)
        tried.append(_Fit(weight, agreed, decidable, fitted.weights, None, "MaxEnt"))
        if not escalate or agreed >= target or weight >= cap:
            return fitted, tried
        weight, initial, rounds = raised(weight, cap), fitted.weights, config.refit_rounds


def _given_back(
    model: Model, evidence: tuple[list[TaskSet], dict[str, np.ndarray], list[Preference]],
    config: TrainConfig, kept: _Fit,
) -> Model:  # fmt: skip
    """A step or ranker family's model refitted as training leaves these families (no
    MaxEnt: their orders come from the step model or the ranker, the reward only scores the
    plan's proposals): the reward the step model's (S, l) fit at the kept weight, its
    posterior on the demos and the answers (`training.judged`'s) at that weight."""
    updated = copy.deepcopy(model)
    assert isinstance(updated.reward, LinearReward)  # `update` refits linear rewards only
    updated.reward.set_weights(np.array([kept.plan[n] for n in model.spec.layout]))
    used, stacked, prefs = evidence
    beta = config.rationality()
    updated.training["preferences"] = (
        {
            "count": len(prefs),
            "factors": sum(len(p.factors()) for p in prefs),
            "weight": kept.weight,
            "rationality": beta,
        }
        if prefs
        else None
    )
    if config.posteriors:
        updated.training["posterior"] = posterior_record(
            updated, used, stacked, prefs, kept.weight, beta, config.l2
        )
    else:  # the model's own is not this fit's
        updated.training.pop("posterior", None)
    return updated


def _decoding(
    trained: dict[str, Any],
    kept: _Fit,
    steps: Mapping[str, float] | None,
    data: _Surrogate,
    offsets: Sequence[_Kept],
    posterior: bool,
) -> dict[str, Any]:
    """training.decoding after the refit: the family's record with the step model's shared
    weights refitted on the demos and each answered part's offset (`offsets`, with its
    posterior for the next question); start model, ranker and policy as trained. A model
    whose training recorded none, the plan."""
    if not trained:
        return {"policy": "plan", "step_weights": None, "demo_accuracy": None}
    out = dict(trained)
    out.pop("ranker_correction", None)  # the model's own is not this fit's
    out.pop("answered", None)
    out.pop("step_offsets", None)
    out.pop("step_posterior", None)
    if steps and kept.steps is not None:
        names = (*data.layout, *data.history)
        out["step_weights"] = kept.steps
        if posterior:  # H, for questions about parts no answer is about
            out["step_posterior"] = shared_record(data.demos, names, data.steps, data.beta)
        if data.offsets:
            out["step_offsets"] = {
                o.part_id: o.record(names, k.delta, k.weight)
                for o, k in zip(data.offsets, offsets, strict=True)
            }
    out["refit"] = {
        "step_weights": "refitted on the demos; answered parts' offsets on the answers"
        if steps
        else None,
        "kept as trained": [k for k in ("policy", "start", "ranker") if trained.get(k)],
        "ranker_correction": "fitted on the answers" if trained.get("ranker") else None,
        "preference_weight": kept.weight,
    }
    return out


def _agreement(comparisons: Sequence[Choices], w: np.ndarray, columns: int) -> tuple[int, int]:
    """(factors whose chosen order scores above every other, factors any weights could tell):
    `preferences.honoured` on the surrogate's comparisons, orders with the chosen one's
    features (mirror images) left out of its factor."""
    agreed = decidable = 0
    for c in comparisons:
        x = c.x[:, :columns]
        values = x @ w
        for s in range(c.steps):
            rows = np.flatnonzero(c.step_of == s)
            best = int(c.chosen_rows[s])
            others = [r for r in rows if r != best and not np.allclose(x[r], x[best], 1e-9, 1e-9)]
            if others:
                decidable += 1
                agreed += bool(values[best] > values[others].max())
    return agreed, decidable


def _comparisons(
    tasksets: Sequence[TaskSet],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    beta: float,
) -> list[Choices]:
    """One softmax 'step' per Plackett–Luce factor over β Φ, Φ the orders' summed (S, l)
    features (`preferences.comparison_choices`), the plan's view of the answers."""
    by_id = {ts.part_id: ts for ts in tasksets}
    out = []
    for part_id, of_part in by_part(prefs).items():
        ts = by_id[part_id]
        part = compile_part(ts, spec)
        blocks, chosen = [], []
        for pref in of_part:
            phi = order_returns_features(part, pref.checked(ts))
            for best, among in pref.factors():
                rows = sorted(among)
                blocks.append(beta * phi[rows])
                chosen.append(rows.index(best))
        out.append(Choices.stack(part_id, blocks, chosen, len(spec.layout)))
    return out
