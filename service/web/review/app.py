"""The review page's web app (Flask): one page and three JSON calls over a ReviewSession.

    GET  /              the page: the question's two orders side by side (?orders=N: N
                        proposals to rank), drawn on the part, to pick or rank, a comment
    GET  /api/question  what the page shows, as JSON (the drawings included)
    POST /api/answers   {"orders": [[ids]], "ranking": [i], "reviewer", "comment"}: stored,
                        201 {"new", "content_hash"}; 400 {"errors": ["field: problem"]}
    POST /api/corrections  {"sequence": [ids], "corrects": [ids], "reviewer", "comment"}:
                        the engineer's order in place of a proposed one, stored as a demo
                        of the part (the session's model named as the proposer), as above
    POST /api/update    the model refitted on everything stored: 200 {"model", "stored"}

A store that fails under a call (its database gone) is 503 {"errors": ["store failure: ..."]}.

Only JSON is accepted for the calls that change something, and only from a page this
server served (Host a loopback name): another site open in the engineer's browser can send
neither a cross-origin JSON request without a preflight (which gets no CORS answer) nor
one through a DNS name rebound to this machine.
"""

from __future__ import annotations

from typing import Any

from flask import Flask, abort, jsonify, render_template, request
from sqlalchemy.exc import SQLAlchemyError

from robots.issues import FileError
from service.store.failure import store_failure
from service.web.review.session import MAX_RANKED, ReviewSession

LOCAL_HOSTS = frozenset({"127.0.0.1", "localhost", "[::1]", "::1"})


def create_app(session: ReviewSession, hosts: frozenset[str] = LOCAL_HOSTS) -> Flask:
    """The app serving `session`; requests whose Host is not in `hosts` are refused (403)."""
    app = Flask(__name__)
    app.json.sort_keys = False

    @app.before_request
    def _local_only() -> None:
        if request.host.rsplit(":", 1)[0] not in hosts:
            abort(403, "this page answers on its loopback address only")

    @app.get("/")
    def page() -> str:
        shown = session.shown(_count())
        return render_template(
            "review.html",
            shown=shown,
            reviewer=session.reviewer,
            answered=session.answered(),
            updates=session.updates,
            stored_model=session.model_name is not None,
            tools=session.plan.colours,
        )

    @app.get("/api/question")
    def question() -> Any:
        return jsonify(session.shown(_count()))

    @app.post("/api/answers")
    def answers() -> Any:
        body = _json_body()
        problems = _shape(body, _ANSWER)
        if problems:
            return jsonify({"errors": problems}), 400
        comment = body.get("comment") or None
        try:
            new, digest = session.submit(body["orders"], body["ranking"], body["reviewer"], comment)
        except FileError as e:
            return jsonify({"errors": [f"{i.field}: {i.message}" for i in e.issues]}), 400
        return jsonify({"new": new, "content_hash": digest}), 201

    @app.post("/api/corrections")
    def corrections() -> Any:
        body = _json_body()
        problems = _shape(body, _CORRECTION)
        if problems:
            return jsonify({"errors": problems}), 400
        comment = body.get("comment") or None
        try:
            new, digest = session.submit_correction(
                body["sequence"], body["corrects"], body["reviewer"], comment
            )
        except FileError as e:
            return jsonify({"errors": [f"{i.field}: {i.message}" for i in e.issues]}), 400
        return jsonify({"new": new, "content_hash": digest}), 201

    @app.post("/api/update")
    def update() -> Any:
        _json_body()
        return jsonify(session.update())

    @app.errorhandler(SQLAlchemyError)
    def store_failed(e: SQLAlchemyError) -> Any:
        return jsonify({"errors": [store_failure(e)]}), 503

    return app


def _count() -> int:
    raw = request.args.get("orders", "2")
    # at most 2 ASCII digits: str.isdigit() also passes "²", and int() refuses 4,300 digits
    if not (raw.isascii() and raw.isdigit() and len(raw) <= 2) or not 2 <= int(raw) <= MAX_RANKED:
        abort(400, f"orders: a whole number from 2 to {MAX_RANKED}")
    return int(raw)


def _json_body() -> dict[str, Any]:
    if not request.is_json:
        abort(415, "send application/json")
    body = request.get_json(silent=True)
    if not isinstance(body, dict):
        abort(400, "expected a JSON object")
    return body


def _shape(body: dict[str, Any], fields: tuple[str, ...]) -> list[str]:
    """What the store's validation cannot word well: the keys of an answer or correction
    (`fields`, the required ones, and a comment) and their JSON types (the record's fields
    are then checked by `service.learning.feedback.answer` or `correct`)."""
    problems = [f"{k}: missing" for k in fields if k not in body]
    problems += [f"{k}: unknown field" for k in sorted(body.keys() - {*fields, "comment"})]
    if "reviewer" in body and not isinstance(body["reviewer"], str):
        problems.append("reviewer: expected a string")
    if body.get("comment") is not None and not isinstance(body["comment"], str):
        problems.append("comment: expected a string")
    return problems


_ANSWER = ("orders", "ranking", "reviewer")
_CORRECTION = ("sequence", "corrects", "reviewer")
