"""Active questions: the proposals whose answer is expected to teach the most.

The reward's uncertainty is the Laplace posterior stored with a trained linear model
(`posterior`). A question is the model's own order (the first proposal) and the other of
the part's diverse proposals that maximises the mutual information between the answer and
the weights (BALD): H(E_w[p]) − E_w[H(p)], p = σ(β (u_w(a) − u_w(b))) the Bradley–Terry
chance that a is preferred, over posterior samples of w, β the judge's rationality the
model was fitted with (1 before any answer). The random baseline picks the other uniformly.
(Asked between two orders both far from the one shown, an answer moved a refit toward the
less wrong of two wrong orders, and turned orders that were right.)

What is uncertain is what orders the part: a model that plans scores an order by its return,
u_w = w·Φ, and its proposals are the best returns; a model that decodes with its step model
(`decoding`) orders the part by that model's likelihood, u_w = ℓ_w at the step where the
compared orders part, as an answer is fitted (`preferences.OrderSteps.diverging`), so the
information is about the one choice the answer will teach, and the question is about the
step model's weights (the part's offset's posterior, `offsets`) and the orders it is chosen
among are the ones the step model would decode from the order shown (its own, or on an
answered part the best order the answers rank, `answered`): that order up to the step where
a posterior draw's greedy order first parts from it, the draw's task there, the rest greedy;
that order turned at the steps where the model's scores put another task nearest its own;
the draws' orders; then, where those are too few, the plan's proposals, diverse as
`proposals.diverse` takes them. A ranker with a refit's correction (`correction`) is asked
the same way about the correction's weights, ℓ under the corrected scores.

Of those pairs with the order shown, the active question is the one whose answer is expected
to put the most tasks in place, the orders of other posterior draws standing for the
expert's: E_d[p_d (agreement of the other with d's order − of the order shown)], p_d the
chance that an expert whose order is d's prefers the other, by Mallows' model: the log-odds
PER_PAIR per task pair the order shown has the other way round from d's beyond the other's
(an engineer prefers the order nearer the one in mind; with the Bradley–Terry chance over
the step likelihoods where the two part, which the answer is fitted by, every gain in the
pool of the rule bench's tool-grouped plate-i at its second question was negative, the
perfect order's −0.12, and BALD asked an order with 0.35 of its tasks in place against the
shown one's 0.54, which the expert took). An answer preferring the other shows it
(`answered`), one preferring the order shown leaves it. So a pair whose other order is
unlikely to win, or would change little if it did, is worth little whatever its BALD
information (the model's order against one turned at a near tie, which the expert mostly
declined, was most of the active questions: ten answers mostly confirmed). The draws
standing for the expert are DECODED apart from those the offered orders come from (an
offered order that was a draw's counted itself as the expert's), and only those whose order
agrees with every answer about the part (no nearer an order an answer was against than to
the order it chose). Ties, and a pool where no answer is expected to help (draws that all
decode the order shown, or none that agrees with the answers), go to BALD.

A question already answered is not asked again: pairs (or, for a ranking, sets) of orders
that an earlier answer about the part compared together are left out while others remain
(with the model's own order first, then any), so that the next question differs from the
last even where the refit changed little.

A ranking question is the same for k > 2 orders: the k proposals whose full ranking, a
Plackett–Luce draw with the same β, shares the most information with w (exact over the k!
rankings, so k ≤ MAX_RANKED). A ranking of 4 carries up to log2(24) ≈ 4.6 bits where a pick
carries one, at the cost of the engineer comparing four drawings instead of two.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from sequencing import decoding, offsets
from sequencing.answered import answered_choices, answered_order
from sequencing.correction import Correction, RankerColumns
from sequencing.model import Model
from sequencing.posterior import posterior_samples
from sequencing.preferences import DEFAULT_RATIONALITY, OrderSteps
from sequencing.proposals import (
    MIN_DISTANCE,
    Proposal,
    as_proposals,
    diverse,
    kendall_distance,
    propose,
    returns,
)
from sequencing.sequencer import canonical
from sequencing.start import start_task
from sequencing.tasks import TaskSet

SAMPLES = 128  # posterior samples per question
PROPOSALS = 6  # proposals the pair is chosen among (15 pairs)
MAX_RANKED = 5  # orders a ranking question weighs exactly (120 rankings)
DECODED = 8  # posterior samples a step reading's orders come from, as many for the expert's
BRANCHES = 8  # its order turned at one step, at as many steps (`_Reading.branches`)
MIN_GAIN = 1e-3  # an expected gain in tasks in place below which a question is chosen by BALD
PER_PAIR = 1.0  # the expert's log-odds per task pair an order has the other way round (Mallows)
Utilities = Callable[[tuple[int, ...]], np.ndarray]


class QuestionError(ValueError):
    """No question can be asked (a part with one order, an unknown strategy)."""


@dataclass(frozen=True)
class Question:
    part_id: str
    first: Proposal
    second: Proposal
    information: float  # expected information gain of the answer, nats
    p_first: float  # predictive probability that the expert prefers `first`
    strategy: str  # "active" or "random"


@dataclass(frozen=True)
class RankingQuestion:
    part_id: str
    proposals: tuple[Proposal, ...]  # best return first
    information: float  # expected information gain of the full ranking, nats
    strategy: str  # "active" or "random"


def _entropy(p: np.ndarray) -> np.ndarray:
    q = np.clip(p, 1e-12, 1.0)
    return -(q * np.log(q)).sum(axis=-1)


def ranking_probabilities(
    samples: np.ndarray, phi: np.ndarray, rationality: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """((k!, k) every ranking of the k orders, best first; (S, k!) its Plackett–Luce
    probability under each sample of w)."""
    return _rankings(rationality * (samples @ phi.T))


def _rankings(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`ranking_probabilities` from (S, k) utilities of the orders under each sample."""
    perms = np.array(list(itertools.permutations(range(u.shape[1]))))
    ranked = u[:, perms]  # (S, k!, k) utilities in ranked order
    below = np.logaddexp.accumulate(ranked[..., ::-1], axis=-1)[..., ::-1]
    return perms, np.exp((ranked - below).sum(axis=-1))


