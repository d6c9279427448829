"""The server reads files only inside the folders its operator names (issue 31).

A real server serves a data folder in tmp_path (``--data-dir``: cells/, parts/, models/);
canaries lie beside it, outside: a shadow-format file with a unique hash, YAML and JSON
files with unique top-level keys, a file of lines ending in ``:``, a usable STL mesh, a URDF
and a model file, with symlinks from inside the folders pointing out to them, a FIFO and a
device. Every probe of issue 31 is replayed over every field that takes a path and every
file reference inside a document: absolute paths, ``..`` out, symlinks out, FIFOs and
devices, each to a canary and to a file that does not exist. Every probe of a field gets
one answer, the same whether its target exists or not (so existence does not leak), and
nothing of the canaries comes back (status messages, field violations, the store,
view_html). Files inside the folders still work.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import grpc
import numpy as np
import pytest
import trimesh
import yaml
from google.rpc import error_details_pb2
from grpctest import GOAL, HOME, PLATE_A, UR5_CELL, running, small_part

from sequencing import Model
from service.grpc.client import field_violations
from service.grpc.gen import planner_pb2 as pb
from service.web.view3d.page import scene_of

TOKEN = f"canary{secrets.token_hex(8)}"  # in every canary; no answer may carry it
CANARIES = {
    "shadow": f"root:$6${TOKEN}$hash:19700:0:99999:7:::\ndaemon:*:19700:0:99999:7:::\n",
    "keys.yaml": f"{TOKEN}_top: 1\n{TOKEN}_other:\n  nested: {TOKEN}_value\n",
    "keys.json": json.dumps({f"{TOKEN}_json": 1, "tasks": [{"id": f"{TOKEN}_task"}]}),
    "colons.txt": f"{TOKEN}_line_one:\n{TOKEN}_line_two:\n",
    "model.json": json.dumps({"format": f"{TOKEN}_format"}),
    "robot.urdf": f'<robot name="{TOKEN}"><link name="{TOKEN}_link"/></robot>',
    "shadow.stl": f"root:$6${TOKEN}$hash:19700:0:99999:7:::\n",
}
DOCUMENTS = ("shadow", "keys.yaml", "keys.json", "colons.txt", "model.json", "robot.urdf")
MESHES = ("secret.stl", "shadow.stl")
# From the machine's own files, should a probe of /etc get through.
SYSTEM_NEEDLES = ("root:x:0:0", "daemon:", "/bin/sh", "/usr/sbin/nologin")
# Box sides: the canary mesh's and the legitimate one's vertices are nobody else's.
CANARY_BOX, LEGIT_BOX = (0.4003, 0.3003, 0.0103), (0.4001, 0.3001, 0.0101)


@dataclass(frozen=True)
class Site:
    top: Path  # holds both: no server path under it may appear in an answer
    outside: Path
    data: Path
    canary_stl: bytes
    canary_vertices: list[bytes]
    legit_vertices: list[bytes]

    def root(self, name: str) -> Path:
        return self.data / name


def _box(path: Path, sides: tuple[float, float, float]) -> list[bytes]:
    """An STL box at ``path``; its vertices as the view stores them (float32)."""
    mesh = trimesh.creation.box(extents=sides)
    mesh.export(path)
    return [v.tobytes() for v in np.asarray(trimesh.load(path).vertices, dtype=np.float32)]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Site:
    top = tmp_path_factory.mktemp("site")
    outside, data = top / "outside", top / "data"
    outside.mkdir()
    for name, text in CANARIES.items():
        (outside / name).write_text(text)
    canary_vertices = _box(outside / "secret.stl", CANARY_BOX)  # a usable mesh
    cells, parts, models = data / "cells", data / "parts", data / "models"
    (parts / "plates").mkdir(parents=True)
    shutil.copy(PLATE_A, parts / "plates")
    cell = yaml.safe_load(UR5_CELL.read_text())
    cell["part"]["file"] = "../parts/plates/plate-a.yaml"  # from cells/ into parts/
    cells.mkdir()
    (cells / "ur5.yaml").write_text(yaml.safe_dump(cell))
    (parts / "legit").mkdir()
    legit_vertices = _box(parts / "legit" / "inside.stl", LEGIT_BOX)
    models.mkdir()
    Model.linear({"travel": -5.0, "tool_change": -3.0}).save(models / "model.json")
    for root in (cells, parts, models):
        for name in (*CANARIES, "secret.stl", "missing.yaml", "missing.stl"):
            (root / f"escape-{name}").symlink_to(outside / name)  # dangling for missing.*
        (root / "escape-dir").symlink_to(outside)
        for suffix in (".yaml", ".stl"):
            os.mkfifo(root / f"fifo{suffix}")
            (root / f"dev-zero{suffix}").symlink_to("/dev/zero")
    return Site(
        top,
        outside,
        data,
        (outside / "secret.stl").read_bytes(),
        canary_vertices,
        legit_vertices,
    )


@pytest.fixture(scope="module")
def client(site, tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(site.top / "cellseq.db"))
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))
        with running(workers=1, queue_size=4, cells=None, parts=None, data=site.data) as (
            _,
            client,
        ):
            yield client


def probes(site: Site, start: Path, root: str, kind: str) -> dict[str, str]:
    """Every way out of the server's folders, each to a canary and to nothing: label →
    the path as a request or a document gives it, relative to ``start`` (the folder it is
    resolved against), through the links planted in folder ``root``. ``kind``: "document"
    and "mesh" (names with a mesh suffix) name files, "folder" folders."""
    links = site.root(root)

    def rel(path: Path) -> str:
        return os.path.relpath(path, start)

    suffix = ".stl" if kind == "mesh" else ".yaml"
    names = {"document": DOCUMENTS, "mesh": MESHES, "folder": ()}[kind]
    found = {}
    for name in (*names, f"missing{suffix}"):
        target = site.outside / name
        found[f"absolute {name}"] = str(target)
        found[f"up and out to {name}"] = rel(target)
        found[f"down, up and out to {name}"] = f"a/b/../../{rel(target)}"
        found[f"a symlink to {name}"] = rel(links / f"escape-{name}")
        found[f"through a symlinked folder to {name}"] = rel(links / "escape-dir" / name)
    found |= {
        "a FIFO": rel(links / f"fifo{suffix}"),
        "a symlink to a device": rel(links / f"dev-zero{suffix}"),
        "a NUL byte": f"x\0y{suffix}",
    }
    if kind != "mesh":
        found |= {
            "/etc/passwd": "/etc/passwd",
            "/etc/shadow": "/etc/shadow",
            "a missing system file": "/etc/no-such-file",
            "a device": "/dev/zero",
            "the folder above": "..",
        }
    if kind == "folder":
        found |= {
            "the outside folder": str(site.outside),
            "up and out to the outside folder": rel(site.outside),
            "a symlinked folder": rel(links / "escape-dir"),
            "/etc": "/etc",
        }
    return found


# ------------------------------------------------------------------ the requests probed

LEGIT_CELL = pb.CellSource(path="ur5.yaml")
LEGIT_PART = pb.PartSource(path="plates/plate-a.yaml")
LEGIT_MODEL = pb.ModelSource(path="model.json")


def _inline_cell(edit: Callable[[dict], None]) -> pb.CellSource:
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {**small_part(2), "pose": doc["part"]["pose"]}
    edit(doc)
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def _mesh(path: str) -> dict:
    return {"type": "mesh", "file": path}


def _part_with_mesh(path: str) -> str:
    return yaml.safe_dump({**small_part(2), "geometry": _mesh(path)})


@dataclass(frozen=True)
class Case:
    """A field that takes a path, in one RPC: where its paths are resolved and how the
    request is built."""

    field: str  # the field violation expected
    root: str  # the server's folder its paths are relative to
    kind: str  # document, mesh or folder
    call: Callable  # (client, path) -> the call's answer, or raises grpc.RpcError


def _unary(method: str, build: Callable[[str], object]) -> Callable:
    return lambda client, path: getattr(client.stub, method)(build(path), timeout=60)


def _streamed(build: Callable[[str], pb.PlanCellRequest]) -> Callable:
    return lambda client, path: client.final_plan(build(path), timeout=60)


def _operation(build: Callable[[str], pb.PlanCellRequest]) -> Callable:
    def call(client, path: str):
        return client.wait(client.start_plan_cell(build(path)).name, timeout=60)

    return call


def _set_robot(key: str, value) -> Callable[[dict], None]:
    return lambda d: d["robot"].update({key: value})


CASES = {
    # CellSource.path
    "PlanMotion cell.path": Case(
        "cell.path",
        "cells",
        "document",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(cell=pb.CellSource(path=p), start=HOME, goal=GOAL),
        ),
    ),
    "PlanCell cell.path": Case(
        "cell.path",
        "cells",
        "document",
        _streamed(lambda p: pb.PlanCellRequest(cell=pb.CellSource(path=p), view=True)),
    ),
    "Validate cell.path": Case(
        "cell.path",
        "cells",
        "document",
        _unary("Validate", lambda p: pb.ValidateRequest(cell=pb.CellSource(path=p))),
    ),
    "StartPlanCell cell.path": Case(
        "cell.path",
        "cells",
        "document",
        _operation(lambda p: pb.PlanCellRequest(cell=pb.CellSource(path=p))),
    ),
    # PartSource.path
    "PlanSequence part.path": Case(
        "part.path",
        "parts",
        "document",
        _unary(
            "PlanSequence",
            lambda p: pb.PlanSequenceRequest(part=pb.PartSource(path=p), model=LEGIT_MODEL),
        ),
    ),
    "PlanCell part.path": Case(
        "part.path",
        "parts",
        "document",
        _streamed(lambda p: pb.PlanCellRequest(cell=LEGIT_CELL, part=pb.PartSource(path=p))),
    ),
    "ProposeOrders part.path": Case(
        "part.path",
        "parts",
        "document",
        _unary(
            "ProposeOrders",
            lambda p: pb.ProposeOrdersRequest(part=pb.PartSource(path=p), model=LEGIT_MODEL),
        ),
    ),
    "AskPreference part.path": Case(
        "part.path",
        "parts",
        "document",
        _unary(
            "AskPreference",
            lambda p: pb.AskPreferenceRequest(part=pb.PartSource(path=p), model=LEGIT_MODEL),
        ),
    ),
    # ModelSource.path
    "PlanSequence model.path": Case(
        "model.path",
        "models",
        "document",
        _unary(
            "PlanSequence",
            lambda p: pb.PlanSequenceRequest(part=LEGIT_PART, model=pb.ModelSource(path=p)),
        ),
    ),
    "ProposeOrders model.path": Case(
        "model.path",
        "models",
        "document",
        _unary(
            "ProposeOrders",
            lambda p: pb.ProposeOrdersRequest(part=LEGIT_PART, model=pb.ModelSource(path=p)),
        ),
    ),
    "AskPreference model.path": Case(
        "model.path",
        "models",
        "document",
        _unary(
            "AskPreference",
            lambda p: pb.AskPreferenceRequest(part=LEGIT_PART, model=pb.ModelSource(path=p)),
        ),
    ),
    "PlanCell model.path": Case(
        "model.path",
        "models",
        "document",
        _streamed(
            lambda p: pb.PlanCellRequest(
                cell=LEGIT_CELL, model=pb.ModelSource(path=p), order="learned"
            )
        ),
    ),
    # references inside an inline cell, resolved against the folder of their kind
    "inline cell part.file": Case(
        "cell.yaml.part.file",
        "parts",
        "document",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(
                cell=_inline_cell(lambda d: d.update(part={"file": p})), start=HOME, goal=GOAL
            ),
        ),
    ),
    "inline cell robot.urdf": Case(
        "cell.yaml.robot.urdf",
        "cells",
        "document",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(
                cell=_inline_cell(lambda d: d.update(robot={"urdf": p, "home": [0.0] * 6})),
                start=HOME,
                goal=GOAL,
            ),
        ),
    ),
    "inline cell robot.srdf": Case(
        "cell.yaml.robot.srdf",
        "cells",
        "document",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(
                cell=_inline_cell(_set_robot("srdf", p)), start=HOME, goal=GOAL
            ),
        ),
    ),
    "inline cell robot.package_dirs": Case(
        "cell.yaml.robot.package_dirs",
        "cells",
        "folder",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(
                cell=_inline_cell(_set_robot("package_dirs", [p])), start=HOME, goal=GOAL
            ),
        ),
    ),
    "inline cell obstacle mesh": Case(
        "cell.yaml.obstacles[5].geometry.file",  # after the cell's five
        "parts",
        "mesh",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(
                cell=_inline_cell(
                    lambda d: d["obstacles"].append({"name": "probe", "geometry": _mesh(p)})
                ),
                start=HOME,
                goal=GOAL,
            ),
        ),
    ),
    "inline cell tool mesh": Case(
        "cell.yaml.tools[0].shapes[0].geometry.file",
        "parts",
        "mesh",
        _unary(
            "PlanMotion",
            lambda p: pb.PlanMotionRequest(
                cell=_inline_cell(lambda d: d["tools"][0]["shapes"][0].update(geometry=_mesh(p))),
                start=HOME,
                goal=GOAL,
            ),
        ),
    ),
    "inline cell part mesh, viewed": Case(
        "cell.yaml.part.geometry.file",
        "parts",
        "mesh",
        _streamed(
            lambda p: pb.PlanCellRequest(
                cell=_inline_cell(lambda d: d["part"].update(geometry=_mesh(p))),
                world=pb.WORLD_MODEL_CAD,
                view=True,
            )
        ),
    ),
    "inline part mesh, viewed": Case(
        "part.yaml.geometry.file",
        "parts",
        "mesh",
        _streamed(
            lambda p: pb.PlanCellRequest(
                cell=LEGIT_CELL,
                part=pb.PartSource(yaml=_part_with_mesh(p)),
                world=pb.WORLD_MODEL_CAD,
                view=True,
            )
        ),
    ),
    "inline part mesh, sequenced": Case(
        "part.yaml.geometry.file",
        "parts",
        "mesh",
        _unary(
            "PlanSequence",
            lambda p: pb.PlanSequenceRequest(
                part=pb.PartSource(yaml=_part_with_mesh(p)), model=LEGIT_MODEL
            ),
        ),
    ),
    "IngestDemos part mesh": Case(
        "part_yamls[0].geometry.file",
        "parts",
        "mesh",
        _unary(
            "IngestDemos",
            lambda p: pb.IngestDemosRequest(
                demos_jsonl=json.dumps(_demo(small_part(2))), part_yamls=[_part_with_mesh(p)]
            ),
        ),
    ),
}


def _demo(part: dict) -> dict:
    return {
        "part": part["id"],
        "sequence": [t["id"] for t in part["tasks"]],
        "demonstrator": "probe",
        "recorded_at": "2026-12-16T10:00:00Z",
    }


def _answer(call: Callable, client, path: str) -> tuple:
    """(status code, message, field violations) of a call, or of an operation's error."""
    try:
        got = call(client, path)
    except grpc.RpcError as e:
        return e.code().name, e.details(), tuple(field_violations(e))
    if hasattr(got, "error"):  # an operation
        details = error_details_pb2.BadRequest()
        for packed in got.error.details:
            packed.Unpack(details)
        violations = tuple((v.field, v.description) for v in details.field_violations)
        code = next(c.name for c in grpc.StatusCode if c.value[0] == got.error.code)
        return code, got.error.message, violations
    return "OK", str(got)[:300], ()


