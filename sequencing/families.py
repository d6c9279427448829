"""Which model family orders new parts: chosen by leave-one-part-out cross-validation.

Three families read the same demo steps (`decoding`): the plan (a linear reward over the
lattice's (S, l) features, best whole order; MaxEnt refits it after the choice), the step
model (a conditional logit over the same features and the history features, decoded over
full histories) and the ranker (gradient-boosted trees over every candidate column,
`ranker`). Each fold leaves a part out, fits each family on the others and orders the part
left out; the family whose orders agree with its demos at the most positions wins (ties to
the step model, then the plan, then the ranker: the fewer parameters). Every fold reuses
the demo steps the feature choice computed over every candidate column (`Selection.data`),
starts its fits at the weights fitted on all parts, and fits its ranker with the choice of
keys or trees alone made once on all parts (`ranker.keys_help`).

The start model picks the first task (where to begin: a corner, the centre, a datum, the
highest value) among the allowed tasks (`start`): a two-key decision list or an L1 logit
over columns of every candidate quantity's first-task value, chosen by the same folds' first
tasks right (the list within one standard error of the best, else the logit's best
strength); the step model and the ranker start there.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sequencing.candidates import ranker_only
from sequencing.choices import Choices, Evidence
from sequencing.decoding import PLAN, RANKER, STEPS, decode, linear_scorer
from sequencing.features import FeatureSpec, compile_part
from sequencing.history import HISTORY_NAMES
from sequencing.metrics import position_accuracy
from sequencing.quantities import TOOL_PREFIX
from sequencing.selection import Selection, fit_l1, one_standard_error
from sequencing.start import StartData, StartWeights, start_task
from sequencing.tasks import TaskSet
from sequencing.threads import fold_map

TIE_ORDER = (STEPS, PLAN, RANKER)
Progress = Callable[[str, int, int], None]


@dataclass
class _Fold:
    held: list[str]
    steps: np.ndarray  # (F,) over the selection's layout
    plan: np.ndarray
    start: list[StartWeights]  # along the start path
    ranker: str | None


@dataclass(frozen=True)
class FamilyChoice:
    """The chosen family, its parameters and the cross-validated figures."""

    policy: str
    step_weights: dict[str, float]
    plan_weights: dict[str, float]
    start: dict[str, Any] | None
    ranker: dict[str, Any] | None
    accuracy: dict[str, float] | None
    folds: list[dict[str, Any]]

    def record(self) -> dict[str, Any]:
        """training.decoding in the model file."""
        why = "fewer than two folds: the plan" if self.accuracy is None else (
            "the best leave-one-part-out position accuracy (ties: steps, plan, ranker)"
        )  # fmt: skip
        return {
            "policy": self.policy,
            "step_weights": self.step_weights or None,
            "plan_weights": self.plan_weights or None,  # where MaxEnt starts (`refit`)
            "start": self.start,
            "ranker": self.ranker,
            "demo_accuracy": self.accuracy,
            "chosen_by": why,
            "folds": self.folds,
        }


class _Data:
    """The selection's cached steps, the column subsets of each family and the compiled
    held-out parts, shared by every fold."""

    def __init__(
        self, tasksets: Sequence[TaskSet], demos: Mapping[str, np.ndarray], selection: Selection
    ) -> None:
        self.sel = selection
        layout = selection.layout
        self.index = {name: i for i, name in enumerate(layout)}
        chosen = [*selection.features, *selection.history]
        self.step_cols = np.array([self.index[n] for n in chosen], dtype=np.int64)
        self.plan_cols = np.array([self.index[n] for n in selection.features], dtype=np.int64)
        # the ranker's columns: the (S, l) features any strength of the path used, every
        # history feature (trees need no penalty to leave a column out) and the ranker's own
        own = [n for n in selection.candidates if ranker_only(n)]
        ranked = [*(selection.screened or selection.features or ("travel",)), *HISTORY_NAMES, *own]
        self.rank_names = tuple(n for n in selection.layout if n in set(ranked))
        self.rank_cols = np.array([self.index[n] for n in self.rank_names], dtype=np.int64)
        self.rank_spec = FeatureSpec(tuple(n for n in self.rank_names if n not in HISTORY_NAMES))
        quantities = [n.partition(":")[2] for n in selection.candidates if n.startswith("first:")]
        tools = sorted({t for ts in tasksets for t in ts.tools})
        if len(tools) > 1:  # which tool the order starts with
            quantities += [f"{TOOL_PREFIX}{t}" for t in tools]
        self.start = StartData(tasksets, demos, list(selection.data), quantities)
        self.parts = {ts.part_id: ts for ts in tasksets}
        self._compiled: dict[str, Any] = {}

    def evidence(self, keys: Sequence[str], cols: np.ndarray) -> Evidence:
        return Evidence([self.sel.data[k].columns(cols) for k in keys])

    def compiled(self, part_id: str) -> Any:
        """The part compiled over the ranker's (S, l) columns."""
        if part_id not in self._compiled:
            self._compiled[part_id] = compile_part(self.parts[part_id], self.rank_spec)
        return self._compiled[part_id]

    def start_record(self, w: StartWeights) -> dict[str, Any] | None:
        return self.start.record(w, 0, ())

    def chosen(self, part_id: str) -> Any:
        """The part compiled over the chosen (S, l) features (the step model's columns)."""
        key = f"{part_id}\0chosen"
        if key not in self._compiled:
            spec = FeatureSpec(self.sel.features or ("travel",))
            self._compiled[key] = compile_part(self.parts[part_id], spec)
        return self._compiled[key]

    def full(self, cols: np.ndarray, w: np.ndarray) -> np.ndarray:
        out = np.zeros(len(self.sel.layout))
        out[cols] = w
        return out


