"""Every RPC's request, fuzzed: its job (what a worker runs) answers or refuses with a
status the API documents, never a crash (which the server reports as INTERNAL), within a
stated time.

Requests are drawn from the message descriptors, so a field added to the .proto is fuzzed
without a change here; fields that name documents or files draw broken versions of valid
ones (the file fuzzers' strategies), the rest any value of their type.
"""

from __future__ import annotations

import importlib
import json
import time

import pytest
import yaml
from fuzzdocs import PLATE_A
from google.protobuf import timestamp_pb2
from google.protobuf.descriptor import FieldDescriptor as FD
from hypothesis import given
from hypothesis import strategies as st
from mutations import ODD_FLOATS, ODD_TEXT, fuzz_settings, json_documents, yaml_documents

from sequencing.model import Model
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS
from service.grpc.gen import planner_pb2 as pb
from service.grpc.inputs import RequestError
from service.grpc.jobs import JOBS
from service.grpc.pool import PRELOAD

# What the API may answer besides a response (docs/api.md): INTERNAL is not among them.
DOCUMENTED = {"invalid_argument", "not_found", "failed_precondition", "unavailable"}
BUDGET = 5.0  # s: the deadline the job is told about (caps each motion's planner time)
STATED_SECONDS = {"PlanCell": 60.0, "Validate": 20.0}  # others: 15 s
RPC_SHARE = 0.05  # of make fuzz's cases per parser: a valid PlanCell plans for seconds
CELL_NAME = "small-cell.yaml"  # the small cell, in the work folder (tests/fuzz/conftest.py)


@pytest.fixture(scope="module", autouse=True)
def served(tmp_path_factory, work_dir):
    """A fresh store, and the folders the jobs may read as a server's (docs/api.md, "Files
    on the server"): the work folder for cells and models, the shipped plates for parts.
    The modules a server's workers have imported before any job (its forkserver's preload)
    are imported here too: the first Train would otherwise spend its stated time on the
    learner's imports (29 s at load 14)."""
    for module in PRELOAD:
        importlib.import_module(module)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        mp.delenv("CELLSEQ_DATA_DIR", raising=False)
        mp.setenv("CELLSEQ_CELLS_DIR", str(work_dir))
        mp.setenv("CELLSEQ_MODELS_DIR", str(work_dir))
        mp.setenv("CELLSEQ_PARTS_DIR", str(PLATE_A.parent))
        yield


@pytest.fixture(scope="module")
def files(work_dir, small_cell, small_cell_doc, small_plan_doc) -> dict:
    """Field name → strategy, for the fields that name a document or a file."""
    model = work_dir / "plates.model.json"
    Model.linear(HIDDEN_WEIGHTS).save(model)
    not_a_model = work_dir / "not-a-model.json"
    not_a_model.write_text(json.dumps({"format": "x"}))
    # Names inside the folders, and ways out of them (absolute, .., a folder).
    paths = [PLATE_A.name, model.name, not_a_model.name, ".", "../x.yaml", "/etc/passwd"]
    part_doc = yaml.safe_load(PLATE_A.read_text())
    demo = (PLATE_A.parents[2] / "demos" / "plates.jsonl").read_text().splitlines()[0]
    plan = json.dumps(small_plan_doc)
    cell_text = yaml.safe_dump(small_cell_doc)
    return {
        "cellseq.v1.CellSource.path": _mostly(st.just(CELL_NAME), st.sampled_from(paths)),
        "cellseq.v1.CellSource.yaml": _mostly(st.just(cell_text), yaml_documents(small_cell_doc)),
        "cellseq.v1.PartSource.path": _mostly(st.just(PLATE_A.name), st.sampled_from(paths)),
        "cellseq.v1.PartSource.yaml": _mostly(
            st.just(PLATE_A.read_text()), yaml_documents(part_doc)
        ),
        "cellseq.v1.PartSource.stored_id": st.sampled_from(["plate-b", "plate-a-cut"]) | ODD_TEXT,
        "cellseq.v1.ModelSource.path": _mostly(st.just(model.name), st.sampled_from(paths)),
        "cellseq.v1.ModelSource.ref": st.sampled_from(["plates", "plates@1", "@", "a@b"])
        | ODD_TEXT,
        "cellseq.v1.PlanCellRequest.order": _mostly(
            st.sampled_from(["", "nearest", "learned", "given:t0,t1"]),
            st.sampled_from(["given:t1,t0,t0", "given:", "given:t9"]) | ODD_TEXT,
        ),
        "cellseq.v1.PlanMotionRequest.tool": _mostly(
            st.sampled_from(["", "drill-5", "drill-8"]), ODD_TEXT
        ),
        "cellseq.v1.PlanningOptions.planner_id": _mostly(
            st.sampled_from(["", "RRTConnect", "PRM", "BITstar"]), ODD_TEXT
        ),
        "cellseq.v1.ValidateRequest.plan_json": _mostly(
            st.just(plan), json_documents(small_plan_doc)
        ),
        "cellseq.v1.IngestDemosRequest.demos_jsonl": json_documents(json.loads(demo)),
        "cellseq.v1.IngestDemosRequest.part_yamls": st.lists(yaml_documents(part_doc), max_size=2),
        "cellseq.v1.SubmitPreferenceRequest.record_time": st.builds(
            timestamp_pb2.Timestamp,
            seconds=st.integers(-(2**63), 2**63 - 1),
            nanos=st.integers(-(2**31), 2**31 - 1),
        ),
        # a home-length list often, so that planning is reached; any list sometimes
        "cellseq.v1.PlanMotionRequest.start": _joints(),
        "cellseq.v1.PlanMotionRequest.goal": _joints(),
    }