def _leaks(site: Site, text: str) -> list[str]:
    """What of the canaries, the machine's files or the server's paths ``text`` holds."""
    needles = (TOKEN, str(site.top), tempfile.gettempdir(), *SYSTEM_NEEDLES)
    return [n for n in needles if n in text]


def test_a_server_without_folders_refuses_paths_and_plans_inline_documents():
    with running(workers=1, queue_size=2, cells=None, parts=None) as (_, client):
        code, message, violations = _answer(
            CASES["PlanMotion cell.path"].call, client, "ur5-drill-plate.yaml"
        )
        assert code == "INVALID_ARGUMENT" and "serves no cells folder" in message
        assert [f for f, _ in violations] == ["cell.path"]
        inline = _inline_cell(lambda d: None)
        reply = client.plan_motion(
            pb.PlanMotionRequest(cell=inline, start=HOME, goal=GOAL), timeout=60
        )
        assert reply.result_code == pb.RESULT_CODE_SUCCESS


@pytest.mark.parametrize("name", list(CASES))
def test_every_way_out_gets_one_answer_that_tells_nothing(client, site, name):
    case = CASES[name]
    start = site.root(case.root)
    answers = {
        label: _answer(case.call, client, path)
        for label, path in probes(site, start, case.root, case.kind).items()
    }
    distinct = {}
    for label, answer in answers.items():
        distinct.setdefault(answer, []).append(label)
    assert len(distinct) == 1, json.dumps({str(a): ls for a, ls in distinct.items()}, indent=1)
    ((code, message, violations),) = distinct
    assert code == "INVALID_ARGUMENT", message
    assert case.field in [f for f, _ in violations], violations
    assert not _leaks(site, repr((message, violations)))


