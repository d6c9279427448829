"""A missing system package skips a test, except where CI requires the packages."""

from __future__ import annotations

import pytest
from systempkgs import REQUIRE_ENV, missing


def test_missing_skips_outside_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(REQUIRE_ENV, "0")
    with pytest.raises(pytest.skip.Exception, match="no nginx"):
        missing("no nginx")


def test_missing_fails_where_ci_requires_the_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(REQUIRE_ENV, "1")
    with pytest.raises(pytest.fail.Exception, match=r"no nginx.*did its install fail"):
        missing("no nginx")
