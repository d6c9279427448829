"""The Laplace posterior of a linear reward's weights, and of a step model's, for active
questions.

Around the trained weights, on the step model (the convex surrogate the feature choice
uses): precision = Σ_steps Cov_p(φ) over the demos + weight × Σ_factors Cov_p(βΦ) over the
preferences + the L2 prior (2 · l2 · demos, as the MaxEnt objective scales it). MaxEnt's own
Hessian would need a second-order pass through log Z; the step model's is closed-form and
the two agree where the demos' steps determine the weights.

A model that decodes with its step model (`decoding`) is asked about that model's weights:
a refit stores their Laplace posterior over the features the L1 fit kept (the lasso's
active set; a dropped feature stays at zero), the answers' curvature that of their factors
over the step likelihood (`preferences.StepComparison.fisher`). Before any refit, only the
reward's posterior is stored: the step model's (S, l) weights are then drawn from it and its
history weights are held.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sequencing.choices import Choices, fisher
from sequencing.model import Model
from sequencing.preferences import Preference, StepComparison, comparisons_under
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


def step_posterior_record(
    demos: Sequence[Choices],
    answers: Sequence[StepComparison],
    names: Sequence[str],
    w: np.ndarray,
    weight: float,
    ridge: float,
) -> dict[str, Any]:
    """The step model's Laplace posterior at its weights `w` over `names` (module doc): on
    the active set, the demo steps' Fisher + weight × the answers' + the fit's ridge."""
    active = np.flatnonzero(w)
    precision = fisher(demos, w) if demos else np.zeros((len(w), len(w)))
    for c in answers if weight else ():
        precision += weight * c.fisher(w)
    steps = max(1, sum(c.steps for c in demos))
    precision += 2 * ridge * steps * np.eye(len(w))
    return {
        "method": "Laplace on the step model's active set",
        "names": [names[int(i)] for i in active],
        "precision": precision[np.ix_(active, active)].round(9).tolist(),
    }


def step_posterior_samples(
    model: Model, steps: Mapping[str, float], count: int, rng: np.random.Generator
) -> tuple[tuple[str, ...], np.ndarray]:
    """(the step model's names, (count, F) weights drawn from its posterior): the stored
    step posterior where a refit wrote one, else the reward's over the (S, l) weights the
    step model uses, its history weights held (module doc)."""
    names = tuple(steps)
    mean = np.array([steps[n] for n in names])
    stored = ((model.training or {}).get("decoding") or {}).get("step_posterior")
    if stored:
        drawn, precision = list(stored["names"]), np.asarray(stored["precision"], dtype=float)
    else:
        layout, full = list(model.spec.layout), _stored_precision(model)
        drawn = [n for n in layout if steps.get(n)]
        at = [layout.index(n) for n in drawn]
        precision = full[np.ix_(at, at)]
    out = np.tile(mean, (count, 1))
    if drawn:
        cov = np.linalg.pinv(precision, hermitian=True)
        cols = [names.index(n) for n in drawn]
        out[:, cols] = rng.multivariate_normal(
            mean[cols], (cov + cov.T) / 2, size=count, method="eigh"
        )
    return names, out


def _stored_precision(model: Model) -> np.ndarray:
    """The reward's stored Laplace precision (model layout)."""
    if not isinstance(model.reward, LinearReward):
        raise PosteriorError("active questions need a linear reward (its posterior is stored)")
    stored = (model.training or {}).get("posterior")
    if not stored:
        raise PosteriorError("the model has no stored posterior: retrain it with this version")
    return np.asarray(stored["precision"], dtype=float)
