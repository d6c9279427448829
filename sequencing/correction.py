"""A linear correction of the ranker's candidate scores, fitted on the expert's answers.

The ranker (`ranker`: priority keys, then LightGBM trees) cannot take an answer in: its keys
and trees are fitted on demo steps, and a refit that kept it as trained left every answer
unheard (ten answers moved nothing on the rule bench's ranker cells). So where a refit has
answers, the ranker's decoding scores a candidate task a at a step as

    z(a) = α_k LEVEL k(a) + α_t t(a) + c·x(a),

k the keys a passes and t the trees' score (the ranker's own score is LEVEL k + t), x the
candidate columns the ranker was fitted on ((S, l) features, then history features), α the
temperatures that make softmax(α_k LEVEL k + α_t t) a next-task model, c the correction.
z is the one score of a corrected part: its decoding, the fit of its answers and the check
that they are honoured all read it (the decoding once took the ranker's own score where c
was 0 while the answers were judged under z, and an answer judged met at c = 0 was not met
by the order shown). A part no answer is about decodes with the ranker's own score.

The two temperatures are the demo steps' maximum likelihood, each with the step model's
ridge on α times its score's spread within a step, under the bound that a key passed
outweighs the trees' spread within any step of the demos and the ranker's own orders
(α_k LEVEL > α_t spread: the ranker's order, keys first): so z with c = 0 decodes the
ranker's own order, and a model without answers orders as trained. (One temperature on the
ranker's sum put a key at 2 nats and the trees' whole range at 0.03: the trees' choices cost
nothing to turn, and one answer on one plate turned the orders of two training plates.)

c is the MAP fit of the answers under a prior that keeps the ranker's decisions: each answer
is a Plackett–Luce factor over its orders' likelihoods ℓ(τ) = log softmax(z_t)[τ_t] at the
step t where they part, as the step model scores its answers (`preferences.StepComparison`,
`OrderSteps.diverging`: "b over a" says b's task there is chosen over a's in that context,
a step preference that carries to other parts; over their whole orders the fit could meet
the answer on any step after, in contexts no other part shares); the prior is
the Bregman divergence from c = 0 of the negative log-likelihood of the demos' steps and of
the ranker's own (uncorrected) order of every part given, NLL(c) − NLL(0) − ∇NLL(0)·c: least
at c = 0 (no answers, no correction, even where the gradient there is not zero), and what
turning those steps costs, exactly and not only to second order. The ranker's own orders
are there as a policy update keeps a KL term to its reference policy: on the parts the
answers are not about, an answer should move the order as little as it can (it still can:
a tie the ranker broke by task order costs nothing to turn, and one answer on plate-g of
the rule bench's centre-out cell turned plate-j's order). Plus the step model's ridge.
Each answer counts `weight` prior steps; the weight is the least that honours the most
answers (`refit`).

Each part answers are about has its own c, fitted on its answers under the prior of its
own steps (its demos and the ranker's own order of it), and looked up when it is decoded
by its task positions (`fingerprint`); every other part keeps c = 0, the ranker's order. One
c shared by every part was fitted on a few pairs and carried where it did not hold: on the
rule bench's centre-out cell, one answer on plate-g took it from 0.16 to 1.00 position
accuracy and plate-j from 1.00 to 0.05 (its order there a tie the ranker broke by task order,
which no prior over the shared c kept), and active questions fell 0.11 after ten answers
where random rose 0.09. Answers teach other parts through what is stored: a corrected order
is a demo of its part for the next training. An answer the ranker already agrees with leaves
its part's c at 0 (pushed further, it turned other choices of the part).

Its Laplace posterior, the prior's Fisher at the fit + weight × the answers' + the ridge,
with its covariance scaled by the κ that maximises the evidence lower bound (`_Data._scale`),
is stored with it for the next question (`questions`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from sequencing.choices import Choices, Evidence, fisher, nll_grad, penalty_scale, step_choices
from sequencing.decoding import Scorer, decode
from sequencing.features import FeatureSpec, PartFeatures, compile_part
from sequencing.preferences import (
    FIRST_RAISE,
    Preference,
    StepComparison,
    by_part,
    raised,
    step_comparisons,
)
from sequencing.ranker import LEVEL, Ranker, key_levels, load_ranker, ranker_scorer
from sequencing.selection import RIDGE, demo_choices
from sequencing.start import start_task
from sequencing.tasks import TaskSet

MIN_TEMPERATURE = 1e-9  # α > 0: with c = 0 each step's best candidate is the ranker's
SCALES = tuple(4.0**-k for k in range(8))  # the Laplace covariance's scales tried (`_scale`)
SCALE_DRAWS = 64
MAX_SHARE = 1.0  # the largest answer weight: one answer worth every step of the prior
KEY_MARGIN = 1.01  # α_k LEVEL ≥ KEY_MARGIN α_t × the trees' largest spread within a step


@dataclass(frozen=True)
class RankerColumns:
    """The ranker of a model's decoding record and the candidate columns it scores."""

    ranker: Ranker
    spec: FeatureSpec
    history: tuple[str, ...]

    @classmethod
    def of(cls, record: Mapping[str, Any]) -> RankerColumns:
        return cls(
            load_ranker(record["model"]),
            FeatureSpec(tuple(record["features"])),
            tuple(record["history"]),
        )

    @property
    def names(self) -> tuple[str, ...]:
        return (*self.spec.layout, *self.history)

    def compile(self, taskset: TaskSet) -> PartFeatures:
        return compile_part(taskset, self.spec)

    def scores(self, c: Choices) -> np.ndarray:
        """(C, 2) the ranker's two scores of every candidate row of `c`: LEVEL per key
        passed, and the trees (`ranker_scorer` adds them)."""
        if not len(c.x):
            return np.zeros((0, 2))
        trees = self.ranker.booster.predict(
            np.column_stack([c.x, c.progress[c.step_of]]), num_threads=1
        )
        levels = np.zeros(len(c.x))
        ends = np.append(c.starts[1:], len(c.x))
        for a, b in zip(c.starts, ends, strict=True):
            x = c.x[a:b][None]
            levels[a:b] = key_levels(self.ranker.keys, x, np.ones(x.shape[:2], bool))[0]
        return np.column_stack([LEVEL * levels, trees])

    def with_scores(self, c: Choices) -> Choices:
        """`c` with the ranker's scores as its first columns (the layout of `Correction.w`)."""
        return replace(c, x=np.column_stack([self.scores(c), c.x]))

    def scorer(self, part: PartFeatures, correction: Correction | None) -> Scorer:
        """Candidate scores for `decoding.decode`: z (module doc) where the part has a
        correction (`Correction.of_part`), else the ranker's own."""
        correction = correction.of_part(part) if correction is not None else None
        if correction is None:
            return ranker_scorer(self.ranker, part.n_active)
        (keys, trees), c = correction.temperatures, correction.c

        def score(t: int, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
            out = np.full(ok.shape, -np.inf)
            rows = x[ok]
            if len(rows):
                progress = np.full((len(rows), 1), t / max(part.n_active, 1))
                tree = self.ranker.booster.predict(np.hstack([rows, progress]), num_threads=1)
                levels = LEVEL * key_levels(self.ranker.keys, x, ok)[ok]
                out[ok] = keys * levels + trees * tree + rows @ c
            return out

        return score

    def order(
        self, part: PartFeatures, correction: Correction | None, first: int | None
    ) -> np.ndarray:
        """The corrected ranker's greedy order of a part compiled with `compile`."""
        return decode(part, self.history, self.scorer(part, correction), 1, first)


@dataclass(frozen=True)
class Correction:
    """α and c (module doc) over `names`, and c's Laplace precision."""

    temperatures: tuple[float, float]  # α of the keys' levels and of the trees
    names: tuple[str, ...]
    c: np.ndarray
    precision: np.ndarray
    weight: float  # one answer's worth in demo steps at the fit
    honoured: tuple[int, int] = (0, 0)  # (factors met, factors decidable)
    parts: tuple[tuple[str, str, Correction], ...] = ()  # (part id, `fingerprint`, its c)

    def of_part(self, part: PartFeatures) -> Correction | None:
        """The correction of the part compiled as `part`: its own where answers are about
        it, else this one where it corrects anything (a question's draw of c), else None:
        the ranker's own scores (a refit's c is zero on the parts no answer is about)."""
        key = fingerprint(part) if self.parts else ""
        own = next((c for _, f, c in self.parts if f == key), None)
        return own if own is not None else (self if self.c.any() else None)

    @property
    def w(self) -> np.ndarray:
        """Weights over (the ranker's two scores, *names): what `OrderSteps` with the
        ranker's scores as its offset scores."""
        return np.concatenate([self.temperatures, self.c])

    def record(self) -> dict[str, Any]:
        return {
            "temperatures": list(self.temperatures),
            "weights": dict(zip(self.names, self.c.tolist(), strict=True)),
            "precision": self.precision.round(9).tolist(),
            "preference_weight": self.weight,
            "honoured": {"factors": self.honoured[0], "decidable": self.honoured[1]},
            **(
                {"parts": {p: {"fingerprint": f, **c.record()} for p, f, c in self.parts}}
                if self.parts
                else {}
            ),
        }

    @classmethod
    def read(cls, record: Mapping[str, Any] | None) -> Correction | None:
        if not record:
            return None
        names = tuple(record["weights"])
        return cls(
            (float(record["temperatures"][0]), float(record["temperatures"][1])),
            names,
            np.array([record["weights"][n] for n in names], dtype=float),
            np.asarray(record["precision"], dtype=float),
            float(record["preference_weight"]),
            (
                int(record.get("honoured", {}).get("factors", 0)),
                int(record.get("honoured", {}).get("decidable", 0)),
            ),
            tuple(
                (p, str(r["fingerprint"]), _read_part(r))
                for p, r in (record.get("parts") or {}).items()
            ),
        )

    def samples(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """(count, len(names)) corrections drawn from the Laplace posterior."""
        cov = np.linalg.pinv(self.precision, hermitian=True)
        return rng.multivariate_normal(self.c, (cov + cov.T) / 2, size=count, method="eigh")


def refit(
    record: Mapping[str, Any],
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    prefs: Sequence[Preference],
    rationality: float,
    weight: float | None,
    first_picked: Sequence[str],
) -> Correction:
    """The correction of the ranker in the decoding `record` on the demos and answers (α
    on the demos, module doc): zero on the parts no answer is about, with the posterior of
    the demos' and every part's own order, and for each part answers are about its own c,
    fitted on its answers under the prior of its own steps (`_part`)."""
    columns = RankerColumns.of(record["ranker"])
    shown = demo_choices(tasksets, demos, columns.spec, columns.history).values()
    demo_steps = [columns.with_scores(c) for c in shown]
    own = [columns.with_scores(c) for c in _own_steps(columns, record, tasksets)]
    alpha = temperatures(demo_steps, demo_steps + own)
    zero = np.zeros(len(columns.names))
    base = _Data(demo_steps + own, [], alpha).correction(zero, 0.0, columns.names)
    by_id = {ts.part_id: ts for ts in tasksets}
    parts = []
    for part_id, of_part in by_part(prefs).items():
        ts = by_id[part_id]
        answers = step_comparisons(
            [ts], of_part, columns.spec, columns.history, rationality, first_picked,
            columns.scores,
        )  # fmt: skip
        prior = [c for c in demo_steps + own if c.part_id == part_id]
        fitted = _part(_Data(prior, answers, alpha), weight, columns.names)
        parts.append((part_id, fingerprint(columns.compile(ts)), fitted))
    met = (sum(p[2].honoured[0] for p in parts), sum(p[2].honoured[1] for p in parts))
    return replace(base, parts=tuple(parts), honoured=met)


def _part(data: _Data, weight: float | None, names: tuple[str, ...]) -> Correction:
    """One part's c at `weight`, or where it is None at the least weight that honours the
    most of its answers, from 0 (c = 0: the ranker's own order, where it already agrees with
    every answer, which a correction pushed further would only turn elsewhere on the part),
    then FIRST_RAISE ×ESCALATION up to one answer worth every step of the part's prior."""
    fits, c = [data.correction(np.zeros(len(names)), 0.0, names)], np.zeros(len(names))
    if weight is None and fits[0].honoured[0] == fits[0].honoured[1]:
        return fits[0]  # the ranker already orders as answered: nothing to correct
    cap = MAX_SHARE * data.count() if weight is None else weight
    at = FIRST_RAISE if weight is None else weight
    fits = [] if weight is not None else fits
    while True:
        c = data.fit(at, c)
        fits.append(data.correction(c, at, names))
        met, decidable = fits[-1].honoured
        if met == decidable or at >= cap:
            break
        at = raised(at, cap)
    return max(fits, key=lambda f: (f.honoured[0], -f.weight))


def fingerprint(part: PartFeatures | TaskSet) -> str:
    """The part's task positions, sorted and rounded to a micrometre, hashed: which part a
    correction is about, whatever order its tasks are listed in (the decoder is given the
    compiled part, not its id); the same of a part and of the part compiled."""
    positions = np.round(np.asarray(part.positions, dtype=float), 6) + 0.0
    ordered = positions[np.lexsort(positions.T[::-1])]
    return hashlib.sha256(ordered.tobytes()).hexdigest()[:16]


def record_of_part(
    decoding: Mapping[str, Any] | None, key: str, part: PartFeatures | TaskSet
) -> dict[str, Any] | None:
    """The record of ``part`` among the per-part records stored under ``decoding[key]``
    (each carrying its part's `fingerprint`), or None: how a model file's per-part
    adjustments find the part they are about."""
    stored = (decoding or {}).get(key)
    if not stored:
        return None
    mark = fingerprint(part)
    return next((r for r in stored.values() if r["fingerprint"] == mark), None)


def _read_part(record: Mapping[str, Any]) -> Correction:
    out = Correction.read(record)
    assert out is not None  # a part's record is never empty
    return out


def _own_steps(
    columns: RankerColumns, record: Mapping[str, Any], tasksets: Sequence[TaskSet]
) -> list[Choices]:
    """The steps of the ranker's own order of every part, uncorrected, decoded as the
    sequencer decodes it (canonical task order, the start model's first task)."""
    from sequencing.sequencer import canonical

    out = []
    for ts in tasksets:
        ordered, _ = canonical(ts)
        part = columns.compile(ordered)
        order = columns.order(part, None, start_task(record.get("start"), ordered))
        out.append(step_choices(ts.part_id, part, order[None], columns.history))
    return out


def temperatures(steps: Sequence[Choices], decoded: Sequence[Choices] = ()) -> tuple[float, float]:
    """(α of the keys' levels, α of the trees): the demo steps' maximum likelihood under
    softmax(α · the ranker's scores), its two scores the first two columns, with the ridge on
    each α × its score's spread within a step, and α_k ≥ r α_t, r the trees' largest spread
    within a step of `steps` and `decoded` over LEVEL (× KEY_MARGIN), so that the keys still
    go first (module doc): fitted as α_k = e + r α_t, e ≥ 0, over the columns (keys, r keys
    + trees)."""
    from scipy.optimize import minimize

    scores = [c.columns(np.arange(2)) for c in steps if c.steps]
    if not scores:
        return 1.0, 1.0
    ratio = KEY_MARGIN * _tree_spread([*steps, *decoded]) / LEVEL
    lifted = [replace(c, x=c.x @ np.array([[1.0, ratio], [0.0, 1.0]])) for c in scores]
    spread = penalty_scale(lifted)
    live = spread > 0  # a score alike for every candidate: its α orders nothing
    scale = np.where(live, spread, 1.0)
    evidence = Evidence(lifted)

    def loss(a: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = nll_grad(evidence, a / scale)
        return value + RIDGE * float(a @ a), grad / scale + 2 * RIDGE * a

    bounds = [
        ((0.0 if i == 0 else MIN_TEMPERATURE), None) if ok else (1.0, 1.0)
        for i, ok in enumerate(live)
    ]
    with threadpool_limits(limits=1, user_api="blas"):
        best = minimize(loss, scale, jac=True, method="L-BFGS-B", bounds=bounds)
    extra, trees = (best.x / scale).tolist()
    return max(extra + ratio * trees, MIN_TEMPERATURE), trees


def _tree_spread(steps: Sequence[Choices]) -> float:
    """The trees' score's largest range among one step's candidates (its second column)."""
    out = 0.0
    for c in steps:
        if c.steps:
            trees = c.x[:, 1]
            span = np.maximum.reduceat(trees, c.starts) - np.minimum.reduceat(trees, c.starts)
            out = max(out, float(span.max()))
    return out


@dataclass(frozen=True)
class _Data:
    """The demo steps and answers over (s, *columns), α fixed."""

    steps: list[Choices]
    answers: list[StepComparison]
    alpha: tuple[float, float]

    def _w(self, c: np.ndarray) -> np.ndarray:
        return np.concatenate([self.alpha, c])

    def count(self) -> float:
        return float(max(1, sum(c.steps for c in self.steps)))

    def fit(self, weight: float, start: np.ndarray) -> np.ndarray:
        """c minimising (Bregman(demos) + weight × answers' NLL) / demo steps + ridge."""
        from scipy.optimize import minimize

        demos = Evidence(self.steps)
        zero = self._w(np.zeros(len(start)))
        base, base_grad = nll_grad(demos, zero) if self.steps else (0.0, np.zeros(len(zero)))
        count = self.count()

        def objective(c: np.ndarray) -> tuple[float, np.ndarray]:
            w = self._w(c)
            loss, grad = nll_grad(demos, w) if self.steps else (0.0, np.zeros(len(w)))
            loss, grad = loss - base - base_grad[2:] @ c, grad[2:] - base_grad[2:]
            for a in self.answers:
                extra, extra_grad = a.loss_grad(w)
                loss, grad = loss + weight * extra / count, grad + weight * extra_grad[2:] / count
            return loss + RIDGE * float(c @ c), grad + 2 * RIDGE * c

        with threadpool_limits(limits=1, user_api="blas"):
            result = minimize(objective, start, jac=True, method="L-BFGS-B")
        return np.asarray(result.x)

    def correction(self, c: np.ndarray, weight: float, names: tuple[str, ...]) -> Correction:
        """The fit `c` at `weight` with its posterior precision: the Laplace precision at c
        divided by the scale κ of its covariance that fits the posterior best (`_scale`); the
        answers in it at least at FIRST_RAISE (an answer the ranker already honours, c = 0
        at weight 0, is still evidence for the next question: `offsets.PartOffset.record`)."""
        w = self._w(c)
        evidence = max(weight, FIRST_RAISE) if self.answers else 0.0
        precision = fisher(self.steps, w)[2:, 2:] if self.steps else np.zeros((len(c),) * 2)
        for a in self.answers:
            precision += evidence * a.fisher(w)[2:, 2:]
        precision += 2 * RIDGE * self.count() * np.eye(len(c))
        met = [a.agreement(w) for a in self.answers]
        honoured = (sum(m for m, _ in met), sum(d for _, d in met))
        precision = precision / self._scale(c, precision, evidence)
        return Correction(self.alpha, names, c, precision, weight, honoured)

    def log_posterior(self, c: np.ndarray, weight: float) -> np.ndarray:
        """(S,) the unnormalised log posterior of corrections (S, F): −(the Bregman
        divergence of the demos' NLL + weight × the answers' NLL) − the ridge (`fit`'s
        objective × the demo steps, summed where `fit`'s is per step)."""
        w = np.column_stack([np.tile(self.alpha, (len(c), 1)), c])
        zero = self._w(np.zeros(c.shape[1]))
        base = _summed_nll(self.steps, zero[None])[0]
        base_grad = nll_grad(Evidence(self.steps), zero)[1][2:] * self.count()
        out = _summed_nll(self.steps, w) - base - c @ base_grad
        for a in self.answers if weight else ():
            u = a.rationality * a.orders.log_likelihood(w)  # (S, k)
            for best, among in a.factors:
                rows = list(among)
                top = u[:, rows].max(axis=1)
                lse = top + np.log(np.exp(u[:, rows] - top[:, None]).sum(axis=1))
                out += weight * (lse - u[:, best])
        return -(out + RIDGE * self.count() * (c * c).sum(axis=1))

    def _scale(self, c: np.ndarray, precision: np.ndarray, weight: float) -> float:
        """κ among SCALES maximising the evidence lower bound of q = N(c, κ Σ), Σ the
        Laplace covariance: E_q[log posterior] + ½ F log κ, by Monte Carlo over the same
        standard normal draws for every κ. Where the demos' steps are near certain under
        the ranker, their likelihood is flat around c and steep past the first step a
        correction turns: the Laplace covariance is then far too wide (its draws turned
        every order), and the bound narrows it."""
        cov = np.linalg.pinv(precision, hermitian=True)
        values, vectors = np.linalg.eigh((cov + cov.T) / 2)
        root = vectors * np.sqrt(np.clip(values, 0.0, None))
        z = np.random.default_rng(0).standard_normal((SCALE_DRAWS, len(c)))

        def bound(kappa: float) -> float:
            draws = c + np.sqrt(kappa) * z @ root.T
            return float(self.log_posterior(draws, weight).mean()) + 0.5 * len(c) * np.log(kappa)

        return max(SCALES, key=bound)


def _summed_nll(steps: Sequence[Choices], w: np.ndarray) -> np.ndarray:
    """(S,) summed negative log-likelihood of the steps under each row of w (S, F)."""
    out = np.zeros(len(w))
    for c in steps:
        if not c.steps:
            continue
        logits = c.x @ w.T  # (C, S)
        top = np.maximum.reduceat(logits, c.starts, axis=0)
        norm = top + np.log(np.add.reduceat(np.exp(logits - top[c.step_of]), c.starts, axis=0))
        out += (norm - logits[c.chosen_rows]).sum(axis=0)
    return out
