"""Automatic feature choice: candidates from the parts, the L1 path, one demo per part."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sequencing import TrainConfig, cross_validate, sequence_part, train
from sequencing.candidates import candidate_features, candidate_quantities
from sequencing.decoding import PLAN, policy
from sequencing.metrics import position_accuracy
from sequencing.selection import consensus_demos, one_standard_error
from sequencing.simulate.partgen import layup_mold
from sequencing.simulate.rules import greedy_attribute, rule_order
from sequencing.simulate.synthetic import random_plate


def test_candidates_come_from_what_the_parts_carry():
    ts = random_plate(np.random.default_rng(0), 3, 4)
    same_as_z = dataclasses.replace(
        ts,
        attributes={**ts.attributes, "height": ts.positions[:, 2].copy()},
        categories={"finish": ("a", "b") * 6},
    )
    quantities = candidate_quantities([same_as_z])
    assert "height" in quantities and "@z" not in quantities  # the attribute is kept
    names = candidate_features([same_as_z])
    for family in ("attr", "rank", "frontier_rank", "first", "vs_done_mean", "nbr_mean"):
        assert f"{family}:diameter" in names
    assert "rank:@centre" in names and "vs_done_mean:@centre" not in names
    assert "cat_change:finish" in names and "is_neighbour" in names


def test_the_one_standard_error_rule_prefers_the_sparser_path_point():
    fold_ll = np.array([[-2.0, -1.02, -1.0], [-2.0, -1.1, -1.0], [-2.0, -1.0, -1.1]] * 2)
    assert one_standard_error(fold_ll) == 1
    assert one_standard_error(fold_ll[:3]) == 2  # three folds: the best mean
    assert one_standard_error(np.array([[-3.0, -2.0, -1.0]] * 5)) == 2


@pytest.fixture(scope="module")
def molds() -> list:
    rng = np.random.default_rng(11)
    return [layup_mold(rng, f"m{k}", (10, 12)) for k in range(8)]


def test_one_demo_per_part_picks_out_a_greedy_rule(molds):
    """Six molds × one demo of 'highest curvature next among the regions touching what is
    draped'; the two held-out molds are ordered as the rule orders them."""
    rule = greedy_attribute("curvature")
    train_parts, held = molds[:6], molds[6:]
    demos = {ts.part_id: [rule_order(ts, rule)] for ts in train_parts}
    model = train(train_parts, demos, TrainConfig())
    chosen = model.training["selection"]
    assert chosen["chosen"] == len(model.spec.names) + len(chosen["history"])
    assert chosen["chosen"] < chosen["candidates"]
    assert any(n.endswith(":curvature") for n in model.spec.names), model.spec.names
    for ts in held:
        found = sequence_part(model, ts)
        # the family the folds chose: the plan (exact on 10-12 regions) or a step family
        assert found.method == ("exact" if policy(model) == PLAN else policy(model))
        assert position_accuracy(found.orders[0].order, rule_order(ts, rule)) >= 0.6
    report = cross_validate(train_parts, demos, model, max_folds=3)
    methods = report["methods"]
    assert report["folds"] == 3 and report["demos"] == 6
    assert methods["learned"]["kendall_tau"] > methods["nearest_neighbour"]["kendall_tau"]


def test_cached_demo_steps_are_the_columns_computed_afresh(molds, monkeypatch):
    """Within `cached_steps` a part's steps are computed once, over every column asked first,
    and a later spec's (a subset, in another layout, with fewer history features) are those
    columns: equal to the steps computed for that spec alone."""
    from sequencing import selection
    from sequencing.features import FeatureSpec
    from sequencing.history import HISTORY_NAMES

    parts = molds[:3]
    rule = greedy_attribute("curvature")
    demos = {ts.part_id: np.stack([rule_order(ts, rule)]) for ts in parts}
    candidates = candidate_features(parts)
    chosen = FeatureSpec((candidates[-1], "travel", candidates[3]))
    history = HISTORY_NAMES[1:3]
    fresh = selection.demo_choices(parts, demos, chosen, history)
    computed = []
    counted = selection.step_choices

    def counting(*args, **kwargs):
        computed.append(args[0])
        return counted(*args, **kwargs)

    monkeypatch.setattr(selection, "step_choices", counting)
    with selection.cached_steps():
        selection.demo_choices(parts, demos, FeatureSpec(candidates), HISTORY_NAMES)
        with selection.cached_steps():  # nested: the same cache
            cached = selection.demo_choices(parts, demos, chosen, history)
    assert computed == [ts.part_id for ts in parts]  # once each, for the first call
    for pid, steps in fresh.items():
        for name in ("x", "step_of", "chosen_rows", "starts", "progress", "first"):
            assert np.array_equal(getattr(steps, name), getattr(cached[pid], name)), name
    with selection.cached_steps():  # a new cache: computed again
        selection.demo_choices(parts, demos, chosen, history)
    assert len(computed) == 2 * len(parts)


def test_the_choice_reads_the_demos_most_of_a_part_share_not_the_first_ones():
    rng = np.random.default_rng(0)
    habit_a, habit_b = np.arange(12), np.arange(12)[::-1]
    orders = []
    for i in range(20):  # as the shipped molds: every fourth demo from the third another's
        order = (habit_b if i % 4 == 2 else habit_a).copy()
        j = rng.integers(11)
        order[[j, j + 1]] = order[[j + 1, j]]  # a slip
        orders.append(order)
    orders = np.array(orders)
    picked = consensus_demos(orders, 4)
    assert len(picked) == 4 and all((o[:6] == habit_a[:6]).sum() >= 4 for o in picked)
    assert not any(np.array_equal(o, habit_b) for o in picked)
    assert consensus_demos(orders[:3], 4).tolist() == orders[:3].tolist()


def test_the_consensus_distances_are_the_pairwise_footrule_sums():
    from sequencing.selection import _footrule_to_all

    rng = np.random.default_rng(3)
    orders = np.array([rng.permutation(15) for _ in range(30)])
    orders[1] = orders[0]  # ties in every column
    positions = np.argsort(orders, axis=1)
    pairwise = np.abs(positions[:, None, :] - positions[None, :, :]).sum(axis=(1, 2))
    assert np.array_equal(_footrule_to_all(orders), pairwise)
