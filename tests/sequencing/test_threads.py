"""Fold threads: results in order, and a fold_map within a fold's thread stays on it."""

from __future__ import annotations

import threading

import pytest

from sequencing import threads


def test_a_fold_map_within_a_fold_runs_on_the_folds_thread(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(threads, "_cores", lambda: 2)

    def outer(i: int) -> tuple[int, int, list[tuple[int, int]]]:
        here = threading.get_ident()
        inner = threads.fold_map(lambda j: (i * 10 + j, threading.get_ident()), range(3))
        return threads.fold_threads(), here, inner

    done: list[int] = []
    results = threads.fold_map(outer, range(4), done.append)
    assert done == [0, 1, 2, 3]
    assert threads.fold_threads() == 2  # the caller's context is not a fold's
    for i, (inside, here, inner) in enumerate(results):
        assert inside == 1
        assert [v for v, _ in inner] == [i * 10, i * 10 + 1, i * 10 + 2]
        assert {t for _, t in inner} == {here}
    assert len({here for _, here, _ in results} - {threading.get_ident()}) >= 1
