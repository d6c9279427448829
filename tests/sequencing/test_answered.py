"""The order an answered part is shown (`sequencing.answered`): the best order its answers
rank, which a later answer can only keep or replace by an order chosen over it."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from seqtest import HIDDEN

from sequencing import Model, TrainConfig, sequence_part, train
from sequencing.answered import answered_choices, answered_order, best_answered
from sequencing.errors import ModelFileError
from sequencing.preferences import Preference
from sequencing.refit import update
from sequencing.sequencer import permuted
from sequencing.simulate.synthetic import random_plate


def plate(seed: int, part_id: str):
    return random_plate(np.random.default_rng(seed), 3, 4, part_id=part_id)


def test_the_best_answered_order_is_the_latest_chosen_one_never_ranked_below_another() -> None:
    a, b, c, d = (0, 1, 2), (2, 1, 0), (1, 0, 2), (0, 2, 1)
    assert best_answered([Preference.pick("p", b, a)]) == b
    # a later answer confirming b (b over c) keeps b; one preferring d over b moves to d
    assert best_answered([Preference.pick("p", b, a), Preference.pick("p", b, c)]) == b
    assert best_answered([Preference.pick("p", b, a), Preference.pick("p", d, b)]) == d
    # an answer about two other orders: its choice c, never ranked below another, is the
    # latest such
    assert best_answered([Preference.pick("p", b, a), Preference.pick("p", c, d)]) == c
    # every chosen order ranked below another (a cycle): the latest answer's choice
    cycle = [Preference.pick("p", b, a), Preference.pick("p", a, b)]
    assert best_answered(cycle) == a
    ranking = Preference("p", (a, b, c), (2, 0, 1))  # c, then a, then b
    assert best_answered([ranking]) == c


@pytest.fixture(scope="module")
def trained():
    """A step-policy model on three plates (refitted without answers), its parts and demos."""
    parts = [plate(s, f"p{s}") for s in range(3)]
    truth = Model.linear(HIDDEN)
    demos = {ts.part_id: [sequence_part(truth, ts).orders[0].order] for ts in parts}
    model = train(parts, demos, TrainConfig(features=tuple(HIDDEN)))
    weights = {**model.weights, "straight": 0.5, "travel_rank": -1.0}
    model.training["decoding"] = {"policy": "steps", "step_weights": weights}
    return update(model, parts, demos, []), parts, demos


def test_a_later_answer_cannot_undo_an_earlier_one(trained, tmp_path) -> None:
    """The part shows the order its answers chose, through its model file and whatever
    order its tasks are listed in; an answer confirming it keeps it; every other part keeps
    the model's order; a part whose tasks changed is no longer bound."""
    model, parts, demos = trained
    ts = parts[0]
    own = sequence_part(model, ts).orders[0].order
    chosen = own[::-1].copy()
    third = np.roll(own, 3)
    first = [Preference.pick(ts.part_id, chosen, own)]
    both = [*first, Preference.pick(ts.part_id, chosen, third)]
    for prefs in (first, both):
        updated = update(model, parts, demos, prefs)
        assert np.array_equal(sequence_part(updated, ts).orders[0].order, chosen)
        for rest in parts[1:]:
            assert np.array_equal(
                sequence_part(updated, rest).orders[0].order,
                sequence_part(model, rest).orders[0].order,
            )
    pairs = answered_choices(updated.training["decoding"], ts)
    assert [(c.tolist(), r.tolist()) for c, r in pairs] == [
        (chosen.tolist(), own.tolist()),
        (chosen.tolist(), third.tolist()),
    ]
    updated.save(tmp_path / "m.json")
    again = Model.load(tmp_path / "m.json")
    perm = np.random.default_rng(1).permutation(ts.n)
    shuffled = permuted(ts, perm)  # new task i is old perm[i]
    back = np.argsort(perm)
    assert np.array_equal(sequence_part(again, shuffled).orders[0].order, back[chosen])
    # the plan's proposals (top_k > 1) lead with it too
    assert np.array_equal(sequence_part(again, ts, top_k=3).orders[0].order, chosen)
    renamed = replace(ts, ids=tuple(f"x{i}" for i in range(ts.n)))
    assert answered_order(again.training["decoding"], renamed) is None


@pytest.mark.parametrize(
    ("entry", "field"),
    [
        ("not a dict", "answered"),
        ({"p0": {"order": ["a"]}}, "answered.p0.fingerprint"),
        ({"p0": {"fingerprint": "f", "order": ["a", "a"]}}, "answered.p0.order"),
        ({"p0": {"fingerprint": "f", "order": ["a"], "choices": [{"chosen": ["a"]}]}},
         "answered.p0.choices[0]"),
    ],
)  # fmt: skip
def test_a_bad_answered_record_is_refused_naming_its_field(trained, tmp_path, entry, field) -> None:
    model, _, _ = trained
    path = tmp_path / "m.json"
    model.save(path)
    data = json.loads(path.read_text())
    data["training"]["decoding"]["answered"] = entry
    path.write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match=field.replace("[", r"\[").replace("]", r"\]")):
        Model.load(path)
