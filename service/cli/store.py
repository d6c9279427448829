"""The store's commands: `cellseq ingest`, `cellseq demos coverage`, `cellseq models ...`.

`register(app)` adds them to the `cellseq` app. Exit codes as everywhere: 0 ok, 1 failure
(the database cannot be reached or fails), 2 bad usage or bad input.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich import box
from rich.table import Table

from robots.issues import FileError
from sequencing.errors import ModelFileError
from service.cli import progress as shown_progress
from service.cli.errors import fail
from service.cli.options import DbOption, JsonFlag
from service.cli.render import err, out, plural

if TYPE_CHECKING:  # the store imports SQLAlchemy, Alembic and trimesh: loaded per command
    from service.store import Store

PROGRESS_LINES = 20_000  # show a progress bar from this many lines on


def register(app: typer.Typer) -> None:
    """Add `ingest`, `demos coverage` and `models list|show|export` to `app`."""
    app.command("ingest")(ingest_command)
    demos = typer.Typer(help="What the stored demos cover.", no_args_is_help=True)
    demos.command("coverage")(coverage_command)
    app.add_typer(demos, name="demos")
    models = typer.Typer(help="Trained models in the store (versioned).", no_args_is_help=True)
    models.command("list")(models_list)
    models.command("show")(models_show)
    models.command("export")(models_export)
    app.add_typer(models, name="models")


@contextmanager
def _store(db: str | None, as_json: bool, must_exist: bool = True) -> Iterator[Store]:
    """The open store (created only where `must_exist` is off: ingest); store errors mapped
    to exit codes (2 bad input, 1 failure)."""
    from service.cli.preflight import ArgumentError, existing_store

    if must_exist:
        try:  # a mistyped --db before SQLAlchemy and Alembic are imported
            existing_store(db)
        except ArgumentError as e:
            fail(e, as_json, 2)
    from sqlalchemy.exc import SQLAlchemyError

    from service.store import StoreError, open_store

    store = None
    try:
        store = open_store(db, must_exist=must_exist)
        yield store
    except (FileError, StoreError) as e:
        fail(e, as_json, 2)
    except (SQLAlchemyError, ModelFileError) as e:
        fail(e, as_json, 1)
    finally:
        if store is not None:
            store.close()


def ingest_command(
    demos: Annotated[
        Path, typer.Argument(metavar="DEMOS", help="Demo file, .jsonl or .csv.", show_default=False)
    ],
    part: Annotated[
        list[Path] | None,
        typer.Option(
            "--part", help="Part YAML file, or a folder of them, the demos refer to (repeatable)."
        ),
    ] = None,
    db: DbOption = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Validate only; store nothing.")
    ] = False,
    skip_invalid: Annotated[
        bool, typer.Option("--skip-invalid", help="Store the valid lines, list the invalid ones.")
    ] = False,
    as_json: JsonFlag = False,
) -> None:
    """Validate every demo line and store the new ones, all in one transaction.

    A demo names a part that is in the store or given with --part. Without --skip-invalid
    any bad line stores nothing (exit 2). Ingesting the same demos again adds nothing.

    Example: cellseq ingest demos.jsonl --part robots/cells/parts/plates/plate-a.yaml
    """
    from service.cli.preflight import ArgumentError, existing_file, existing_paths

    try:  # before the store and the part loader are imported
        existing_file(demos, "DEMOS")
        existing_paths(part, "--part")
    except ArgumentError as e:
        fail(e, as_json, 2)
    with _store(db, as_json, must_exist=False) as store, _progress(demos, as_json) as progress:
        from service.store.ingest import ingest

        report = ingest(store, demos, part or [], dry_run, skip_invalid, progress)
    if as_json:
        print(json.dumps(report.to_json(), indent=2))
        return
    for issue in report.invalid:
        err.print(str(issue), markup=False, highlight=False)
    skipped = f", {report.invalid_lines} invalid (skipped)" if report.invalid_lines else ""
    out.print(f"{demos}: {plural(report.records, 'demo')} read, {report.valid} valid{skipped}")
    dups = report.duplicates_in_file + report.duplicates_in_store
    detail = (
        f"{report.duplicates_in_file} repeated in the file, {report.duplicates_in_store} stored"
    )
    verb = "would store" if dry_run else "stored"
    out.print(
        f"{verb} [bold]{report.new}[/] new, {plural(dups, 'duplicate')} ({detail}) "
        f"in {report.seconds:.2f} s -> {store.url}",
        soft_wrap=True,
    )
    if report.parts_added:
        out.print(f"parts added: {', '.join(report.parts_added)}")


@contextmanager
def _progress(demos: Path, as_json: bool) -> Iterator[Callable[[str, int, int], None] | None]:
    """The command's progress (`service.cli.progress`) for large files; None otherwise, where
    reading is over before a bar would help."""
    try:
        from service.store.demofile import count_lines

        large = count_lines(demos) >= PROGRESS_LINES
    except OSError:
        large = False
    with shown_progress.shown(quiet=as_json or not large) as listener:
        yield listener


def coverage_command(db: DbOption = None, as_json: JsonFlag = False) -> None:
    """Demos per part and per demonstrator, agreement between demonstrators (mean Kendall τ),
    and which feature bin pairs the demos cover poorly: the parts to demonstrate next.

    Example: cellseq demos coverage --json
    """
    with _store(db, as_json) as store:
        from service.store.coverage import coverage

        report = coverage(store)
    if as_json:
        print(json.dumps(report, indent=2))
        return
    _print_coverage(report)


def _print_coverage(report: dict[str, Any]) -> None:
    out.print(f"{plural(report['demos'], 'demo')} of {plural(report['parts'], 'part')}")
    agree = {a["part"]: a for a in report["agreement"]}
    table = Table("part", "demos", "demonstrators", "τ between", "τ within")
    for part, n in report["per_part"].items():
        a = agree.get(part)
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        table.add_row(
            part,
            str(n),
            str(a["demonstrators"]) if a else "0",
            fmt(a["between"]) if a else "-",
            fmt(a["within"]) if a else "-",
        )
    out.print(table)
    people = Table("demonstrator", "demos")
    for who, n in report["per_demonstrator"].items():
        people.add_row(who, str(n))
    out.print(people)
    bp = report["bin_pairs"]
    out.print(
        f"feature bin pairs seen: {bp['seen']} of {bp['possible']} possible "
        f"({bp['share']:.0%}); {report['bins']}"
    )
    pairs = Table("features", "seen / possible", "missing (parts offering them)")
    for p in report["feature_pairs"]:
        if p["share"] < 1.0:
            missing = "; ".join(
                f"{a}/{b} ({', '.join(m['parts'][:3])})"
                for m in p["missing"]
                for a, b in [m["bins"]]
            )
            pairs.add_row(" × ".join(p["features"]), f"{p['seen']}/{p['possible']}", missing)
    out.print(pairs)
    if report["demonstrate_next"]:
        top = ", ".join(
            f"{s['part']} ({s['unseen_bin_pairs']})" for s in report["demonstrate_next"][:5]
        )
        out.print(f"demonstrate next (unseen bin pairs offered): {top}")


def models_list(db: DbOption = None, as_json: JsonFlag = False) -> None:
    """Every stored model version.

    Example: cellseq models list
    """
    with _store(db, as_json) as store:
        from service.store import list_models

        infos = list_models(store)
    if as_json:
        print(json.dumps([i.to_json() for i in infos], indent=2))
        return
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for column in ("model", "created (UTC)", "reward", "demos", "LL/demo"):
        table.add_column(column, no_wrap=True)
    for i in infos:
        ll = "-" if i.validation_log_likelihood is None else f"{i.validation_log_likelihood:.3f}"
        created = i.created_at.astimezone(UTC).strftime("%Y-%m-%d %H:%M:%S")
        table.add_row(i.ref, created, i.reward, str(i.train_demos), ll)
    out.print(table)
    for i in infos:  # the names in full, wrapped between names, never inside one
        out.print(f"{i.ref} features: {', '.join(i.features)}", highlight=False)


def _stored_model(ref: str, db: str | None, as_json: bool) -> None:
    """Exit 2 naming the nearest stored names where the store lacks ``ref``: read from the
    tables alone, before SQLAlchemy and the model's reader (torch) load."""
    from service.learning.storeids import StoreError, check_ids

    try:
        check_ids(db, None, ref)
    except StoreError as e:
        fail(e, as_json, 2)


