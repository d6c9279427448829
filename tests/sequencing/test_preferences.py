"""Preferences over orders: validation, the Plackett–Luce likelihood, learning from them,
diverse proposals and active questions."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from seqtest import HIDDEN

from sequencing import Model, TrainConfig, sequence_part, train
from sequencing.choices import Choices, heldout, step_choices
from sequencing.correction import KEY_MARGIN, RankerColumns, fingerprint, temperatures
from sequencing.errors import TrainingError
from sequencing.history import HISTORY_NAMES
from sequencing.offsets import offset_weights
from sequencing.preferences import (
    PREFERENCE_WEIGHTS,
    RATIONALITIES,
    OrderSteps,
    Preference,
    PreferenceError,
    comparison_choices,
    honoured,
)
from sequencing.proposals import distinct_returns, kendall_distance, propose, returns
from sequencing.questions import (
    MAX_RANKED,
    QuestionError,
    ask,
    ask_ranking,
    expected_gain,
    information,
    judge_rationality,
    ranking_information,
)
from sequencing.ranker import LEVEL, fit_ranker
from sequencing.refit import update
from sequencing.selection import demo_choices
from sequencing.simulate.synthetic import random_plate

FEATURES = tuple(HIDDEN)


def plate(seed: int, rows: int = 3, cols: int = 3, part_id: str = "p"):
    return random_plate(np.random.default_rng(seed), rows, cols, part_id=part_id)


def random_orders(ts, count: int, rng) -> list[tuple[int, ...]]:
    return [tuple(rng.permutation(ts.n).tolist()) for _ in range(count)]


def true_preferences(parts, count: int, seed: int) -> list[Preference]:
    """Pairs of random orders, the one with the higher return under HIDDEN preferred."""
    truth, rng, prefs = Model.linear(HIDDEN), np.random.default_rng(seed), []
    for k in range(count):
        ts = parts[k % len(parts)]
        a, b = random_orders(ts, 2, rng)
        value, _ = returns(truth, truth.compile(ts), np.array([a, b]))
        better, worse = (a, b) if value[0] >= value[1] else (b, a)
        prefs.append(Preference.pick(ts.part_id, better, worse))
    return prefs


def agreement(model: Model, prefs: list[Preference], parts) -> float:
    """Share of preferences whose preferred order the model gives the higher return."""
    by_id = {ts.part_id: ts for ts in parts}
    hits = 0
    for p in prefs:
        ts = by_id[p.part_id]
        value, _ = returns(model, model.compile(ts), p.checked(ts))
        hits += value[p.ranking[0]] > value[1 - p.ranking[0]]
    return hits / len(prefs)


@pytest.mark.parametrize(
    ("orders", "ranking", "message"),
    [
        (((0, 1, 2),), (0,), "≥ 2 orders"),
        (((0, 1, 2), (0, 1, 2)), (0,), "compared with itself"),
        (((0, 1, 2), (2, 1, 0)), (0, 0), "distinct"),
        (((0, 1, 2), (2, 1, 0)), (2,), "lie in [0, 2)"),
        (((0, 1, 2), (2, 1, 0)), (), "distinct"),
    ],
)
def test_a_preference_that_cannot_be_one_is_refused(orders, ranking, message) -> None:
    with pytest.raises(PreferenceError, match=message.replace("[", r"\[").replace(")", r"\)")):
        Preference("p", orders, ranking)


def test_rankings_become_plackett_luce_factors() -> None:
    orders = ((0, 1, 2), (2, 1, 0), (1, 0, 2))
    assert Preference("p", orders[:2], (1,)).factors() == [(1, [1, 0])]
    assert Preference("p", orders, (2, 0, 1)).factors() == [(2, [2, 0, 1]), (0, [0, 1])]
    assert Preference("p", orders, (2,)).factors() == [(2, [2, 0, 1])]  # the rest tied below


def test_the_likelihood_is_plackett_luce_over_order_returns() -> None:
    ts = plate(0)
    model = Model.linear(HIDDEN)
    part = model.compile(ts)
    orders = np.array(random_orders(ts, 3, np.random.default_rng(1)))
    pref = Preference("p", tuple(map(tuple, orders.tolist())), (2, 0, 1))
    value, _ = returns(model, part, orders)
    expected = (value[2] - np.log(np.exp(value).sum())) + (
        value[0] - np.log(np.exp(value[[0, 1]]).sum())
    )
    w = model.reward.as_numpy().weights
    ll, factors, _ = heldout([comparison_choices("p", part, ts, [pref])], w)
    assert factors == 2 and ll == pytest.approx(expected, rel=1e-9)


def test_preferences_alone_teach_a_part_with_no_demos() -> None:
    parts = [plate(s, part_id=f"p{s}") for s in range(3)]
    prefs, unseen = true_preferences(parts, 60, seed=0), true_preferences(parts, 60, seed=1)
    model = train(parts, {}, TrainConfig(features=FEATURES), preferences=prefs)
    assert model.training["preferences"]["count"] == 60
    assert model.training["train_log_likelihood_per_demo"] is None
    assert agreement(model, unseen, parts) >= 0.85
    untrained = Model.linear(dict.fromkeys(FEATURES, 0.0))
    assert agreement(untrained, unseen, parts) == 0.0  # ties count as misses


def test_preferences_added_to_demos_move_the_model_toward_the_judge() -> None:
    """Demos of one reward, preferences of another: the preferences pull the model their way,
    with the weight chosen by cross-validation."""
    parts = [plate(s, part_id=f"p{s}") for s in range(4)]
    rng = np.random.default_rng(2)
    demos = {ts.part_id: [rng.permutation(ts.n)] for ts in parts}  # random demos: no signal
    prefs, unseen = true_preferences(parts, 24, seed=3), true_preferences(parts, 40, seed=4)
    config = TrainConfig(features=FEATURES)
    alone = train(parts, demos, config)
    both = train(parts, demos, config, preferences=prefs)
    record = both.training["preferences"]
    assert record["weight"] in PREFERENCE_WEIGHTS and record["weight_choice"]["scores"]
    assert agreement(both, unseen, parts) > agreement(alone, unseen, parts) + 0.15


def test_an_update_keeps_the_features_and_starts_from_the_weights() -> None:
    parts = [plate(s, part_id=f"p{s}") for s in range(3)]
    demos = {ts.part_id: [sequence_part(Model.linear(HIDDEN), ts).orders[0].order] for ts in parts}
    model = train(parts, demos, TrainConfig(features=FEATURES))
    prefs = true_preferences(parts, 6, seed=5)
    updated = update(model, parts, demos, prefs)
    assert updated.spec.names == model.spec.names
    assert updated.training["preferences"]["count"] == 6
    assert updated.training["posterior"]["precision"]


def test_an_update_without_preferences_gives_the_model_back() -> None:
    """The update repeats the fit that made the model (chosen features: the step model at
    the chosen strength, then MaxEnt), so it adds nothing of its own."""
    parts = [plate(s, 3, 4, part_id=f"p{s}") for s in range(3)]
    truth = Model.linear(HIDDEN)
    demos = {ts.part_id: [sequence_part(truth, ts).orders[0].order] for ts in parts}
    model = train(parts, demos)
    assert model.training["selection"] is not None
    again = update(model, parts, demos, [])
    assert again.spec.names == model.spec.names
    for name, weight in model.weights.items():
        assert again.weights[name] == pytest.approx(weight, abs=1e-6)


def test_a_preference_worth_little_moves_the_weights_little() -> None:
    """The L1 penalties' scale counts a comparison's row at its worth: a whole order's Φ,
    counted once, would move every weight however small the preference weight. (Against
    the refit at weight 0: with answers MaxEnt refits the reward, as training does.)"""
    parts = [plate(s, 3, 4, part_id=f"p{s}") for s in range(3)]
    truth = Model.linear(HIDDEN)
    demos = {ts.part_id: [sequence_part(truth, ts).orders[0].order] for ts in parts}
    model = train(parts, demos)
    prefs = true_preferences(parts, 2, seed=10)

    def refit(weight: float) -> Model:
        config = TrainConfig(preference_weight=weight, judge_rationality=1.0)
        return update(model, parts, demos, prefs, config)

    alone = refit(0.0).weights
    moved = {}
    for weight in (1e-6, 1.0):
        updated = refit(weight)
        moved[weight] = max(abs(updated.weights[n] - w) for n, w in alone.items())
    assert moved[1e-6] < 1e-3 < moved[1.0]


def test_proposals_are_diverse_and_explained() -> None:
    ts = plate(6, 3, 4)
    model = Model.linear(HIDDEN)
    found = propose(model, ts, k=4, min_distance=0.15)
    assert len(found) == 4
    assert np.array_equal(found[0].order, sequence_part(model, ts).orders[0].order)
    assert [p.reward for p in found] == sorted((p.reward for p in found), reverse=True)
    for i in range(4):
        assert sum(found[i].contributions.values()) == pytest.approx(found[i].reward)
        for j in range(i):
            assert kendall_distance(found[i].order, found[j].order) >= 0.15


def test_proposals_stay_best_first_where_none_is_far_enough() -> None:
    """No two orders of a part are a Kendall distance of 1 apart but an order and its
    reverse: from the third on, each pick is the most distant one left, not the next best."""
    ts = plate(6, 3, 4)
    found = propose(Model.linear(HIDDEN), ts, k=5, min_distance=1.0)
    assert len(found) == 5
    assert [p.reward for p in found] == sorted((p.reward for p in found), reverse=True)


def test_active_questions_pick_the_most_informative_pair() -> None:
    parts = [plate(s, part_id=f"p{s}") for s in range(3)]
    demos = {ts.part_id: [sequence_part(Model.linear(HIDDEN), ts).orders[0].order] for ts in parts}
    model = train(parts, demos, TrainConfig(features=FEATURES))
    active = ask(model, parts[0], "active", seed=0)
    rand = ask(model, parts[0], "random", seed=0)
    assert active.information >= rand.information and 0 < active.p_first < 1
    assert not np.array_equal(active.first.order, active.second.order)
    same = np.zeros((4, len(model.spec.layout)))
    gain, p = information(same, np.ones(len(model.spec.layout)), np.zeros(len(model.spec.layout)))
    assert gain == pytest.approx(0.0, abs=1e-12) and p == 0.5  # certain weights: nothing to learn


def test_an_answered_question_is_not_asked_again() -> None:
    parts = [plate(s, part_id=f"p{s}") for s in range(3)]
    demos = {ts.part_id: [sequence_part(Model.linear(HIDDEN), ts).orders[0].order] for ts in parts}
    model = train(parts, demos, TrainConfig(features=FEATURES))
    first = ask(model, parts[0], "active", seed=0)
    shown = {tuple(first.first.order), tuple(first.second.order)}
    for strategy in ("active", "random"):
        again = ask(model, parts[0], strategy, seed=0, answered=[list(shown)])
        assert {tuple(again.first.order), tuple(again.second.order)} != shown
    ranked = ask_ranking(model, parts[0], 3, seed=0)
    asked = [[tuple(p.order) for p in ranked.proposals]]
    other = ask_ranking(model, parts[0], 3, seed=0, answered=asked)
    assert {tuple(p.order) for p in other.proposals} != set(asked[0])


def test_orders_with_the_same_return_and_features_count_as_one() -> None:
    values = np.array([2.0, 1.0, 1.0, 1.0])
    phi = np.array([[1.0, 0.0], [0.5, 0.5], [0.5, 0.5], [0.0, 1.0]])  # 1 and 2: mirror images
    assert distinct_returns(values, phi).tolist() == [0, 1, 3]
    ts = plate(6, 3, 4)
    model = Model.linear(HIDDEN)
    found = propose(model, ts, k=6, min_distance=0.0)
    _, summed = returns(model, model.compile(ts), np.stack([p.order for p in found]))
    keys = {(round(p.reward, 9), *np.round(f, 9)) for p, f in zip(found, summed, strict=True)}
    assert len(keys) == len(found)


def test_honoured_counts_the_answers_the_weights_agree_with() -> None:
    ts = plate(4)
    truth = Model.linear(HIDDEN)
    a, b = random_orders(ts, 2, np.random.default_rng(0))
    value, _ = returns(truth, truth.compile(ts), np.array([a, b]))
    better, worse = (a, b) if value[0] > value[1] else (b, a)
    spec = truth.spec
    assert honoured([ts], [Preference.pick("p", better, worse)], spec, truth.weights) == (1, 1)
    assert honoured([ts], [Preference.pick("p", worse, better)], spec, truth.weights) == (0, 1)
    flat = dict.fromkeys(truth.weights, 0.0)  # no weights: each answer unmet, still decidable
    assert honoured([ts], [Preference.pick("p", better, worse)], spec, flat) == (0, 1)


def test_ranking_questions_weigh_every_ranking_of_the_proposals() -> None:
    """A ranking of two is a pick; of four, the set whose Plackett–Luce ranking shares the
    most information with the weights, and at least as much as any of its pairs."""
    rng = np.random.default_rng(3)
    samples, phi = rng.normal(size=(256, 3)), rng.normal(size=(4, 3))
    assert ranking_information(samples, phi[:2]) == pytest.approx(
        information(samples, phi[0], phi[1])[0]
    )
    four = ranking_information(samples, phi)
    assert all(four >= information(samples, phi[i], phi[j])[0] for i in range(4) for j in range(i))
    parts = [plate(s, part_id=f"p{s}") for s in range(3)]
    demos = {ts.part_id: [sequence_part(Model.linear(HIDDEN), ts).orders[0].order] for ts in parts}
    model = train(parts, demos, TrainConfig(features=FEATURES))
    active = ask_ranking(model, parts[0], 4, "active", seed=0)
    rand = ask_ranking(model, parts[0], 4, "random", seed=0)
    assert len({tuple(p.order) for p in active.proposals}) == 4
    assert [p.reward for p in active.proposals] == sorted(
        (p.reward for p in active.proposals), reverse=True
    )
    assert active.information >= rand.information > 0
    for bad in (1, MAX_RANKED + 1):
        with pytest.raises(QuestionError, match="orders to rank"):
            ask_ranking(model, parts[0], bad)


def test_the_judges_rationality_is_chosen_by_how_well_it_predicts_their_answers() -> None:
    """Answers that follow the demonstrator's reward are trusted more than coin flips, which
    are held near chance (the smallest β) and so cannot pull the reward away from the demos."""
    parts = [plate(s, part_id=f"p{s}") for s in range(4)]
    truth = Model.linear(HIDDEN)
    demos = {ts.part_id: [sequence_part(truth, ts).orders[0].order] for ts in parts}
    config = TrainConfig(features=FEATURES)
    consistent, unseen = true_preferences(parts, 20, seed=6), true_preferences(parts, 40, seed=9)
    rng = np.random.default_rng(7)
    flips = [Preference(p.part_id, p.orders, (int(rng.integers(2)),)) for p in consistent]
    trusted = train(parts, demos, config, preferences=consistent)
    doubted = train(parts, demos, config, preferences=flips)
    beta_trusted = trusted.training["preferences"]["rationality"]
    assert doubted.training["preferences"]["rationality"] == min(RATIONALITIES) < beta_trusted
    scores = doubted.training["preferences"]["weight_choice"]["scores"]
    assert len(scores) == len(PREFERENCE_WEIGHTS) * len(RATIONALITIES)
    alone = train(parts, demos, config)
    assert agreement(doubted, unseen, parts) >= agreement(alone, unseen, parts) - 0.05


def test_a_given_rationality_is_used_and_a_bad_one_refused() -> None:
    parts = [plate(s, part_id=f"p{s}") for s in range(3)]
    prefs = true_preferences(parts, 6, seed=8)
    config = TrainConfig(features=FEATURES, preference_weight=2.0, judge_rationality=0.5)
    model = train(parts, {}, config, preferences=prefs)
    assert model.training["preferences"]["rationality"] == 0.5
    assert judge_rationality(model) == 0.5
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(TrainingError, match="judge_rationality"):
            TrainConfig(judge_rationality=bad)


STEP_HISTORY = ("straight", "travel_rank")


def step_model(parts, demos) -> Model:
    """A model trained on named features whose decoding is a step model over them and two
    history features (as `families` records one), the step model fitted on the demos by a
    refit without answers."""
    model = train(parts, demos, TrainConfig(features=FEATURES))
    weights = {**model.weights, "straight": 0.5, "travel_rank": -1.0}
    model.training["decoding"] = {"policy": "steps", "step_weights": weights}
    return update(model, parts, demos, [])


def test_an_order_is_scored_as_the_step_model_decodes_it() -> None:
    """ℓ_w(τ) is the sum of the step softmax's log-probabilities along τ (what the decoder
    maximises step by step), the first step left out where the start model picks it, and
    its gradient is that sum's."""
    ts = plate(3, 3, 4)
    part = Model.linear(HIDDEN).compile(ts)
    orders = np.array(random_orders(ts, 3, np.random.default_rng(4)))
    w = np.random.default_rng(5).normal(size=len(part.spec.layout) + len(STEP_HISTORY))
    steps = OrderSteps.diverging(part, orders, STEP_HISTORY, drop_first=False, whole=True)
    later = OrderSteps.diverging(part, orders, STEP_HISTORY, drop_first=True, whole=True)
    for i, order in enumerate(orders):
        c = step_choices("p", part, order[None], STEP_HISTORY)
        ll, _, _ = heldout([c], w)
        assert steps.log_likelihood(w)[i] == pytest.approx(ll, rel=1e-9)
        first, _, _ = heldout([step_choices("p", part, order[None, :1], STEP_HISTORY)], w)
        assert later.log_likelihood(w)[i] == pytest.approx(ll - first, rel=1e-9)
    samples = np.stack([w, 2 * w])
    assert steps.log_likelihood(samples)[1] == pytest.approx(steps.log_likelihood(2 * w))
    eps, e0 = 1e-6, np.eye(len(w))[0]
    numeric = (steps.log_likelihood(w + eps * e0) - steps.log_likelihood(w - eps * e0)) / (2 * eps)
    assert steps.gradient(w)[:, 0] == pytest.approx(numeric, rel=1e-5, abs=1e-7)


