"""Feature library: named, scaled to [0, 1] per part, the same on a scaled copy of a part."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sequencing.features import (
    PAIR_FEATURES,
    SET_FEATURES,
    FeatureError,
    FeatureSpec,
    compile_part,
    describe,
)
from sequencing.rollout import order_features
from sequencing.synthetic import random_plate

ALL = (
    *PAIR_FEATURES,
    *SET_FEATURES,
    "attr:diameter",
    "attr_change:diameter",
    "attr:curvature",
)


def _orders(part, rng, count=20):
    active = np.flatnonzero(part.active)
    return np.stack([rng.permutation(active) for _ in range(count)])


def test_every_feature_is_in_unit_interval_and_described(rng):
    spec = FeatureSpec(ALL)
    ts = random_plate(rng, 3, 4, joint_cost=True)
    part = compile_part(ts, spec)
    assert part.pair.shape == (12, 12, len(spec.pair_names))
    pair, set_ = order_features(part, _orders(part, rng))
    for values in (part.pair, pair, set_):
        assert values.min() >= 0.0 and values.max() <= 1.0 + 1e-12
    assert all(describe(name) for name in spec.layout)
    assert spec.layout[: len(spec.pair_names)] == spec.pair_names


def test_features_do_not_change_when_the_part_is_scaled_and_moved(rng):
    spec = FeatureSpec(ALL)
    ts = random_plate(rng, 3, 4, joint_cost=True)
    big = dataclasses.replace(
        ts,
        positions=ts.positions * 7.5 + np.array([3.0, -2.0, 1.0]),
        joint_cost=ts.joint_cost * 4.0,
    )
    a, b = compile_part(ts, spec), compile_part(big, spec)
    orders = _orders(a, rng)
    np.testing.assert_allclose(a.pair, b.pair, atol=1e-12)
    np.testing.assert_allclose(
        order_features(a, orders)[1], order_features(b, orders)[1], atol=1e-12
    )


def test_first_step_has_zero_pair_features_and_empty_set_features(rng):
    spec = FeatureSpec(("travel", "tool_change", "nbr_done_frac", "dist_to_done"))
    part = compile_part(random_plate(rng, 2, 3), spec)
    pair, set_ = order_features(part, _orders(part, rng, 3))
    assert not pair[:, 0].any()
    assert not set_[:, 0].any()


def test_tool_change_and_travel_match_their_definitions(rng):
    ts = random_plate(rng, 2, 3)
    part = compile_part(ts, FeatureSpec(("travel", "tool_change")))
    dist = np.linalg.norm(ts.positions[:, None] - ts.positions[None], axis=-1)
    np.testing.assert_allclose(part.pair[..., 0], dist / dist.max())
    tools = np.array(ts.tools)
    np.testing.assert_array_equal(part.pair[..., 1], tools[:, None] != tools[None, :])


def test_processed_neighbour_count_sums_to_the_edge_count_on_every_order(rng):
    """Documented property: this feature is order-invariant for a linear whole-order reward."""
    ts = random_plate(rng, 3, 3)
    part = compile_part(ts, FeatureSpec(("nbr_done_count",)))
    _, set_ = order_features(part, _orders(part, rng))
    max_degree = ts.adjacency.sum(axis=0).max()
    np.testing.assert_allclose(set_[..., 0].sum(axis=1) * max_degree, ts.adjacency.sum() / 2)


def test_unknown_feature_and_missing_data_are_named(rng):
    with pytest.raises(FeatureError, match="unknown feature 'travle'"):
        FeatureSpec(("travle",))
    ts = random_plate(rng, 2, 2)
    with pytest.raises(FeatureError, match=r"needs TaskSet\.joint_cost"):
        compile_part(ts, FeatureSpec(("joint_travel",)))
    with pytest.raises(FeatureError, match="needs attribute 'hardness'"):
        compile_part(ts, FeatureSpec(("attr:hardness",)))
