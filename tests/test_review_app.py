"""The review page without a browser: the drawing as XML (tasks where the part file puts
them, y up, the box outline), and the app through Flask's test client on a model file,
whose refits stay in the server (no version stored) while the answers are stored."""

from __future__ import annotations

import itertools
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from robots import EXAMPLE_CELLS as CELLS
from robots.cell import load_part
from service.store import export_model, get_part, list_models, open_store
from service.store.preferences import load_preferences
from service.web.review.app import create_app
from service.web.review.drawing import PAD, WIDTH, PartPlan
from service.web.review.session import ReviewSession

SVG = "{http://www.w3.org/2000/svg}"


def test_an_order_is_drawn_where_the_part_file_puts_its_tasks():
    part = load_part(CELLS / "parts" / "plates" / "plate-h.yaml")  # a 300 x 240 mm box
    plan = PartPlan.of(part)
    order = [t.id for t in part.tasks]
    root = ET.fromstring(plan.svg(order, "plate-h in file order"))
    dots = root.findall(f"{SVG}circle[@class='task']")
    assert [d.get("data-task") for d in dots] == order
    numbers = [t.text for t in root.findall(f"{SVG}text[@class='number']")]
    assert numbers == [str(k) for k in range(1, len(order) + 1)]
    moves = root.findall(f"{SVG}line")
    assert len(moves) == len(order) - 1
    changes = [m for m in moves if "tool-change" in m.get("class")]
    tools = [t.tool for t in part.tasks]
    assert len(changes) == sum(a != b for a, b in itertools.pairwise(tools)) > 0
    # the box's corners are the outline, the width fills the drawing, y grows upwards
    corners = [
        tuple(map(float, p.split(","))) for p in root.find(f"{SVG}polygon").get("points").split()
    ]
    xs, ys = sorted({x for x, _ in corners}), sorted({y for _, y in corners})
    assert len(corners) == 4 and xs == [PAD, WIDTH - PAD]
    scale = (WIDTH - 2 * PAD) / 0.3
    assert ys[1] - ys[0] == pytest.approx(0.24 * scale, abs=0.2)
    for dot, task in zip(dots, part.tasks, strict=True):
        x, y = float(dot.get("cx")), float(dot.get("cy"))
        assert x == pytest.approx(PAD + (task.position[0] + 0.15) * scale, abs=0.1)
        assert y == pytest.approx(ys[1] - (task.position[1] + 0.12) * scale, abs=0.1)


def test_without_geometry_the_outline_surrounds_the_tasks():
    part = load_part(CELLS / "parts" / "plates" / "plate-b.yaml").model_copy(
        update={"geometry": None}
    )
    plan = PartPlan.of(part)
    xs = [x for x, _ in plan.outline]
    ys = [y for _, y in plan.outline]
    for x, y in plan.xy.values():
        assert min(xs) < x < max(xs) and min(ys) < y < max(ys)


@pytest.fixture
def app_on_a_model_file(tmp_path, feedback_store):
    path = tmp_path / "cellseq.db"
    shutil.copy(feedback_store, path)
    store = open_store(f"sqlite:///{path}")
    model_file = tmp_path / "plates.model.json"
    export_model(store, "plates@1", model_file)
    from service.learning.training import load_model

    part = get_part(store, "plate-b")
    session = ReviewSession(
        store, part, PartPlan.of(part), load_model(model_file), str(model_file), None, "ada"
    )
    yield create_app(session).test_client(), session, store
    store.close()


def test_a_model_file_is_refitted_in_the_server_only(app_on_a_model_file):
    client, session, store = app_on_a_model_file
    page = client.get("/")
    assert page.status_code == 200 and b"refits are kept in this server only" in page.data
    shown = client.get("/api/question").get_json()
    orders = [o["order"] for o in shown["orders"]]
    n = shown["common_start"]
    assert orders[0][:n] == orders[1][:n] and orders[0][n] != orders[1][n]
    if n:
        assert f"agree on their first {n} task".encode() in page.data
    stored = client.post(
        "/api/answers", json={"orders": orders, "ranking": [1], "reviewer": "ada", "comment": ""}
    )
    assert stored.status_code == 201 and stored.get_json()["new"]
    before = session.model.weights
    updated = client.post("/api/update", json={}).get_json()
    assert updated["stored"] is False and updated["model"] == session.model_label
    assert session.model.weights != before and session.updates == 1
    assert [m.ref for m in list_models(store)] == ["plates@1"]
    (answer,) = load_preferences(store, ["plate-b"])
    assert answer.ranking == [1] and answer.comment is None


def test_up_to_five_orders_to_rank_are_the_most_informative_beyond_the_best(app_on_a_model_file):
    client, _, _ = app_on_a_model_file
    asked = client.get("/api/question?orders=4").get_json()
    assert asked["strategy"] == "ranking" and asked["asked"] == "active"
    assert len(asked["orders"]) == 4 and asked["information"] > 0
    page = client.get("/?orders=4")
    assert b"The 4 proposals whose ranking should teach the model most" in page.data
    best = client.get("/api/question?orders=6").get_json()
    assert "asked" not in best and len(best["orders"]) == 6
    assert b"The 6 best proposals" in client.get("/?orders=6").data


def test_the_app_refuses_what_it_should(app_on_a_model_file):
    client, _, store = app_on_a_model_file
    orders = [o["order"] for o in client.get("/api/question").get_json()["orders"]]
    answer = {"orders": orders, "ranking": [0], "reviewer": "ada"}
    assert client.get("/?orders=9").status_code == 400
    for count in ("²", "9" * 5000):  # a digit to isdigit(); more digits than int() reads
        assert client.get(f"/api/question?orders={count}").status_code == 400
    assert client.get("/", headers={"Host": "attacker.example"}).status_code == 403
    assert client.post("/api/answers", data="{}", content_type="text/plain").status_code == 415
    extra = client.post("/api/answers", json={**answer, "when": "now"})
    assert extra.status_code == 400 and extra.get_json()["errors"] == ["when: unknown field"]
    typed = client.post("/api/answers", json={**answer, "reviewer": 7})
    assert typed.get_json()["errors"] == ["reviewer: expected a string"]
    assert load_preferences(store, ["plate-b"]) == []


def test_a_store_that_fails_under_the_page_is_a_503_naming_it(app_on_a_model_file):
    client, _, store = app_on_a_model_file
    orders = [o["order"] for o in client.get("/api/question").get_json()["orders"]]
    store.engine.dispose()  # every connection to the file goes, then the file is no database
    path = Path(store.engine.url.database)
    for stale in path.parent.glob(path.name + "-*"):  # the WAL and its index
        stale.unlink()
    path.write_bytes(b"these are not the pages of an SQLite database\n" * 100)
    failed = client.post("/api/answers", json={"orders": orders, "ranking": [0], "reviewer": "a"})
    assert failed.status_code == 503, failed.get_data()
    assert failed.get_json()["errors"][0].startswith("store failure: DatabaseError")
