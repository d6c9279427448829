"""The Laplace posterior of a linear reward's weights, for active questions.

Around the trained weights, on the step model (the convex surrogate the feature choice
uses): precision = Σ_steps Cov_p(φ) over the demos + weight × Σ_factors Cov_p(βΦ) over the
preferences + the L2 prior (2 · l2 · demos, as the MaxEnt objective scales it). MaxEnt's own
Hessian would need a second-order pass through log Z; the step model's is closed-form and
the two agree where the demos' steps determine the weights.

A model that decodes with its step model (`decoding`) is asked about that model's weights on
the part asked about, the posterior of its offset (`offsets`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sequencing.choices import Choices, fisher
from sequencing.model import Model
from sequencing.preferences import Preference, comparisons_under
from sequencing.rewards import LinearReward
from sequencing.selection import demo_choices
from sequencing.tasks import TaskSet


class PosteriorError(ValueError):
    """The model has no posterior to sample (a nonlinear reward, an older model file)."""


def posterior_precision(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    comparisons: Sequence[Choices],
    weight: float,
    l2: float,
) -> np.ndarray:
    """(F, F) Laplace precision of the linear weights (module doc), model layout."""
    assert isinstance(model.reward, LinearReward)
    w = model.reward.as_numpy().weights
    steps = list(demo_choices(tasksets, demos, model.spec).values())
    precision = fisher(steps, w)
    if weight and comparisons:
        precision += weight * fisher(comparisons, w)
    n_demos = max(1, sum(len(v) for v in demos.values()))
    return precision + 2 * l2 * n_demos * np.eye(len(w))


def posterior_record(
    model: Model,
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    prefs: Sequence[Preference],
    weight: float,
    rationality: float,
    l2: float,
) -> dict[str, object]:
    """The posterior as a trained model stores it (`posterior_samples` reads it back):
    the precision on the demos and on the preferences judged at `rationality`."""
    by = comparisons_under(tasksets, prefs, model.spec, rationality)
    comps = [c for cs in by.values() for c in cs]
    precision = posterior_precision(model, tasksets, demos, comps, weight, l2)
    return {"method": "Laplace on the step model", "precision": precision.round(9).tolist()}


def posterior_samples(model: Model, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, F) weights drawn from the model's stored Laplace posterior."""
    precision = _stored_precision(model)
    assert isinstance(model.reward, LinearReward)  # `_stored_precision` checked it
    mean = model.reward.as_numpy().weights
    cov = np.linalg.pinv(precision, hermitian=True)
    return rng.multivariate_normal(mean, (cov + cov.T) / 2, size=count, method="eigh")


def _stored_precision(model: Model) -> np.ndarray:
    """The reward's stored Laplace precision (model layout)."""
    if not isinstance(model.reward, LinearReward):
        raise PosteriorError("active questions need a linear reward (its posterior is stored)")
    stored = (model.training or {}).get("posterior")
    if not stored:
        raise PosteriorError("the model has no stored posterior: retrain it with this version")
    return np.asarray(stored["precision"], dtype=float)
