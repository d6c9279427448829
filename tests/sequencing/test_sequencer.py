"""The sequencer: exact where computable, beam beyond with a gap bound, file order irrelevant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from seqtest import HIDDEN

from sequencing.beam import beam_search, exact_best
from sequencing.model import Model
from sequencing.sequencer import _gap_bound, canonical, permuted, sequence_part
from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import TaskSet, check_order

TIED = {"travel": -1.0}  # a grid plate under travel alone has many exactly tied orders


def _regular(rows: int, cols: int, part_id: str, seed: int) -> TaskSet:
    """A plate whose holes lie on an exact grid, so that many orders tie on travel."""
    ts = random_plate(np.random.default_rng(seed), rows, cols, part_id=part_id)
    grid = [[c * 0.05, r * 0.04, 0.0] for r in range(rows) for c in range(cols)]
    return dataclasses.replace(ts, positions=np.array(grid))


PARTS = {"small": _regular(3, 4, "small", 5), "large": _regular(5, 6, "large", 6)}


@settings(max_examples=12, deadline=None)
@given(
    which=st.sampled_from(sorted(PARTS)),
    weights=st.sampled_from([HIDDEN, TIED]),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_order_does_not_depend_on_the_task_list_order(which, weights, seed):
    ts = PARTS[which]
    model = Model.linear(weights)
    reference = sequence_part(model, ts)
    shuffled = permuted(ts, np.random.default_rng(seed).permutation(ts.n))
    got = sequence_part(model, shuffled)
    assert got.orders[0].ids == reference.orders[0].ids
    assert got.method == reference.method
    check_order(shuffled, got.orders[0].order)
    assert [shuffled.ids[i] for i in got.orders[0].order] == list(got.orders[0].ids)


def test_exact_within_the_limit_and_beam_beyond_with_a_valid_gap_bound():
    model = Model.linear(HIDDEN)
    small = sequence_part(model, PARTS["small"], top_k=3)
    assert small.method == "exact" and small.gap_bound == 0.0
    assert small.orders[0].score == pytest.approx(exact_best(model, PARTS["small"]).score)
    assert [o.score for o in small.orders] == sorted((o.score for o in small.orders), reverse=True)
    large = sequence_part(model, PARTS["large"])
    assert large.method == "beam" and large.gap_bound is not None and large.gap_bound >= 0
    for seed in range(20):  # the bound holds where the optimum is known
        ts = random_plate(np.random.default_rng(100 + seed), 3, 4, precedence_edges=seed % 4)
        optimum = exact_best(model, ts).score
        found = beam_search(model, ts, width=2, window=0).orders[0].score
        assert optimum <= found + _gap_bound(model, canonical(ts)[0], found) + 1e-9


def test_exact_ties_go_to_the_shorter_travel_then_the_ids():
    ts = PARTS["small"]
    model = Model.linear({"tool_change": -1.0})  # travel plays no part in the reward
    result = sequence_part(model, ts, top_k=4)
    tied = [o for o in result.orders if o.score == pytest.approx(result.orders[0].score)]
    travel = [np.linalg.norm(np.diff(ts.positions[o.order], axis=0), axis=1).sum() for o in tied]
    assert travel == sorted(travel)


def test_unreachable_tasks_are_left_out_and_reported_by_either_method():
    model = Model.linear(HIDDEN)
    for ts in PARTS.values():
        reach = np.ones(ts.n, dtype=bool)
        reach[[1, 5]] = False
        result = sequence_part(model, dataclasses.replace(ts, reachable=reach))
        assert set(result.unreachable) == {ts.ids[1], ts.ids[5]}
        assert not {1, 5} & set(result.orders[0].order.tolist())
        assert len(result.orders[0].order) == ts.n - 2 - len(result.blocked)


def test_task_ids_of_any_text_sort_naturally():
    """ "٣" is a digit run; "²" (a digit to str.isdigit(), which int() refuses) is text, and so
    is nothing else: each crashed every sequencing of its part, as did a run of 5,000 digits
    (int() reads at most 4,300). Equal numbers ("h03", "h3") go by their text."""
    plate = random_plate(np.random.default_rng(0), 3, 3)
    huge = "h" + "9" * 5000
    ids = ("h10", "²", "h2", "t٣", huge, "h3", "h03", "t2", "h")
    canon, perm = canonical(dataclasses.replace(plate, ids=ids))
    assert list(canon.ids) == ["h", "h2", "h03", "h3", "h10", huge, "t2", "t٣", "²"]
    assert [ids[i] for i in perm] == list(canon.ids)
