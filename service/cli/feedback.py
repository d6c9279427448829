"""The expert's commands: `cellseq propose`, `cellseq prefer`, `cellseq correct`, `cellseq ask`.

`register(app)` adds them to the `cellseq` app. Exit codes as everywhere: 0 ok, 1 failure,
2 bad usage or bad input. Heavy imports (torch, the store) happen inside each command.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from robots.issues import FileError
from service.cli.errors import fail_input
from service.cli.options import DbOption, JsonFlag, ModelOption, PartOption
from service.cli.render import out, plural


def register(app: typer.Typer) -> None:
    """Add `propose`, `prefer`, `correct`, `ask` and `review` to `app`."""
    from service.cli.review import review_command

    app.command("propose")(propose_command)
    app.command("prefer")(prefer_command)
    app.command("correct")(correct_command)
    app.command("ask")(ask_command)
    app.command("review")(review_command)


def _print_orders(orders: list[dict[str, Any]]) -> None:
    for k, o in enumerate(orders, start=1):
        out.print(f"{k}. reward {o['reward']:.3f}: {' '.join(o['order'])}")
        if o["contributions"]:
            shares = ", ".join(f"{n} {v:+.2f}" for n, v in o["contributions"].items())
            out.print(f"   driven by: {shares}")


def propose_command(
    part: PartOption,
    model: ModelOption,
    k: Annotated[int, typer.Option("-k", help="How many orders.", min=1, max=20)] = 4,
    min_distance: Annotated[
        float,
        typer.Option(
            help="Least share of task pairs any two proposals order differently (Kendall).",
            min=0.0,
            max=1.0,
        ),
    ] = 0.1,
    seed: Annotated[int, typer.Option(help="Seed of the orders drawn from the policy.")] = 0,
    db: DbOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Propose the k best orders of a part that are meaningfully different.

    Each with its reward and the features that drive it (weight × summed feature along the
    order, largest first; a linear reward's shares sum to its reward).

    Example: cellseq propose --part robots/cells/parts/plates/plate-b.yaml
    --model plates.model.json -k 4
    """
    _stored_or_files(part, model, db, as_json)
    from sequencing.threads import set_torch_threads
    from service.learning.feedback import proposals_for
    from service.learning.training import resolve_model, resolve_part
    from service.store import StoreError

    set_torch_threads()
    try:
        found = resolve_part(part, db)
        orders = proposals_for(resolve_model(model, db), found, k, min_distance, seed)
    except (FileError, StoreError, ValueError) as e:
        fail_input(e, as_json)
    if as_json:
        print(json.dumps({"part": found.id, "orders": orders}, indent=2))
        return
    out.print(f"{plural(len(orders), 'proposal')} for part {found.id}:")
    _print_orders(orders)


def prefer_command(
    preferences: Annotated[
        Path, typer.Argument(help="Preference file, .jsonl (docs/formats.md).", show_default=False)
    ],
    part: Annotated[
        list[Path] | None,
        typer.Option(help="Part file or folder of the preferences' parts not yet stored."),
    ] = None,
    db: DbOption = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Validate only.")] = False,
    as_json: JsonFlag = False,
) -> None:
    """Validate every preference line and store the new ones, all in one transaction.

    Any bad line stores nothing (exit 2); storing the same file again adds nothing.

    Example: cellseq prefer answers.jsonl --db sqlite:///cellseq.db
    """
    _existing(preferences, "PREFERENCES", part, as_json)  # before the store is imported
    from service.store.preferences import ingest_preferences

    _store_file(ingest_preferences, preferences, "preference", part, db, dry_run, as_json)


