"""How many threads torch uses: set in one place, from the cores this process may run on.

The learner's tensors are small (one per layer of a part's lattice), so a second thread seldom
helps, and on a busy machine its barrier waits made a pass 10–100× slower (docs/sequencing.md,
"Torch threads"). So each concurrent job gets half of its share of the cores, at least one;
``$CELLSEQ_TORCH_THREADS`` overrides that for every job. Setting the count does not import
torch: decoding a linear model never loads it, and `sequencing.trainable`, which a fit and an
MLP model load torch through, applies the count when it does.
"""

from __future__ import annotations

import os
import sys

THREADS_ENV = "CELLSEQ_TORCH_THREADS"
_requested: list[int] = []  # the count `set_torch_threads` last asked for, if it was called


def torch_threads(jobs: int = 1) -> int:
    """Threads for each of ``jobs`` concurrent torch jobs: the environment's, else half a share."""
    value = os.environ.get(THREADS_ENV, "").strip()
    if value:
        if not (value.isascii() and value.isdigit()) or not 1 <= int(value) <= 1024:
            raise ValueError(f"{THREADS_ENV}={value!r}: expected a whole number from 1 to 1024")
        return int(value)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // (2 * max(1, jobs)))


def set_torch_threads(jobs: int = 1) -> int:
    """Set torch's intra-op threads for this process (see `torch_threads`): now if torch is
    loaded, else when it is (`apply_torch_threads`); returns the count."""
    threads = torch_threads(jobs)
    _requested[:] = [threads]
    if "torch" in sys.modules:
        apply_torch_threads()
    return threads


def apply_torch_threads() -> None:
    """Give torch the count `set_torch_threads` asked for, if it was called."""
    if _requested:
        import torch

        torch.set_num_threads(_requested[0])
