"""Feature library: named, scaled to [0, 1] per part, the same on a scaled copy of a part."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sequencing.features import (
    PAIR_FEATURES,
    QUANTITY_PAIR_FEATURES,
    QUANTITY_SET_FEATURES,
    SET_FEATURES,
    FeatureError,
    FeatureSpec,
    compile_part,
    describe,
)
from sequencing.quantities import GEOMETRIC, quantity
from sequencing.rollout import order_features
from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import TaskSet

QUANTITIES = ("diameter", "curvature", *GEOMETRIC)
ALL = (
    *PAIR_FEATURES,
    *SET_FEATURES,
    *(
        f"{base}:{q}"
        for base in (*QUANTITY_PAIR_FEATURES, *QUANTITY_SET_FEATURES)
        for q in QUANTITIES
    ),
    "cat_change:finish",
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
    signed = np.array([n.startswith("vs_") for n in spec.set_names])
    for values in (part.pair, pair, set_[..., ~signed]):
        assert values.min() >= 0.0 and values.max() <= 1.0 + 1e-12
    assert set_[..., signed].min() >= -1.0 and set_[..., signed].max() <= 1.0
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

    with pytest.raises(FeatureError, match="unknown feature 'rank:@middle'"):
        FeatureSpec(("rank:@middle",))


def test_a_missing_attribute_turns_its_features_off(rng):
    """A part without the attribute, or a task without it, gets 0 from every feature over it."""
    ts = random_plate(rng, 3, 3)
    spec = FeatureSpec(("attr:hardness", "rank:hardness", "attr_change:hardness"))
    part = compile_part(ts, spec)
    assert not part.pair.any()
    assert not part.set_features(part.empty(1)).any()
    values = np.arange(ts.n, dtype=float)
    values[0] = np.nan
    holed = dataclasses.replace(ts, attributes={"hardness": values})
    part = compile_part(holed, spec)
    ranks = part.set_features(part.empty(1))[0, :, 1]
    assert ranks[0] == 0 and ranks[-1] == 1 and not part.pair[0].any()


def _line(values: list[float]) -> TaskSet:
    """Tasks at x = 0, 1, 2, ... in a chain of edge neighbours, attribute v."""
    n = len(values)
    return TaskSet(
        part_id="line",
        ids=tuple(f"t{i}" for i in range(n)),
        positions=np.array([[float(i), 0.0, 0.0] for i in range(n)]),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=("drill",) * n,
        kinds=("drill",) * n,
        adjacency=np.abs(np.arange(n)[:, None] - np.arange(n)[None, :]) == 1,
        precedence=np.zeros((n, n), dtype=bool),
        attributes={"v": np.array(values)},
    )


def test_done_set_features_on_a_hand_checked_line():
    """v = 3 1 2 0 (scaled 1, 1/3, 2/3, 0); after t0 is done, t1..t3 may come next."""
    names = (
        "rank:v",
        "frontier_rank:v",
        "first:v",
        "on_frontier",
        "vs_done_mean:v",
        "vs_rest_max:v",
        "dist_to_centroid",
    )
    part = compile_part(_line([3.0, 1.0, 2.0, 0.0]), FeatureSpec(names))
    start = part.set_features(part.empty(1))[0]
    np.testing.assert_allclose(start[:, 0], [1.0, 1 / 3, 2 / 3, 0.0])  # rank among all four
    np.testing.assert_allclose(start[:, 2], [1.0, 1 / 3, 2 / 3, 0.0])  # first step: the value
    after = part.empty(1).extend(np.zeros(1, dtype=np.int64), np.array([0]), part)
    got = part.set_features(after)[0]
    np.testing.assert_allclose(got[1:, 0], [0.5, 1.0, 0.0])  # rank among t1, t2, t3
    np.testing.assert_allclose(got[1:, 1], [1.0, 0.0, 0.0])  # only t1 touches t0
    assert not got[:, 2].any()
    np.testing.assert_allclose(got[1:, 3], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(got[1:, 4], [1 / 3 - 1, 2 / 3 - 1, -1.0])
    np.testing.assert_allclose(got[1:, 5], [1 / 3 - 2 / 3, 0.0, -2 / 3])
    np.testing.assert_allclose(got[1:, 6], [1 / 3, 2 / 3, 1.0])


def test_rows_and_columns_of_a_grid():
    ts = random_plate(np.random.default_rng(3), 3, 4)
    grid = dataclasses.replace(
        ts, positions=np.array([[c * 0.05, r * 0.04, 0.0] for r in range(3) for c in range(4)])
    )
    part = compile_part(grid, FeatureSpec(("row_change", "col_change")))
    assert part.pair[0, 3, 0] == 0 and part.pair[0, 4, 0] == 1  # same row / next row
    assert part.pair[0, 4, 1] == 0 and part.pair[0, 1, 1] == 1  # same column / next column


def test_row_and_column_quantities_band_a_jittered_grid_and_are_named_not_offered():
    from sequencing.candidates import candidate_quantities

    rng = np.random.default_rng(4)
    ts = random_plate(rng, 3, 4)
    cells = np.array([[c * 0.05, r * 0.04, 0.0] for r in range(3) for c in range(4)])
    grid = dataclasses.replace(ts, positions=cells + rng.normal(0, 0.004, (12, 3)) * [1, 1, 0])
    np.testing.assert_allclose(quantity(grid, "@row"), np.repeat([0.0, 0.5, 1.0], 4))
    np.testing.assert_allclose(quantity(grid, "@column"), np.tile([0.0, 1 / 3, 2 / 3, 1.0], 3))
    assert not np.allclose(quantity(grid, "@row"), quantity(grid, "@y"))  # bands, not y
    assert not {"@row", "@column"} & set(candidate_quantities([grid]))  # named only
    compile_part(grid, FeatureSpec(("rank:@row", "frontier_rank:@column")))  # as a user names


def test_tool_early_marks_one_tools_tasks_by_what_remains():
    ts = random_plate(np.random.default_rng(0), 3, 4)
    tool = ts.tools[0]
    part = compile_part(ts, FeatureSpec((f"tool_early:{tool}",)))
    start = part.set_features(part.empty(1))[0, :, 0]
    np.testing.assert_array_equal(start, [float(t == tool) for t in ts.tools])
    after = part.empty(1).extend(np.zeros(1, dtype=np.int64), np.array([0]), part)
    np.testing.assert_allclose(part.set_features(after)[0, :, 0], start * 10 / 11)


def test_tool_start_is_the_quantity_where_a_tool_group_begins():
    ts = random_plate(np.random.default_rng(0), 3, 4)
    part = compile_part(ts, FeatureSpec(("tool_start:@x",)))
    x = quantity(ts, "@x")
    other = np.array(ts.tools)[:, None] != np.array(ts.tools)[None, :]
    assert other.any() and (~other).any()
    np.testing.assert_allclose(part.pair[..., 0], np.where(other, x[None, :], 0.0))


def test_outline_follows_the_layout_not_its_bounding_box():
    """An L of grid points: the notch's inner corner is on the outline, though it lies deep
    inside the bounding box (where @boundary calls it interior)."""
    cells = [(c, r) for r in range(6) for c in range(6) if not (c >= 3 and r >= 3)]
    ts = random_plate(np.random.default_rng(1), 1, len(cells))
    ts = dataclasses.replace(ts, positions=np.array([[c, r, 0.0] for c, r in cells]) * 0.05)
    outline, boundary = quantity(ts, "@outline"), quantity(ts, "@boundary")
    at = {cell: k for k, cell in enumerate(cells)}
    assert outline[at[0, 0]] == pytest.approx(0.75)  # a corner of the L
    assert outline[at[0, 3]] == pytest.approx(0.5)  # on a side
    on_outline = [
        any((c + dc, r + dr) not in at for dc, dr in ((1, 0), (-1, 0), (0, 1), (0, -1)))
        for c, r in cells
    ]
    assert np.all(outline[on_outline] >= 0.375)
    inside = outline[~np.array(on_outline)]
    assert np.all(inside <= 0.25)
    assert np.median(inside) == pytest.approx(0.125)  # 8 neighbours 45° apart
    assert boundary[at[3, 2]] > boundary[at[1, 1]]  # the bounding box calls it deeper inside


def test_value_is_the_quantity_at_every_step():
    """value:v is v (scaled) whatever is done, 0 where a task lacks v."""
    part = compile_part(_line([3.0, 1.0, np.nan, 0.0]), FeatureSpec(("value:v", "attr:v")))
    start = part.set_features(part.empty(1))[0]
    np.testing.assert_allclose(start[:, 0], [1.0, 1 / 3, 0.0, 0.0])
    after = part.empty(1).extend(np.zeros(1, dtype=np.int64), np.array([0]), part)
    got = part.set_features(after)[0]
    np.testing.assert_allclose(got[:, 0], [1.0, 1 / 3, 0.0, 0.0])
    np.testing.assert_allclose(got[:, 1], got[:, 0] * 2 / 3)  # attr: times the share left


def test_rank_tables_rank_each_quantity_among_the_marked_tasks():
    """RankTable against the definition: among the marked tasks with the value, (lower +
    half the equal others) / (count - 1), 1 alone, 0 unmarked or missing; ties and NaN."""
    from sequencing.features import Quantity, RankTable

    rng = np.random.default_rng(0)
    for _ in range(200):
        n, m = int(rng.integers(1, 20)), int(rng.integers(1, 4))
        values = rng.integers(0, 4, (int(rng.integers(1, 5)), n)) / 3.0
        values[rng.random(values.shape) < 0.2] = np.nan
        among = rng.random((m, n)) < 0.6
        tasks = rng.permutation(n)[: int(rng.integers(1, n + 1))]  # the columns asked for
        got = RankTable.of([Quantity.of(v) for v in values], n).ranks(among, tasks)
        for j, k, c in np.ndindex(m, len(values), len(tasks)):
            v, a = values[k], tasks[c]
            live = among[j] & ~np.isnan(v)
            if not live[a]:
                assert got[j, k, c] == 0.0
                continue
            others = v[live]
            below, equal = int((others < v[a]).sum()), int((others == v[a]).sum()) - 1
            total = len(others)
            expected = (below + 0.5 * equal) / (total - 1) if total > 1 else 1.0
            assert got[j, k, c] == expected


def test_set_features_of_some_tasks_are_those_columns_of_all(rng):
    """A window's features (`set_features` for its tasks alone) equal the whole part's at
    those tasks, for every set feature, on sets reached along random orders."""
    spec = FeatureSpec(ALL)
    part = compile_part(random_plate(rng, 3, 4, joint_cost=True), spec)
    sets = part.empty(6)
    for order in _orders(part, rng, 6).T[:7]:  # six sets of each size up to 7
        sets = sets.extend(np.arange(6), order, part)
        full = part.set_features(sets)
        for tasks in (rng.permutation(part.n)[:5], np.array([3]), np.arange(part.n)):
            assert np.array_equal(part.set_features(sets, tasks), full[:, tasks], equal_nan=True)


def test_typical_spacing_is_the_median_nearest_distance(rng):
    """The median taken by hand (np.median imports numpy.ma) is np.median's float."""
    from sequencing.quantities import typical_spacing

    for n in (1, 2, 3, 8, 13, 60):
        positions = rng.normal(size=(n, 3))
        dist = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
        np.fill_diagonal(dist, np.inf)
        expected = float(np.median(dist.min(axis=1))) if n > 1 else 0.0
        assert typical_spacing(positions) == expected
