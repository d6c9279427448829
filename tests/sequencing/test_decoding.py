"""Decoding: a demonstrator who chooses step by step is followed step by step, a planner's
demos keep the sequencer, and the choice travels with the model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sequencing import TrainConfig, sequence_part, train
from sequencing.baselines import nearest_neighbour_order
from sequencing.decoding import PLAN, STEPS, policy, step_order
from sequencing.metrics import position_accuracy
from sequencing.model import Model, ModelFileError
from sequencing.simulate.partgen import layup_mold
from sequencing.simulate.rules import demonstrate, greedy_attribute, rule_order
from sequencing.simulate.synthetic import random_plate
from sequencing.start import start_task


def _plates(seed: int, count: int) -> list:
    rng = np.random.default_rng(seed)
    plates = [random_plate(rng, 3, 4, part_id=f"p{k}") for k in range(count)]
    return [  # scattered holes: the nearest-neighbour chain is not the best tour
        dataclasses.replace(
            ts, positions=ts.positions + rng.normal(0.0, 0.02, (ts.n, 3)) * [1, 1, 0]
        )
        for ts in plates
    ]


@pytest.fixture(scope="module")
def greedy_model() -> tuple[Model, list, list]:
    """Generated molds, one demo each from the greedy rule (the highest curvature on the
    frontier next) with one step in ten swapped."""
    parts = [layup_mold(np.random.default_rng(1000 + k), part_id=f"m{k}") for k in range(10)]
    rule = greedy_attribute("curvature")
    demos = {
        ts.part_id: [demonstrate(ts, rule, np.random.default_rng(k), 0.1)]
        for k, ts in enumerate(parts[:6])
    }
    return train(parts[:6], demos), parts[6:], [rule_order(ts, rule) for ts in parts[6:]]


def test_a_step_by_step_demonstrator_is_followed_step_by_step(greedy_model):
    model, held, refs = greedy_model
    chosen = model.training["decoding"]
    assert policy(model) == STEPS, chosen["demo_accuracy"]
    # chosen by the folds: at least as accurate as the plan and the ranker there (a tie
    # goes to the step model)
    assert chosen["demo_accuracy"][STEPS] >= max(chosen["demo_accuracy"].values())
    assert len(chosen["folds"]) == 5 and chosen["chosen_by"]  # 6 parts, at most 5 folds
    steps = [sequence_part(model, ts) for ts in held]
    assert all(r.method == STEPS for r in steps)
    for ts, result in zip(held, steps, strict=True):
        weights = chosen["step_weights"]
        first = start_task(chosen["start"], ts)
        np.testing.assert_array_equal(
            result.orders[0].order, step_order(model, model.compile(ts), weights, first=first)
        )
    followed = np.mean(
        [position_accuracy(r.orders[0].order, ref) for r, ref in zip(steps, refs, strict=True)]
    )
    planned = np.mean(
        [
            position_accuracy(sequence_part(model, ts, decoding=PLAN).orders[0].order, ref)
            for ts, ref in zip(held, refs, strict=True)
        ]
    )
    assert followed >= planned and followed >= 0.9


def test_the_steps_order_comes_first_and_the_plans_follow(greedy_model):
    model, held, _ = greedy_model
    steps = sequence_part(model, held[0], top_k=3)
    plans = sequence_part(model, held[0], top_k=3, decoding=PLAN)
    assert plans.method in ("exact", "beam")
    assert steps.orders[0].score <= plans.orders[0].score + 1e-9  # the plan's reward is best
    behind = plans.orders[0].score - steps.orders[0].score
    if plans.method == "exact":  # the optimum is known: the gap is the steps order's own
        assert steps.gap_bound == pytest.approx(behind)
    else:  # beam: a bound, at least what the best order found is ahead
        assert steps.gap_bound >= behind - 1e-9
    rest = [o.order.tolist() for o in steps.orders[1:]]
    assert rest == [o.order.tolist() for o in plans.orders if o.order.tolist() in rest]


def test_the_decoding_is_kept_in_the_model_file(greedy_model, tmp_path):
    model, held, _ = greedy_model
    path = tmp_path / "model.json"
    model.save(path)
    loaded = Model.load(path)
    assert policy(loaded) == STEPS
    np.testing.assert_array_equal(
        sequence_part(loaded, held[0]).orders[0].order,
        sequence_part(model, held[0]).orders[0].order,
    )


def test_named_features_and_a_single_part_keep_the_sequencer():
    parts = _plates(1, 2)
    demos = {ts.part_id: [nearest_neighbour_order(ts)] for ts in parts}
    named = train(parts, demos, TrainConfig(features=("travel", "dist_to_done")))
    assert policy(named) == PLAN and named.training["decoding"]["demo_accuracy"] is None
    single = train(parts[:1], {parts[0].part_id: demos[parts[0].part_id]})
    assert policy(single) == PLAN


@pytest.mark.parametrize(
    ("decoding", "field"),
    [
        ({"policy": "sideways"}, "training.decoding.policy"),
        ({"policy": "steps", "step_weights": None}, "training.decoding.step_weights"),
        ({"policy": "steps", "step_weights": {"travel": 1.0}}, "training.decoding.step_weights"),
        ("steps", "training.decoding.policy"),
    ],
)
def test_a_bad_decoding_in_a_model_file_is_named(greedy_model, decoding, field):
    model, _, _ = greedy_model
    data = model.to_dict()
    data["training"] = {**data["training"], "decoding": decoding}
    with pytest.raises(ModelFileError, match=field):
        Model.from_dict(data, source="m.json")
    if isinstance(decoding, dict) and decoding.get("step_weights"):
        bad = dict.fromkeys(model.spec.layout, float("nan"))
        data["training"]["decoding"] = {"policy": "steps", "step_weights": bad}
        with pytest.raises(ModelFileError, match="finite"):
            Model.from_dict(data, source="m.json")