def test_a_part_is_known_by_its_task_positions_in_any_order() -> None:
    """A correction is looked up by the part's positions, not by how its tasks are listed."""
    ts = plate(3, 3, 4)
    part = Model.linear(HIDDEN).compile(ts)
    shuffled = replace(part, positions=part.positions[::-1].copy())
    moved = replace(part, positions=part.positions + 1e-3)
    assert fingerprint(shuffled) == fingerprint(part) != fingerprint(moved)


def test_an_answer_is_scored_where_its_orders_part() -> None:
    """Orders that share a prefix are compared at the step after it, in its one context:
    ℓ(a) − ℓ(b) is a's task's score there minus b's (what one step's choice says, and what
    carries to other parts); parting at a first task the start model picks, whole orders."""
    ts = plate(3, 3, 4)
    part = Model.linear(HIDDEN).compile(ts)
    rng = np.random.default_rng(6)
    w = rng.normal(size=len(part.spec.layout) + len(STEP_HISTORY))
    a = np.array(random_orders(ts, 1, rng)[0])
    b = a.copy()
    b[[4, 7]] = b[[7, 4]]  # the same first four tasks
    steps = OrderSteps.diverging(part, np.stack([a, b]), STEP_HISTORY, drop_first=True)
    c = step_choices("p", part, a[None, :5], STEP_HISTORY)
    block = c.x[c.starts[-1] :]
    allowed = sorted(set(range(ts.n)) - set(a[:4].tolist()))
    z = block @ w
    ll = steps.log_likelihood(w)
    assert ll[0] - ll[1] == pytest.approx(z[allowed.index(a[4])] - z[allowed.index(a[7])])
    assert steps.steps.steps == 2
    first = np.stack([a, np.roll(a, 1)])
    whole = OrderSteps.diverging(part, first, STEP_HISTORY, drop_first=True, whole=True)
    parted = OrderSteps.diverging(part, first, STEP_HISTORY, drop_first=True)
    assert parted.log_likelihood(w) == pytest.approx(whole.log_likelihood(w))


