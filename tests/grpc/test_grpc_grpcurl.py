"""grpcurl, the tool docs/api.md shows, lists and describes the service through reflection."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

GRPCURL = "github.com/fullstorydev/grpcurl/cmd/grpcurl@v1.9.4"
BIN = Path.home() / ".cache" / "cellseq" / "bin"


def grpcurl() -> str:
    """grpcurl from the PATH, or built once with Go (the module proxy is reachable)."""
    found = shutil.which("grpcurl") or shutil.which("grpcurl", path=str(BIN))
    if found:
        return found
    if shutil.which("go") is None:
        pytest.skip("grpcurl is not installed and there is no Go toolchain to build it")
    BIN.mkdir(parents=True, exist_ok=True)
    build = subprocess.run(
        ["go", "install", GRPCURL],
        env={**os.environ, "GOBIN": str(BIN)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    if build.returncode != 0:
        pytest.skip(f"could not build grpcurl: {build.stderr.strip()[-300:]}")
    return str(BIN / "grpcurl")


def test_grpcurl_lists_and_describes_the_service(shipped_server) -> None:
    tool = grpcurl()
    address = f"127.0.0.1:{shipped_server[0].port}"
    listed = subprocess.run(
        [tool, "-plaintext", address, "list"], capture_output=True, text=True, timeout=60
    )
    assert listed.returncode == 0, listed.stderr
    services = {"cellseq.v1.PlannerService", "google.longrunning.Operations"}
    assert services | {"grpc.health.v1.Health"} <= set(listed.stdout.split())
    described = subprocess.run(
        [tool, "-plaintext", address, "describe", "cellseq.v1.PlannerService"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert described.returncode == 0, described.stderr
    for rpc in (
        "IngestDemos",
        "Train",
        "ListModels",
        "PlanSequence",
        "PlanMotion",
        "PlanCell",
        "StartPlanCell",
        "Validate",
    ):
        assert f"rpc {rpc} " in described.stdout
    assert "returns ( stream .cellseq.v1.PlanCellResponse )" in described.stdout
    train = "rpc Train ( .cellseq.v1.TrainRequest ) returns ( .google.longrunning.Operation )"
    assert train in described.stdout
