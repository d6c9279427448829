"""A trained model's start model and ranker fitted again on other demos, as training chose.

`refit.update` keeps both as trained: an answer compares whole orders, not first tasks or
next-task ranks. A cross-validation fold must not keep them: they have seen the demos of
the parts it holds out. `refit_decoders` fits both on the fold's parts with what training
chose for them (the start model's quantities and kind, decision list or L1 strength; the
ranker's columns and whether its keys go first, as `families`' folds take that choice).
Within `selection.cached_steps` a part's steps are the training's, their columns taken, where
the fold reads as many of its demos as training did (`selection.demo_choices` caps them).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sequencing.features import FeatureSpec
from sequencing.selection import demo_choices
from sequencing.start import StartData
from sequencing.tasks import Demos, TaskSet, check_orders


def refit_decoders(
    decoding: Mapping[str, Any], tasksets: Sequence[TaskSet], demos: Demos
) -> dict[str, Any]:
    """The decoding record with its start model and ranker fitted on `demos` (module doc)."""
    out = dict(decoding)
    shown = [ts for ts in tasksets if len(demos.get(ts.part_id, ()))]
    stacked = {ts.part_id: check_orders(ts, demos[ts.part_id]) for ts in shown}
    if out.get("start"):
        out["start"] = _start(out["start"], shown, stacked)
    if out.get("ranker"):
        out["ranker"] = _ranker(out["ranker"], shown, stacked)
    return out


def _start(
    record: Mapping[str, Any], shown: Sequence[TaskSet], demos: Mapping[str, np.ndarray]
) -> dict[str, Any] | None:
    quantities = [name.removeprefix("first:") for name in record["first"]]
    keys = [ts.part_id for ts in shown]
    data = StartData(shown, demos, keys, quantities)
    if record["kind"] == "decision list":
        w = data.fit_list(keys)
    else:
        w = data.fit(keys, float(record["strength"]))
    weights = {n: float(v) for n, v in zip(data.names, w.weights, strict=True) if v}
    if not weights:
        return None
    bounds = {n: b for n, b in w.bounds.items() if n in weights}  # the refit's, not training's
    kept = {k: v for k, v in record.items() if k != "bounds"}
    return {**kept, "weights": weights, **({"bounds": bounds} if bounds else {})}


def _ranker(
    record: Mapping[str, Any], shown: Sequence[TaskSet], demos: Mapping[str, np.ndarray]
) -> dict[str, Any] | None:
    # imported here: fitting imports lightgbm
    from sequencing.ranker import band_columns, fit_ranker, frame_columns, load_ranker

    spec = FeatureSpec(tuple(record["features"]))
    steps = demo_choices(shown, dict(demos), spec, tuple(record["history"]))
    data = list(steps.values())
    if not sum(c.steps for c in data):
        return None
    keys = bool(load_ranker(record["model"]).keys)  # training's choice, as its folds take it
    names = (*spec.layout, *record["history"])  # the columns of `data`, as training's
    model = fit_ranker(data, keys=keys, frame=frame_columns(names), bands=band_columns(names))
    return {**record, "model": model}
