"""How many threads torch and a fit's folds use: set in one place, from the cores this process
may run on.

The learner's tensors are small (one per layer of a part's lattice), so a second thread seldom
helps, and on a busy machine its barrier waits made a pass 10–100× slower (docs/sequencing.md,
"Torch threads"). So each concurrent job gets half of its share of the cores, at least one;
``$CELLSEQ_TORCH_THREADS`` overrides that for every job. Setting the count does not import
torch: decoding a linear model never loads it, and `sequencing.trainable`, which a fit and an
MLP model load torch through, applies the count when it does.

A fit's folds are another matter: each is seconds of numpy, SciPy and LightGBM work, whose
large array operations and tree training release the GIL, with no barrier per operation, so
``fold_map`` runs them on the job's whole share of the cores.
"""

from __future__ import annotations

import contextvars
import os
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

THREADS_ENV = "CELLSEQ_TORCH_THREADS"
_requested: list[int] = []  # the count `set_torch_threads` last asked for, if it was called
_jobs: list[int] = []  # the concurrent jobs it was told of
# Set in a fold's thread: a fold_map within it runs on that thread (its cores are taken).
_IN_FOLD: contextvars.ContextVar[bool] = contextvars.ContextVar("in_fold", default=False)
T = TypeVar("T")
R = TypeVar("R")


def _cores() -> int:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return cores or 1


def torch_threads(jobs: int = 1) -> int:
    """Threads for each of ``jobs`` concurrent torch jobs: the environment's, else half a share."""
    value = os.environ.get(THREADS_ENV, "").strip()
    if value:
        if not (value.isascii() and value.isdigit()) or not 1 <= int(value) <= 1024:
            raise ValueError(f"{THREADS_ENV}={value!r}: expected a whole number from 1 to 1024")
        return int(value)
    return max(1, _cores() // (2 * max(1, jobs)))


def set_torch_threads(jobs: int = 1) -> int:
    """Set torch's intra-op threads for this process (see `torch_threads`): now if torch is
    loaded, else when it is (`apply_torch_threads`); returns the count."""
    threads = torch_threads(jobs)
    _requested[:] = [threads]
    _jobs[:] = [max(1, jobs)]
    if "torch" in sys.modules:
        apply_torch_threads()
    return threads


def apply_torch_threads() -> None:
    """Give torch the count `set_torch_threads` asked for, if it was called."""
    if _requested:
        import torch

        torch.set_num_threads(_requested[0])


def fold_threads() -> int:
    """Threads for a fit's folds: the cores over the concurrent jobs `set_torch_threads` was
    told of (one job when it was not called), at least one; one within a fold's thread."""
    if _IN_FOLD.get():
        return 1
    return max(1, _cores() // (_jobs[0] if _jobs else 1))


def _in_fold(fn: Callable[[T], R], item: T) -> R:
    _IN_FOLD.set(True)  # in this call's own copy of the context
    return fn(item)


def fold_map(
    fn: Callable[[T], R], items: Iterable[T], done: Callable[[int], None] | None = None
) -> list[R]:
    """[fn(item) for item in items], on `fold_threads` threads: each call in a copy of the
    caller's context (its caches, `selection.cached_steps`), BLAS at one thread meanwhile
    (its setting is the process's: set here, not by each thread); ``done(i)`` in the
    caller's thread as the i-th result is in, in order. fn must not depend on the order of
    the calls. Within a fold's thread, fold_map runs its calls there, one after another."""
    todo = list(items)
    threads = min(fold_threads(), len(todo))
    if threads <= 1:
        out = []
        for i, item in enumerate(todo):
            out.append(fn(item))
            if done is not None:
                done(i)
        return out
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(threads) as pool:
        futures = [pool.submit(contextvars.copy_context().run, _in_fold, fn, item) for item in todo]
        out = []
        for i, future in enumerate(futures):
            out.append(future.result())
            if done is not None:
                done(i)
        return out
