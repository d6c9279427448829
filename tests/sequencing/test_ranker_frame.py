"""The ranker's keys prefer the part's own frame among keys equally right (`ranker`)."""

from __future__ import annotations

import numpy as np
import pytest

from sequencing.choices import Choices
from sequencing.ranker import fit_keys, frame_columns


def _mirror_steps(seed: int) -> list[Choices]:
    """Steps whose task done ties another on column 0; columns 1 and 2 both tell them apart
    (and both pick a third task when alone), so a key over either is equally right."""
    rng = np.random.default_rng(seed)
    blocks, chosen = [], []
    for _ in range(12):
        done, twin, other = rng.uniform(0.3, 0.6), rng.uniform(0.0, 0.25), rng.uniform(0.8, 1.0)
        rows = np.array([[1.0, done, done], [1.0, twin, twin], [0.0, other, other]])
        order = rng.permutation(3)
        blocks.append(rows[order])
        chosen.append(int(np.flatnonzero(order == 0)[0]))
    return [Choices.stack("p", blocks, chosen, 3)]


def test_keys_equally_right_take_the_one_over_the_parts_frame():
    data = _mirror_steps(0)
    plain = fit_keys(data)
    assert [(k.column, k.sign) for k in plain] == [(0, 1.0), (1, 1.0)]  # the earlier column
    framed = fit_keys(data, np.array([False, False, True]))
    assert [(k.column, k.sign) for k in framed] == [(0, 1.0), (2, 1.0)]
    # a key that gets more right is kept whatever the frame says
    assert fit_keys(data, np.array([False, True, False]))[0].column == 0
    with pytest.raises(ValueError, match="frame marks"):
        fit_keys(data, np.array([True, False]))


def test_frame_columns_are_those_grading_candidates_by_x_y_or_the_sides():
    names = ["rank:@x", "attr:@y", "frontier_rank:@x", "first:@x", "attr_change:@x",
             "attr:height", "travel", "long_rank", "d_short", "long_end", "value:@y",
             "value:height"]  # fmt: skip
    np.testing.assert_array_equal(
        frame_columns(names),
        [True, True, True, False, False, False, False, True, True, False, True, False],
    )
