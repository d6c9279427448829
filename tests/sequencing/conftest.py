"""Fixtures for the sequencing tests; shared helpers live in seqtest.py."""

from __future__ import annotations

import numpy as np
import pytest

from sequencing.threads import set_torch_threads

# The machine is shared with other work; one thread keeps timings and load predictable
# (a second torch thread mostly adds barrier waits on these small per-layer tensors).
set_torch_threads()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
