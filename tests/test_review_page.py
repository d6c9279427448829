"""The review page in a real browser: `cellseq review` on a copy of a small store (two cut
shipped plates, their shipped demos, a trained model), Debian's chromium driven by
Playwright clicks an order, adds a comment and submits; the preference is in the store, the
model refitted and stored as its next version, the next question on the page. Then a ranking
of four proposals, and answers the server must refuse (nothing stored)."""

from __future__ import annotations

import json
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from sequencing.model import Model
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS
from service.store import list_models, open_store
from service.store.preferences import load_preferences

CELLSEQ = Path(sys.executable).with_name("cellseq")
URL = re.compile(r"http://127\.0\.0\.1:\d+/")


@pytest.fixture
def review(tmp_path, feedback_store):
    """`cellseq review` on a copy of the store: (page URL, store URL, the process)."""
    path = tmp_path / "cellseq.db"
    shutil.copy(feedback_store, path)
    db = f"sqlite:///{path}"
    command = [str(CELLSEQ), "review", "--db", db, "--part", "plate-b", "--model", "plates"]
    proc = subprocess.Popen(
        [*command, "--reviewer", "ada"],
        stdout=subprocess.PIPE,
        stderr=(tmp_path / "review.log").open("w"),
        text=True,
        # Ctrl-C as from a terminal, even when the tests run where SIGINT is ignored (a
        # background job of a script), which the command would inherit
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    try:
        found = URL.search(lines.get(timeout=120))
        assert found, (tmp_path / "review.log").read_text()
        yield found.group(0), db, proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def _preferences(db: str) -> list:
    store = open_store(db)
    try:
        return load_preferences(store, ["plate-b"])
    finally:
        store.close()


def _versions(db: str) -> list[str]:
    store = open_store(db)
    try:
        return [m.ref for m in list_models(store)]
    finally:
        store.close()


def _post(url: str, body: bytes, headers: dict[str, str]) -> tuple[int, dict]:
    request = urllib.request.Request(url, data=body, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=30) as reply:
            return reply.status, json.loads(reply.read())
    except urllib.error.HTTPError as e:
        text = e.read()
        return e.code, json.loads(
            text
        ) if e.headers.get_content_type() == "application/json" else {}


def test_an_engineer_picks_an_order_and_the_next_question_follows(browser, review):
    from playwright.sync_api import expect

    url, db, proc = review
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(url)
    expect(page.locator("h1")).to_contain_text("plate-b")
    expect(page.locator("#model")).to_have_text("plates@1")
    cards = page.locator(".card")
    expect(cards).to_have_count(2)
    for k in range(2):  # each order drawn: 10 numbered tasks, 9 moves, the part's outline
        svg = cards.nth(k).locator("svg")
        expect(svg.locator("circle.task")).to_have_count(10)
        expect(svg.locator("text.number")).to_have_count(10)
        expect(svg.locator("line.move")).to_have_count(9)
        expect(svg.locator("polygon.outline")).to_have_count(1)
    shown = json.loads(page.locator("#shown").text_content())
    numbers = cards.nth(1).locator("text.number").all_text_contents()
    assert numbers == [str(k) for k in range(1, 11)]

    submit = page.get_by_role("button", name="Submit answer")
    expect(submit).to_be_disabled()
    page.get_by_role("button", name="Choose order B").click()
    expect(cards.nth(1)).to_have_class(re.compile(r"\branked\b"))
    expect(cards.nth(1).locator(".rank")).to_have_text("best")
    page.get_by_label("Comment (optional)").fill("B finishes a row before the next")
    submit.click()
    expect(page.locator("#model")).to_have_text("plates@2", timeout=120_000)  # reloaded

    stored = _preferences(db)
    assert len(stored) == 1
    answer = stored[0]
    assert answer.orders == shown and answer.ranking == [1]
    assert (answer.reviewer, answer.comment, answer.source) == (
        "ada",
        "B finishes a row before the next",
        "review page",
    )
    assert _versions(db) == ["plates@1", "plates@2"]
    expect(page.locator("#answered")).to_have_text("1")
    expect(page.locator(".card")).to_have_count(2)  # the next question
    expect(page.get_by_role("button", name="Submit answer")).to_be_disabled()

    page.goto(url + "?orders=4")  # rank four proposals: C best, then A
    expect(page.locator(".card")).to_have_count(4)
    ranked = json.loads(page.locator("#shown").text_content())
    page.get_by_role("button", name="Choose order C").click()
    page.get_by_role("button", name="Choose order A").click()
    expect(page.locator(".card").nth(0).locator(".rank")).to_have_text("2nd")
    page.get_by_role("button", name="Submit answer").click()
    expect(page.locator("#model")).to_have_text("plates@3", timeout=120_000)
    last = _preferences(db)[-1]
    assert last.orders == ranked and last.ranking == [2, 0] and last.comment is None
    assert errors == []
    page.close()

    same = json.dumps({"orders": [shown[0], shown[0]], "ranking": [0], "reviewer": "ada"})
    answers = url + "api/answers"
    status, reply = _post(answers, same.encode(), {"Content-Type": "application/json"})
    assert status == 400 and reply["errors"][0].startswith("orders[1]: the same order")
    assert _post(answers, same.encode(), {"Content-Type": "text/plain"})[0] == 415
    elsewhere = {"Content-Type": "application/json", "Host": "example.com"}
    assert _post(answers, same.encode(), elsewhere)[0] == 403
    assert len(_preferences(db)) == 2
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 0


def test_a_bad_answer_names_its_field(review):
    url, db, _ = review
    with urllib.request.urlopen(url + "api/question", timeout=60) as reply:
        shown = json.loads(reply.read())
    first, second = (o["order"] for o in shown["orders"])
    cases = {
        "unknown task": ([first, [*second[:-1], "x9"]], [0], "orders[1][9]"),
        "not a permutation": ([first, [second[0], *second[:-1]]], [0], "orders[1][1]"),
        "out of range": ([first, second], [5], "ranking"),
    }
    for name, (orders, ranking, field) in cases.items():
        body = json.dumps({"orders": orders, "ranking": ranking, "reviewer": "ada"}).encode()
        request = urllib.request.Request(
            url + "api/answers", data=body, headers={"Content-Type": "application/json"}
        )
        with pytest.raises(urllib.error.HTTPError) as caught:
            urllib.request.urlopen(request, timeout=30)
        assert caught.value.code == 400, name
        errors = json.loads(caught.value.read())["errors"]
        assert any(e.startswith(f"{field}:") for e in errors), (name, errors)
    assert _preferences(db) == []


def test_the_page_counts_answers_in_words_and_the_log_has_no_ansi_codes(review, tmp_path):
    """`cellseq review` with its stderr in a file: werkzeug's request lines without the
    colours it gives a 404 or a 400, and "1 answer" on the page (issue 29)."""
    url = review[0]

    def page() -> str:
        with urllib.request.urlopen(url, timeout=60) as reply:
            return reply.read().decode()

    assert '<span id="answered">0</span> answers stored' in page()
    with pytest.raises(urllib.error.HTTPError) as missing:
        urllib.request.urlopen(url + "nope", timeout=30)
    assert missing.value.code == 404
    with urllib.request.urlopen(url + "api/question", timeout=60) as reply:
        orders = [o["order"] for o in json.loads(reply.read())["orders"]]
    json_body = {"Content-Type": "application/json"}
    answer = json.dumps({"orders": orders, "ranking": [1], "reviewer": "ada"}).encode()
    assert _post(url + "api/answers", answer, json_body)[0] == 201
    assert '<span id="answered">1</span> answer stored' in page()
    same = json.dumps({"orders": [orders[0]] * 2, "ranking": [0], "reviewer": "ada"}).encode()
    assert _post(url + "api/answers", same, json_body)[0] == 400
    log = (tmp_path / "review.log").read_text()
    assert '"GET /nope HTTP/1.1" 404' in log and '"POST /api/answers HTTP/1.1" 400' in log, log
    assert "\x1b[" not in log


def test_review_refuses_what_it_cannot_serve(tmp_path, feedback_store):
    """Exit 2 naming the problem, before serving anything."""
    from typer.testing import CliRunner

    from service.cli.app import app

    path = tmp_path / "cellseq.db"
    shutil.copy(feedback_store, path)
    db = f"sqlite:///{path}"
    runner = CliRunner()
    cases = {
        "plate-z|plates": "part 'plate-z' is not in the store",
        "plate-b|molds": "model 'molds' is not in the store",
        "plate-b|plates@7": "model 'plates@7' is not in the store; stored: plates@1",
    }
    old = tmp_path / "hidden.model.json"  # weights alone: no posterior to ask with
    Model.linear(HIDDEN_WEIGHTS).save(old)
    cases[f"plate-b|{old}"] = "no stored posterior"
    for spec, message in cases.items():
        part, model = spec.split("|")
        result = runner.invoke(app, ["review", "--db", db, "--part", part, "--model", model])
        assert result.exit_code == 2 and message in result.stderr, (spec, result.output)
    missing = runner.invoke(
        app,
        [
            "review",
            "--db",
            f"sqlite:///{tmp_path / 'none.db'}",
            "--part",
            "plate-b",
            "--model",
            "plates",
        ],
    )
    assert missing.exit_code == 2 and missing.stderr.strip()


def test_an_engineer_corrects_an_order_by_dragging_and_typing_it(browser, review):
    """Drag a task, type the order, submit: the correction is a demo of the part with the
    reviewer and the order and model it corrected, the model refitted; a bad one is refused
    naming its field, and nothing stored."""
    from playwright.sync_api import expect

    url, db, _ = review
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.goto(url)
    proposed = json.loads(page.locator("#shown").text_content())[0]
    expect(page.locator("#correction")).to_be_hidden()
    page.get_by_role("button", name="Correct order A").click()
    items = page.locator("#corrected li")
    expect(items).to_have_count(10)
    items.nth(1).drag_to(items.nth(0))  # the second task dropped on the first: done first
    dragged = [proposed[1], proposed[0], *proposed[2:]]
    typed = page.get_by_label("Order (task ids)")
    expect(typed).to_have_value(" ".join(dragged))
    mine = [*dragged[:-2], dragged[-1], dragged[-2]]  # and the last two typed the other way
    typed.fill(" ".join(mine))
    expect(items.nth(9)).to_have_text(mine[9])
    page.get_by_label("Comment (optional)").fill("start where the sheet is clamped")
    page.get_by_role("button", name="Submit correction").click()
    expect(page.locator("#model")).to_have_text("plates@2", timeout=120_000)
    expect(page.locator("#answered")).to_have_text("1")
    assert errors == []
    page.close()

    (stored,) = _corrections(db)
    assert (stored.sequence, stored.proposed, stored.model) == (mine, proposed, "plates@1")
    assert (stored.reviewer, stored.comment, stored.source) == (
        "ada",
        "start where the sheet is clamped",
        "review page",
    )
    bad = {"sequence": [*mine[:-1], "x9"], "corrects": proposed, "reviewer": "ada"}
    status, reply = _post(
        url + "api/corrections", json.dumps(bad).encode(), {"Content-Type": "application/json"}
    )
    assert status == 400 and reply["errors"][0].startswith("sequence[9]: unknown task id 'x9'")
    assert len(_corrections(db)) == 1


def _corrections(db: str) -> list:
    from service.store.corrections import load_corrections

    store = open_store(db)
    try:
        return load_corrections(store, ["plate-b"])
    finally:
        store.close()
