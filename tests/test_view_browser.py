"""The view in a real browser: Debian's chromium, headless, driven by Playwright, opens the
page from disk (file://, no server, no network), draws the cell and moves the arm along the
plan: the pictures at t = 0 and mid-plan are not blank and differ where the arm is, and
nowhere else; play advances the time; a layer toggles; the page logs no error."""

from __future__ import annotations

import io

import numpy as np
import pytest

from robots.validation import validate_plan
from service.planning.cellplan import plan_cell
from service.web.view3d.build import view_of_plan
from service.web.view3d.page import write_html

CHANGED = 30  # a pixel changed when a channel moves by more than this (of 255)


@pytest.fixture(scope="module")
def page_file(tmp_path_factory, ur5, ur5_cell):
    """A three-task plate plan on CAD alone, its validation (it meets the hidden cable) and
    the view of both; the time at which the arm stands at the plan's middle task."""
    plan = plan_cell(ur5, ur5_cell, ["t0", "t1", "t2"])
    segments = [s.segment for s in plan.segments]
    report = validate_plan(ur5, ur5_cell, segments)
    path = tmp_path_factory.mktemp("view") / "view.html"
    write_html(view_of_plan(ur5, ur5_cell, segments, plan.order, report), path)
    ends = np.cumsum([s.trajectory.duration for s in segments])
    at_task = [e for s, e in zip(segments, ends, strict=True) if s.kind == "approach"]
    return path, float(at_task[len(at_task) // 2])


def _image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _not_blank(image: np.ndarray) -> None:
    colours = np.unique(image.reshape(-1, 3) // 8, axis=0)
    assert image.std() > 10 and len(colours) > 50, "the picture is (nearly) one colour"


def test_view_plays_the_plan_in_chromium(browser, page_file) -> None:
    path, mid = page_file
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(path.resolve().as_uri())
    page.wait_for_function("window.cellseqView && window.cellseqView.ready", timeout=60_000)
    assert page.evaluate("window.cellseqView.segments") > 0
    # Task numbers are HTML over the canvas and change style as tasks are done: off here.
    page.evaluate("window.cellseqView.show('labels', false)")
    view = page.locator("#view")

    page.evaluate("window.cellseqView.seek(0)")
    first = _image(view.screenshot())
    box0 = page.evaluate("window.cellseqView.screenBox(['robot', 'tool'])")
    page.evaluate(f"window.cellseqView.seek({mid})")
    middle = _image(view.screenshot())
    box1 = page.evaluate("window.cellseqView.screenBox(['robot', 'tool'])")
    _not_blank(first)
    _not_blank(middle)

    changed = np.abs(first - middle).max(axis=2) > CHANGED
    arm = np.zeros_like(changed)
    h, w = changed.shape
    for box in (box0, box1):
        top, bottom = max(0, int(box["top"]) - 4), min(h, int(box["bottom"]) + 5)
        left, right = max(0, int(box["left"]) - 4), min(w, int(box["right"]) + 5)
        arm[top:bottom, left:right] = True
    assert changed[arm].mean() > 0.01, "the arm did not move between t = 0 and mid-plan"
    assert changed[~arm].mean() < 0.001, "pixels away from the arm changed"

    hidden = page.evaluate("window.cellseqView.screenBox(['hidden'])")
    page.evaluate("window.cellseqView.show('hidden', false)")
    without = _image(view.screenshot())
    rows = slice(max(0, int(hidden["top"])), min(h, int(hidden["bottom"])))
    cols = slice(max(0, int(hidden["left"])), min(w, int(hidden["right"])))
    assert (np.abs(without - middle).max(axis=2) > CHANGED)[rows, cols].mean() > 0.01

    page.evaluate("window.cellseqView.seek(0)")
    page.get_by_role("button", name="play").click()
    page.wait_for_timeout(800)
    assert page.evaluate("window.cellseqView.time()") > 0.2
    assert errors == []
    page.close()
