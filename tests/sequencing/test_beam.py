"""Beam search: near the exact optimum, honours precedence and reachability."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import torch
from seqtest import HIDDEN, feasible_orders, order_totals

from sequencing.beam import _FutureBound, beam_search, exact_best
from sequencing.model import Model
from sequencing.rewards import values
from sequencing.rollout import order_features
from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import check_order


@pytest.fixture(scope="module")
def model() -> Model:
    return Model.linear(HIDDEN)


def test_beam_32_finds_the_exact_optimum_on_95_percent_of_12_task_parts(model):
    rng = np.random.default_rng(2026)
    found, gaps = 0, []
    for _ in range(100):
        ts = random_plate(rng, 3, 4, precedence_edges=int(rng.integers(0, 4)))
        best = exact_best(model, ts)
        beam = beam_search(model, ts, width=32).orders[0]
        assert beam.score <= best.score + 1e-9
        found += beam.score >= best.score - 1e-9
        gaps.append((best.score - beam.score) / abs(best.score))
    assert found >= 95
    assert np.mean(gaps) <= 0.01


def test_exact_best_is_the_brute_force_optimum(model):
    ts = random_plate(np.random.default_rng(3), 2, 4, precedence_edges=3)
    orders = feasible_orders(ts)
    part = model.compile(ts)
    with torch.no_grad():
        totals = order_totals(part, model.reward, orders).numpy()
    best = exact_best(model, ts)
    assert abs(best.score - totals.max()) < 1e-9
    assert best.order.tolist() == orders[int(np.argmax(totals))].tolist()


def test_top_k_orders_are_distinct_sorted_feasible_and_scored_right(model, rng):
    ts = random_plate(rng, 3, 4, precedence_edges=4)
    result = beam_search(model, ts, width=16, top_k=5)
    assert len(result.orders) == 5
    scores = [o.score for o in result.orders]
    assert scores == sorted(scores, reverse=True)
    assert len({tuple(o.order) for o in result.orders}) == 5
    part = model.compile(ts)
    for scored in result.orders:
        check_order(ts, scored.order)
        with torch.no_grad():
            total = float(order_totals(part, model.reward, scored.order[None])[0])
        assert abs(total - scored.score) < 1e-9
        assert scored.ids == tuple(ts.ids[i] for i in scored.order)


def test_unreachable_tasks_are_skipped_and_reported(model, rng):
    ts = random_plate(rng, 3, 4)
    precedence = np.zeros((12, 12), dtype=bool)
    precedence[2, 7] = True
    reachable = np.ones(12, dtype=bool)
    reachable[[2, 5]] = False
    masked = dataclasses.replace(ts, precedence=precedence, reachable=reachable)
    result = beam_search(model, masked, width=8, top_k=2)
    assert result.unreachable == (ts.ids[2], ts.ids[5])
    assert result.blocked == (ts.ids[7],)
    for scored in result.orders:
        assert sorted(scored.order.tolist()) == [0, 1, 3, 4, 6, 8, 9, 10, 11]


def test_beam_handles_a_250_task_part_with_precedence(model, rng):
    ts = random_plate(rng, 10, 25, precedence_edges=30)
    result = beam_search(model, ts, width=32, top_k=2)
    for scored in result.orders:
        check_order(ts, scored.order)
    assert result.orders[0].score >= result.orders[1].score


def test_refinement_never_lowers_the_score(model, rng):
    for _ in range(10):
        ts = random_plate(rng, 4, 5, precedence_edges=5, tool_layout="random")
        plain = beam_search(model, ts, width=4, window=0).orders[0]
        refined = beam_search(model, ts, width=4).orders[0]
        check_order(ts, refined.order)
        assert refined.score >= plain.score - 1e-9


@pytest.mark.parametrize(
    "weights",
    [
        {"travel": -6.0, "tool_change": -2.0, "kind_change": -0.5, "axis_sweep": 1.0},
        {"travel": -3.0, "approach_change": -1.0, "attr:diameter": 1.5},
        {"height_change": 2.0, "attr:diameter": -1.0, "attr:curvature": 0.5},
    ],
)
def test_ranking_bound_is_optimistic_for_pair_and_attr_rewards(weights, rng):
    """The look-ahead never underestimates the best completion (set terms it covers)."""
    model = Model.linear(weights)
    for _ in range(6):
        ts = random_plate(rng, 2, 3, tool_layout="random")
        part = model.compile(ts)
        bound = _FutureBound.of(part, model.reward)
        perm = rng.permutation(6)
        depth = int(rng.integers(0, 4))
        todo = np.ones(6, dtype=bool)
        todo[perm[:depth]] = False
        ahead = bound.children(todo[None])[0]
        for a in np.flatnonzero(todo):
            rest = [x for x in np.flatnonzero(todo) if x != a]
            orders = np.array([[*perm[:depth], a, *p] for p in itertools.permutations(rest)])
            steps = values(model.reward, *order_features(part, orders))
            assert ahead[a] >= steps[:, depth + 1 :].sum(axis=1).max() - 1e-9