def test_documents_in_the_folders_cannot_point_out_of_them(client, site):
    """A cell file and a part file inside the folders whose references leave them: the
    same one answer, whatever lies outside."""
    cells, parts = site.root("cells") / "probes", site.root("parts") / "probes"
    cells.mkdir()
    parts.mkdir()
    cell = yaml.safe_load(UR5_CELL.read_text())
    for field, folder, kind, request in (
        ("cell.path.part.file", cells, "document", _cell_naming_part),
        ("part.path.geometry.file", parts, "mesh", _part_naming_mesh),
    ):
        answers = set()
        for k, path in enumerate(probes(site, folder, folder.parent.name, kind).values()):
            answers.add(_answer(request(cell, folder / f"{k}.yaml", path), client, ""))
        assert len(answers) == 1, answers
        ((code, message, violations),) = answers
        assert code == "INVALID_ARGUMENT" and field in [f for f, _ in violations], answers
        assert not _leaks(site, repr((message, violations)))


def _cell_naming_part(cell: dict, file: Path, path: str) -> Callable:
    file.write_text(yaml.safe_dump({**cell, "part": {"file": path}}))
    cell_path = str(file.relative_to(file.parents[1]))
    request = pb.PlanMotionRequest(cell=pb.CellSource(path=cell_path), start=HOME, goal=GOAL)
    return lambda client, _: client.plan_motion(request, timeout=60)