def test_an_answer_moves_the_order_a_step_model_decodes(tmp_path) -> None:
    """A step model decodes its own likelihood, not the summed scores w·Φ: an answer against
    the order it gives is honoured on that likelihood by an offset of that part's weights
    (`offsets`), and the refitted model gives another order there and, with the file, keeps
    it; the shared weights stay the demos' and every other part's order is unchanged; an
    answer the model already agrees with offsets nothing; the next question is about the
    part's weights as decoded (its offset's posterior stored by the refit)."""
    parts = [plate(s, 3, 4, part_id=f"p{s}") for s in range(3)]
    truth = Model.linear(HIDDEN)
    demos = {ts.part_id: [sequence_part(truth, ts).orders[0].order] for ts in parts}
    model = step_model(parts, demos)
    ts = parts[0]
    own = sequence_part(model, ts).orders[0].order
    other = own[::-1].copy()
    pref = Preference.pick(ts.part_id, other, own)
    updated = update(model, parts, demos, [pref])
    decoding = updated.training["decoding"]
    steps = [e for e in updated.training["preferences"]["escalation"] if e["fit"] != "MaxEnt"]
    assert steps[-1]["step_model"] == {"honoured": 1, "decidable": 1}
    assert decoding["step_weights"] == model.training["decoding"]["step_weights"]
    (offset,) = decoding["step_offsets"].values()
    assert offset["honoured"] == {"factors": 1, "decidable": 1}
    assert any(offset["weights"].values()) and offset["precision"]
    part = updated.compile(ts)
    history = tuple(n for n in decoding["step_weights"] if n in STEP_HISTORY)
    given = offset_weights(decoding, part, decoding["step_weights"])
    w = np.array([given[n] for n in (*part.spec.layout, *history)])
    ll = OrderSteps.diverging(part, np.stack([other, own]), history, False).log_likelihood(w)
    assert ll[0] > ll[1]
    after = sequence_part(updated, ts).orders[0].order
    assert np.array_equal(after, other)  # the order chosen is shown (`answered`)
    for rest in parts[1:]:  # no answer is about them: their orders stay the model's
        assert np.array_equal(
            sequence_part(updated, rest).orders[0].order, sequence_part(model, rest).orders[0].order
        )
    updated.save(tmp_path / "m.json")
    assert np.array_equal(sequence_part(Model.load(tmp_path / "m.json"), ts).orders[0].order, after)
    agreed = update(model, parts, demos, [Preference.pick(ts.part_id, own, other)])
    assert not any(agreed.training["decoding"]["step_offsets"]["p0"]["weights"].values())
    assert np.array_equal(sequence_part(agreed, ts).orders[0].order, own)
    q = ask(updated, ts, "active", seed=0, answered=[(tuple(other), tuple(own))])
    assert not np.array_equal(q.first.order, q.second.order)
    assert np.array_equal(q.first.order, after)  # asked about the order shown
    assert {tuple(q.first.order), tuple(q.second.order)} != {tuple(other), tuple(own)}