def ranking_information(samples: np.ndarray, phi: np.ndarray, rationality: float = 1.0) -> float:
    """Mutual information of the expert's ranking of the orders (rows of Φ) with w."""
    return _ranking_information(rationality * (samples @ phi.T))


def _ranking_information(u: np.ndarray) -> float:
    _, p = _rankings(u)
    return float(_entropy(p.mean(axis=0)) - _entropy(p).mean())


def information(
    samples: np.ndarray, phi_a: np.ndarray, phi_b: np.ndarray, rationality: float = 1.0
) -> tuple[float, float]:
    """(mutual information of the answer with w, predictive P(a ≻ b))."""
    return _information(rationality * (samples @ np.stack([phi_a, phi_b]).T))


def _information(u: np.ndarray) -> tuple[float, float]:
    """`information` from (S, 2) utilities of the pair under each sample."""
    perms, p = _rankings(u)
    mean = p.mean(axis=0)
    return float(_entropy(mean) - _entropy(p).mean()), float(mean[perms[:, 0] == 0][0])


def judge_rationality(model: Model) -> float:
    """β the model's preferences were fitted with; 1 (the demonstrator's) before any."""
    prefs = (model.training or {}).get("preferences") or {}
    return float(prefs.get("rationality") or DEFAULT_RATIONALITY)


def ask(
    model: Model,
    taskset: TaskSet,
    strategy: str = "active",
    proposals: int = PROPOSALS,
    samples: int = SAMPLES,
    seed: int = 0,
    answered: Sequence[Sequence[Sequence[int]]] = (),
) -> Question:
    """The question to put to the expert about this part (module doc); `answered`: the
    orders (task indices) of each earlier answer about it."""
    rng = np.random.default_rng(seed)
    pool = _pool(model, taskset, strategy, proposals, samples, rng, seed)
    offered, u = pool.offered, pool.utilities
    pairs = _unasked(offered, 2, answered)
    scored = [(*_information(u((i, j))), i, j) for i, j in pairs]
    if strategy == "active":
        value = {(i, j): pool.gain(i, j, u((i, j))) for _, _, i, j in scored}
        best = max(value.values())
        if best > MIN_GAIN:  # the pair whose answer is expected to put most tasks right
            gain, p_first, i, j = max(
                (s for s in scored if value[s[2], s[3]] >= best - MIN_GAIN), key=lambda s: s[0]
            )
        else:  # no answer is expected to help: the one that teaches the weights most
            gain, p_first, i, j = max(scored, key=lambda s: s[0])
    else:
        gain, p_first, i, j = scored[int(rng.integers(len(scored)))]
    return Question(taskset.part_id, offered[i], offered[j], gain, p_first, strategy)


