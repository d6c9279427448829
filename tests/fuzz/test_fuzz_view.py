"""The 3-D view's validation file (issue 15), fed broken documents: read and fitted to its
plan as `cellseq view` does, it gives the view's marks or raises ViewInputError naming the
file, never anything else, within its stated time. ``make fuzz`` runs the long count; the
default run a derandomized few."""

from __future__ import annotations

import json
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mutations import fuzz_settings, json_documents

from robots.validation import validate_plan
from service.planning.planfile import plan_segments, read_plan
from service.web.view3d.scene import validation_marks
from service.web.view3d.validation import ViewInputError, read_validation

# CPU seconds: reading is milliseconds; fitting finds the closest approach again along the
# small plan's replay samples (a few hundred python-fcl distances).
FIT_SECONDS = 10.0


@pytest.fixture(scope="module")
def small_plan(small_plan_doc, small_cell, small_robot, work_dir):
    path = work_dir / "view-plan.json"
    path.write_text(json.dumps(small_plan_doc))
    segments = plan_segments(read_plan(path), small_robot, small_cell, path.name)
    report = validate_plan(small_robot, small_cell, segments)
    return small_robot, segments, json.loads(json.dumps(report.to_json()))


@given(data=st.data())
@fuzz_settings(short=30)
def test_validation_files(data, small_plan, small_cell, work_dir) -> None:
    robot, segments, report = small_plan
    path = work_dir / "validation.json"
    path.write_text(data.draw(json_documents(report)), encoding="utf-8", errors="replace")
    began = time.process_time()
    try:
        record = read_validation(path)
        validation_marks(robot, small_cell, segments, record, path.name)
    except ViewInputError as e:
        assert str(e).startswith((path.name, str(path))), str(e)
    took = time.process_time() - began
    assert took < FIT_SECONDS, f"took {took:.2f} CPU s, stated bound {FIT_SECONDS} s"
