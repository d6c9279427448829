"""The committed stubs are what grpcio-tools generates from the .proto today."""

from __future__ import annotations

from service.grpc.codegen import GEN_DIR, generate


def test_committed_stubs_match_a_fresh_generation(tmp_path):
    fresh = generate(tmp_path)
    assert {p.name for p in fresh} == {"planner_pb2.py", "planner_pb2.pyi", "planner_pb2_grpc.py"}
    for path in fresh:
        committed = GEN_DIR / path.name
        assert committed.read_text() == path.read_text(), (
            f"{committed} is stale: run python -m service.grpc.codegen"
        )
