"""A cross-validation fold fits the start model and the ranker on its own parts
(`sequencing.foldfit`): on every part the training's own fit comes back, and without a part
a fit that has not seen it."""

from __future__ import annotations

import numpy as np
from test_training_cost import _as_ranker, _molds

from sequencing import train
from sequencing.foldfit import refit_decoders


def _ranker_model():
    parts, demos = _molds(5)
    return _as_ranker(train(parts, demos), parts, demos), parts, demos


def test_decoders_refitted_on_every_part_are_the_trained_ones():
    model, parts, demos = _ranker_model()
    decoding = model.training["decoding"]
    again = refit_decoders(decoding, parts, demos)
    assert again["ranker"] == decoding["ranker"]
    assert again.get("start") == decoding.get("start")


def test_a_fold_s_ranker_has_not_seen_the_part_it_holds_out():
    model, parts, demos = _ranker_model()
    decoding = model.training["decoding"]
    kept = {ts.part_id: demos[ts.part_id] for ts in parts[1:]}
    fold = refit_decoders(decoding, parts, kept)
    assert fold["ranker"]["model"] != decoding["ranker"]["model"]
    # the held-out part's demos cannot move it: another demo of it gives the same fold fit
    other = {**kept, parts[0].part_id: [np.roll(np.asarray(demos[parts[0].part_id][0]), 1)]}
    assert refit_decoders(decoding, parts[1:], other)["ranker"] == fold["ranker"]