def ask_ranking(
    model: Model,
    taskset: TaskSet,
    k: int = 4,
    strategy: str = "active",
    proposals: int = PROPOSALS,
    samples: int = SAMPLES,
    seed: int = 0,
    answered: Sequence[Sequence[Sequence[int]]] = (),
) -> RankingQuestion:
    """The k proposals to put to the expert to rank (module doc): among `proposals` diverse
    ones (at least k), the k whose ranking is expected to teach the most, or k at random;
    sets an earlier answer (`answered`, as for `ask`) ranked are left out."""
    if not 2 <= k <= MAX_RANKED:
        raise QuestionError(f"orders to rank: 2 to {MAX_RANKED}, got {k}")
    rng = np.random.default_rng(seed)
    pool = _pool(model, taskset, strategy, max(proposals, k), samples, rng, seed)
    offered, u = pool.offered, pool.utilities
    sets = _unasked(offered, min(k, len(offered)), answered)
    if strategy == "active":
        scored = [(_ranking_information(u(s)), s) for s in sets]
        gain, best = max(scored, key=lambda t: t[0])
    else:
        best = sets[int(rng.integers(len(sets)))]
        gain = _ranking_information(u(best))
    # best return first (`propose` keeps its most distant order where none is far enough,
    # which need not come in return order)
    shown = tuple(sorted((offered[i] for i in best), key=lambda p: -p.reward))
    return RankingQuestion(taskset.part_id, shown, gain, strategy)


def _unasked(
    offered: Sequence[Proposal], k: int, answered: Sequence[Sequence[Sequence[int]]]
) -> list[tuple[int, ...]]:
    """The choices of k of the `offered` orders (tuples of indices) to ask among: those
    with the model's own order (the first) whose orders no earlier answer compared all
    together; where every such choice was answered, any such choice of the others; where
    all were, every choice."""
    done = [{tuple(int(t) for t in o) for o in orders} for orders in answered]
    every = list(itertools.combinations(range(len(offered)), k))

    def fresh(c: tuple[int, ...]) -> bool:
        return not any({tuple(int(t) for t in offered[i].order) for i in c} <= d for d in done)

    own = [c for c in every if 0 in c and fresh(c)]
    return own or [c for c in every if fresh(c)] or every


def _pool(
    model: Model,
    taskset: TaskSet,
    strategy: str,
    proposals: int,
    samples: int,
    rng: np.random.Generator,
    seed: int,
) -> _Pool:
    """The diverse orders a question is chosen among, and their β-scaled utilities under
    posterior samples of the weights, (S, len(c)) for a choice c of them (module doc)."""
    if strategy not in ("active", "random"):
        raise QuestionError(f"strategy: 'active' or 'random', got {strategy!r}")
    beta = judge_rationality(model)
    policy = decoding.policy(model)
    record = (model.training or {}).get("decoding") or {}
    if policy == decoding.STEPS or (policy == decoding.RANKER and record.get("ranker_correction")):
        reading = _step_reading if policy == decoding.STEPS else _ranker_reading
        offered, of, gain = _step_pool(model, taskset, proposals, samples, rng, seed, reading)
        if policy == decoding.STEPS:  # its answers are fitted over one step's logits
            beta = float((record.get("step_posterior") or {}).get("rationality", beta))
    else:
        offered = propose(model, taskset, k=proposals, seed=seed)
        draws = posterior_samples(model, samples, rng)
        _, phi = returns(model, model.compile(taskset), np.stack([p.order for p in offered]))
        u = draws @ phi.T

        def of(c: tuple[int, ...]) -> np.ndarray:
            return u[:, list(c)]

        gain = None
    if len(offered) < 2:
        raise QuestionError(f"part {taskset.part_id}: fewer than two orders to compare")
    return _Pool(offered, lambda c: beta * of(c), gain)


