"""Stubs generated from ``service/proto`` by ``python -m service.grpc.codegen`` (committed)."""