RefArgument = Annotated[
    str,
    typer.Argument(
        metavar="REF", help="NAME (latest version) or NAME@VERSION.", show_default=False
    ),
]


def models_show(ref: RefArgument, db: DbOption = None, as_json: JsonFlag = False) -> None:
    """One model version: its training summary and metrics, its weights.

    Example: cellseq models show plates@2
    """
    _stored_model(ref, db, as_json)
    with _store(db, as_json) as store:
        from service.store import show_model

        shown = show_model(store, ref)
    if as_json:
        print(json.dumps(shown, indent=2))
        return
    model = shown["model"]
    out.print(f"[bold]{shown['ref']}[/] created {shown['created_at']}, reward {shown['reward']}")
    out.print(f"trained on {json.dumps(shown['training_summary'])}")
    training = model["training"]
    out.print(
        f"train LL/demo {training.get('train_log_likelihood_per_demo')}, validation "
        f"LL/demo {training.get('validation_log_likelihood_per_demo')}, "
        f"{training.get('rounds')} rounds"
    )
    if model["reward"]["kind"] == "linear":
        table = Table("feature", "weight")
        for name, w in model["reward"]["weights"].items():
            table.add_row(name, f"{w:+.4f}")
        out.print(table)


def models_export(
    ref: RefArgument,
    out_file: Annotated[
        Path, typer.Option("--out", help="Model JSON file to write.", show_default=False)
    ],
    db: DbOption = None,
    as_json: JsonFlag = False,
) -> None:
    """Write a stored model to a model JSON file (format version 1, as `Model.load` reads).

    Example: cellseq models export plates@2 --out plates-2.json
    """
    _stored_model(ref, db, as_json)
    with _store(db, as_json) as store:
        from service.store import export_model

        info = export_model(store, ref, out_file)
    if as_json:
        print(json.dumps({**info.to_json(), "file": str(out_file)}, indent=2))
    else:
        out.print(f"{info.ref} -> {out_file}")
