"""The commands that learn and order: ``train``, ``sequence``, ``demo``.

Each imports what it uses inside its body: the learner (torch) costs seconds to import, and a
command that fails on its arguments should say so at once.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from robots.issues import FileError
from service.cli import render
from service.cli.errors import fail_input
from service.cli.options import DbOption, JsonFlag, ModelOption, PartOption
from service.cli.render import out

if TYPE_CHECKING:
    from sequencing.trainconfig import TrainConfig

FeaturesOption = Annotated[
    str | None,
    typer.Option(
        help="Comma-separated feature names (docs/sequencing.md). Default: chosen "
        "automatically among every candidate the parts support."
    ),
]
CvFlag = Annotated[
    bool,
    typer.Option(
        "--cv/--no-cv",
        help="Leave-one-part-out figures of the model and the baselines (retrains per fold).",
    ),
]
PreferenceWeightOption = Annotated[
    float | None,
    typer.Option(
        help="Worth of one stored preference choice in demo steps (default: chosen by "
        "cross-validation among 0, 2, 8, 32).",
        min=0.0,
    ),
]
JudgeRationalityOption = Annotated[
    float | None,
    typer.Option(
        help="How far the reviewers' answers follow the reward, 1 as far as the "
        "demonstrators' choices (default: chosen with the weight among 1, 0.25, 0.0625).",
        min=1e-6,
    ),
]
ServerOption = Annotated[
    str | None,
    typer.Option(
        help="Train on this planning server's store instead (HOST:PORT, cellseq serve), "
        "as a long-running operation: its progress, then the same report."
    ),
]
DetachFlag = Annotated[
    bool,
    typer.Option(
        help="With --server: print the operation's name and return at once "
        "(cellseq operations wait NAME attaches again)."
    ),
]


def register(app: typer.Typer) -> None:
    """Add ``train``, ``sequence`` and ``demo`` to ``app``."""
    app.command()(train)
    app.command()(sequence)
    app.command()(demo)


def train(
    demos: Annotated[
        Path | None, typer.Option(help="Demo JSONL file (else: the store's demos).")
    ] = None,
    parts: Annotated[
        Path | None, typer.Option(help="Folder of the demos' part files (with --demos).")
    ] = None,
    out_file: Annotated[Path | None, typer.Option("--out", help="Model JSON to write.")] = None,
    name: Annotated[
        str | None, typer.Option(help="Store the model under this name (a new version).")
    ] = None,
    db: DbOption = None,
    part_ids: Annotated[
        list[str] | None, typer.Option("--part", help="Train on these stored parts only.")
    ] = None,
    features: FeaturesOption = None,
    reward: Annotated[str, typer.Option(help="linear or mlp.")] = "linear",
    l2: Annotated[float, typer.Option(help="L2 regularization weight.")] = 1e-3,
    holdout: Annotated[
        float, typer.Option(help="Share of the demos held out for early stopping (0: none).")
    ] = 0.0,
    cv: CvFlag = True,
    preference_weight: PreferenceWeightOption = None,
    judge_rationality: JudgeRationalityOption = None,
    seed: Annotated[int, typer.Option(help="Seed for the held-out split and sampling.")] = 0,
    server: ServerOption = None,
    detach: DetachFlag = False,
    as_json: JsonFlag = False,
) -> None:
    """Learn a MaxEnt IRL reward over sequencing features from demonstrated orders.

    From files (--demos and --parts) or from the store's demos (cellseq ingest) and preferences
    (cellseq prefer); the model goes to --out, to the store under --name (versioned, never
    overwritten), or both. A part needs one demo, or preferences; how well a few demos teach a rule
    is measured, not promised (docs/benchmarks/rules.md). Without --features the features are chosen
    by leave-one-part-out cross-validation.

    Example: cellseq train --demos robots/cells/demos/plates.jsonl
    --parts robots/cells/parts/plates --out plates.model.json
    """
    local = {"--demos": demos, "--parts": parts, "--out": out_file, "--db": db}
    local |= {"--preference-weight": preference_weight, "--judge-rationality": judge_rationality}
    local |= {"--l2": l2 != 1e-3 or None, "--holdout": holdout or None}
    try:  # every argument checked before the learner (torch) is imported
        _check_train_arguments(server, local, name)
    except ValueError as e:
        fail_input(e, as_json)
    if server is not None:
        from service.cli.operations import remote_train

        remote_train(server, name, part_ids, features, reward, seed, cv, detach, as_json)
        return
    from sequencing import TrainConfig

    named = tuple(f.strip() for f in features.split(",") if f.strip()) if features else None
    try:
        config = TrainConfig(
            features=named,
            reward=reward,
            l2=l2,
            holdout=holdout,
            preference_weight=preference_weight,
            judge_rationality=judge_rationality,
            seed=seed,
        )
    except ValueError as e:
        fail_input(e, as_json)
    report = _train_here(config, demos, parts, db, part_ids, cv, out_file, name, as_json)
    if as_json:
        print(json.dumps(report, indent=2, default=str))
    else:
        render.print_training(report)


def _check_train_arguments(server: str | None, local: dict, name: str | None) -> None:
    """ValueError for options that do not go together (``local``: the options that only
    training in this process takes, None where not given)."""
    if server is not None:
        given = [flag for flag, value in local.items() if value is not None]
        if given:
            raise ValueError(f"--server trains on the server: not with {given}")
        return
    if local["--out"] is None and name is None:
        raise ValueError("give --out MODEL.json, --name NAME, or both")
    if (local["--demos"] is None) != (local["--parts"] is None):
        raise ValueError("--demos and --parts go together")


def _train_here(
    config: TrainConfig,
    demos: Path | None,
    parts: Path | None,
    db: str | None,
    part_ids: list[str] | None,
    cv: bool,
    out_file: Path | None,
    name: str | None,
    as_json: bool,
) -> dict:
    """Train in this process on the files or the store; save the model to ``out_file``
    and/or the store under ``name``; the training report."""
    from sequencing.threads import set_torch_threads
    from service.learning.training import (
        data_from_files,
        data_from_store,
        train_model,
        training_report,
    )
    from service.store import StoreError, open_store, save_model

    set_torch_threads()
    try:
        if demos is not None:
            data = data_from_files(demos, parts)
        else:
            data = data_from_store(db, part_ids or None)
        model = train_model(data, config, cv)
    except (FileError, StoreError, ValueError) as e:
        fail_input(e, as_json)
    report = training_report(model, data.summary)
    if out_file is not None:
        model.save(out_file)
        report["model"] = str(out_file)
    if name is not None:
        report["stored"] = f"{name}@{save_model(open_store(db), model, name, data.summary)}"
    return report


def sequence(
    part: PartOption,
    model: ModelOption,
    db: DbOption = None,
    beam: Annotated[int, typer.Option(help="Beam width.")] = 32,
    top_k: Annotated[int, typer.Option(help="How many orders to list.")] = 3,
    as_json: JsonFlag = False,
) -> None:
    """Order a part's tasks with a learned model: the best orders with their rewards.

    The exact optimum of the model's reward when the part's precedence-feasible subsets fit
    in memory (about 16 unconstrained tasks), beam search beyond, with a bound on how far
    below the optimum its order can be (linear rewards). A model trained to follow its demos
    step by step (their demonstrator chose the best next task, not the best whole order)
    gives that greedy order first. The task list's order in the part file never changes the
    answer; exactly tied orders go to the shorter travel.

    Example: cellseq sequence --part robots/cells/parts/plates/plate-a.yaml
    --model plates.model.json --top-k 3
    """
    from sequencing.threads import set_torch_threads
    from service.learning.training import order_part, resolve_model, resolve_part
    from service.store import StoreError

    set_torch_threads()
    try:
        result = order_part(resolve_model(model, db), resolve_part(part, db), beam, top_k)
    except (FileError, StoreError, ValueError) as e:
        fail_input(e, as_json)
    orders = [{"order": list(o.ids), "reward": round(float(o.score), 6)} for o in result.orders]
    search = {"method": result.method, "gap_bound": result.gap_bound}
    if as_json:
        report = {"part": part, **search, "orders": orders, "unreachable": list(result.unreachable)}
        print(json.dumps(report, indent=2))
        return
    gap = "" if result.gap_bound is None else f", optimum at most {result.gap_bound:.3f} higher"
    how = {
        "exact": "exact optimum",
        "beam": f"beam search{gap}",
        "steps": f"step by step, as the demos were made (docs/sequencing.md, Decoding){gap}",
    }[result.method]
    out.print(f"{how}; unreachable: {', '.join(result.unreachable) or 'none'}")
    for k, o in enumerate(orders, start=1):
        out.print(f"{k}. reward {o['reward']:.3f}: {' '.join(o['order'])}")


def demo(
    out_dir: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("out/demo"),
) -> None:
    """Run the main job end to end on the shipped example families.

    For each family: ingest the shipped simulated demos into a fresh store, train the MaxEnt
    model, order the part of the example cell that no demo covered, plan and time every
    motion on the observed model, validate on the ground-truth cell, and write a report
    folder (plan, validation, summary, plots). The summary compares the learned order's
    agreement with the demonstrator on that unseen part against nearest neighbour.

    Example: cellseq demo --out out/demo
    """
    from service.demo.run import run_demo

    with out.status("starting") as status:
        runs = run_demo(out_dir, lambda msg: status.update(msg))
    render.print_demo(runs)