def ranker_model(parts, demos) -> Model:
    """A model trained on named features whose decoding is a ranker over them and every
    history feature (as `families` records one), refitted without answers (which stores
    the correction's temperature and prior)."""
    model = train(parts, demos, TrainConfig(features=FEATURES))
    data = list(demo_choices(parts, demos, model.spec, HISTORY_NAMES).values())
    model.training["decoding"] = {
        "policy": "ranker",
        "ranker": {
            "model": fit_ranker(data),
            "features": list(model.spec.names),
            "history": list(HISTORY_NAMES),
        },
    }
    return update(model, parts, demos, [])


def test_an_answer_moves_the_order_a_ranker_decodes(tmp_path) -> None:
    """The ranker is kept as trained and its scores corrected on the answers (`correction`):
    without answers the correction is zero and every order the ranker's; an answer against
    the order it gives is honoured on the corrected likelihood, the refitted model gives
    another order, nearer the chosen one, and keeps it through its file; the next question
    is about the correction (its posterior stored) and not the pair just answered."""
    parts = [plate(s, 3, 4, part_id=f"p{s}") for s in range(3)]
    truth = Model.linear(HIDDEN)
    demos = {ts.part_id: [sequence_part(truth, ts).orders[0].order] for ts in parts}
    model = ranker_model(parts, demos)
    decoding = model.training["decoding"]
    fitted = decoding["ranker_correction"]
    assert min(fitted["temperatures"]) > 0 and not any(fitted["weights"].values())
    columns = RankerColumns.of(decoding["ranker"])
    ts = parts[0]
    own = sequence_part(model, ts).orders[0].order
    assert np.array_equal(own, columns.order(columns.compile(ts), None, None))
    other = own[::-1].copy()
    updated = update(model, parts, demos, [Preference.pick(ts.part_id, other, own)])
    fitted = updated.training["decoding"]["ranker_correction"]
    assert fitted["honoured"] == {"factors": 1, "decidable": 1}
    assert list(fitted["parts"]) == [ts.part_id] and any(fitted["parts"]["p0"]["weights"].values())
    after = sequence_part(updated, ts).orders[0].order
    assert kendall_distance(after, other) < kendall_distance(own, other)
    for rest in parts[1:]:  # no answer is about them: their orders stay the ranker's
        assert np.array_equal(
            sequence_part(updated, rest).orders[0].order, sequence_part(model, rest).orders[0].order
        )
    agreed = update(model, parts, demos, [Preference.pick(ts.part_id, own, other)])
    kept = agreed.training["decoding"]["ranker_correction"]["parts"]["p0"]
    assert not any(kept["weights"].values())  # the ranker already agrees: nothing corrected
    # the part is decoded by the score its answer was judged under, which at c = 0 gives
    # the ranker's own order (its keys still first)
    for part in parts:
        assert np.array_equal(
            sequence_part(agreed, part).orders[0].order, sequence_part(model, part).orders[0].order
        )
    updated.save(tmp_path / "m.json")
    again = Model.load(tmp_path / "m.json")
    assert np.array_equal(sequence_part(again, ts).orders[0].order, after)
    q = ask(again, ts, "active", seed=0, answered=[(tuple(other), tuple(own))])
    assert q.information > 0
    assert {tuple(q.first.order), tuple(q.second.order)} != {tuple(other), tuple(own)}


