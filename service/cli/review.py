"""`cellseq review`: serve the review page of one stored part on this machine.

Registered by `service.cli.feedback.register`; imports only typer and click at the top, the
model, the store and Flask when the command runs.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Annotated

import click
import typer

from robots.issues import FileError
from service.cli.errors import fail_input
from service.cli.options import DbOption


def review_command(
    part: Annotated[
        str,
        typer.Option(
            help="The id of a stored part (answers are stored with it).", show_default=False
        ),
    ],
    model: Annotated[
        str,
        typer.Option(
            help="A stored model, NAME or NAME@VERSION (each refit stored as its next "
            "version), or a model JSON file (refits kept in the server only).",
            show_default=False,
        ),
    ],
    db: DbOption = None,
    port: Annotated[
        int, typer.Option(help="Port on 127.0.0.1 (0: a free one, printed).", min=0, max=65535)
    ] = 0,
    reviewer: Annotated[str, typer.Option(help="The reviewer's name, filled in on the page.")] = "",
    strategy: Annotated[
        str, typer.Option(help="active (most informative pair) or random.")
    ] = "active",
) -> None:
    """Serve a local web page to judge the proposed orders of a part and teach the model.

    The page draws the question's two orders (or four proposals to rank) side by side on the
    part from above; the engineer picks or ranks them and may comment. Each answer is stored
    at once, the model refitted on every stored demo and preference, and the next question
    shown. Stop with Ctrl-C.

    Example: cellseq review --db sqlite:///cellseq.db --part plate-b --model plates
    --reviewer ada
    """
    _checked(part, model, db, strategy)
    from werkzeug.serving import make_server

    from sequencing.posterior import PosteriorError
    from sequencing.questions import QuestionError
    from sequencing.threads import set_torch_threads
    from service.store import StoreError, open_store
    from service.web.review.app import create_app

    set_torch_threads()
    try:
        store = open_store(db, must_exist=True)
    except StoreError as e:
        fail_input(e, False)
    try:
        session = _session(store, part, model, reviewer, strategy)
        session.shown()  # the first question: any problem with part or model shows here
    except (FileError, StoreError, PosteriorError, QuestionError, ValueError) as e:
        store.close()
        fail_input(e, False)
    if not sys.stderr.isatty():  # a pipe or a log file
        logging.getLogger("werkzeug").addFilter(_unstyled)
    server = make_server("127.0.0.1", port, create_app(session), threaded=True)
    print(
        f"review page of part {part}, model {session.model_label}: "
        f"http://127.0.0.1:{server.server_port}/ (Ctrl-C to stop)",
        flush=True,
    )
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
        store.close()


def _checked(part: str, model: str, db: str | None, strategy: str) -> None:
    """Exit 2 on a bad option, a part that is no stored id, or a model that is neither a
    file nor a stored model: before the learner, the store's SQLAlchemy and Flask load."""
    from service.cli.preflight import ArgumentError, looks_like_path, stored_or_files

    try:
        if strategy not in ("active", "random"):
            raise ArgumentError(f"--strategy: 'active' or 'random', got {strategy!r}")
        if looks_like_path(part):
            raise ArgumentError(
                f"--part: the id of a stored part, not a file: {part} (ingest stores a part)"
            )
        stored_or_files(part, model, db)
    except ArgumentError as e:
        fail_input(e, False)


def _session(store, part_id: str, spec: str, reviewer: str, strategy: str):
    """The ReviewSession of a stored part and a model file or stored model."""
    from robots.cell import CellError
    from robots.geometry import is_file
    from sequencing.rewards import LinearReward
    from service.learning.training import load_model as load_model_file
    from service.store import list_models, load_model, parse_ref
    from service.store.parts import get_part, get_part_with_geometry
    from service.web.review.drawing import PartPlan
    from service.web.review.session import ReviewSession

    part = get_part(store, part_id)
    try:
        drawn = get_part_with_geometry(store, part_id)  # the outline where the mesh is here
    except CellError:
        drawn = part
    if is_file(Path(spec)):
        found, label, name = load_model_file(spec), spec, None
    else:
        found = load_model(store, spec)
        name, version = parse_ref(spec)
        if version is None:
            version = max(m.version for m in list_models(store) if m.name == name)
        label = f"{name}@{version}"
    if not isinstance(found.reward, LinearReward):
        raise ValueError(
            f"model {spec}: the page refits the model after each answer, which needs a linear "
            "reward (train it without --reward mlp)"
        )
    return ReviewSession(
        store, part, PartPlan.of(drawn), found, label, name, reviewer=reviewer, strategy=strategy
    )


def _unstyled(record: logging.LogRecord) -> bool:
    """The request line without its ANSI colours: werkzeug colours a 404 yellow and a 400
    red whatever its stream is, which puts escape codes into a log."""
    record.msg, record.args = click.unstyle(record.getMessage()), ()
    return True
