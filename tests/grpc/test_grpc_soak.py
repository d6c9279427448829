"""8 concurrent clients on a server of two workers and a queue of eight: every call answers
OK, the three kinds of call side by side (client k starts with kind k mod 3), for
``CELLSEQ_SOAK_SECONDS``: 15 s by default (`make test`), a minute in `make soak`
(``pytest -m "not soak"`` leaves it out)."""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from grpctest import GOAL, HOME, inline_cell, part_path, running, small_part, ur5

from sequencing import Model
from service.grpc.gen import planner_pb2 as pb

CLIENTS = 8
SECONDS = float(os.environ.get("CELLSEQ_SOAK_SECONDS", "15"))


@pytest.mark.soak
def test_eight_clients_under_sustained_load_get_no_errors(tmp_path):
    Model.linear({"travel": -5.0, "tool_change": -3.0}).save(tmp_path / "model.json")
    calls = [
        lambda c: c.plan_motion(pb.PlanMotionRequest(cell=ur5(), start=HOME, goal=GOAL), 60),
        lambda c: c.plan_sequence(
            pb.PlanSequenceRequest(part=part_path(), model=pb.ModelSource(path="model.json")),
            60,
        ),
        lambda c: c.final_plan(pb.PlanCellRequest(cell=inline_cell(small_part(2))), 120),
    ]
    with running(workers=2, queue_size=CLIENTS, models=tmp_path) as (server, client):
        end = time.monotonic() + SECONDS

        def loop(k: int) -> list[str]:
            codes = []
            while time.monotonic() < end:
                reply = calls[(k + len(codes)) % len(calls)](client)
                codes.append(pb.ResultCode.Name(getattr(reply, "result_code", 0)))
            return codes

        with ThreadPoolExecutor(CLIENTS) as pool:
            results = [c for codes in pool.map(loop, range(CLIENTS)) for c in codes]
        assert server.pool.stats().rejected == 0 and server.pool.stats().terminated == 0
    assert len(results) >= CLIENTS and set(results) == {"RESULT_CODE_SUCCESS"}, results