def test_the_corrected_rankers_temperatures_keep_its_keys_first() -> None:
    """Demo steps whose chosen task fails the key the other passes would put the trees above
    the key; the temperatures keep a key passed worth more than the trees' spread in any
    step, so z at c = 0 orders as the ranker does (`correction`)."""
    blocks = [np.array([[LEVEL, 0.0], [0.0, 5.0]]) for _ in range(20)]
    steps = [Choices.stack("p", blocks, [1] * 20, 2)]
    keys, trees = temperatures(steps)
    assert keys * LEVEL >= KEY_MARGIN * trees * 5.0 * (1 - 1e-9) and trees > 0
    wider = [Choices.stack("q", [np.array([[0.0, 0.0], [0.0, 50.0]])], [0], 2)]
    keys, trees = temperatures(steps, wider)  # a spread of 50 in a step decoded
    assert keys * LEVEL >= KEY_MARGIN * trees * 50.0 * (1 - 1e-9)


def test_the_expected_gain_of_a_question_counts_tasks_put_in_place() -> None:
    """Asking the order shown against another is worth the chance the other wins, the
    expert's order one of the truths and nearer one order than the other by task pairs
    (Mallows), times the tasks it then puts in place; nothing where the truths give its own."""
    own, moved = np.array([0, 1, 2, 3]), np.array([1, 0, 2, 3])  # one pair apart
    win = 1 / (1 + np.exp(-1.0))  # the other one pair nearer the truth: σ(1)
    assert expected_gain(own, moved, np.stack([moved, moved])) == pytest.approx(win * 0.5)
    assert expected_gain(own, moved, np.stack([own, own])) == pytest.approx(-(1 - win) * 0.5)
    assert expected_gain(own, moved, np.zeros((0, 4), dtype=int)) == 0.0
    far = np.array([3, 2, 0, 1])  # nearer `moved` by one pair, no task in place for either
    assert expected_gain(own, moved, far[None], per_pair=50.0) == pytest.approx(0.0)
    sure = expected_gain(own, moved, np.stack([moved, own]), per_pair=50.0)
    assert sure == pytest.approx(0.25)  # won under the first truth alone: half its tasks
