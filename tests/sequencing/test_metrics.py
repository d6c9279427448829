"""Sequence metrics on hand-checked cases."""

from __future__ import annotations

import numpy as np
import pytest

from sequencing.metrics import (
    exact_match,
    kendall_tau,
    mean_log_likelihood,
    next_task_accuracy,
    next_task_hits,
    position_accuracy,
)


def test_order_comparisons():
    demo = np.array([0, 1, 2, 3])
    assert exact_match(demo, demo) and not exact_match(np.array([1, 0, 2, 3]), demo)
    assert position_accuracy(np.array([1, 0, 2, 3]), demo) == 0.5
    assert kendall_tau(demo, demo) == pytest.approx(1.0)
    assert kendall_tau(demo[::-1], demo) == pytest.approx(-1.0)
    # one adjacent swap out of 6 pairs: (5 - 1) / 6
    assert kendall_tau(np.array([1, 0, 2, 3]), demo) == pytest.approx(4 / 6)
    with pytest.raises(ValueError, match="permutations"):
        position_accuracy(np.array([0, 1, 2, 2]), demo)


def test_next_task_hits_skip_forced_steps():
    inf = -np.inf
    scores = np.array([[[0.0, 1.0, inf], [inf, inf, 5.0], [2.0, inf, inf]]])
    demos = np.array([[1, 2, 0]])
    # step 0 has two options (hit), steps 1 and 2 are forced and not counted
    assert next_task_hits(scores, demos) == (1, 1)
    scores[0, 0] = [1.0, 0.0, inf]
    assert next_task_accuracy(scores, demos) == 0.0
    assert mean_log_likelihood(np.array([-1.0, -3.0])) == -2.0


def test_kendall_tau_is_scipys_number():
    """Without scipy.stats, the same float as scipy.stats.kendalltau on random permutations
    of many lengths (and the inversion count a brute-force count)."""
    from scipy.stats import kendalltau

    from sequencing.metrics import inversions

    rng = np.random.default_rng(7)
    for n in [*range(2, 30), 64, 257, 1000]:
        for _ in range(5):
            predicted, demo = rng.permutation(n), rng.permutation(n)
            position = np.empty(n, dtype=np.int64)
            position[predicted] = np.arange(n)
            expected = float(kendalltau(np.arange(n), position[demo]).statistic)
            assert kendall_tau(predicted, demo) == expected
            if n < 30:
                brute = sum(int(a > b) for i, a in enumerate(demo) for b in demo[i + 1 :])
                assert inversions(demo) == brute
