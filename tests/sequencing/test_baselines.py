"""Baselines: nearest neighbour and per-step conditional logit."""

from __future__ import annotations

import dataclasses

import numpy as np
from seqtest import HIDDEN

from sequencing.baselines import (
    conditional_logit_order,
    conditional_logit_scores,
    nearest_neighbour_order,
    nearest_neighbour_scores,
    train_conditional_logit,
)
from sequencing.metrics import next_task_accuracy
from sequencing.simulate.demonstrator import Demonstrator
from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import check_order


def test_nearest_neighbour_walks_a_line_in_order():
    ts = random_plate(np.random.default_rng(0), 1, 6)
    line = np.zeros((6, 3))
    line[:, 0] = [0.0, 5.0, 1.0, 4.0, 2.0, 3.0]
    ts = dataclasses.replace(ts, positions=line)
    assert nearest_neighbour_order(ts).tolist() == [0, 2, 4, 5, 3, 1]


def test_nearest_neighbour_honours_precedence_and_reachability(rng):
    ts = random_plate(rng, 3, 4, precedence_edges=6)
    reachable = np.ones(12, dtype=bool)
    reachable[4] = False
    masked = dataclasses.replace(ts, reachable=reachable)
    order = nearest_neighbour_order(masked)
    check_order(masked, order)
    assert 4 not in order.tolist()
    scores = nearest_neighbour_scores(masked, order[None])
    assert np.isneginf(scores[0, :, 4]).all()


def test_conditional_logit_learns_from_demos(rng):
    parts = [random_plate(rng, 3, 3, f"p{i}") for i in range(3)]
    demonstrator = Demonstrator(HIDDEN)
    demos = {p.part_id: demonstrator.sample(p, 20, rng) for p in parts}
    model = train_conditional_logit(parts, demos, tuple(HIDDEN))
    assert model.weights["travel"] < 0
    test = random_plate(rng, 3, 3)
    held = demonstrator.sample(test, 20, rng)
    uniform = np.where(np.isfinite(conditional_logit_scores(model, test, held)), 0.0, -np.inf)
    learned = next_task_accuracy(conditional_logit_scores(model, test, held), held)
    chance = next_task_accuracy(uniform + rng.random(uniform.shape) * 1e-6, held)
    assert learned > chance + 0.2


def test_conditional_logit_order_follows_its_own_argmax(rng):
    parts = [random_plate(rng, 2, 4, f"p{i}", precedence_edges=3) for i in range(2)]
    demos = {p.part_id: Demonstrator(HIDDEN).sample(p, 10, rng) for p in parts}
    model = train_conditional_logit(parts, demos, tuple(HIDDEN))
    order = conditional_logit_order(model, parts[0])
    check_order(parts[0], order)
    scores = conditional_logit_scores(model, parts[0], order[None])[0]
    assert (np.argmax(scores, axis=1) == order).all()
