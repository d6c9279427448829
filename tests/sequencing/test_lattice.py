"""The lattice's precedence groups (counted without building the lattice) against scipy."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from sequencing.lattice import _group_of


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 30), st.floats(0.0, 0.2), st.integers(0, 2**32 - 1))
def test_groups_are_scipys_connected_components(n: int, density: float, seed: int):
    links = np.random.default_rng(seed).random((n, n)) < density
    links |= links.T
    count, label = connected_components(csr_matrix(links), directed=False)
    mine = _group_of(links)
    assert len(np.unique(mine)) == count
    same_scipy = label[:, None] == label[None, :]
    same_mine = mine[:, None] == mine[None, :]
    np.testing.assert_array_equal(same_mine, same_scipy)
    assert all(mine[i] == np.flatnonzero(same_mine[i])[0] for i in range(n))  # lowest member