def correct_command(
    corrections: Annotated[
        Path, typer.Argument(help="Correction file, .jsonl (docs/review.md).", show_default=False)
    ],
    part: Annotated[
        list[Path] | None,
        typer.Option(help="Part file or folder of the corrections' parts not yet stored."),
    ] = None,
    db: DbOption = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Validate only.")] = False,
    as_json: JsonFlag = False,
) -> None:
    """Store engineers' corrections of proposed orders as demos of their parts, all in one
    transaction.

    Each line is the engineer's own order of a part (`sequence`), who and when, and what it
    corrects (`corrects`: the proposed order and the model that proposed it). Validated as a
    demo is (known part, every task once, the precedence honoured), the proposed order too;
    any bad line stores nothing (exit 2); storing the same file again adds nothing. Training
    and refits learn from each as a demo and as a preference of it over the proposed order.

    Example: cellseq correct corrections.jsonl --db sqlite:///cellseq.db
    """
    _existing(corrections, "CORRECTIONS", part, as_json)  # before the store is imported
    from service.store.corrections import ingest_corrections

    _store_file(ingest_corrections, corrections, "correction", part, db, dry_run, as_json)


def _store_file(
    ingest: Callable,
    path: Path,
    what: str,
    part: list[Path] | None,
    db: str | None,
    dry_run: bool,
    as_json: bool,
) -> None:
    """Store one feedback file with ``ingest`` (all of it or, on a bad line, nothing: exit 2)
    and report what it stored."""
    from service.store import StoreError, open_store

    try:
        store = open_store(db, must_exist=False)
        try:
            report = ingest(store, path, part or [], dry_run)
        finally:
            store.close()
    except (FileError, StoreError) as e:
        fail_input(e, as_json)
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
        return
    verb = "would store" if dry_run else "stored"
    out.print(
        f"{path}: {plural(report.records, what)} read, {report.valid} valid; "
        f"{verb} [bold]{report.valid - report.duplicates}[/] new, "
        f"{plural(report.duplicates, 'duplicate')}"
    )


def ask_command(
    part: PartOption,
    model: ModelOption,
    strategy: Annotated[
        str, typer.Option(help="active (most informative pair) or random.")
    ] = "active",
    orders: Annotated[
        int,
        typer.Option(help="Orders to compare: 2, a pick; 3 to 5, a ranking.", min=2, max=5),
    ] = 2,
    seed: Annotated[int, typer.Option(help="Seed of the proposals and posterior samples.")] = 0,
    db: DbOption = None,
    as_json: JsonFlag = False,
) -> None:
    """The question whose answer should teach the model most: two of the part's proposals
    to pick from, or (--orders 3 to 5) that many to rank.

    Chosen by expected information gain over samples of the reward's posterior (active) or
    at random among the same proposals. Answer with a preference line (`cellseq prefer`) or
    on the review page (`cellseq review`).

    Example: cellseq ask --part plate-b --model plates@1 --db sqlite:///cellseq.db
    """
    _stored_or_files(part, model, db, as_json)
    from sequencing.posterior import PosteriorError
    from sequencing.questions import QuestionError
    from sequencing.threads import set_torch_threads
    from service.learning.feedback import question_json
    from service.learning.training import resolve_model, resolve_part
    from service.store import StoreError

    set_torch_threads()
    try:
        found = resolve_part(part, db)
        report = question_json(resolve_model(model, db), found, orders, strategy, seed)
    except (FileError, StoreError, PosteriorError, QuestionError, ValueError) as e:
        fail_input(e, as_json)
    if as_json:
        print(json.dumps(report, indent=2))
        return
    gain = f"expected information {report['information']:.3f} nats"
    if orders == 2:
        out.print(
            f"part {found.id}: which order is better? ({gain}; "
            f"the model gives the first {report['p_first']:.0%})"
        )
    else:
        count = len(report["orders"])  # fewer where the part has fewer distinct proposals
        out.print(f"part {found.id}: rank these {count} orders, best first ({gain})")
    _print_orders(report["orders"])


def _existing(path: Path, flag: str, part: list[Path] | None, as_json: bool) -> None:
    """Exit 2 where the file or a --part path does not exist."""
    from service.cli.preflight import ArgumentError, existing_file, existing_paths

    try:
        existing_file(path, flag)
        existing_paths(part, "--part")
    except ArgumentError as e:
        fail_input(e, as_json)


def _stored_or_files(part: str, model: str, db: str | None, as_json: bool) -> None:
    """Exit 2 where --part or --model names no file and no stored id, before the learner."""
    from service.cli.preflight import ArgumentError, stored_or_files

    try:
        stored_or_files(part, model, db)
    except ArgumentError as e:
        fail_input(e, as_json)
