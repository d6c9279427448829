"""What a training run is asked to do (`training.train`, `refit.update`), checked when made."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sequencing.errors import TrainingError
from sequencing.preferences import DEFAULT_RATIONALITY, RATIONALITIES


@dataclass(frozen=True)
class TrainConfig:
    """Training options.

    features None: build every candidate the parts support and choose among them
    (`selection`); a tuple names the features. holdout: share of the demos held out for
    early stopping (0: train on every demo). refit_rounds: MaxEnt rounds after an automatic
    choice, which starts from the step-model weights (more importance-sampled rounds
    lowered held-out accuracy on the rule benchmark). exact_limit None means 16 for the
    linear reward, 12 for the MLP, lower with many features (`limit`). preference_weight:
    worth of one preference factor in demo steps; judge_rationality: β of the judge's
    answers (1 = as rational as the demonstrator); None chooses each by cross-validation
    (`preferences.choose_weight`). posteriors: keep with the model what the next question
    reads (the Laplace posteriors, a ranker's correction without answers); False for a model
    that only orders parts (the cross-validation report's fold refits), whose orders are the
    same without them.
    """

    features: tuple[str, ...] | None = None
    reward: str = "linear"
    hidden: int = 16
    l2: float = 1e-3
    max_rounds: int = 30
    iters_per_round: int = 20
    patience: int = 2
    holdout: float = 0.0
    exact_limit: int | None = None
    is_samples: int = 512
    max_folds: int = 5
    refit_rounds: int = 1
    preference_weight: float | None = None
    judge_rationality: float | None = None
    seed: int = 0
    posteriors: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.holdout < 1.0:
            raise TrainingError(f"holdout: must be in [0, 1), got {self.holdout}")
        if self.l2 < 0 or not np.isfinite(self.l2):
            raise TrainingError(f"l2: must be a finite number ≥ 0, got {self.l2}")
        if self.max_folds < 2:
            raise TrainingError(f"max_folds: must be ≥ 2, got {self.max_folds}")
        w = self.preference_weight
        if w is not None and not (np.isfinite(w) and w >= 0):
            raise TrainingError(f"preference_weight: must be a finite number ≥ 0, got {w}")
        b = self.judge_rationality
        if b is not None and not (np.isfinite(b) and b > 0):
            raise TrainingError(f"judge_rationality: must be a finite number > 0, got {b}")

    def rationality(self) -> float:
        """β when given, else the default a single choice falls back to."""
        return DEFAULT_RATIONALITY if self.judge_rationality is None else self.judge_rationality

    def rationalities(self) -> tuple[float, ...]:
        """The βs cross-validation chooses among: the given one, else RATIONALITIES."""
        return RATIONALITIES if self.judge_rationality is None else (self.judge_rationality,)

    def limit(self, features: int) -> int:
        """The exact limit for a reward over `features` features: `exact_limit`, else the
        largest N ≤ 16 (12 for the MLP) whose lattice pass, O(2^N N² F), costs at most what
        N = 16 with the 8 base features does."""
        if self.exact_limit is not None:
            return self.exact_limit
        top = 16 if self.reward == "linear" else 12
        budget = 2**16 * 16**2 * 8
        return max(n for n in range(2, top + 1) if 2**n * n * n * max(features, 1) <= budget)


DEFAULT_CONFIG = TrainConfig()  # frozen, so one instance serves as every default argument
