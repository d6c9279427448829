"""IngestDemos, Train and ListModels: the store (``$CELLSEQ_DB``) behind the API.

Run in the worker processes like the planning jobs: ingest validates every line and
training is CPU-bound. Each job opens the store and closes it again, so a worker holds no
connection between requests.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterable
from pathlib import Path

from robots.geometry import resolving
from robots.issues import FileError, Issue
from service.grpc import inputs as inp
from service.grpc.gen import planner_pb2 as pb
from service.grpc.streamed import Streamed
from service.store.db import StoreError

PART_FILE = re.compile(r"^part-(\d+)\.yaml$")


def ingest_demos(data: bytes, budget: float | None, emit) -> bytes:
    from service.store.ingest import ingest

    req = pb.IngestDemosRequest.FromString(data)
    if not req.demos_jsonl.strip():
        raise inp.invalid("demos_jsonl", "required: the demo file's text")
    if len(req.part_yamls) > inp.MAX_INGEST_PARTS:
        count = len(req.part_yamls)
        raise inp.invalid("part_yamls", f"{count} part files; at most {inp.MAX_INGEST_PARTS}")
    with inp.request_files(req.meshes) as files:
        tmp = files.inline
        demos = tmp / "demos.jsonl"
        demos.write_text(inp.document(req.demos_jsonl, "demos_jsonl"))
        parts = []
        for k, text in enumerate(req.part_yamls):
            parts.append(tmp / f"part-{k}.yaml")
            parts[-1].write_text(inp.document(text, f"part_yamls[{k}]"))
        with inp.job_store() as store:
            try:
                with resolving(files):  # a part's mesh: one sent, or the server's parts folder
                    _meshes_named(req.meshes, parts)
                    report = ingest(store, demos, parts, req.dry_run, req.skip_invalid)
            except FileError as e:
                violations = _in_request_terms(e.issues, tmp)
                raise inp.RequestError(
                    "invalid_argument", f"{len(violations)} problems", violations
                ) from e
    # `cellseq ingest --json`'s report, naming the request's fields, not the temporary files
    errors = [f"{f}: {d}" for f, d in _in_request_terms(report.invalid, tmp)]
    return pb.IngestDemosResponse(
        lines=report.records,
        stored=report.stored,
        duplicates=report.duplicates_in_file + report.duplicates_in_store,
        invalid=report.invalid_lines,
        parts_added=report.parts_added,
        report_json=json.dumps({**report.to_json(), "file": "demos_jsonl", "errors": errors}),
    ).SerializeToString()


def train(data: bytes, budget: float | None, emit) -> bytes:
    """Train on the stored demos; runs as a long-running operation, each stage reported."""
    from sequencing import TrainConfig, TrainingError
    from sequencing import train as fit
    from sequencing.evaluation import cross_validate
    from service.learning.training import training_report
    from service.store import modelstore
    from service.store.training import load_training_data

    req = pb.TrainRequest.FromString(data)
    if not modelstore.NAME.match(req.name):
        raise inp.invalid(
            "name", "letters, digits, '.', '_', '-' (1 to 200), first a letter or digit"
        )
    if req.reward not in ("", "linear", "mlp"):
        raise inp.invalid("reward", "linear or mlp")
    config = TrainConfig(
        features=tuple(req.features) or None,  # none named: chosen automatically
        reward=req.reward or "linear",
        seed=req.seed,
    )
    began = time.perf_counter()

    def progress(stage: int, message: str) -> None:
        seconds = time.perf_counter() - began
        emit(pb.Progress(stage=stage, message=message, seconds=seconds).SerializeToString())

    with inp.job_store() as store:
        try:
            training = load_training_data(store, list(req.part_ids) or None)
        except StoreError as e:
            raise inp.RequestError("not_found", f"part_ids: {e}") from e
        if not training.demos and not training.preferences:
            raise inp.RequestError("not_found", "no stored demos or preferences for these parts")
        demos = sum(len(v) for v in training.demos.values())
        judged = len(training.preferences)
        parts = len(training.tasksets)
        progress(pb.STAGE_LOADING, f"{demos} demos and {judged} preferences of {parts} parts")
        progress(pb.STAGE_TRAINING, "fitting the reward")
        steps = Streamed(emit, began, {}, pb.Progress.SerializeToString, pb.STAGE_TRAINING)
        try:
            model = fit(
                training.tasksets,
                training.demos,
                config,
                preferences=training.preferences,
                progress=steps,  # "L1 path", "fold", "MaxEnt", each done of total
            )
        except (TrainingError, ValueError) as e:
            raise inp.invalid("features", str(e)) from e
        progress(pb.STAGE_TRAINING, f"features: {', '.join(model.spec.names)}")
        if req.cross_validation:
            progress(pb.STAGE_CROSS_VALIDATION, "leave-one-part-out folds")
            report = cross_validate(training.tasksets, training.demos, model, config)
            model.training["cross_validation"] = report
            folds = report["folds"] if report else 0
            progress(pb.STAGE_CROSS_VALIDATION, f"{folds} leave-one-part-out folds")
        version = modelstore.save_model(store, model, req.name, training.summary)
        info = next(m for m in modelstore.list_models(store) if m.ref == f"{req.name}@{version}")
        progress(pb.STAGE_STORING, f"stored {info.ref}")
    report = {**training_report(model, training.summary), "stored": info.ref}
    return pb.TrainResponse(
        model=_model(info),
        training_json=json.dumps(report, default=str),  # what `cellseq train --json` prints
        weights=model.weights or {},
    ).SerializeToString()


def list_models(data: bytes, budget: float | None, emit) -> bytes:
    from service.store import modelstore

    with inp.job_store() as store:
        models = modelstore.list_models(store)
    return pb.ListModelsResponse(models=[_model(m) for m in models]).SerializeToString()


def _meshes_named(sent, parts: list[Path]) -> None:
    """Refuse a sent mesh that no part names (a file name mistyped, most likely): it would
    not be stored. FileError when a part cannot be read, as ingest would raise."""
    if not sent:
        return
    from robots.geometry import Mesh
    from service.store.parts import read_part_files

    named = {
        Path(pf.part.geometry.file).name
        for pf in read_part_files(parts)
        if isinstance(pf.part.geometry, Mesh)
    }
    unused = [
        (f"meshes[{k}].name", f"no part of part_yamls names {mesh.name!r}")
        for k, mesh in enumerate(sent)
        if mesh.name not in named
    ]
    if unused:
        raise inp.RequestError("invalid_argument", "; ".join(d for _, d in unused), unused)


def _model(info) -> pb.Model:
    out = pb.Model(
        name=info.name,
        version=info.version,
        ref=info.ref,
        created_at=info.created_at.isoformat(timespec="seconds"),
        reward=info.reward,
        features=info.features,
        train_demos=info.train_demos,
    )
    if info.validation_log_likelihood is not None:
        out.validation_log_likelihood = info.validation_log_likelihood
    return out


def _in_request_terms(issues: Iterable[Issue], folder: Path) -> list[tuple[str, str]]:
    """Issues name the temporary files; these name the request fields they came from, also
    inside messages (no server path reaches the client), cut and escaped as a loader's."""
    temp_file = re.compile(re.escape(str(folder)) + r"/(?:part-(\d+)\.yaml|demos\.jsonl)")
    violations = []
    for issue in issues:
        found = PART_FILE.match(Path(issue.file).name)
        where = f"part_yamls[{found.group(1)}]" if found else "demos_jsonl"
        line = f"line {issue.line}: " if issue.line else ""
        message = inp.bounded(line + temp_file.sub(_field_of, issue.message), inp.MAX_QUOTE_CHARS)
        field = inp.bounded(f"{where}.{issue.field}" if issue.field else where, inp.MAX_FIELD_CHARS)
        violations.append((field, message))
    return violations


def _field_of(found: re.Match) -> str:
    return f"part_yamls[{found.group(1)}]" if found.group(1) else "demos_jsonl"
