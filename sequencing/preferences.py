"""Expert preferences over orders of a part, and their likelihood under the reward.

A preference ranks some orders of one part, best first; orders it does not rank count as
tied below the ranked ones (a pick of one among k ranks one). Its likelihood is
Plackett–Luce over the order returns (Bradley–Terry for a pair):

    P(ranking) = Π_i exp(R(τ_{r_i})) / Σ_{j ≥ i, or unranked} exp(R(τ_j)),

R(τ) = Σ_t r(S_t, l_t, a_t), the exponent of MaxEnt's P(τ), scaled by the judge's
rationality β: demos and preferences share one reward, but a judge picking between two long
orders that differ little is less reliable than the demonstrator's every step, so β (1 = as
rational as the demonstrator) is chosen with the weight by cross-validation (APReL's
rationality coefficient). Each factor is a softmax choice among whole orders, so for a
linear reward it has the form of a demo step with β Φ(τ), Φ = Σ_t φ_t, in place of φ_t, and
the step-model machinery of `selection` fits both (`comparison_choices`); the MaxEnt fit
scores the same factors under its own reward (`compare`, `preference_log_likelihood`).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from sequencing.choices import Choices, Evidence, heldout, step_choices
from sequencing.features import FeatureSpec, PartFeatures, compile_part
from sequencing.rewards import Reward
from sequencing.rollout import order_features, order_tensors
from sequencing.selection import Selection, demo_choices, fit_l1, select_features
from sequencing.tasks import TaskSet, check_order

if TYPE_CHECKING:
    import torch

# Worth of one preference factor (one choice among compared orders) in demo steps, the
# candidates of the cross-validated choice; 0 is "demos alone".
PREFERENCE_WEIGHTS = (0.0, 2.0, 8.0, 32.0)
DEFAULT_WEIGHT = 8.0  # with too few preferences to cross-validate
# The judge's rationality β, the candidates of the same choice: 1 trusts an answer as much
# as the demonstrator's choices, 1/16 as an answer between orders a few nats apart.
RATIONALITIES = (1.0, 0.25, 0.0625)
DEFAULT_RATIONALITY = 1.0
MIN_CV_PREFERENCES = 3
MAX_PREFERENCE_FOLDS = 5
ESCALATION = 4.0  # a refit's preference weight's step while answers are not honoured
FIRST_RAISE = min(w for w in PREFERENCE_WEIGHTS if w > 0)  # the step up from weight 0


def raised(weight: float, cap: float) -> float:
    """The next preference weight of a refit's escalation (`refit`), at most `cap`."""
    return min(cap, weight * ESCALATION if weight > 0 else FIRST_RAISE)


class PreferenceError(ValueError):
    """A preference that cannot be one (too few orders, bad ranking, orders not permutations)."""


@dataclass(frozen=True)
class Preference:
    """Orders of one part (task indices) and the indices of `orders` ranked best first."""

    part_id: str
    orders: tuple[tuple[int, ...], ...]
    ranking: tuple[int, ...]

    def __post_init__(self) -> None:
        k = len(self.orders)
        if k < 2:
            raise PreferenceError(f"part {self.part_id}: a preference compares ≥ 2 orders")
        if len(set(self.orders)) < k:
            raise PreferenceError(f"part {self.part_id}: the same order is compared with itself")
        if not self.ranking or len(set(self.ranking)) < len(self.ranking):
            raise PreferenceError(f"part {self.part_id}: ranking must list distinct orders")
        if any(not 0 <= r < k for r in self.ranking):
            raise PreferenceError(f"part {self.part_id}: ranking indices must lie in [0, {k})")

    @classmethod
    def pick(cls, part_id: str, better: Sequence[int], worse: Sequence[int]) -> Preference:
        """`better` preferred to `worse` (a Bradley–Terry pair)."""
        return cls(part_id, (tuple(better), tuple(worse)), (0,))

    def factors(self) -> list[tuple[int, list[int]]]:
        """(chosen order, the orders it was chosen among) per Plackett–Luce factor."""
        ranked = list(self.ranking)
        rest = [i for i in range(len(self.orders)) if i not in ranked]
        choices = len(ranked) if rest else len(ranked) - 1  # a full ranking's last is no choice
        return [(r, ranked[i:] + rest) for i, r in enumerate(ranked[:choices])]

    def checked(self, taskset: TaskSet) -> np.ndarray:
        """(k, n) the orders as arrays, each a precedence-feasible permutation of the part."""
        return np.stack([check_order(taskset, np.asarray(o)) for o in self.orders])


