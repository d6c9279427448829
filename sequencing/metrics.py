"""How close predicted orders are to demonstrated ones.

Orders are arrays of task indices. Comparisons are over the tasks both orders contain.
"""

from __future__ import annotations

import numpy as np

# The cross-validation report's figures (`evaluation.cross_validate`), named here so that a
# report can be shown without importing the learner.
METRICS = ("next_task_accuracy", "position_accuracy", "kendall_tau", "exact", "first_task")


def _check_pair(predicted: np.ndarray, demo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, ref = np.asarray(predicted, dtype=np.int64), np.asarray(demo, dtype=np.int64)
    if pred.shape != ref.shape or not np.array_equal(np.sort(pred), np.sort(ref)):
        raise ValueError("predicted and demonstrated orders must be permutations of one task set")
    return pred, ref


def exact_match(predicted: np.ndarray, demo: np.ndarray) -> bool:
    pred, ref = _check_pair(predicted, demo)
    return bool(np.array_equal(pred, ref))


def position_accuracy(predicted: np.ndarray, demo: np.ndarray) -> float:
    """Fraction of positions holding the same task in both orders."""
    pred, ref = _check_pair(predicted, demo)
    return float(np.mean(pred == ref)) if len(ref) else 1.0


def kendall_tau(predicted: np.ndarray, demo: np.ndarray) -> float:
    """Kendall's τ between the positions the two orders give each task (1 = same order).

    Two permutations have no ties, so τ = (P − 2D) / P over the P pairs, D of them discordant,
    computed as scipy.stats.kendalltau computes it (the same float), without importing
    scipy.stats (0.9 s of CPU, idle, in every training run's cross-validation)."""
    pred, ref = _check_pair(predicted, demo)
    if len(ref) < 2:
        return 1.0
    rank_pred = np.empty(pred.max() + 1, dtype=np.int64)
    rank_pred[pred] = np.arange(len(pred))
    pairs = len(ref) * (len(ref) - 1) // 2
    tau = (pairs - 2 * inversions(rank_pred[ref])) / np.sqrt(pairs) / np.sqrt(pairs)
    return float(min(1.0, max(-1.0, tau)))


def inversions(perm: np.ndarray) -> int:
    """Pairs i < j with perm[i] > perm[j] (the discordant pairs): an n × n comparison, as
    orders here are of tens to hundreds of tasks."""
    perm = np.asarray(perm)
    return int(np.triu(perm[:, None] > perm[None, :], k=1).sum())


def next_task_hits(scores: np.ndarray, demos: np.ndarray) -> tuple[int, int]:
    """(correct, counted) argmax next-task predictions given the expert's prefix.

    scores (D, K, N): a predictor's score for each candidate at each step of each demo, -inf
    for tasks not allowed; demos (D, K). Steps with a single allowed task are not counted.
    Counts, not a ratio, so that accuracy can be pooled over parts.
    """
    scores, demos = np.asarray(scores), np.asarray(demos)
    choice = np.isfinite(scores).sum(axis=2) > 1
    hit = np.argmax(scores, axis=2) == demos
    return int(hit[choice].sum()), int(choice.sum())


def next_task_accuracy(scores: np.ndarray, demos: np.ndarray) -> float:
    """Fraction of correct next-task predictions (see `next_task_hits`); 1.0 if none counted."""
    hits, counted = next_task_hits(scores, demos)
    return hits / counted if counted else 1.0


def mean_log_likelihood(per_demo: np.ndarray) -> float:
    """Mean log-likelihood per demo (from `scoring.log_likelihood`)."""
    return float(np.mean(per_demo)) if len(per_demo) else 0.0