def _joints() -> st.SearchStrategy[list[float]]:
    near_home = st.tuples(*(st.floats(-3.2, 3.2) for _ in range(6))).map(list)
    return _mostly(near_home, st.lists(ODD_FLOATS | st.floats(-1e308, 1e308), max_size=8))


def _scalar(field) -> st.SearchStrategy:
    """Plausible values three times in four (so that requests reach the work), any value of
    the type otherwise."""
    if field.type in (FD.TYPE_DOUBLE, FD.TYPE_FLOAT):
        return _mostly(st.sampled_from([0.0, 0.05, 0.5, 1.0]), ODD_FLOATS | st.just(1e-300))
    if field.type in (FD.TYPE_UINT32, FD.TYPE_FIXED32):
        return _mostly(st.sampled_from([0, 1, 2, 3, 8]), st.integers(0, 2**32 - 1))
    if field.type in (FD.TYPE_UINT64, FD.TYPE_FIXED64):
        return _mostly(st.integers(0, 8), st.integers(0, 2**64 - 1))
    if field.type == FD.TYPE_ENUM:
        known = st.sampled_from([v.number for v in field.enum_type.values])
        return _mostly(known, st.integers(-(2**31), 2**31 - 1))
    if field.type in (FD.TYPE_INT32, FD.TYPE_SINT32):
        return _mostly(st.integers(-2, 8), st.integers(-(2**31), 2**31 - 1))
    if field.type in (FD.TYPE_INT64, FD.TYPE_SINT64):
        return st.integers(-(2**63), 2**63 - 1)
    if field.type == FD.TYPE_BOOL:
        return st.booleans()
    if field.type == FD.TYPE_BYTES:
        return st.binary(max_size=64)
    return _mostly(st.sampled_from(["", "linear", "mlp", "travel", "plates"]), ODD_TEXT)


def _mostly(plausible: st.SearchStrategy, anything: st.SearchStrategy) -> st.SearchStrategy:
    return st.integers(0, 3).flatmap(lambda k: plausible if k else anything)


@st.composite
def message(draw: st.DrawFn, descriptor, files: dict, depth: int = 0):
    """A message of ``descriptor`` with a random subset of its fields set; one member of
    each oneof at most."""
    out = {}
    for oneof in descriptor.oneofs:
        chosen = draw(st.sampled_from([None, *oneof.fields]))
        if chosen is not None:
            out[chosen.name] = draw(_value(chosen, files, depth))
    for field in descriptor.fields:
        if field.containing_oneof is None and draw(st.booleans()):
            out[field.name] = draw(_value(field, files, depth))
    return descriptor._concrete_class(**out)


@st.composite
def near(draw: st.DrawFn, base, files: dict, depth: int = 0):
    """``base`` (a valid request) with about one field in six drawn anew, at every level:
    requests that get past the first checks into the work."""
    out = type(base)()
    out.CopyFrom(base)
    for field in base.DESCRIPTOR.fields:
        nested = field.type == FD.TYPE_MESSAGE and not _repeated(field)
        if nested and base.HasField(field.name) and draw(st.integers(0, 3)):
            getattr(out, field.name).CopyFrom(draw(near(getattr(base, field.name), files, depth)))
        elif not draw(st.integers(0, 5)):
            value = draw(_value(field, files, depth))
            out.ClearField(field.name)
            if value is not None:
                out.MergeFrom(type(base)(**{field.name: value}))
    return out