def order_returns_features(part: PartFeatures, orders: np.ndarray) -> np.ndarray:
    """(k, F) Φ(τ) = Σ_t φ_t of each order, pair then set features (the Choices layout)."""
    pair, set_ = order_features(part, orders)
    return np.concatenate([pair, set_], axis=-1).sum(axis=1)


def comparison_choices(
    part_id: str,
    part: PartFeatures,
    taskset: TaskSet,
    prefs: Sequence[Preference],
    rationality: float = DEFAULT_RATIONALITY,
) -> Choices:
    """Every Plackett–Luce factor of a part's preferences as one softmax 'step' over β Φ."""
    blocks, chosen = [], []
    for pref in prefs:
        phi = rationality * order_returns_features(part, pref.checked(taskset))
        for best, among in pref.factors():
            rows = sorted(among)
            blocks.append(phi[rows])
            chosen.append(rows.index(best))
    return Choices.stack(part_id, blocks, chosen, part.pair.shape[-1] + len(part.spec.set_names))


@dataclass(frozen=True)
class OrderSteps:
    """Compared orders as a step model decodes them: each order's steps that had a choice,
    rows as in `Choices`; the first step left out where a start model picks the first task
    (the decoder never scores it, so weights moved there would change no decoded order).

    A step model orders a part by its own likelihood ℓ_w(τ) = Σ_t log softmax(w·φ_t)[τ_t],
    not by the summed scores w·Φ(τ) (the normalisers differ along the two orders, and a
    feature constant among a step's candidates moves w·Φ without moving any choice), so a
    preference is honoured by the step model when ℓ_w of the chosen order is the highest.
    """

    steps: Choices
    member: np.ndarray  # (k, T) 1 where step t belongs to order i
    drop_first: bool

    @classmethod
    def diverging(
        cls,
        part: PartFeatures,
        orders: np.ndarray,
        history: tuple[str, ...],
        drop_first: bool,
        offset: Callable[[Choices], np.ndarray] | None = None,
        whole: bool = False,
    ) -> OrderSteps:
        """The orders' one step where they part: the step after their common prefix, the
        same candidates in the same context for every order, each its own task chosen, so
        ℓ(a) − ℓ(b) = z(a's task) − z(b's task) there (`LOCAL`). Where they part at the
        first task and the start model picks it, or with `whole`, every step of each
        order (their whole likelihoods). `offset`: columns put before the features,
        computed on each order's steps (the ranker's scores, whose correction is fitted on
        them: `correction`)."""
        same = np.all(orders == orders[:1], axis=0)
        at = int(np.argmin(same)) if not same.all() else len(same)
        if whole or at >= orders.shape[1] or (at == 0 and drop_first):
            return cls(*_every_step(part, orders, history, drop_first, offset), drop_first)
        blocks, chosen = [], []
        for order in orders:
            c = _with_offset(step_choices("", part, order[None, : at + 1], history), offset)
            blocks.append(c.x[c.starts[-1] :])
            chosen.append(int(c.chosen_rows[-1] - c.starts[-1]))
        steps = Choices.stack("", blocks, chosen, blocks[0].shape[1])
        return cls(steps, np.eye(len(orders)), drop_first)

    def log_likelihood(self, w: np.ndarray) -> np.ndarray:
        """ℓ of each order: (k,) for weights (F,), (S, k) for samples (S, F)."""
        c = self.steps
        if not c.steps:
            return np.zeros(self.member.shape[0] if w.ndim == 1 else (len(w), len(self.member)))
        logits = c.x @ np.atleast_2d(w).T  # (C, S)
        top = np.maximum.reduceat(logits, c.starts, axis=0)
        norm = top + np.log(np.add.reduceat(np.exp(logits - top[c.step_of]), c.starts, axis=0))
        out = (self.member @ (logits[c.chosen_rows] - norm)).T  # (S, k)
        return out[0] if w.ndim == 1 else out

    def gradient(self, w: np.ndarray) -> np.ndarray:
        """(k, F) ∇ℓ of each order at w: Σ_t φ_t(τ_t) − E_p[φ_t]."""
        c = self.steps
        if not c.steps:
            return np.zeros((self.member.shape[0], c.x.shape[1]))
        logits = c.x @ w
        p = np.exp(logits - np.maximum.reduceat(logits, c.starts)[c.step_of])
        p /= np.add.reduceat(p, c.starts)[c.step_of]
        expected = np.add.reduceat(p[:, None] * c.x, c.starts, axis=0)
        return self.member @ (c.x[c.chosen_rows] - expected)


