"""An MLP's numpy rewards (`MLPValues`, what decoding evaluates) are its torch forward pass's
values exactly, whichever way they are evaluated: a pair-only reward once per pair, a large
lattice layer a block of rows at a time."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sequencing import trainable
from sequencing.trainable import MLPReward

SHAPES = [  # (pair features' leading shape, set features' leading shape)
    ((1, 16, 16), (2000, 1, 16)),  # a lattice layer: pairs (l, a) against sets (S, a)
    ((512, 16), (512, 16)),  # importance samples: one step per row
    ((16, 16), (300, 1, 16)),  # fewer dimensions on one side
    ((700, 1, 16), (1, 16, 16)),  # the rows on the pair side
    ((16,), (16,)),  # one step's candidates
    ((), ()),  # one step
]


@pytest.mark.parametrize(("n_pair", "n_set"), [(2, 0), (1, 3), (3, 2)])
def test_numpy_rewards_are_the_forward_pass(n_pair, n_set, monkeypatch):
    monkeypatch.setattr(trainable, "UNITS_BLOCK", 16384)  # many blocks on these small shapes
    rng = np.random.default_rng(n_pair * 10 + n_set)
    module = MLPReward(n_pair, n_set, hidden=8, seed=3)
    values = module.as_numpy()
    for pair_shape, set_shape in SHAPES:
        pair = rng.normal(size=(*pair_shape, n_pair))
        set_ = rng.normal(size=(*set_shape, n_set))
        with torch.no_grad():
            expected = module(torch.from_numpy(pair), torch.from_numpy(set_)).numpy()
        got = values(pair, set_)
        assert got.shape == expected.shape, (pair_shape, set_shape)
        np.testing.assert_array_equal(got, expected)
        assert got.flags.writeable  # a caller may add to it in place