def _part_naming_mesh(cell: dict, file: Path, path: str) -> Callable:
    file.write_text(_part_with_mesh(path))
    part = pb.PartSource(path=str(file.relative_to(file.parents[1])))
    request = pb.PlanCellRequest(cell=LEGIT_CELL, part=part, world=pb.WORLD_MODEL_CAD, view=True)
    return lambda client, _: client.final_plan(request, timeout=60)


def test_no_mesh_from_outside_reaches_the_store_or_a_view(client, site):
    """The old hole: IngestDemos stored any server mesh a part named, and PlanCell's view
    sent it back. Every outside mesh is refused (above); here nothing of the canary mesh is
    in the store, while a mesh of the parts folder is stored and viewed."""
    part = {**small_part(2), "id": "probe-part"}
    ingest = _unary(
        "IngestDemos",
        lambda p: pb.IngestDemosRequest(
            demos_jsonl=json.dumps(_demo(part)),
            part_yamls=[yaml.safe_dump({**part, "geometry": _mesh(p)})],
        ),
    )
    for path in probes(site, site.root("parts"), "parts", "mesh").values():
        code, _, _ = _answer(ingest, client, path)
        assert code == "INVALID_ARGUMENT"
    stored_part = pb.PlanCellRequest(cell=LEGIT_CELL, part=pb.PartSource(stored_id="probe-part"))
    code, message, _ = _answer(lambda c, _: c.final_plan(stored_part, timeout=60), client, "")
    assert code == "NOT_FOUND" and not _leaks(site, message)

    legit = {**small_part(2), "id": "legit-part", "geometry": _mesh("legit/inside.stl")}
    stored = client.stub.IngestDemos(
        pb.IngestDemosRequest(
            demos_jsonl=json.dumps(_demo(legit)), part_yamls=[yaml.safe_dump(legit)]
        ),
        timeout=120,
    )
    assert stored.parts_added == ["legit-part"]
    assert not _leaks(site, stored.report_json)  # no temporary path of the server either
    assert json.loads(stored.report_json)["file"] == "demos_jsonl"
    store = b"".join(p.read_bytes() for p in site.top.glob("cellseq.db*"))
    assert site.canary_stl not in store and TOKEN.encode() not in store
    plan = client.final_plan(
        pb.PlanCellRequest(
            cell=LEGIT_CELL,
            part=pb.PartSource(stored_id="legit-part"),
            world=pb.WORLD_MODEL_CAD,
            view=True,
        ),
        timeout=300,
    )
    # planned on the CAD model, validated on the truth: the hidden cable is met, and viewed
    assert plan.result_code == pb.RESULT_CODE_INVALID_MOTION_PLAN, plan.message
    scene = scene_of(plan.view_html)
    assert all(v in scene.data for v in site.legit_vertices)  # the check can see a mesh
    assert not any(v in scene.data for v in site.canary_vertices)
    assert not _leaks(site, json.dumps(scene.doc))


