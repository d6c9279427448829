"""The gRPC planning service: generated stubs (``gen``), worker pool, servicer, server, client."""