def _with_offset(c: Choices, offset: Callable[[Choices], np.ndarray] | None) -> Choices:
    """`c` with the offset's columns before its features (`OrderSteps.diverging`)."""
    return c if offset is None else replace(c, x=np.column_stack([offset(c), c.x]))


def _every_step(
    part: PartFeatures,
    orders: np.ndarray,
    history: tuple[str, ...],
    skip_first: bool,
    offset: Callable[[Choices], np.ndarray] | None,
) -> tuple[Choices, np.ndarray]:
    """Every step with a choice of each order, stacked, and the (k, T) steps' owners."""
    blocks, chosen, owner = [], [], []
    for i, order in enumerate(orders):
        c = _with_offset(step_choices("", part, order[None], history), offset)
        for s in range(c.steps):
            if skip_first and c.first[s]:
                continue
            end = c.starts[s + 1] if s + 1 < c.steps else len(c.x)
            blocks.append(c.x[c.starts[s] : end])
            chosen.append(int(c.chosen_rows[s] - c.starts[s]))
            owner.append(i)
    width = part.pair.shape[-1] + len(part.spec.set_names) + len(history)
    width = blocks[0].shape[1] if blocks else width  # with the offset's columns
    member = np.zeros((len(orders), len(blocks)))
    member[owner, np.arange(len(blocks))] = 1.0
    return Choices.stack("", blocks, chosen, width), member


@dataclass(frozen=True)
class StepComparison:
    """One preference as the step model scores it: its orders' `OrderSteps` where they part
    (`OrderSteps.diverging`) and its Plackett–Luce factors over β ℓ_w (`factors`)."""

    orders: OrderSteps
    factors: tuple[tuple[int, tuple[int, ...]], ...]
    rationality: float

    def loss_grad(self, w: np.ndarray) -> tuple[float, np.ndarray]:
        """Negative log-likelihood of the factors and its gradient in w."""
        u = self.rationality * self.orders.log_likelihood(w)
        grad_l = self.rationality * self.orders.gradient(w)
        loss, grad = 0.0, np.zeros(len(w))
        for best, among in self.factors:
            rows = list(among)
            top = u[rows].max()
            p = np.exp(u[rows] - top)
            p /= p.sum()
            loss += float(top + np.log(np.exp(u[rows] - top).sum()) - u[best])
            grad += p @ grad_l[rows] - grad_l[best]
        return loss, grad

    def agreement(self, w: np.ndarray) -> tuple[int, int]:
        """(factors whose chosen order ℓ_w ranks above every other, factors the weights
        could tell: orders with the chosen one's ℓ and ∇ℓ at w (mirror images under the
        features) left out of its factor)."""
        values, grads = self.orders.log_likelihood(w), self.orders.gradient(w)
        agreed = decidable = 0
        for best, among in self.factors:
            others = [
                i
                for i in among
                if i != best
                and not (
                    np.isclose(values[i], values[best], 1e-9, 1e-9)
                    and np.allclose(grads[i], grads[best], 1e-9, 1e-9)
                )
            ]
            if others:
                decidable += 1
                agreed += bool(values[best] > values[others].max())
        return agreed, decidable

    def fisher(self, w: np.ndarray) -> np.ndarray:
        """(F, F) Gauss–Newton curvature of the factors at w: Σ_factors Cov_p(β ∇ℓ)."""
        u = self.rationality * self.orders.log_likelihood(w)
        g = self.rationality * self.orders.gradient(w)
        out = np.zeros((len(w), len(w)))
        for _, among in self.factors:
            rows = list(among)
            p = np.exp(u[rows] - u[rows].max())
            p /= p.sum()
            mean = p @ g[rows]
            out += (g[rows] * p[:, None]).T @ g[rows] - np.outer(mean, mean)
        return out


def step_comparisons(
    tasksets: Sequence[TaskSet],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    history: tuple[str, ...],
    rationality: float,
    first_picked: Collection[str],
    offset: Callable[[Choices], np.ndarray] | None = None,
) -> list[StepComparison]:
    """Each preference as the step model over `spec` and `history` scores it, at the step
    where its orders part (`OrderSteps.diverging`); on the parts `first_picked` the start
    model picks the first task; `offset` as `OrderSteps.diverging`."""
    by_id = {ts.part_id: ts for ts in tasksets}
    out = []
    for part_id, of_part in by_part(prefs).items():
        part = compile_part(by_id[part_id], spec)
        drop = part_id in first_picked
        for pref in of_part:
            orders = pref.checked(by_id[part_id])
            steps = OrderSteps.diverging(part, orders, history, drop, offset)
            factors = tuple((b, tuple(a)) for b, a in pref.factors())
            out.append(StepComparison(steps, factors, rationality))
    return out