def _value(field, files: dict, depth: int) -> st.SearchStrategy:
    if field.full_name in files:
        return files[field.full_name]
    if field.type == FD.TYPE_MESSAGE:
        if depth >= 3 or field.message_type.full_name.startswith("google."):
            return st.none()
        single = message(field.message_type, files, depth + 1)
        return st.lists(single, max_size=2) if _repeated(field) else single
    if _repeated(field):
        return st.lists(_scalar(field), max_size=8)
    return _scalar(field)


def _repeated(field) -> bool:
    return field.is_repeated


REQUESTS = {
    "PlanSequence": pb.PlanSequenceRequest,
    "PlanMotion": pb.PlanMotionRequest,
    "PlanCell": pb.PlanCellRequest,
    "Validate": pb.ValidateRequest,
    "IngestDemos": pb.IngestDemosRequest,
    "Train": pb.TrainRequest,
    "ListModels": pb.ListModelsRequest,
    "ProposeOrders": pb.ProposeOrdersRequest,
    "AskPreference": pb.AskPreferenceRequest,
    "SubmitPreference": pb.SubmitPreferenceRequest,
}


@pytest.fixture(scope="module")
def bases(files, small_cell, small_cell_doc, small_plan_doc, work_dir) -> dict:
    """A valid request of each RPC, for ``near`` to vary."""
    home = list(small_cell.robot.home)
    demo = (PLATE_A.parents[2] / "demos" / "plates.jsonl").read_text().splitlines()[0]
    return {
        "PlanSequence": pb.PlanSequenceRequest(
            part=pb.PartSource(path=PLATE_A.name),
            model=pb.ModelSource(path="plates.model.json"),
            options=pb.SequencingOptions(beam_width=4, top_k=1),
        ),
        "PlanMotion": pb.PlanMotionRequest(
            cell=pb.CellSource(path=CELL_NAME),
            start=home,
            goal=[home[0] + 0.5, *home[1:]],
        ),
        "PlanCell": pb.PlanCellRequest(
            cell=pb.CellSource(yaml=yaml.safe_dump(small_cell_doc)), world=pb.WORLD_MODEL_CAD
        ),
        "Validate": pb.ValidateRequest(
            cell=pb.CellSource(path=CELL_NAME), plan_json=json.dumps(small_plan_doc)
        ),
        "IngestDemos": pb.IngestDemosRequest(
            demos_jsonl=demo, part_yamls=[(PLATE_A.parent / "plate-b.yaml").read_text()]
        ),
        "Train": pb.TrainRequest(name="plates"),
        "ListModels": pb.ListModelsRequest(),
        "ProposeOrders": pb.ProposeOrdersRequest(
            part=pb.PartSource(path=PLATE_A.name),
            model=pb.ModelSource(path="plates.model.json"),
            count=2,
        ),
        "AskPreference": pb.AskPreferenceRequest(
            part=pb.PartSource(path=PLATE_A.name),
            model=pb.ModelSource(path="plates.model.json"),
        ),
        "SubmitPreference": pb.SubmitPreferenceRequest(
            part_id="plate-b",
            orders=[pb.TaskOrder(task_ids=["t0", "t1"]), pb.TaskOrder(task_ids=["t1", "t0"])],
            ranking=[0],
            reviewer="fuzz",
        ),
    }


@pytest.mark.parametrize("rpc", list(REQUESTS))
@given(data=st.data())
@fuzz_settings(short=6, long_share=RPC_SHARE)
def test_requests_answer_or_are_refused_with_a_documented_status(rpc, data, files, bases) -> None:
    descriptor = REQUESTS[rpc].DESCRIPTOR
    request = data.draw(message(descriptor, files) | near(bases[rpc], files))
    if rpc == "IngestDemos":
        request.dry_run = True  # keep the store empty: Train then refuses at once
    began = time.perf_counter()
    try:
        JOBS[rpc](request.SerializeToString(), BUDGET, lambda _: None)
    except RequestError as e:
        assert e.code in DOCUMENTED, f"{e.code}: {e}"
        assert all(f and d for f, d in e.violations), e.violations
    took = time.perf_counter() - began
    bound = STATED_SECONDS.get(rpc, 15.0)
    assert took < bound, f"{rpc} took {took:.1f} s, stated bound {bound} s"


@pytest.mark.parametrize("rpc", ["PlanSequence", "PlanMotion", "Validate", "ProposeOrders"])
def test_the_valid_requests_the_fuzzer_varies_name_served_files(rpc, bases) -> None:
    """The bases' paths name files inside the folders served, so that varying them fuzzes
    the files' contents and not only the refusal of paths that leave the folders."""
    JOBS[rpc](bases[rpc].SerializeToString(), BUDGET, lambda _: None)