def _fit_fold(d: _Data, train: list[str], held: list[str], keys: bool) -> _Fold:
    sel = d.sel
    start_w = np.array([sel.weights.get(sel.layout[i], 0.0) for i in d.step_cols])
    steps = fit_l1(d.evidence(train, d.step_cols), sel.strength, sel.scale[d.step_cols], start_w)
    plan = np.zeros(0)
    if len(d.plan_cols):
        evidence = d.evidence(train, d.plan_cols)
        plan = fit_l1(evidence, sel.strength, sel.scale[d.plan_cols], start_w[: len(d.plan_cols)])
    starts = [d.start.fit_at(train, i) for i in range(d.start.choices)]
    ranker = _ranker_text([sel.data[k].columns(d.rank_cols) for k in train], keys, d.rank_names)
    return _Fold(held, d.full(d.step_cols, steps), d.full(d.plan_cols, plan), starts, ranker)


def _ranker_text(data: Sequence[Choices], keys: bool, names: Sequence[str]) -> str | None:
    """The ranker over the columns `names` (its keys prefer those over the part's frame, and
    band the quantities' own values)."""
    from sequencing.ranker import band_columns, fit_ranker, frame_columns

    if not sum(c.steps for c in data):
        return None
    return fit_ranker(data, keys=keys, frame=frame_columns(names), bands=band_columns(names))


def _keys_first(data: Sequence[Choices], names: Sequence[str]) -> bool:
    """Whether the ranker's keys go first (`ranker.keys_help`) on every part's steps."""
    from sequencing.ranker import band_columns, frame_columns, keys_help

    if not sum(c.steps for c in data):
        return True
    return keys_help(data, frame=frame_columns(names), bands=band_columns(names))


def _demos_of(key: str, demos: Mapping[str, np.ndarray]) -> tuple[str, np.ndarray]:
    part_id, _, j = key.partition("#")
    orders = demos[part_id]
    return part_id, orders[int(j) : int(j) + 1] if j else orders


def _score_fold(
    d: _Data, fold: _Fold, demos: Mapping[str, np.ndarray], start_at: int
) -> dict[str, list[float]]:
    """Position accuracy per held-out demo of each family."""
    from sequencing.beam import beam_search
    from sequencing.model import Model
    from sequencing.ranker import load_ranker, ranker_scorer

    out: dict[str, list[float]] = {STEPS: [], PLAN: [], RANKER: []}
    booster = load_ranker(fold.ranker) if fold.ranker else None
    plan_model = None
    if len(d.plan_cols):
        plan_model = Model.linear({d.sel.layout[i]: float(fold.plan[i]) for i in d.plan_cols})
    for key in fold.held:
        part_id, orders = _demos_of(key, demos)
        part = d.compiled(part_id)
        first = start_task(d.start_record(fold.start[start_at]), d.parts[part_id])
        chosen = d.chosen(part_id)
        names = (*chosen.spec.layout, *d.sel.history)
        w = np.array([fold.steps[d.index[n]] if n in d.index else 0.0 for n in names])
        steps = decode(chosen, d.sel.history, linear_scorer(w), 1, first)
        ranked = (
            decode(part, HISTORY_NAMES, ranker_scorer(booster, part.n_active), 1, first)
            if booster is not None else steps
        )  # fmt: skip
        # the plan by beam search alone (no exact pass, no window refinement): cheaper than
        # the sequencer, and the plan's best order on the parts where it is exact
        planned = (
            beam_search(plan_model, d.parts[part_id], window=0).orders[0].order
            if plan_model is not None else steps
        )  # fmt: skip
        for order, name in ((steps, STEPS), (planned, PLAN), (ranked, RANKER)):
            out[name] += [position_accuracy(order, demo) for demo in orders]
    return out


