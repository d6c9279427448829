"""`cellseq train`, `cellseq sequence` and `cellseq plan --order learned` from files."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from robots import EXAMPLE_CELLS as CELLS
from service.cli.app import app

sys.path.insert(0, str(Path(__file__).parent / "bench"))
from smallplates import write_small_plates

runner = CliRunner()
PLATES = CELLS / "parts" / "plates"
DEMOS = CELLS / "demos"


@pytest.fixture(scope="module")
def small_family(tmp_path_factory) -> tuple[Path, Path]:
    """Two 16-hole plates and four of their shipped demos each: exact lattice, quick folds."""
    folder = tmp_path_factory.mktemp("family")
    parts = folder / "parts"
    parts.mkdir()
    for pid in ("plate-b", "plate-h"):
        (parts / f"{pid}.yaml").write_text((PLATES / f"{pid}.yaml").read_text())
    lines = [
        line
        for pid in ("plate-b", "plate-h")
        for line in [
            x
            for x in (DEMOS / "plates.jsonl").read_text().splitlines()
            if json.loads(x)["part"] == pid
        ][:4]
    ]
    demos = folder / "demos.jsonl"
    demos.write_text("\n".join(lines) + "\n")
    return parts, demos


@pytest.fixture(scope="module")
def cut_family(tmp_path_factory) -> tuple[Path, Path]:
    """plate-b and plate-h cut to their first 10 holes, four demos each cut alike
    (tests/bench/smallplates.py): for the tests of the store's commands, not of the learner."""
    folder = tmp_path_factory.mktemp("cut")
    write_small_plates(folder, tasks=10, demos_each=4)
    return folder, folder / "demos.jsonl"


