"""Rule demonstrators and generated part families: valid orders, each rule on a hand-checked
case, and noise at its stated rate."""

from __future__ import annotations

import numpy as np
import pytest

from sequencing.simulate import partgen, rules
from sequencing.tasks import TaskSet, check_order

ALL_RULES = [
    rules.greedy_attribute("diameter"),
    rules.greedy_attribute("diameter", highest=False),
    rules.centre_out(),
    rules.centre_out(outward=False),
    rules.serpentine("x"),
    rules.serpentine("y"),
    rules.tool_then_nearest(),
    rules.corners_last(),
    rules.tack_then_fill(),
    rules.raster_columns(),
    rules.spiral_inward(),
    rules.alternate_ends(),
    rules.attribute_bands("diameter"),
]


def grid(rows: int, cols: int, tools: list[str] | None = None, **attributes) -> TaskSet:
    """Unit-pitch grid, row-major indices (index = row * cols + col, x = col, y = row)."""
    n = rows * cols
    r, c = np.divmod(np.arange(n), cols)
    adjacency = np.abs(r[:, None] - r[None]) + np.abs(c[:, None] - c[None]) == 1
    return TaskSet(
        part_id=f"grid-{rows}x{cols}",
        ids=tuple(f"t{i}" for i in range(n)),
        positions=np.stack([c, r, np.zeros(n)], axis=1).astype(float),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=tuple(tools or ["drill"] * n),
        kinds=("drill",) * n,
        adjacency=adjacency,
        precedence=np.zeros((n, n), dtype=bool),
        attributes={k: np.asarray(v, dtype=float) for k, v in attributes.items()},
    )


def with_precedence(ts: TaskSet, edges: list[tuple[int, int]]) -> TaskSet:
    precedence = np.zeros((ts.n, ts.n), dtype=bool)
    for i, j in edges:
        precedence[i, j] = True
    return TaskSet(
        ts.part_id, ts.ids, ts.positions, ts.normals, ts.tools, ts.kinds, ts.adjacency,
        precedence, ts.attributes,
    )  # fmt: skip


def test_greedy_takes_the_highest_value_on_the_frontier():
    ts = grid(3, 3, value=[5, 1, 2, 3, 9, 4, 8, 7, 6])
    # 4 (9) first; then 7 (7) beats 5, 3, 1 on the frontier although 0 (5) is higher off it.
    order = rules.rule_order(ts, rules.greedy_attribute("value"))
    assert order.tolist() == [4, 7, 6, 8, 5, 3, 0, 2, 1]
    low = rules.rule_order(ts, rules.greedy_attribute("value", highest=False))
    assert low.tolist() == [1, 2, 5, 0, 3, 8, 7, 6, 4]


def test_greedy_needs_the_attribute():
    with pytest.raises(ValueError, match="no attribute 'curvature'"):
        rules.rule_order(grid(2, 2), rules.greedy_attribute("curvature"))


def test_centre_out_and_outside_in_on_a_row():
    ts = grid(1, 5)
    assert rules.rule_order(ts, rules.centre_out()).tolist() == [2, 1, 3, 4, 0]
    assert rules.rule_order(ts, rules.centre_out(outward=False)).tolist() == [0, 4, 3, 1, 2]


def test_serpentine_alternates_rows_along_either_axis():
    ts = grid(2, 3)
    assert rules.rule_order(ts, rules.serpentine("x")).tolist() == [0, 1, 2, 5, 4, 3]
    assert rules.rule_order(ts, rules.serpentine("y")).tolist() == [0, 3, 4, 1, 2, 5]


def test_tool_groups_in_the_given_order_then_nearest():
    ts = grid(1, 4, tools=["a", "b", "a", "b"])
    assert rules.rule_order(ts, rules.tool_then_nearest()).tolist() == [0, 2, 1, 3]
    assert rules.rule_order(ts, rules.tool_then_nearest(("b",))).tolist() == [1, 3, 2, 0]


def test_corners_last_classes_and_order():
    ts = grid(3, 3)
    assert rules.edge_class(ts).tolist() == [2, 1, 2, 1, 0, 1, 2, 1, 2]
    assert rules.rule_order(ts, rules.corners_last()).tolist() == [4, 1, 3, 7, 5, 2, 0, 6, 8]


def test_tack_opposite_corners_then_fill():
    ts = grid(3, 3)
    assert rules.tack_tasks(ts).tolist() == [0, 8, 6, 2]
    assert rules.rule_order(ts, rules.tack_then_fill()).tolist() == [0, 8, 6, 2, 1, 4, 3, 7, 5]


def test_bands_split_where_values_jump():
    values = np.array([0.0, 2.1, 0.2, 1.0, 2.0, 0.4])
    assert rules.bands(values, 0.5).tolist() == [0, 2, 0, 1, 2, 0]


def test_raster_columns_keep_their_direction():
    ts = grid(3, 4)  # x is the long axis: columns are x = 0..3, each swept up in y
    assert rules.rule_order(ts, rules.raster_columns()).tolist() == [
        0,
        4,
        8,
        1,
        5,
        9,
        2,
        6,
        10,
        3,
        7,
        11,
    ]
    tall = grid(4, 2)  # y is longer: columns are the rows y = 0..3, each swept along +x
    assert rules.rule_order(tall, rules.raster_columns()).tolist() == [0, 1, 2, 3, 4, 5, 6, 7]


