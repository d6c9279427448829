"""TaskSet validation: bad inputs fail with an error naming the field."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sequencing.simulate.synthetic import random_plate
from sequencing.tasks import TaskSet, TaskSetError, check_order, schedulable


def _fields(n: int = 4) -> dict:
    rng = np.random.default_rng(0)
    return dict(
        part_id="p",
        ids=tuple(f"t{i}" for i in range(n)),
        positions=rng.normal(size=(n, 3)),
        normals=np.tile([0.0, 0.0, 1.0], (n, 1)),
        tools=("a",) * n,
        kinds=("drill",) * n,
        adjacency=np.zeros((n, n), dtype=bool),
        precedence=np.zeros((n, n), dtype=bool),
        attributes={"diameter": np.arange(n, dtype=float)},
    )


def test_valid_taskset_is_read_only():
    ts = TaskSet(**_fields())
    assert ts.n == 4
    with pytest.raises(ValueError):
        ts.positions[0, 0] = 1.0


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("positions", np.zeros((4, 2)), "positions"),
        ("normals", np.ones((4, 3)), "normals"),
        ("normals", np.tile([0.0, 0.0, 1.01], (4, 1)), "normals"),
        ("tools", ("a",) * 3, "tools"),
        ("kinds", ("drill", "drill", "", "drill"), "kinds"),
        ("adjacency", np.triu(np.ones((4, 4), dtype=bool), 1), "adjacency"),
        ("precedence", np.zeros((3, 3), dtype=bool), "precedence"),
        ("attributes", {"diameter": np.zeros(5)}, "attributes['diameter']"),
        ("joint_cost", -np.ones((4, 4)), "joint_cost"),
        ("reachable", np.ones(3, dtype=bool), "reachable"),
        ("ids", ("t0", "t0", "t1", "t2"), "ids"),
        ("positions", np.full((4, 3), np.nan), "positions"),
    ],
)
def test_bad_field_is_named(field, value, message):
    fields = _fields()
    fields[field] = value
    with pytest.raises(TaskSetError, match=re.escape(f"field '{message}'")):
        TaskSet(**fields)


def test_cyclic_precedence_is_rejected():
    fields = _fields()
    prec = np.zeros((4, 4), dtype=bool)
    prec[0, 1] = prec[1, 2] = prec[2, 0] = True
    fields["precedence"] = prec
    with pytest.raises(TaskSetError, match="'precedence': contains a cycle"):
        TaskSet(**fields)


def test_demo_must_be_a_precedence_respecting_permutation():
    fields = _fields()
    prec = np.zeros((4, 4), dtype=bool)
    prec[2, 0] = True
    fields["precedence"] = prec
    ts = TaskSet(**fields)
    assert check_order(ts, [2, 0, 1, 3]).tolist() == [2, 0, 1, 3]
    with pytest.raises(TaskSetError, match="'sequence': is not a permutation"):
        check_order(ts, [2, 0, 1, 1])
    with pytest.raises(TaskSetError, match="'sequence': is not a permutation"):
        check_order(ts, [2, 0, 1])
    with pytest.raises(TaskSetError, match="'sequence': breaks precedence: 't2' must come"):
        check_order(ts, [0, 2, 1, 3])
    with pytest.raises(TaskSetError, match="unknown task ids"):
        ts.index_of(["t0", "zz"])


def test_unreachable_tasks_and_their_successors_are_not_schedulable():
    fields = _fields()
    prec = np.zeros((4, 4), dtype=bool)
    prec[1, 3] = True
    fields["precedence"] = prec
    fields["reachable"] = np.array([True, False, True, True])
    ts = TaskSet(**fields)
    assert schedulable(ts).tolist() == [True, False, True, False]
    assert check_order(ts, [2, 0]).tolist() == [2, 0]
    with pytest.raises(TaskSetError, match="'sequence'"):
        check_order(ts, [2, 0, 3])


def test_synthetic_plates_are_valid_and_vary_in_size(rng):
    plates = [random_plate(rng, 3, 4, precedence_edges=3) for _ in range(5)]
    spans = [np.ptp(p.positions, axis=0).max() for p in plates]
    assert max(spans) / min(spans) > 1.5
    assert all(p.adjacency.sum() == 2 * (3 * 3 + 2 * 4) for p in plates)


def test_rounded_normals_are_accepted_and_normalised():
    fields = _fields()
    fields["normals"] = np.tile([0.7071, 0.0, 0.7071], (4, 1))
    ts = TaskSet(**fields)
    np.testing.assert_allclose(np.linalg.norm(ts.normals, axis=1), 1.0, atol=1e-15)