def choose_family(
    tasksets: Sequence[TaskSet],
    demos: Mapping[str, np.ndarray],
    selection: Selection,
    progress: Progress | None = None,
) -> FamilyChoice:
    """The family (module doc) by leave-one-part-out CV over the selection's folds."""
    d = _Data(tasksets, demos, selection)
    keys = list(selection.data)
    split = selection.folds
    fold_records: list[dict[str, Any]] = []
    pooled: dict[str, list[float]] = {STEPS: [], PLAN: [], RANKER: []}
    start_hits = np.zeros(d.start.choices)
    start_count = 0

    def tick(offset: int) -> Callable[[int], None]:
        return lambda f: progress("fold", offset + f + 1, 2 * len(split)) if progress else None

    all_data = [c.columns(d.rank_cols) for c in selection.data.values()]
    keys_first = _keys_first(all_data, d.rank_names) if split else True
    # the folds on the job's cores (`threads.fold_map`): each reads the shared data only
    fitted = fold_map(
        lambda held: _fit_fold(d, [k for k in keys if k not in held], held, keys_first),
        split,
        tick(0),
    )
    fold_rates = []
    for fold in fitted:
        rates = []
        for i, w in enumerate(fold.start):
            hits, count = d.start.hits(fold.held, w)
            start_hits[i] += hits
            rates.append(hits / max(count, 1))
        start_count += count
        if count:
            fold_rates.append(rates)
    # the list where its held-out first tasks right are within one standard error of the
    # best's (one first step a part gives a handful of folds, which cannot tell a two-key
    # list from a weighing of many columns that happens to fit one fold more), else the
    # path's strength with the most (the whole path under the rule took its strongest
    # strength, half right, where the best had two in three: generated molds' tacks)
    start_at = 0
    if fold_rates and one_standard_error(np.array(fold_rates)) > 0:
        start_at = 1 + int(np.argmax(start_hits[1:]))
    scored = fold_map(lambda fold: _score_fold(d, fold, demos, start_at), fitted, tick(len(split)))
    for fold, scores in zip(fitted, scored, strict=True):
        for name, values in scores.items():
            pooled[name] += values
        fold_records.append(
            {"held_out": fold.held, **{n: float(np.mean(v)) for n, v in scores.items()}}
        )
    sel = selection
    cv_first = (start_hits / max(start_count, 1)).tolist()
    start = d.start.record(d.start.fit_at(keys, start_at), start_at, cv_first) if split else None
    accuracy = {n: float(np.mean(v)) for n, v in pooled.items()} if split else None
    chosen = PLAN
    if accuracy is not None:
        chosen = max(TIE_ORDER, key=lambda n: (accuracy[n], -TIE_ORDER.index(n)))
    ranker = None
    if chosen == RANKER:
        text = _ranker_text(all_data, keys_first, d.rank_names)
        history = [n for n in d.rank_names if n in HISTORY_NAMES]
        ranker = {"model": text, "features": list(d.rank_spec.names), "history": history}
    plan_w = {sel.layout[i]: sel.weights.get(sel.layout[i], 0.0) for i in d.plan_cols}
    if len(d.plan_cols) and sel.history:  # the (S, l) features refitted without the history
        evidence = d.evidence(keys, d.plan_cols)
        w0 = np.array(list(plan_w.values()))
        fitted_w = fit_l1(evidence, sel.strength, sel.scale[d.plan_cols], w0)
        plan_w = dict(zip(plan_w, fitted_w.tolist(), strict=True))
    return FamilyChoice(
        policy=chosen,
        step_weights=dict(sel.weights),
        plan_weights=plan_w,
        start=start,
        ranker=ranker,
        accuracy=accuracy,
        folds=fold_records,
    )