def test_spiral_goes_round_the_outline_then_inward():
    assert rules.hull_rings(grid(4, 5)).reshape(4, 5).tolist() == [
        [0, 0, 0, 0, 0],
        [0, 1, 1, 1, 0],
        [0, 1, 1, 1, 0],
        [0, 0, 0, 0, 0],
    ]
    # counter-clockwise from the datum corner: along the bottom, up the right, back along the
    # top and down the left; then the inner ring from where the outer one ended
    order = rules.rule_order(grid(3, 4), rules.spiral_inward())
    assert order.tolist() == [0, 1, 2, 3, 7, 11, 10, 9, 8, 4, 5, 6]


def test_alternate_ends_work_inward_from_both_ends():
    order = rules.rule_order(grid(3, 4), rules.alternate_ends())
    assert order.tolist() == [0, 3, 4, 7, 8, 11, 9, 10, 5, 6, 1, 2]


def test_attribute_bands_highest_first_then_nearest():
    ts = grid(2, 3, value=[1, 2, 3, 4, 5, 6])  # terciles {1, 2}, {3, 4}, {5, 6}
    assert rules.rule_order(ts, rules.attribute_bands("value")).tolist() == [4, 5, 2, 3, 0, 1]
    with pytest.raises(ValueError, match="no attribute 'curvature'"):
        rules.rule_order(ts, rules.attribute_bands("curvature"))


def test_precedence_makes_a_rule_wait():
    ts = with_precedence(grid(1, 5), [(4, 2)])  # the centre only after the right end
    assert rules.rule_order(ts, rules.centre_out()).tolist() == [1, 3, 4, 2, 0]


@pytest.mark.parametrize("make", [partgen.layup_mold, partgen.fastener_panel])
def test_generated_parts(make):
    spans = []
    for seed in range(12):
        ts = make(np.random.default_rng(seed), part_id=f"p{seed}")
        assert 12 <= ts.n <= 60
        assert ts.adjacency.any(axis=1).all()  # every task has a neighbour
        spans.append(np.ptp(ts.positions[:, :2], axis=0).max())
        for rule in ALL_RULES:
            if rule.name.startswith("greedy") and make is partgen.layup_mold:
                rule = rules.greedy_attribute("curvature", "high" in rule.name)
            if rule.name.startswith("bands") and make is partgen.layup_mold:
                rule = rules.attribute_bands("curvature")
            order = rules.demonstrate(ts, rule, np.random.default_rng(seed), 0.3)
            check_order(ts, order)
    assert max(spans) > 2 * min(spans)  # scale varies per part


def test_molds_and_panels_carry_what_the_rules_use():
    mold = partgen.layup_mold(np.random.default_rng(0))
    assert {"curvature", "area_fraction", "complexity", "height", "corner_neighbours"} <= set(
        mold.attributes
    )
    panels = [partgen.fastener_panel(np.random.default_rng(s)) for s in range(5)]
    assert all(len(set(p.tools)) >= 2 and p.precedence.any() for p in panels)


def inversions(order: np.ndarray, reference: np.ndarray) -> int:
    rank = np.empty(len(reference), dtype=np.int64)
    rank[reference] = np.arange(len(reference))
    r = rank[order]
    return int(np.triu(r[:, None] > r[None], 1).sum())


def test_swap_noise_rate_and_determinism():
    ts = grid(5, 6)
    rule = rules.serpentine("x")
    clean = rules.rule_order(ts, rule)
    assert np.array_equal(rules.demonstrate(ts, rule, np.random.default_rng(0), 0.0), clean)
    noisy = [rules.demonstrate(ts, rule, np.random.default_rng(s), 0.2) for s in range(200)]
    rate = np.mean([inversions(o, clean) for o in noisy]) / (ts.n - 1)
    assert rate == pytest.approx(0.2, abs=0.02)  # each swap adds exactly one inversion
    again = rules.demonstrate(ts, rule, np.random.default_rng(7), 0.2)
    assert np.array_equal(again, noisy[7])


def test_swap_noise_never_breaks_precedence():
    chain = [(i, i + 1) for i in range(0, 29, 2)]  # pairs (0, 1), (2, 3), ... are fixed
    ts = with_precedence(grid(5, 6), chain)
    for seed in range(50):
        check_order(ts, rules.demonstrate(ts, rules.centre_out(), np.random.default_rng(seed), 1))


def test_slip_noise_rate():
    ts = grid(4, 5)
    rule = rules.corners_last()
    keys = rule.prepare(ts)
    slips = steps = 0
    for seed in range(100):
        order = rules.demonstrate(ts, rule, np.random.default_rng(seed), 0.25, noise="slip")
        done = np.zeros(ts.n, dtype=bool)
        last = -1
        for task in order[:-1]:  # the last step has no choice
            slips += int(task != rules.next_choice(ts, keys, done, last))
            steps += 1
            done[task], last = True, int(task)
    assert slips / steps == pytest.approx(0.25, abs=0.03)


def test_unknown_noise_model():
    with pytest.raises(ValueError, match="noise must be"):
        rules.demonstrate(grid(2, 2), rules.centre_out(), np.random.default_rng(0), 0.1, "jitter")