def test_files_inside_the_folders_still_work(client, site):
    reply = client.plan_motion(
        pb.PlanMotionRequest(cell=LEGIT_CELL, start=HOME, goal=GOAL), timeout=60
    )
    assert reply.result_code == pb.RESULT_CODE_SUCCESS
    ordered = client.plan_sequence(
        pb.PlanSequenceRequest(
            part=LEGIT_PART, model=LEGIT_MODEL, options=pb.SequencingOptions(top_k=1)
        ),
        timeout=60,
    )
    assert ordered.result_code == pb.RESULT_CODE_SUCCESS
    # an inline cell names a part of the parts folder, relative to it
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {"file": "plates/plate-a.yaml", "pose": doc["part"]["pose"]}
    reply = client.plan_motion(
        pb.PlanMotionRequest(cell=pb.CellSource(yaml=yaml.safe_dump(doc)), start=HOME, goal=GOAL),
        timeout=60,
    )
    assert reply.result_code == pb.RESULT_CODE_SUCCESS
    # a file missing inside the folders may say so, without any path
    code, message, _ = _answer(
        CASES["PlanMotion cell.path"].call, client, "plates/no-such-cell.yaml"
    )
    assert code == "NOT_FOUND" and "cells folder" in message and not _leaks(site, message)


def test_the_check_itself(tmp_path):
    """service.grpc.inputs.inside on the cases a server rarely meets: a symlink loop and a
    name too long are missing (inside the folder), a symlink out then back up is out, a way
    down and up again that stays inside is in."""
    from service.grpc.inputs import NotThere, OutOfBounds, inside

    root, outside = tmp_path / "root", tmp_path / "outside"
    (root / "sub").mkdir(parents=True)
    outside.mkdir()
    (root / "cell.yaml").write_text("name: x\n")
    (outside / "cell.yaml").write_text("name: outside\n")
    (root / "loop").symlink_to(root / "loop")
    (root / "out").symlink_to(outside / "sub", target_is_directory=True)
    (outside / "sub").mkdir()
    assert inside(root, "sub/../cell.yaml", [root]) == root / "cell.yaml"
    assert inside(root, "sub", [root], folder=True) == root / "sub"
    for missing in ("loop", "x" * 5000, "sub/nothing.yaml"):
        with pytest.raises(NotThere):
            inside(root, missing, [root])
    for out in ("out/../cell.yaml", "sub", "../outside/cell.yaml", "/etc/passwd", ""):
        with pytest.raises(OutOfBounds):
            inside(root, out, [root])
