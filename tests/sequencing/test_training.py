"""MaxEnt IRL from simulated demos: weight recovery, held-out accuracy, the approximation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from seqtest import HIDDEN

from sequencing.approx import draw_samples, log_partition_is
from sequencing.baselines import (
    conditional_logit_scores,
    nearest_neighbour_scores,
    train_conditional_logit,
)
from sequencing.errors import TrainingError
from sequencing.metrics import next_task_hits
from sequencing.scoring import log_likelihood, next_task_scores
from sequencing.simulate.demonstrator import Demonstrator
from sequencing.simulate.synthetic import random_plate
from sequencing.softdp import compile_exact, log_partition
from sequencing.tasks import TaskSetError
from sequencing.trainable import TorchLinear
from sequencing.trainconfig import TrainConfig
from sequencing.training import train

SHAPES = [(3, 3), (2, 5), (3, 4), (2, 6), (3, 3), (2, 5), (3, 4), (2, 4)]
FEATURES = tuple(HIDDEN)


def _parts(rng, shapes, prefix):
    return [
        random_plate(rng, r, c, f"{prefix}{i}", precedence_edges=int(rng.integers(0, 3)))
        for i, (r, c) in enumerate(shapes)
    ]


@pytest.fixture(scope="module")
def world():
    """200 exact MaxEnt demos over 8 synthetic parts, and a model trained on them."""
    rng = np.random.default_rng(2026)
    demonstrator = Demonstrator(HIDDEN)
    parts = _parts(rng, SHAPES, "train")
    demos = {p.part_id: list(demonstrator.sample(p, 25, rng)) for p in parts}
    model = train(parts, demos, TrainConfig(features=FEATURES, l2=1e-4, holdout=0.2))
    held_out = _parts(rng, [(3, 4), (2, 5), (3, 3), (2, 6), (3, 4), (2, 5)], "new")
    held_demos = {p.part_id: demonstrator.sample(p, 30, rng) for p in held_out}
    return dict(
        demonstrator=demonstrator,
        parts=parts,
        demos=demos,
        model=model,
        held_out=held_out,
        held_demos=held_demos,
    )


def _cosine(model, weights):
    learned = np.array([model.weights[k] for k in weights])
    hidden = np.array(list(weights.values()))
    return learned @ hidden / np.linalg.norm(learned) / np.linalg.norm(hidden)


def test_learned_weights_point_the_same_way_as_the_hidden_ones(world):
    assert sum(len(v) for v in world["demos"].values()) == 200
    assert _cosine(world["model"], HIDDEN) >= 0.95


def test_held_out_next_task_accuracy_near_truth_and_above_baselines(world):
    bc = train_conditional_logit(world["parts"], world["demos"], FEATURES)
    truth = world["demonstrator"].model()
    predictors = {
        "irl": lambda p, o: next_task_scores(world["model"], p, o),
        "truth": lambda p, o: next_task_scores(truth, p, o),
        "bc": lambda p, o: conditional_logit_scores(bc, p, o),
        "nn": nearest_neighbour_scores,
    }
    accuracy = {}
    for name, predict in predictors.items():
        hits = [
            next_task_hits(
                predict(p, world["held_demos"][p.part_id]), world["held_demos"][p.part_id]
            )
            for p in world["held_out"]
        ]
        accuracy[name] = sum(h for h, _ in hits) / sum(c for _, c in hits)
    assert abs(accuracy["irl"] - accuracy["truth"]) <= 0.05, accuracy
    assert accuracy["irl"] > accuracy["bc"], accuracy
    assert accuracy["irl"] > accuracy["nn"], accuracy


def test_training_records_metrics_and_held_out_log_likelihood(world):
    model = world["model"]
    info = model.training
    assert info["rounds"] >= 1 and len(info["history"]) == info["rounds"]
    assert info["validation_log_likelihood_per_demo"] is not None
    assert model.data["train_demos"] + model.data["validation_demos"] == 200
    assert {p["estimator"] for p in model.data["parts"]} == {"exact"}
    part = world["held_out"][0]
    ll = log_likelihood(model, part, world["held_demos"][part.part_id])
    assert ll.shape == (30,) and np.all(ll < 0)
    # the model explains held-out demos far better than a uniform choice of order
    uniform = -np.log(float(np.prod(np.arange(1, part.n + 1))))
    assert ll.mean() > uniform + 3


def test_importance_sampled_log_partition_is_close_to_exact(world):
    model = world["demonstrator"].model()
    rng = np.random.default_rng(5)
    part = model.compile(random_plate(rng, 3, 4))
    # the torch estimators take the torch reward training fits, with the demonstrator's weights
    reward = TorchLinear(len(model.reward.w_pair), len(model.reward.w_set))
    reward.set_weights(model.reward.weights)
    with torch.no_grad():
        exact = float(log_partition(reward, compile_exact(part)))
        errors = [
            float(log_partition_is(reward, draw_samples(part, model.reward, 512, rng))) - exact
            for _ in range(8)
        ]
    assert abs(np.mean(errors)) < 0.2 and np.std(errors) < 0.3


def test_training_above_the_exact_limit_uses_importance_sampling(world):
    parts = world["parts"][:4]
    demos = {p.part_id: world["demos"][p.part_id] for p in parts}
    config = TrainConfig(features=FEATURES, l2=1e-4, exact_limit=6, is_samples=256, max_rounds=6)
    model = train(parts, demos, config)
    assert {p["estimator"] for p in model.data["parts"]} == {"importance_sampling"}
    assert _cosine(model, HIDDEN) >= 0.85


def test_mlp_reward_fits_better_than_no_reward(world):
    # three parts of 8-10 tasks: their lattices a quarter of a 12-task part's, the MLP's cost
    parts = [world["parts"][i] for i in (0, 1, 7)]
    demos = {p.part_id: world["demos"][p.part_id] for p in parts}
    model = train(
        parts, demos, TrainConfig(features=FEATURES, reward="mlp", hidden=8, max_rounds=3)
    )
    orders = world["demos"][parts[0].part_id]
    uniform = -np.log(float(np.prod(np.arange(1, parts[0].n + 1))))
    assert log_likelihood(model, parts[0], orders).mean() > uniform + 3


def test_bad_training_data_is_rejected(world):
    part = world["parts"][0]
    with pytest.raises(TrainingError, match="unknown parts"):
        train([part], {"nope": [np.arange(part.n)]})
    with pytest.raises(TaskSetError, match="'sequence'"):
        train([part], {part.part_id: [np.arange(part.n - 1)]})
    with pytest.raises(TrainingError, match="no training demos"):
        train([part], {part.part_id: []})
