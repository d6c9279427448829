"""Per-part offsets of the step model's weights, fitted on the expert's answers about a part.

A refit that moved the step model's shared weights w to honour an answer turned the orders
of parts no answer was about: on the rule bench's serpentine cell one answer confirming
plate-g's own order took plate-h from 0.81 to 0.31 position accuracy, and ten active answers
lost 0.13. So answers leave w to the demos, and each part answers are about gets its own
offset δ on w's features (the L1 fit's active set: a feature w dropped stays at zero): the
part is decoded with w + δ (`decoding.step_order` adds it, found by the part's task
positions, `correction.fingerprint`); every other part with w, its order unchanged. Answers
teach other parts through what is stored: a corrected order is a demo for the next training.

δ is the MAP fit of the part's answers (Plackett–Luce factors over β ℓ at the step where the
orders part, `preferences.StepComparison`, each answer counted `weight` prior steps) under
a prior of two terms: a part's weights differ from the shared ones as much as the demos
leave those uncertain, ½ δᵀ H δ with H the demo steps' Fisher at w (the Laplace precision
of w); and the part's own decisions are kept, the Bregman divergence from δ = 0 of the
negative log-likelihood of its prior steps (its demos and the step model's own order of it
under w), NLL(w + δ) − NLL(w) − ∇NLL(w)·δ, least at δ = 0, and what turning those steps
costs; plus the step model's ridge. Where w already honours every answer about the part,
δ stays 0. `refit` raises the weight until the answers are honoured.

A question about a part (`questions`) samples the part's weights from the Laplace posterior
of that objective at w + δ (`PartOffset.precision`), for a part without answers at w (H and
its own order's steps): what is uncertain is the order of that part as it is decoded. (The
own order's steps alone, tens of them, left a posterior whose draws decoded orders with a
tenth of the tasks in place, and every question was the model's order against one of them.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from sequencing.choices import Choices, Evidence, fisher, nll_grad, step_choices
from sequencing.features import PartFeatures
from sequencing.preferences import FIRST_RAISE, StepComparison
from sequencing.selection import RIDGE


@dataclass(frozen=True)
class PartOffset:
    """One part's prior steps and answers over the step model's active columns, w over
    them fixed; fits and scores the offset δ (module doc)."""

    part_id: str
    fingerprint: str
    active: np.ndarray  # indices of w's active columns among the step model's columns
    base: np.ndarray  # w over the active columns
    prior: tuple[Choices, ...]  # the part's demos and own order, active columns
    shared: np.ndarray  # (A, A) H: the demo steps' Fisher at w, active columns
    answers: tuple[StepComparison, ...]  # over every column (their ℓ reads w + δ lifted)
    columns: int  # the step model's columns (layout + history)

    def count(self) -> float:
        return float(max(1, sum(c.steps for c in self.prior)))

    def lifted(self, delta: np.ndarray) -> np.ndarray:
        """w + δ over every column (inactive ones zero)."""
        out = np.zeros(self.columns)
        out[self.active] = self.base + delta
        return out

    def fit(self, weight: float, start: np.ndarray) -> np.ndarray:
        """δ minimising (Bregman(prior) + weight × the answers' NLL) / prior steps + ridge."""
        from scipy.optimize import minimize

        prior = Evidence(list(self.prior))
        base, base_grad = nll_grad(prior, self.base)
        answers = self.answers if weight else ()
        shared = self.shared / self.count()

        def objective(delta: np.ndarray) -> tuple[float, np.ndarray]:
            loss, grad = nll_grad(prior, self.base + delta)
            loss, grad = loss - base - base_grad @ delta, grad - base_grad
            loss, grad = loss + 0.5 * float(delta @ shared @ delta), grad + shared @ delta
            for a in answers:
                extra, extra_grad = a.loss_grad(self.lifted(delta))
                loss += weight * extra / self.count()
                grad = grad + weight * extra_grad[self.active] / self.count()
            return loss + RIDGE * float(delta @ delta), grad + 2 * RIDGE * delta

        if not answers:
            return np.zeros(len(self.active))
        with threadpool_limits(limits=1, user_api="blas"):
            result = minimize(objective, start, jac=True, method="L-BFGS-B")
        return np.asarray(result.x)

    def agreement(self, delta: np.ndarray) -> tuple[int, int]:
        """(answers' factors w + δ honours, factors it could): `StepComparison.agreement`."""
        met = [a.agreement(self.lifted(delta)) for a in self.answers]
        return sum(m for m, _ in met), sum(d for _, d in met)

    def precision(self, delta: np.ndarray, weight: float) -> np.ndarray:
        """(A, A) the Laplace precision at δ over the active columns, in summed units: H +
        the prior steps' Fisher + weight × the answers' + the ridge."""
        theta = self.base + delta
        out = self.shared + fisher(list(self.prior), theta)
        for a in self.answers if weight else ():
            out += weight * a.fisher(self.lifted(delta))[np.ix_(self.active, self.active)]
        return out + 2 * RIDGE * self.count() * np.eye(len(theta))

    def record(self, names: Sequence[str], delta: np.ndarray, weight: float) -> dict[str, Any]:
        """What the model file keeps of the fit: δ by feature name, the weight, the answers
        honoured, and the posterior's precision (`questions` reads it), the answers in it at
        least at FIRST_RAISE: an answer the shared weights already honour (weight 0, δ 0) is
        still evidence, and a posterior without it asked the next question as if it had not
        been given."""
        met, decidable = self.agreement(delta)
        return {
            "fingerprint": self.fingerprint,
            "weights": {names[int(i)]: float(d) for i, d in zip(self.active, delta, strict=True)},
            "preference_weight": weight,
            "honoured": {"factors": met, "decidable": decidable},
            "precision": self.precision(delta, max(weight, FIRST_RAISE)).round(9).tolist(),
        }


def own_steps(
    part_id: str, part: PartFeatures, order: np.ndarray, history: tuple[str, ...]
) -> Choices:
    """The steps of the step model's own order of a part: what its offset's prior keeps."""
    return step_choices(part_id, part, order[None], history)


def prior_precision(
    shared: np.ndarray, steps: Choices, active: np.ndarray, theta: np.ndarray
) -> np.ndarray:
    """The Laplace precision of a part without answers at w (`PartOffset.precision` with H
    `shared` and its own order's steps as the prior)."""
    data = steps.columns(active)
    return shared + fisher([data], theta) + 2 * RIDGE * max(1, data.steps) * np.eye(len(theta))


def shared_record(
    demos: Sequence[Choices], names: Sequence[str], w: np.ndarray, rationality: float
) -> dict[str, Any]:
    """H (module doc) as the model file keeps it: the demo steps' Fisher at the shared
    weights w over their active columns, by name; and β the answers' factors are fitted
    with (`questions` weighs a question's answer with it)."""
    active = np.flatnonzero(w)
    h = fisher([c.columns(active) for c in demos], w[active]) if demos else None
    return {
        "method": "the demo steps' Fisher at the step model's shared weights, active set",
        "names": [names[int(i)] for i in active],
        "precision": (h if h is not None else np.zeros((len(active),) * 2)).round(9).tolist(),
        "rationality": rationality,
    }


def shared_precision(decoding: Mapping[str, Any] | None, names: Sequence[str]) -> np.ndarray:
    """H over `names` from the stored record (`shared_record`); zero where a model has none
    (trained and not yet refitted: its questions weigh the part's own steps alone)."""
    stored = (decoding or {}).get("step_posterior")
    out = np.zeros((len(names), len(names)))
    if stored:
        at = [names.index(n) if n in names else -1 for n in stored["names"]]
        h = np.asarray(stored["precision"], dtype=float)
        keep = [i for i, a in enumerate(at) if a >= 0]
        rows = [at[i] for i in keep]
        out[np.ix_(rows, rows)] = h[np.ix_(keep, keep)]
    return out


def part_record(decoding: Mapping[str, Any] | None, part: PartFeatures) -> dict[str, Any] | None:
    """The stored offset of the part compiled as `part` (`PartOffset.record`), or None."""
    from sequencing.correction import record_of_part

    return record_of_part(decoding, "step_offsets", part)


def offset_weights(
    decoding: Mapping[str, Any] | None, part: PartFeatures, weights: Mapping[str, float]
) -> dict[str, float]:
    """The step model's weights on a part: `weights` plus the part's stored offset."""
    record = part_record(decoding, part)
    out = dict(weights)
    for name, d in (record or {}).get("weights", {}).items():
        out[name] = out.get(name, 0.0) + float(d)
    return out
