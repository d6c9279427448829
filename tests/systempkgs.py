"""What a test does when a system package it starts for real is missing.

Elsewhere it skips with the reason. In CI (``CELLSEQ_REQUIRE_SYSTEM=1``, which the Makefile sets
when ``$CI`` is) it fails instead: `make test` installs those packages (the Makefile's
DEBIAN_PACKAGES), so a missing one means its install failed, and the run must not pass with
the tests that need it unrun.
"""

from __future__ import annotations

import os
from typing import NoReturn

import pytest

REQUIRE_ENV = "CELLSEQ_REQUIRE_SYSTEM"


def missing(reason: str) -> NoReturn:
    """Skip for ``reason``, or fail where the environment requires the system packages."""
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(f"{reason} ({REQUIRE_ENV}=1: make test installs it; did its install fail?)")
    pytest.skip(reason)