Gain = Callable[[int, int, np.ndarray], float]


@dataclass(frozen=True)
class _Pool:
    """The orders a question is chosen among, their utilities under posterior samples,
    and where the model reads step by step the expected gain of asking a pair (`expected_gain`)."""

    offered: list[Proposal]
    utilities: Utilities
    expected: Gain | None

    def gain(self, i: int, j: int, u: np.ndarray) -> float:
        """The expected gain of asking orders i and j, their utilities `u`; 0 where the
        model's posterior orders no part (a planning model's)."""
        return 0.0 if self.expected is None else self.expected(i, j, u)


@dataclass(frozen=True)
class _Reading:
    """A step reading of the model (its step model, or its ranker with the correction) on a
    part in canonical task order: the order it shows, its order under given weights, its
    posterior samples, and the likelihoods ℓ of orders under them."""

    own: np.ndarray  # the order the model shows: its decoded one, or the best answered
    draws: np.ndarray  # (S, F) posterior samples
    order: Callable[[np.ndarray], np.ndarray]  # weights (F,) -> the greedy order under them
    likelihoods: Callable[[np.ndarray], np.ndarray]  # (k, n) orders -> (S, k) ℓ under draws,
    # as an answer about them is fitted (`preferences.step_comparisons`)
    decode: Callable[[decoding.Scorer], np.ndarray]  # the greedy order under a scorer that
    # takes the first task itself (no start model)
    scorer: decoding.Scorer  # the model's own
    decoded: dict[int, np.ndarray] = field(default_factory=dict, compare=False)

    def order_of(self, rows: Sequence[int] | np.ndarray) -> np.ndarray:
        """(k, n) the greedy orders under the posterior draws `rows`, each decoded once."""
        for i in rows:
            if int(i) not in self.decoded:
                self.decoded[int(i)] = self.order(self.draws[int(i)])
        return np.array([self.decoded[int(i)] for i in rows], dtype=np.int64).reshape(
            -1, len(self.own)
        )

    def forced(self, at: int, task: int) -> np.ndarray:
        """The order shown up to step `at`, `task` there, greedy after: the order an answer
        preferring a turn of that step shows (`answered`)."""

        def score(t: int, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
            if t > at:
                return self.scorer(t, x, ok)
            return _only(int(self.own[t]) if t < at else task, ok.shape[1])

        return self.decode(score)

    def branches(self, count: int) -> list[np.ndarray]:
        """The order shown turned at one step: the model's best other task taken at each of
        the `count` steps where the model's scores put it nearest the shown order's, the
        rest greedy (orders one answer may give: a posterior that the demos pin down decodes
        its own order under most samples)."""
        margins: dict[int, float] = {}
        runner_up: dict[int, int] = {}

        def recording(t: int, x: np.ndarray, ok: np.ndarray) -> np.ndarray:
            z = self.scorer(t, x, ok)
            others = ok[0].copy()
            others[int(self.own[t])] = False
            if others.any():
                runner_up[t] = int(np.argmax(np.where(others, z[0], -np.inf)))
                margins[t] = float(z[0][int(self.own[t])] - z[0][runner_up[t]])
            return _only(int(self.own[t]), ok.shape[1])

        self.decode(recording)
        margins.pop(0, None)  # the first task may be the start model's

        return [
            self.forced(t, int(runner_up[t]))
            for t in sorted(margins, key=margins.__getitem__)[:count]
        ]


def _only(task: int, n: int) -> np.ndarray:
    """(1, n) scores that leave the decoder `task` alone."""
    return np.where(np.arange(n) == task, 0.0, -np.inf)[None]


def _step_reading(
    model: Model, ordered: TaskSet, samples: int, rng: np.random.Generator
) -> _Reading:
    """The step model's reading of the part as it is decoded, the shared weights plus the
    part's offset (`offsets`): its weights drawn from the offset's stored posterior, or for a
    part no answer is about from the Laplace posterior of its own order's steps."""
    record = model.training["decoding"]
    weights = record["step_weights"]
    part = model.compile(ordered)
    first = start_task(record.get("start"), ordered)
    _, history = decoding.split_weights(weights)
    columns = (*part.spec.layout, *history)
    given = offsets.offset_weights(record, part, weights)
    mean = np.array([given.get(n, 0.0) for n in columns])
    active = np.flatnonzero([weights.get(n, 0.0) for n in columns])
    own = decoding.decode(part, history, decoding.linear_scorer(mean), 1, first)
    stored = offsets.part_record(record, part)
    if stored is not None:
        precision = np.asarray(stored["precision"], dtype=float)
    else:
        steps = offsets.own_steps(ordered.part_id, part, own, history)
        shared = offsets.shared_precision(record, [columns[int(i)] for i in active])
        precision = offsets.prior_precision(shared, steps, active, mean[active])
    cov = np.linalg.pinv(precision, hermitian=True)
    draws = np.tile(mean, (samples, 1))
    if len(active):
        draws[:, active] = rng.multivariate_normal(
            mean[active], (cov + cov.T) / 2, size=samples, method="eigh"
        )

    def order(w: np.ndarray) -> np.ndarray:
        return decoding.decode(part, history, decoding.linear_scorer(w), 1, first)

    def likelihoods(orders: np.ndarray) -> np.ndarray:
        return OrderSteps.diverging(part, orders, history, first is not None).log_likelihood(draws)

    def decode(scorer: decoding.Scorer) -> np.ndarray:
        return decoding.decode(part, history, scorer, 1)

    return _Reading(own, draws, order, likelihoods, decode, decoding.linear_scorer(mean))


def _ranker_reading(
    model: Model, ordered: TaskSet, samples: int, rng: np.random.Generator
) -> _Reading:
    """The ranker's reading: its correction's weights, drawn from their stored posterior,
    the ranker's score a fixed column at the correction's temperature (`correction`)."""
    record = model.training["decoding"]
    columns = RankerColumns.of(record["ranker"])
    stored = Correction.read(record["ranker_correction"])
    assert stored is not None  # `_pool` asks a ranker only with its correction
    part = columns.compile(ordered)
    fitted = stored.of_part(part) or stored  # the part's own where answers are about it
    draws = fitted.samples(samples, rng)
    first = start_task(record.get("start"), ordered)

    def order(c: np.ndarray) -> np.ndarray:
        return columns.order(part, replace(fitted, c=c), first)

    def likelihoods(orders: np.ndarray) -> np.ndarray:
        steps = OrderSteps.diverging(
            part, orders, columns.history, first is not None, columns.scores
        )
        return steps.log_likelihood(
            np.column_stack([np.tile(fitted.temperatures, (len(draws), 1)), draws])
        )

    def decode(scorer: decoding.Scorer) -> np.ndarray:
        return decoding.decode(part, columns.history, scorer, 1)

    own = columns.order(part, stored, first)  # as the sequencer decodes it
    return _Reading(own, draws, order, likelihoods, decode, columns.scorer(part, stored))


def _step_pool(
    model: Model,
    taskset: TaskSet,
    proposals: int,
    samples: int,
    rng: np.random.Generator,
    seed: int,
    reading: Callable[[Model, TaskSet, int, np.random.Generator], _Reading],
) -> tuple[list[Proposal], Utilities, Gain]:
    """A step reading's orders to ask about (module doc), their likelihoods ℓ under its
    posterior samples, (S, len(c)) for a choice c of them, as an answer about those orders
    would be fitted, and the expected gain of a pair (`expected_gain`); decoded on the part in
    canonical task order, as the sequencer decodes, and returned in the part's own
    indices."""
    ordered, perm = canonical(taskset)
    read = reading(model, ordered, samples, rng)
    record = (model.training or {}).get("decoding")
    kept = answered_order(record, ordered)
    if kept is not None:  # the order the part is shown (`answered`)
        read = replace(read, own=kept)
    decoded = read.order_of(range(min(DECODED, len(read.draws))))
    truths = _truths(read, answered_choices(record, ordered))
    back = np.empty_like(perm)
    back[perm] = np.arange(len(perm))
    forced: dict[tuple[int, int], np.ndarray] = {}

    def moved(at: int, task: int) -> np.ndarray:
        if (at, task) not in forced:
            forced[at, task] = read.forced(at, task)
        return forced[at, task]

    # priority: the order shown; it turned where a posterior draw's order parts from it, to
    # the draw's task there, by how many draws part there; turned at its nearest steps; the
    # draws' orders by how many gave each; the plan's proposals only where those are fewer
    # than asked
    found, counts = np.unique(decoded, axis=0, return_counts=True)
    by_count = [found[i] for i in np.argsort(-counts, kind="stable")]
    partings = [_parting(read.own, o) for o in decoded]
    keys = [(t, int(o[t])) for t, o in zip(partings, decoded, strict=True) if t is not None]
    where = [k for k, _ in sorted(Counter(keys).items(), key=lambda kc: -kc[1])]
    turns = [moved(t, task) for t, task in where]
    candidates: list[np.ndarray] = []
    for order in [read.own, *turns, *read.branches(BRANCHES), *by_count]:
        if not any(np.array_equal(order, c) for c in candidates):
            candidates.append(order)
    if len(candidates) < proposals:
        for p in propose(model, taskset, k=proposals, seed=seed):
            if not any(np.array_equal(back[p.order], c) for c in candidates):
                candidates.append(back[p.order])
    orders = np.stack(candidates)
    chosen = orders[diverse(orders, np.arange(len(orders)), proposals, MIN_DISTANCE)]
    offered = as_proposals(model, model.compile(taskset), perm[chosen])

    def gain(i: int, j: int, u: np.ndarray) -> float:
        if i != 0:  # a pair without the model's own order: no gain is read
            return 0.0
        return expected_gain(read.own, chosen[j], truths)

    return offered, lambda c: read.likelihoods(chosen[list(c)]), gain


def _truths(read: _Reading, choices: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """(D, n) the orders standing for the expert's in `expected_gain`: the greedy orders of
    DECODED posterior draws apart from those the offered orders come from (an offered order
    that is a draw's agreed with itself as the expert's, and the draws' farthest orders won),
    those of them that agree with every answer about the part: no nearer (Kendall) an order
    the answer was against than the order it chose (an order the answers refute does not
    stand for the expert)."""
    rows = np.arange(DECODED, min(2 * DECODED, len(read.draws)))

    def agrees(order: np.ndarray) -> bool:
        return all(kendall_distance(order, c) <= kendall_distance(order, r) for c, r in choices)

    kept = [o for o in read.order_of(rows) if agrees(o)]
    return np.array(kept, dtype=np.int64).reshape(-1, len(read.own))


def _parting(own: np.ndarray, order: np.ndarray) -> int | None:
    """The first step where `order` leaves the model's own, or None (the same order)."""
    differ = np.flatnonzero(own != order)
    return int(differ[0]) if len(differ) else None


def expected_gain(
    own: np.ndarray, other: np.ndarray, truths: np.ndarray, per_pair: float = PER_PAIR
) -> float:
    """The expected gain in tasks in place of asking the order shown, `own`, against
    `other`, the orders `truths` (D, n) standing for the expert's: under truth d the expert
    prefers the other with the Mallows chance σ(per_pair (D(own, d) − D(other, d))), D the
    task pairs an order has the other way round from d, and the part then shows the other
    (`answered`); preferred, its own stays. E_d[p_d (share of the other in d's places −
    share of its own)]."""
    if not len(truths):
        return 0.0
    pairs = len(own) * (len(own) - 1) / 2
    apart = np.array([[kendall_distance(o, t) for o in (own, other)] for t in truths]) * pairs
    p = 1.0 / (1.0 + np.exp(np.clip(per_pair * (apart[:, 1] - apart[:, 0]), -50, 50)))
    better = (other[None] == truths).mean(axis=1) - (own[None] == truths).mean(axis=1)
    return float(np.mean(p * better))
