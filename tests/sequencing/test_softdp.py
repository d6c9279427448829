"""Exact MaxEnt pass over the subset lattice against brute-force enumeration of all orders."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from seqtest import HIDDEN, feasible_orders, order_totals

from sequencing.features import FeatureSpec, compile_part
from sequencing.lattice import LatticeTooLarge, build_lattice
from sequencing.rollout import order_features
from sequencing.simulate.synthetic import random_plate
from sequencing.softdp import (
    backward,
    best_order,
    compile_exact,
    log_partition,
    next_task_values,
    sample_orders,
)
from sequencing.trainable import DTYPE, MLPReward, TorchLinear

SPEC = FeatureSpec((*HIDDEN, "nbr_done_count", "attr_change:diameter", "attr:curvature"))


def _linear(rng, scale=1.0):
    reward = TorchLinear(len(SPEC.pair_names), len(SPEC.set_names))
    reward.set_weights(torch.tensor(rng.normal(size=len(SPEC.layout)) * 3 * scale, dtype=DTYPE))
    return reward


def _cases(rng):
    """(taskset) with and without precedence and with a reachability mask, N ≤ 8."""
    plain = random_plate(rng, 2, 4)
    ordered = random_plate(rng, 2, 4, precedence_edges=4)
    masked = dataclasses.replace(
        random_plate(rng, 2, 4, precedence_edges=2),
        reachable=np.array([True, True, False, True, True, True, True, True]),
    )
    return {"plain": plain, "precedence": ordered, "reachability": masked}


@pytest.mark.parametrize("case", ["plain", "precedence", "reachability"])
def test_log_partition_equals_brute_force(case, rng):
    ts = _cases(rng)[case]
    part = compile_part(ts, SPEC)
    ex = compile_exact(part)
    orders = feasible_orders(ts)
    for reward in (_linear(rng), MLPReward(len(SPEC.pair_names), len(SPEC.set_names), 8, 3)):
        with torch.no_grad():
            brute = torch.logsumexp(order_totals(part, reward, orders), dim=0)
            assert abs(float(log_partition(reward, ex)) - float(brute)) < 1e-9
            assert abs(float(backward(reward, ex)[0][0, 0]) - float(brute)) < 1e-9


def test_precedence_and_mask_reduce_the_number_of_orders(rng):
    cases = _cases(rng)
    counts = {name: len(feasible_orders(ts)) for name, ts in cases.items()}
    assert counts["plain"] == 40320
    assert counts["precedence"] < 40320 and counts["reachability"] <= 5040
    zero = TorchLinear(len(SPEC.pair_names), len(SPEC.set_names))
    for name, ts in cases.items():
        with torch.no_grad():
            log_z = float(log_partition(zero, compile_exact(compile_part(ts, SPEC))))
        assert abs(log_z - np.log(counts[name])) < 1e-9


def test_gradient_equals_finite_differences(rng):
    ts = random_plate(rng, 2, 4, precedence_edges=2)
    ex = compile_exact(compile_part(ts, SPEC))
    reward = _linear(rng)
    log_partition(reward, ex).backward()
    analytic = torch.cat([reward.w_pair.grad, reward.w_set.grad]).numpy()
    base = reward.weights.detach().clone()
    eps = 1e-6
    numeric = np.empty_like(analytic)
    for i in range(len(base)):
        values = []
        for sign in (1, -1):
            shifted = base.clone()
            shifted[i] += sign * eps
            reward.set_weights(shifted)
            with torch.no_grad():
                values.append(float(log_partition(reward, ex)))
        numeric[i] = (values[0] - values[1]) / (2 * eps)
    np.testing.assert_allclose(analytic, numeric, atol=1e-7)


def test_mlp_gradient_equals_finite_differences(rng):
    ts = random_plate(rng, 2, 3, precedence_edges=1)
    ex = compile_exact(compile_part(ts, SPEC))
    reward = MLPReward(len(SPEC.pair_names), len(SPEC.set_names), 4, seed=7)
    log_partition(reward, ex).backward()
    eps = 1e-6
    for param in (reward.w1_pair, reward.b1, reward.w2):
        flat = param.data.view(-1)
        for i in range(0, flat.numel(), max(1, flat.numel() // 5)):
            values = []
            for sign in (1, -1):
                flat[i] += sign * eps
                with torch.no_grad():
                    values.append(float(log_partition(reward, ex)))
                flat[i] -= sign * eps
            numeric = (values[0] - values[1]) / (2 * eps)
            assert abs(param.grad.view(-1)[i].item() - numeric) < 1e-7


def test_gradient_is_expected_feature_count(rng):
    """∂ log Z / ∂w = E_P[Φ(τ)] over the enumerated orders, to 1e-9."""
    ts = random_plate(rng, 2, 3, precedence_edges=1)
    part = compile_part(ts, SPEC)
    reward = _linear(rng)
    log_partition(reward, compile_exact(part)).backward()
    analytic = torch.cat([reward.w_pair.grad, reward.w_set.grad]).numpy()
    orders = feasible_orders(ts)
    with torch.no_grad():
        probs = torch.softmax(order_totals(part, reward, orders), dim=0).numpy()
    pair, set_ = order_features(part, orders)
    counts = np.concatenate([pair.sum(axis=1), set_.sum(axis=1)], axis=1)
    np.testing.assert_allclose(analytic, probs @ counts, atol=1e-9)


def test_best_order_is_the_brute_force_argmax(rng):
    for ts in _cases(rng).values():
        part = compile_part(ts, SPEC)
        reward = _linear(rng)
        order, score = best_order(reward, compile_exact(part))
        orders = feasible_orders(ts)
        with torch.no_grad():
            totals = order_totals(part, reward, orders).numpy()
        assert abs(score - totals.max()) < 1e-9
        assert order.tolist() == orders[int(np.argmax(totals))].tolist()


def test_samples_follow_the_maxent_distribution(rng):
    ts = random_plate(rng, 2, 3, precedence_edges=2)
    part = compile_part(ts, SPEC)
    reward = _linear(rng, scale=0.5)
    orders = feasible_orders(ts)
    with torch.no_grad():
        probs = torch.softmax(order_totals(part, reward, orders), dim=0).numpy()
    draws = sample_orders(reward, compile_exact(part), 20000, rng)
    index = {tuple(o): i for i, o in enumerate(orders.tolist())}
    freq = np.bincount([index[tuple(d)] for d in draws.tolist()], minlength=len(orders)) / 20000
    top = np.argsort(-probs)[:10]
    tolerance = 4 * np.sqrt(probs[top] * (1 - probs[top]) / 20000) + 1e-3
    assert np.all(np.abs(freq[top] - probs[top]) <= tolerance)


def test_soft_q_values_give_the_exact_next_task_probabilities(rng):
    ts = random_plate(rng, 2, 3, precedence_edges=1)
    part = compile_part(ts, SPEC)
    reward = _linear(rng)
    ex = compile_exact(part)
    orders = feasible_orders(ts)
    with torch.no_grad():
        probs = torch.softmax(order_totals(part, reward, orders), dim=0).numpy()
    q = next_task_values(reward, ex, orders[:1])[0, 0]
    first = np.array([probs[orders[:, 0] == a].sum() for a in range(ts.n)])
    np.testing.assert_allclose(np.exp(q - np.logaddexp.reduce(q)), first, atol=1e-12)


def test_large_rewards_give_finite_values_and_gradients(rng):
    ts = random_plate(rng, 3, 4, precedence_edges=3)
    part = compile_part(ts, SPEC)
    ex = compile_exact(part)
    reward = _linear(rng, scale=1000.0)
    log_z = log_partition(reward, ex)
    log_z.backward()
    assert torch.isfinite(log_z.detach())
    assert torch.isfinite(reward.w_pair.grad).all() and torch.isfinite(reward.w_set.grad).all()
    order, score = best_order(reward, ex)
    # at this scale the distribution is concentrated: log Z is within log(N!) of the max
    assert score <= float(log_z.detach()) <= score + np.log(float(np.prod(np.arange(1, 13))))
    assert np.isfinite(next_task_values(reward, ex, order[None])).any()


@pytest.mark.parametrize("edges", [0, 3, 8])
def test_a_lattice_too_large_is_refused_as_building_it_would(edges, rng):
    """Independent precedence groups multiply their set counts, so a lattice far too large is
    refused before it is built; the limit itself is where building it would stop."""
    ts = random_plate(rng, 3, 4, precedence_edges=edges)
    part = compile_part(ts, FeatureSpec(("travel",)))
    size = sum(len(m) for m in build_lattice(part, 10**6).masks)
    assert build_lattice(part, size).masks  # exactly at the limit: built
    with pytest.raises(LatticeTooLarge):
        build_lattice(part, size - 1)


def test_features_batched_across_layers_equal_one_layer_at_a_time(rng, monkeypatch):
    """compile_exact joins small layers into one set_features call (FEATURE_BATCH); a window
    with a task after it, and a whole part, must get the features layer by layer would."""
    import sequencing.softdp as softdp

    ts = random_plate(rng, 3, 4, precedence_edges=3)
    part = compile_part(ts, SPEC)
    tasks = np.zeros(part.n, dtype=bool)
    tasks[[1, 2, 5, 6, 9]] = True
    base = part.empty(1).extend(np.zeros(1, dtype=np.int64), np.array([0]), part)
    cases = [{}, {"base": base, "tasks": tasks, "prev": 0, "next_": 3}]
    batched = [compile_exact(part, **kw) for kw in cases]
    monkeypatch.setattr(softdp, "FEATURE_BATCH", 1)
    for kw, joined in zip(cases, batched, strict=True):
        alone = compile_exact(part, **kw)
        assert len(alone.sets) == len(joined.sets)
        for a, b in zip(alone.sets, joined.sets, strict=True):
            np.testing.assert_array_equal(a, b)
        if alone.next_step is not None:
            assert joined.next_step is not None
            for a, b in zip(alone.next_step, joined.next_step, strict=True):
                np.testing.assert_array_equal(a, b)