@pytest.fixture(scope="module")
def model_file(small_family, tmp_path_factory) -> Path:
    parts, demos = small_family
    out = tmp_path_factory.mktemp("model") / "model.json"
    result = runner.invoke(
        app, ["train", "--demos", str(demos), "--parts", str(parts), "--out", str(out), "--json"]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    weights = report["reward"]["weights"]
    assert set(weights) == set(report["features"]) and weights, report
    # the reward's features, and the step model's history features beside them
    assert len(weights) <= report["selection"]["chosen"] <= report["selection"]["candidates"]
    stages = [line.split("] ", 1)[1] for line in result.stderr.splitlines()]
    assert stages[0].startswith("L1 path (") and "cross-validation (1)" in stages, stages
    decoding = report["decoding"]
    assert decoding["policy"] in ("plan", "steps", "ranker")
    assert {"plan", "steps"} <= set(decoding["demo_accuracy"])
    cv = report["cross_validation"]
    assert cv["folds"] == 2 and cv["demos"] == 8
    methods = cv["methods"]
    assert set(methods) == {"learned", "nearest_neighbour", "conditional_logit"}
    assert (
        methods["learned"]["next_task_accuracy"]
        > methods["nearest_neighbour"]["next_task_accuracy"]
    ), methods
    stored = json.loads(out.read_text())["training"]
    assert stored["cross_validation"] == cv
    assert stored["selection"]["chosen"] == report["selection"]["chosen"]
    return out


def test_named_features_and_the_mlp_reward_train_and_report(small_family, tmp_path) -> None:
    parts, demos = small_family
    common = ["train", "--demos", str(demos), "--parts", str(parts), "--no-cv", "--json"]
    named = runner.invoke(
        app, [*common, "--out", str(tmp_path / "n.json"), "--features", "travel,tool_change"]
    )
    assert named.exit_code == 0, named.output
    report = json.loads(named.stdout)
    assert report["reward"]["weights"]["travel"] < 0 and report["selection"] is None
    assert report["decoding"] == {"policy": "plan", "demo_accuracy": None}  # no step model
    assert named.stderr.strip(), "progress on stderr"  # (a line a stage: not a terminal)
    mlp = runner.invoke(
        app,
        [
            *common,
            *("--out", str(tmp_path / "m.json"), "--reward", "mlp", "--features", "travel"),
            "--quiet",
        ],
    )
    assert mlp.exit_code == 0, mlp.output
    assert mlp.stderr == ""  # --quiet: no progress
    report = json.loads(mlp.stdout)
    assert report["reward"]["kind"] == "mlp" and "tanh units" in report["reward"]["description"]
    assert report["likelihood"]["train log-likelihood per demo"] < 0


def test_mlp_reward_reports_held_out_likelihood_and_cross_validation(small_family, tmp_path):
    """What an MLP reward can report, in the table form (the JSON form of an MLP's report is
    the test above's): its shape, train and held-out likelihood, CV metrics; the model file
    keeps the same figures. One training: an MLP with two CV folds is the slow part."""
    parts, demos = small_family
    out = tmp_path / "m.json"
    args = ["train", "--demos", str(demos), "--parts", str(parts), "--reward", "mlp"]
    args += ["--features", "travel,tool_change", "--holdout", "0.25", "--out", str(out)]
    table = runner.invoke(app, args)
    assert table.exit_code == 0, table.output
    assert "tanh units" in table.stdout and "leave-one-part-out: 2 folds" in table.stdout
    held_out = re.search(r"held-out log-likelihood per demo: (-?\d+\.\d+)", table.stdout)
    assert held_out and float(held_out[1]) < 0, table.stdout
    training = json.loads(out.read_text())["training"]
    assert abs(training["validation_log_likelihood_per_demo"] - float(held_out[1])) <= 5e-4
    cv = training["cross_validation"]
    assert cv["folds"] == 2 and set(cv["methods"]) >= {"learned", "nearest_neighbour"}
    assert 0 <= cv["methods"]["learned"]["next_task_accuracy"] <= 1


@pytest.mark.parametrize(
    ("features", "message"),
    [
        ("travle", "unknown feature 'travle'"),
        ("rank:hardness", "no training part has attribute 'hardness'"),
    ],
)
def test_bad_feature_names_are_named(small_family, tmp_path, features, message) -> None:
    parts, demos = small_family
    result = runner.invoke(
        app,
        [
            *("train", "--demos", str(demos), "--parts", str(parts)),
            *("--out", str(tmp_path / "x.json"), "--features", features),
        ],
    )
    assert result.exit_code == 2 and message in result.output, result.output


def test_sequence_lists_complete_orders_best_first(model_file) -> None:
    result = runner.invoke(
        app,
        [
            "sequence",
            "--part",
            str(PLATES / "plate-a.yaml"),
            "--model",
            str(model_file),
            "--top-k",
            "3",
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    orders = report["orders"]
    assert len(orders) == 3 and all(len(o["order"]) == 24 == len(set(o["order"])) for o in orders)
    rewards = [o["reward"] for o in orders]
    assert rewards == sorted(rewards, reverse=True)  # best first by the reward shown
    chosen = [o for o in orders if o["chosen"]]
    assert len(chosen) == 1 and (report["method"] in ("steps", "ranker") or chosen[0] is orders[0])
    assert report["explained"] and report["decoding"] in ("plan", "steps", "ranker")
    first = chosen[0]["order"]
    tacks = {"t0", "t1", "t2", "t3"}
    last_tack = max(first.index(t) for t in tacks)
    assert all(first.index(h) > last_tack for h in first if h.startswith("c")), (
        "bolt circle after the tacks"
    )


def test_decoding_plan_chooses_the_best_whole_order(model_file) -> None:
    args = ["sequence", "--part", str(PLATES / "plate-b.yaml"), "--model", str(model_file)]
    result = runner.invoke(app, [*args, "--decoding", "plan", "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["method"] == "exact" and report["orders"][0]["chosen"]
    assert report["explained"].startswith("the exact optimum")
    text = runner.invoke(app, [*args, "--decoding", "plan"])
    assert "orders, best reward first (* the one the model chooses)" in text.stdout
    listed = [line for line in text.stdout.splitlines() if line[1:3] == "1."]
    assert listed[0].startswith("*1. reward "), text.stdout


def test_decoding_steps_chooses_the_step_models_order(model_file) -> None:
    """Issue 29, item 5: the step model's greedy order, marked among orders listed best first,
    its gap to the best whole order said in words."""
    args = ["sequence", "--part", str(PLATES / "plate-b.yaml"), "--model", str(model_file)]
    result = runner.invoke(app, [*args, "--decoding", "steps", "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["method"] == report["decoding"] == "steps"
    rewards = [o["reward"] for o in report["orders"]]
    assert rewards == sorted(rewards, reverse=True)
    (chosen,) = [o for o in report["orders"] if o["chosen"]]
    gap = report["gap_bound"]
    assert report["explained"].startswith("step by step, its step model's best next task")
    assert gap is not None and rewards[0] - chosen["reward"] <= gap + 1e-6
    assert ("also the best whole order" in report["explained"]) == (gap == 0)


def test_a_model_refuses_a_part_lacking_what_its_features_read(tmp_path) -> None:
    """Issue 29, item 4: a plates model driven by `diameter` asked to order a mold."""
    from sequencing import Model

    model = tmp_path / "plates.json"
    Model.linear({"travel": -5.0, "rank:diameter": 2.0, "tool_early:drill-5": 1.0}).save(model)
    mold = str(CELLS / "parts" / "molds" / "mold-a.yaml")
    args = ["sequence", "--part", mold, "--model", str(model)]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2
    assert "attribute 'diameter' (rank:diameter); tool 'drill-5' (tool_early:drill-5)" in (
        refused.stderr
    )
    assert "--allow-missing-features" in refused.stderr
    allowed = runner.invoke(app, [*args, "--allow-missing-features", "--json"])
    assert allowed.exit_code == 0, allowed.output
    plate = runner.invoke(
        app, ["sequence", "--part", str(PLATES / "plate-b.yaml"), "--model", str(model)]
    )
    assert plate.exit_code == 0, plate.output


def test_plan_with_the_learned_order(model_file, tmp_path) -> None:
    out = tmp_path / "plan.json"
    args = [
        "plan",
        "--cell",
        str(CELLS / "ur5-drill-plate.yaml"),
        "--world",
        "cad",
        "--order",
        "learned",
        "--model",
        str(model_file),
        "--out",
        str(out),
        "--json",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert len(json.loads(result.stdout)["order"]) == 24


def test_learned_order_needs_a_model(tmp_path) -> None:
    args = [
        "plan",
        "--cell",
        str(CELLS / "ur5-drill-plate.yaml"),
        "--order",
        "learned",
        "--out",
        str(tmp_path / "p.json"),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "--order learned needs --model MODEL" in result.stderr


def test_bad_demo_lines_are_all_reported(small_family, tmp_path) -> None:
    parts, demos = small_family
    good = demos.read_text().splitlines()[0]
    line = json.loads(good)
    bad = [
        good,
        "{not json",
        json.dumps({**line, "part": "plate-zz"}),
        json.dumps({**line, "sequence": [*line["sequence"][:-1], "q9"]}),
        json.dumps({**line, "sequence": line["sequence"][:-1]}),
        json.dumps({**line, "sequence": [line["sequence"][0], *line["sequence"]]}),
    ]
    path = tmp_path / "bad.jsonl"
    path.write_text("\n".join(bad) + "\n")
    out = tmp_path / "model.json"
    result = runner.invoke(
        app, ["train", "--demos", str(path), "--parts", str(parts), "--out", str(out)]
    )
    assert result.exit_code == 2 and not out.exists()
    err = result.stderr
    assert "bad.jsonl:2: not valid JSON" in err
    assert "bad.jsonl:3: part: unknown part 'plate-zz'" in err
    assert "bad.jsonl:4: sequence[15]: unknown task id 'q9'" in err
    assert "bad.jsonl:5: sequence: missing 1 of" in err
    assert "bad.jsonl:6: sequence[1]: task" in err and "repeated (first at sequence[0])" in err


def test_a_precedence_violation_is_named(small_family, tmp_path) -> None:
    parts, demos = small_family
    line = json.loads(
        next(x for x in demos.read_text().splitlines() if json.loads(x)["part"] == "plate-h")
    )
    sequence = line["sequence"]
    circle = next(t for t in sequence if t.startswith("c"))
    swapped = [circle, *[t for t in sequence if t != circle]]
    path = tmp_path / "early.jsonl"
    path.write_text(json.dumps({**line, "sequence": swapped}) + "\n")
    result = runner.invoke(
        app,
        ["train", "--demos", str(path), "--parts", str(parts), "--out", str(tmp_path / "m.json")],
    )
    assert (
        result.exit_code == 2
        and "early.jsonl:1: sequence[" in result.stderr
        and f"must come before {circle!r}" in result.stderr
    )


def test_train_and_sequence_from_the_store(cut_family, tmp_path) -> None:
    parts, demos = cut_family
    db = f"sqlite:///{tmp_path / 'store.db'}"
    ingest = runner.invoke(app, ["ingest", str(demos), "--part", str(parts), "--db", db])
    assert ingest.exit_code == 0, ingest.output
    # version 1 with its features chosen, version 2 on named ones (no choice to make)
    for version, named in ((1, []), (2, ["--features", "travel,tool_change"])):
        args = ["train", "--db", db, "--name", "plates", "--no-cv", *named, "--json"]
        trained = runner.invoke(app, args)
        assert trained.exit_code == 0, trained.output
        report = json.loads(trained.stdout)
        assert report["stored"] == f"plates@{version}" and report["data"]["demos"] == 8
    result = runner.invoke(
        app, ["sequence", "--part", "plate-h", "--model", "plates@1", "--db", db, "--json"]
    )
    assert result.exit_code == 0, result.output
    order = json.loads(result.stdout)["orders"][0]["order"]
    assert sorted(order) == sorted(json.loads(demos.read_text().splitlines()[-1])["sequence"])
    missing = runner.invoke(
        app, ["sequence", "--part", "plate-h", "--model", "plates@9", "--db", db]
    )
    assert missing.exit_code == 2 and "stored: plates@1, plates@2" in missing.stderr
    mistyped = runner.invoke(
        app, ["sequence", "--part", "plate-hh", "--model", "plates", "--db", db]
    )
    assert "part 'plate-hh' is not in the store; nearest stored: plate-h" in mistyped.stderr
    no_file = runner.invoke(app, ["sequence", "--part", "plate-h.yaml", "--model", "x", "--db", db])
    assert no_file.exit_code == 2 and "--part: no such file: plate-h.yaml" in no_file.stderr


def test_names_the_os_refuses_are_ids_not_crashes(tmp_path) -> None:
    db = f"sqlite:///{tmp_path / 'none.db'}"
    for name in ("x" * 5000, "a\x00b"):
        result = runner.invoke(app, ["sequence", "--part", name, "--model", name, "--db", db])
        assert result.exit_code == 2 and "no store at" in result.output, result.output


def test_deeply_nested_demo_json_is_a_bad_line(small_family, tmp_path) -> None:
    """`train --demos` reads demos with the store's hardened reader: nesting that would
    exhaust the recursion limit is that line's problem, not a RecursionError."""
    parts, demos = small_family
    path = tmp_path / "deep.jsonl"
    path.write_text(demos.read_text().splitlines()[0] + "\n" + "[" * 100_000 + "]" * 100_000 + "\n")
    out = tmp_path / "model.json"
    result = runner.invoke(
        app, ["train", "--demos", str(path), "--parts", str(parts), "--out", str(out)]
    )
    assert result.exit_code == 2 and not out.exists(), result.output
    assert "deep.jsonl:2: not a demo record" in result.stderr