def by_part(prefs: Sequence[Preference]) -> dict[str, list[Preference]]:
    out: dict[str, list[Preference]] = {}
    for p in prefs:
        out.setdefault(p.part_id, []).append(p)
    return out


def comparisons_under(
    tasksets: Sequence[TaskSet],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    rationality: float = DEFAULT_RATIONALITY,
) -> dict[str, list[Choices]]:
    """Part id -> one `comparison_choices` per preference of that part, under `spec`."""
    by_id = {ts.part_id: ts for ts in tasksets}
    out = {}
    for part_id, of_part in by_part(prefs).items():
        ts = by_id[part_id]
        part = compile_part(ts, spec)
        out[part_id] = [comparison_choices(part_id, part, ts, [p], rationality) for p in of_part]
    return out


@dataclass
class Compared:
    """A part's preferences: features of every compared order, and per Plackett–Luce factor
    the chosen order and a mask of the orders it was chosen among."""

    features: tuple[torch.Tensor, torch.Tensor]  # (M, K, Fp), (M, K, Fs)
    chosen: torch.Tensor  # (C,) row of the chosen order
    among: torch.Tensor  # (C, M) 0 where the order was among the choice, -inf elsewhere
    rationality: float  # β: the judge's answers follow exp(β R)


def compare(
    tasksets: Sequence[TaskSet],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    rationality: float,
) -> list[Compared]:
    """The preferences as `preference_log_likelihood` scores them, one `Compared` a part."""
    by_id = {ts.part_id: ts for ts in tasksets}
    return [
        _compared_part(by_id[part_id], of_part, spec, rationality)
        for part_id, of_part in by_part(prefs).items()
    ]


def _compared_part(
    taskset: TaskSet, prefs: Sequence[Preference], spec: FeatureSpec, rationality: float
) -> Compared:
    part = compile_part(taskset, spec)
    orders, chosen, masks, offset = [], [], [], 0
    rows = sum(len(p.orders) for p in prefs)
    for pref in prefs:
        orders.append(pref.checked(taskset))
        for best, among in pref.factors():
            mask = np.full(rows, -np.inf)
            mask[[offset + i for i in among]] = 0.0
            chosen.append(offset + best)
            masks.append(mask)
        offset += len(pref.orders)
    import torch  # a fit's term: asking and proposing never import torch

    feats = order_tensors(part, np.concatenate(orders))
    masks_t = torch.from_numpy(np.stack(masks))
    return Compared(feats, torch.tensor(chosen), masks_t, rationality)


def preference_log_likelihood(
    reward: Reward, compared: Sequence[Compared]
) -> tuple[torch.Tensor, int]:
    """Summed Plackett–Luce log-likelihood of the preference factors, and their count."""
    import torch

    total = torch.zeros((), dtype=torch.float64)
    count = 0
    for c in compared:
        returns = c.rationality * reward(*c.features).sum(dim=-1)
        log_norm = torch.logsumexp(returns[None, :] + c.among, dim=1)
        total = total + (returns[c.chosen] - log_norm).sum()
        count += len(c.chosen)
    return total, count


def honoured(
    tasksets: Sequence[TaskSet],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    weights: Mapping[str, float],
) -> tuple[int, int]:
    """(factors the linear reward `weights` agrees with, factors it could): a factor is
    agreed with when the chosen order's return is above every other's it was chosen among;
    orders with the same features Φ as the chosen one (mirror images under the features) no
    weights can tell from it, and are left out of its factor."""
    w = np.array([weights.get(n, 0.0) for n in spec.layout])
    by_id = {ts.part_id: ts for ts in tasksets}
    agreed = decidable = 0
    for part_id, of_part in by_part(prefs).items():
        part = compile_part(by_id[part_id], spec)
        for pref in of_part:
            phi = order_returns_features(part, pref.checked(by_id[part_id]))
            values = phi @ w
            for best, among in pref.factors():
                others = [
                    i for i in among if i != best and not np.allclose(phi[i], phi[best], 1e-9, 1e-9)
                ]
                if not others:
                    continue
                decidable += 1
                agreed += bool(values[best] > values[others].max())
    return agreed, decidable


def _scaled(comps: Sequence[Choices], factor: float) -> list[Choices]:
    """Comparisons under another rationality: β enters only as a factor on Φ."""
    return [replace(c, x=c.x * factor) for c in comps]


