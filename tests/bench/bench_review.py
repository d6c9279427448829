"""The expert loop's latencies: what an engineer waits for on the review page and through
the gRPC SubmitPreference, on the shipped 16-hole plates (plate-b and plate-h, all their
shipped demos, a model trained on them) and on the same plates cut to 10 tasks.

Per round: the page with a new question (the ask), the page again (cached), storing an
answer, the refit (MaxEnt with the preferences, features kept) and the refit stored as a new
version; then SubmitPreference through a one-worker server, storing only and with
`model_ref` (store, refit, store the version, ask the next question). Medians of the rounds.
The page is served by Flask's test client (no socket: loopback adds under a millisecond).

    .venv/bin/python tests/bench/bench_review.py [--rounds 3] [--no-write]  (docs/benchmarks/review.md)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml
from report import stamp, write_section

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "grpc"))
CELLS = ROOT / "robots" / "cells"
PARTS = ("plate-b", "plate-h")
SECTION = "review"
MODULES = (
    "service/web/review",
    "service/learning/feedback.py",
    "service/learning/training.py",
    "service/grpc/feedbackjobs.py",
    "service/store/preferences.py",
    "service/store/modelstore.py",
    "sequencing",
)
REFIT = "refit + store the version"
LOOP = ("page, new question", "store an answer", REFIT)  # one answer's round trip on the page


def family(folder: Path, tasks: int | None, per_part: int) -> tuple[list[Path], Path]:
    """The two plates (cut to their first `tasks`) and `per_part` shipped demos of each."""
    kept: dict[str, list[str]] = {}
    files = []
    for part_id in PARTS:
        doc = yaml.safe_load((CELLS / "parts" / "plates" / f"{part_id}.yaml").read_text())
        doc["tasks"] = doc["tasks"][:tasks] if tasks else doc["tasks"]
        kept[part_id] = [t["id"] for t in doc["tasks"]]
        for t in doc["tasks"]:
            for relation in ("neighbors", "after"):
                t[relation] = [n for n in t.get(relation, []) if n in kept[part_id]]
        files.append(folder / f"{part_id}.yaml")
        files[-1].write_text(yaml.safe_dump(doc))
    demos = folder / "demos.jsonl"
    taken = dict.fromkeys(kept, 0)
    with demos.open("w") as out:
        for line in (CELLS / "demos" / "plates.jsonl").read_text().splitlines():
            demo = json.loads(line)
            if demo["part"] in kept and taken[demo["part"]] < per_part:
                taken[demo["part"]] += 1
                demo["sequence"] = [t for t in demo["sequence"] if t in kept[demo["part"]]]
                out.write(json.dumps(demo) + "\n")
    return files, demos


def measure(tasks: int | None, per_part: int, rounds: int) -> dict[str, float]:
    from sequencing import TrainConfig
    from sequencing.threads import set_torch_threads
    from service.grpc.gen import planner_pb2 as pb
    from service.learning.training import train_model
    from service.store import (
        get_part,
        load_model,
        load_training_data,
        open_store,
        save_model,
    )
    from service.store.ingest import ingest
    from service.store.parts import get_part_with_geometry
    from service.web.review.app import create_app
    from service.web.review.drawing import PartPlan
    from service.web.review.session import ReviewSession

    set_torch_threads()
    times: dict[str, list[float]] = {}

    def took(name: str, began: float) -> None:
        times.setdefault(name, []).append(time.perf_counter() - began)

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        parts, demos = family(folder, tasks, per_part)
        url = f"sqlite:///{folder / 'cellseq.db'}"
        store = open_store(url)
        ingest(store, demos, parts)
        data = load_training_data(store)
        train_model(data, TrainConfig(features=("travel",)), False)  # warm: first-call costs
        began = time.perf_counter()
        save_model(store, train_model(data, TrainConfig(), False), "plates", data.summary)
        took("train (features chosen)", began)
        part = get_part(store, "plate-b")
        session = ReviewSession(
            store,
            part,
            PartPlan.of(get_part_with_geometry(store, "plate-b")),
            load_model(store, "plates"),
            "plates@1",
            "plates",
        )
        client = create_app(session).test_client()
        for k in range(rounds):
            began = time.perf_counter()
            assert client.get("/").status_code == 200
            took("page, new question", began)
            began = time.perf_counter()
            assert client.get("/").status_code == 200
            took("page again", began)
            orders = [o["order"] for o in client.get("/api/question").get_json()["orders"]]
            answer = {"orders": orders, "ranking": [k % 2], "reviewer": "bench"}
            began = time.perf_counter()
            assert client.post("/api/answers", json=answer).status_code == 201
            took("store an answer", began)
            began = time.perf_counter()
            assert client.post("/api/update", json={}).get_json()["stored"]
            took("refit + store the version", began)
        store.close()

        from grpctest import running

        os.environ["CELLSEQ_DB"] = url
        with running(workers=1, queue_size=2) as (_, grpc_client):
            tasks_of = [t.id for t in part.tasks]
            for k in range(rounds):
                for refit in (False, True):
                    request = pb.SubmitPreferenceRequest(
                        part_id="plate-b",
                        orders=[
                            pb.TaskOrder(task_ids=tasks_of),
                            pb.TaskOrder(task_ids=tasks_of[k + 1 :] + tasks_of[: k + 1]),
                        ],
                        ranking=[int(refit)],
                        reviewer="bench",
                        model_ref="plates" if refit else "",
                    )
                    began = time.perf_counter()
                    grpc_client.stub.SubmitPreference(request, timeout=600)
                    name = "SubmitPreference, " + ("with model_ref" if refit else "store only")
                    took(name, began)
    return {name: statistics.median(values) for name, values in times.items()}


def reading(small: dict, few: dict, many: dict) -> list[str]:
    """What the figures say about the wait after an answer, computed from them."""
    loop = sum(small[step] for step in LOOP)
    by_size, by_data = few[REFIT] / small[REFIT], many[REFIT] / few[REFIT]
    train = "train (features chosen)"
    return [
        f"The review tests cut the plates to 10 tasks, where an answer's round trip (a new "
        f"question, the answer stored, the refit) takes {loop:.2f} s. The refit takes "
        f"{by_size:.1f}× as long on the 16-task plates as on the 10-task cut (two demos each) "
        f"and {by_data:.1f}× as long with twenty demos as with two (16 tasks): "
        f"{small[REFIT]:.2f}, {few[REFIT]:.2f} and {many[REFIT]:.2f} s (training those "
        f"models: {small[train]:.2f}, {few[train]:.2f} and {many[train]:.2f} s).",
        "SubmitPreference with `model_ref` adds the next question (an ask) to the refit.",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    sizes = {
        "10 tasks, 2 demos each": (10, 2),
        "16 tasks, 2 demos each": (None, 2),
        "16 tasks, 20 demos each": (None, 20),
    }
    found = {label: measure(n, d, args.rounds) for label, (n, d) in sizes.items()}
    names = list(next(iter(found.values())))
    lines = [
        "## The expert loop (review page, SubmitPreference)",
        "",
        stamp(SECTION, MODULES) + f" Load average before: {load:.1f}.",
        "",
        "plate-b and plate-h (cut to their first 10 tasks, as the review tests do, or whole) "
        "with the first of their shipped demos (2 or 20 each), a linear model trained on them "
        "(features chosen); "
        "seconds, median of the rounds, and the ratio of the 16-task columns to the 10-task one.",
        "",
        "| step | " + " | ".join(sizes) + " | ratios |",
        "|---|" + "---|" * (len(sizes) + 1),
    ]
    for name in names:
        small, *large = (found[label][name] for label in sizes)
        ratios = " / ".join(f"{x / small:.1f}" for x in large)
        figures = " | ".join(f"{found[label][name]:.3f}" for label in sizes)
        lines.append(f"| {name} | {figures} | {ratios} |")
    lines += ["", *reading(*found.values())]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section(SECTION, text)


if __name__ == "__main__":
    main()
