"""The commands that learn and order: ``train``, ``sequence``, ``demo``.

Each imports what it uses inside its body: the learner (torch) costs seconds to import, and a
command that fails on its arguments should say so at once.
"""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from robots.issues import FileError
from service.cli import progress, render
from service.cli.errors import fail_input
from service.cli.options import DbOption, JsonFlag, ModelOption, PartOption, QuietFlag
from service.cli.render import out

if TYPE_CHECKING:
    from sequencing.trainconfig import TrainConfig


class Decoding(StrEnum):
    plan = "plan"
    steps = "steps"
    ranker = "ranker"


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
DecodingOption = Annotated[
    Decoding | None,
    typer.Option(
        help="plan: the best whole order by the reward; steps: the best next task at each "
        "step by the step model; ranker: the next task its learned ranker puts first (both "
        "as a model trained so reads its demos). Default: the one training chose.",
        show_default=False,
    ),
]
AllowMissingFlag = Annotated[
    bool,
    typer.Option(
        "--allow-missing-features",
        help="Order a part that lacks attributes or tools the model's features read (they "
        "are then off on it). Without it such a part is refused (exit 2).",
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
    quiet: QuietFlag = False,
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
        _check_train_files(demos, parts, out_file, features)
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
    with progress.shown(quiet) as listener:
        report = _train_here(
            config, demos, parts, db, part_ids, cv, out_file, name, as_json, listener
        )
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


def _check_train_files(
    demos: Path | None, parts: Path | None, out_file: Path | None, features: str | None
) -> None:
    """ArgumentError for a demo file or part folder that is not there, an --out that cannot
    be written, or a feature name sequencing does not know (sequencing.features needs no
    learner)."""
    from service.cli import preflight

    if demos is not None:
        preflight.existing_file(demos, "--demos")
    if parts is not None:
        preflight.existing_folder(parts, "--parts")
    if out_file is not None:
        preflight.writable_at(out_file, "--out")
    if features:
        from sequencing.features import FeatureError, is_pair_feature

        for name in (f.strip() for f in features.split(",") if f.strip()):
            try:
                is_pair_feature(name)
            except FeatureError as e:
                raise preflight.ArgumentError(f"--features: {e}") from None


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
    listener: progress.Listener | None = None,
) -> dict:
    """Train in this process on the files or the store; save the model to ``out_file``
    and/or the store under ``name``; the training report. ``listener`` sees the stages."""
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
        model = train_model(data, config, cv, progress=listener)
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
    beam: Annotated[int, typer.Option(help="Beam width.", min=1)] = 32,
    top_k: Annotated[int, typer.Option(help="How many orders to list.", min=1)] = 3,
    decoding: DecodingOption = None,
    allow_missing_features: AllowMissingFlag = False,
    as_json: JsonFlag = False,
) -> None:
    """Order a part's tasks with a learned model: the best orders with their rewards.

    The orders are listed best first by the model's reward. The exact optimum when the
    part's precedence-feasible subsets fit in memory (about 16 unconstrained tasks), beam
    search beyond, with a bound on how far the best possible order's reward can lie above
    the first listed (linear rewards). A model trained to follow its demos step by step
    (their demonstrator chose the best next task, not the best whole order) chooses its
    greedy order, marked in the list; --decoding plan chooses the best whole order instead.
    The task list's order in the part file never changes the answer; exactly tied orders
    go to the shorter travel.

    Example: cellseq sequence --part robots/cells/parts/plates/plate-a.yaml
    --model plates.model.json --top-k 3
    """
    from service.cli.preflight import ArgumentError, stored_or_files

    try:  # paths and ids before the learner (torch) is imported
        stored_or_files(part, model, db)
    except ArgumentError as e:
        fail_input(e, as_json)
    from sequencing.threads import set_torch_threads
    from service.learning.training import (
        order_part,
        ranked,
        resolve_model,
        resolve_part,
        search_explained,
    )
    from service.store.location import StoreError

    set_torch_threads()
    try:
        found = resolve_part(part, db)
        result = order_part(
            resolve_model(model, db),
            found,
            beam,
            top_k,
            decoding=decoding.value if decoding else None,
            allow_missing=allow_missing_features,
            model_name=model,
        )
    except (FileError, StoreError, ValueError) as e:  # partfit.MissingFeatures too
        fail_input(e, as_json)
    orders = [
        {"order": list(o.ids), "reward": round(float(o.score), 6), "chosen": chosen}
        for o, chosen in ranked(result)
    ]
    if as_json:
        report = {
            "part": part,
            "method": result.method,
            "decoding": result.method if result.method in ("steps", "ranker") else "plan",
            "gap_bound": result.gap_bound,
            "explained": search_explained(result.method, result.gap_bound),
            "orders": orders,
            "unreachable": list(result.unreachable),
        }
        print(json.dumps(report, indent=2))
        return
    render.print_orders(found.id, len(found.tasks), result.method, result.gap_bound, orders)
    if result.unreachable:
        out.print(f"unreachable, left out: {', '.join(result.unreachable)}")


def demo(
    out_dir: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("out/demo"),
) -> None:
    """Run the main job end to end on the shipped example families.

    For each family: ingest the shipped simulated demos into a fresh store, train the MaxEnt
    model, order the part of the example cell that no demo covered, plan and time every
    motion on the observed model, validate on the ground-truth cell, and write a report
    folder (plan, validation, summary, plots). The summary sets the learned order beside
    nearest neighbour and the conditional logit, on that unseen part and in cross-validation.

    Example: cellseq demo --out out/demo
    """
    from service.demo.run import run_demo

    with out.status("starting") as status:
        runs = run_demo(out_dir, lambda msg: status.update(msg))
    render.print_demo(runs)
