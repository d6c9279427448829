"""``python -m service.grpc.healthcheck [HOST:PORT]``: exit 0 when the Planner is SERVING.

The container health check: the image needs no separate grpc_health_probe binary.
"""

from __future__ import annotations

import sys

import grpc

from service.grpc.client import PlannerClient


def main(argv: list[str]) -> int:
    address = argv[0] if argv else "127.0.0.1:50051"
    try:
        with PlannerClient(address) as client:
            return 0 if client.healthy("cellseq.v1.PlannerService", timeout=3.0) else 1
    except grpc.RpcError as e:
        print(f"{address}: {e.code().name}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