@dataclass
class WeightChoice:
    """The preference weight (worth of one preference factor in demo steps) and the judge's
    rationality, and their record."""

    weight: float
    rationality: float
    selection: Selection | None
    folds: int
    scores: dict[tuple[float, float], float]  # (weight, β) -> held-out ll per factor

    def summary(self) -> dict[str, object]:
        return {
            "weight": self.weight,
            "rationality": self.rationality,
            "method": f"{self.folds}-fold CV over preferences, held-out log-likelihood per factor"
            if self.folds
            else f"default (fewer than {MIN_CV_PREFERENCES} preferences to cross-validate)",
            "scores": {f"weight {w:g}, rationality {b:g}": s for (w, b), s in self.scores.items()},
        }


def choose_weight(
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    prefs: Sequence[Preference],
    candidates: tuple[str, ...],
    select: bool,
    max_folds: int = 10,
    seed: int = 0,
    strength: float = 0.0,
    rationalities: Sequence[float] = RATIONALITIES,
    start: Mapping[str, float] | None = None,
) -> WeightChoice:
    """The weight among PREFERENCE_WEIGHTS and the rationality among `rationalities` that
    best predict held-out preferences.

    On the step model, as the feature choice: per weight, the features are chosen on demos
    and every preference at β = 1 (`select`; else `candidates` are the features, at
    `strength`), then per β each fold refits at that strength without its preferences and
    scores them under β. Ties go to the smaller weight, then the larger β; weight 0 (demos
    alone) competes. Fewer than MIN_CV_PREFERENCES: the defaults, untested. Without a
    feature choice the fold fits start from `start` (a refit's weights: each fold differs
    from them by a few answers), each fold's fit from the last fold's.
    """
    spec = FeatureSpec(candidates)
    comps = comparisons_under(tasksets, prefs, spec)
    if len(prefs) < MIN_CV_PREFERENCES:
        chosen = (
            select_features(tasksets, demos, candidates, max_folds, comps, DEFAULT_WEIGHT)
            if select
            else None
        )
        beta = DEFAULT_RATIONALITY if DEFAULT_RATIONALITY in rationalities else rationalities[0]
        return WeightChoice(DEFAULT_WEIGHT, beta, chosen, 0, {})
    steps = list(demo_choices(tasksets, demos, spec).values())
    flat = [c for cs in comps.values() for c in cs]
    k = min(MAX_PREFERENCE_FOLDS, len(flat))
    fold_of = np.random.default_rng(seed).permutation(len(flat)) % k
    scores, selections = {}, {}
    for weight in PREFERENCE_WEIGHTS:
        chosen = (
            select_features(tasksets, demos, candidates, max_folds, comps, weight)
            if select
            else None
        )
        selections[weight] = chosen
        at = chosen.strength if chosen else strength
        given = chosen.weights if chosen else start or {}
        warm = np.array([given.get(n, 0.0) for n in spec.layout])
        for beta in rationalities:
            judged = _scaled(flat, beta)
            scale = Evidence(steps, judged, weight).scale()
            total, count = 0.0, 0
            for f in range(k):
                train = [c for c, g in zip(judged, fold_of, strict=True) if g != f]
                # each fit from the last: folds and βs differ by a few answers' worth
                w = warm = fit_l1(Evidence(steps, train, weight), at, scale, warm)
                ll, n, _ = heldout([c for c, g in zip(judged, fold_of, strict=True) if g == f], w)
                total, count = total + ll, count + n
            scores[weight, beta] = total / max(count, 1)
    best_w, best_b = max(scores, key=lambda wb: (scores[wb], -wb[0], wb[1]))
    return WeightChoice(best_w, best_b, selections[best_w], k, scores)


def step_weights(
    tasksets: Sequence[TaskSet],
    demos: dict[str, np.ndarray],
    prefs: Sequence[Preference],
    spec: FeatureSpec,
    strength: float,
    weight: float,
    rationality: float = DEFAULT_RATIONALITY,
    start: Mapping[str, float] | None = None,
) -> dict[str, float]:
    """The step model's weights over `spec` on demos and preferences at an L1 `strength`:
    what the feature choice gives its features, for a refit that keeps them. From `start`
    (the choice's own weights), so that without preferences the fit ends where it began
    rather than wherever the optimiser's tolerance stops it from zero."""
    steps = list(demo_choices(tasksets, demos, spec).values())
    by = comparisons_under(tasksets, prefs, spec, rationality)
    comps = [c for cs in by.values() for c in cs]
    evidence = Evidence(steps, comps, weight)
    start_w = np.array([(start or {}).get(n, 0.0) for n in spec.layout])
    w = fit_l1(evidence, strength, evidence.scale(), start_w)
    return dict(zip(spec.layout, w.tolist(), strict=True))
