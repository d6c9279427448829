"""From files to sequencing: part folders, demo JSONL, training, and ordering a new part.

Demo lines are checked one by one and every problem is reported as ``FILE:LINE: field:
problem`` before anything is trained, so a bad file never yields a half-informed model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from robots.cell import Part, load_part
from robots.geometry import is_file
from robots.issues import FileError, Issue
from sequencing import Model, TrainConfig
from sequencing.beam import ScoredOrder
from sequencing.sequencer import SequenceResult, sequence_part
from service import store
from service.learning import storeids
from service.learning.partfit import check_fit
from service.store.demofile import DemoRecord, PartRules, checked_records
from service.tasksets import part_taskset

Progress = Callable[[str, int, int], None]  # (stage, done, total)


class NoStepModel(ValueError):
    """Step-by-step or ranker decoding asked of a model trained without that family."""


class DemoFileError(FileError):
    """A demo file with lines that cannot be used."""


def load_parts(folder: str | Path) -> dict[str, Part]:
    """Every part file (``*.yaml``) in a folder, by part id."""
    folder = Path(folder)
    paths = sorted(folder.glob("*.yaml"))
    if not paths:
        raise FileError([Issue(str(folder), None, "", "no part files (*.yaml) in this folder")])
    parts: dict[str, Part] = {}
    for path in paths:
        part = load_part(path)
        if part.id in parts:
            raise FileError(
                [Issue(path.name, None, "id", f"part id {part.id!r} is used by another file too")]
            )
        parts[part.id] = part
    return parts


def read_demos(path: str | Path, parts: dict[str, Part]) -> dict[str, list[np.ndarray]]:
    """Demo orders by part id, as task indices, read as `cellseq ingest` reads them
    (service.store.demofile); DemoFileError with every bad line."""
    path = Path(path)
    rules = {
        pid: PartRules.from_tasks(pid, ((t.id, t.after) for t in p.tasks))
        for pid, p in parts.items()
    }
    tasksets = {pid: part_taskset(p) for pid, p in parts.items()}
    demos: dict[str, list[np.ndarray]] = {}
    issues: list[Issue] = []
    for _, result in checked_records(path, rules.get):
        if isinstance(result, DemoRecord):
            order = tasksets[result.part].index_of(result.sequence)
            demos.setdefault(result.part, []).append(order)
        else:
            issues += result
    if issues:
        raise DemoFileError(issues)
    if not demos:
        raise DemoFileError([Issue(str(path), None, "", "no demonstrations in the file")])
    return demos


def data_from_store(db: str | None, part_ids: list[str] | None) -> store.TrainingData:
    """The store's demos (of ``part_ids``, or of every part) and a summary of them."""
    return store.load_training_data(store.open_store(db, must_exist=True), part_ids)


def data_from_files(demos: str | Path, parts: str | Path) -> store.TrainingData:
    """Every demo in the file, over the part files in the folder."""
    files = load_parts(parts)
    tasksets = {pid: part_taskset(p) for pid, p in files.items()}
    orders = read_demos(demos, files)
    summary = {"demos_file": str(demos), "demos": sum(len(v) for v in orders.values())}
    return store.TrainingData([tasksets[p] for p in orders], orders, summary)


def train_model(
    data: store.TrainingData,
    config: TrainConfig,
    cross_validation: bool,
    folds: int = 5,
    progress: Progress | None = None,
) -> Model:
    """Train on the data's demos and preferences; with cross_validation, the held-out figures
    of the model and the baselines on leave-one-part-out folds of the demonstrated parts (at
    most `folds`, each retrains on demos) go into ``model.training["cross_validation"]``.
    ``progress`` sees the stages as progress(stage, done, total)."""
    from sequencing import train  # the fit imports torch; ordering a part does not
    from sequencing.evaluation import cross_validate
    from sequencing.selection import cached_steps

    demos, preferences = data.demos, data.preferences
    with cached_steps():  # the folds' refits reuse the training's demo steps
        model = train(data.tasksets, demos, config, preferences=preferences, progress=progress)
        if cross_validation:
            if progress is not None:
                progress("cross-validation", 0, 1)
            # the folds' models only order their held-out parts: no posteriors for questions
            orders_only = replace(config, posteriors=False)
            report = cross_validate(data.tasksets, data.demos, model, orders_only, folds)
            model.training["cross_validation"] = report
            if progress is not None:
                progress("cross-validation", 1, 1)
    return model


def load_model(path: str | Path) -> Model:
    """A model file from ``cellseq train``; a bad one raises naming the file and field."""
    return Model.load(path)


def resolve_model(spec: str, db: str | None) -> Model:
    """A model file from ``cellseq train``, or else a stored ``NAME[@VERSION]`` (StoreError
    naming the nearest stored names where it is not stored)."""
    if is_file(Path(spec)):
        return load_model(spec)
    found = store.open_store(db, must_exist=True)
    storeids.check_model(found, spec)
    return store.load_model(found, spec)


def resolve_part(spec: str, db: str | None) -> Part:
    """A part file, or else the id of a part in the store (StoreError naming the nearest
    stored ids where it is not stored)."""
    if is_file(Path(spec)):
        return load_part(spec)
    found = store.open_store(db, must_exist=True)
    storeids.check_part(found, spec)
    return store.get_part(found, spec)


def order_part(
    model: Model,
    part: Part,
    width: int,
    top_k: int,
    reachable: np.ndarray | None = None,
    decoding: str | None = None,
    allow_missing: bool = False,
    model_name: str = "the model",
) -> SequenceResult:
    """The model's best orders for a part: the exact optimum where the lattice fits, else beam
    (unreachable tasks left out and reported); ``decoding`` "plan" or "steps" instead of the
    model's own. MissingFeatures when the part lacks what the model's features read (a model
    of another family), unless ``allow_missing``."""
    taskset = part_taskset(part, reachable=reachable)
    needs = {"steps": "step_weights", "ranker": "ranker"}.get(decoding or "")
    if needs and not (model.training.get("decoding") or {}).get(needs):
        what = "step model (it was trained on named features)" if needs == "step_weights" else needs
        raise NoStepModel(f"decoding {decoding!r}: this model has no {what}")
    if not allow_missing:
        check_fit(model_name, _read_features(model), taskset)
    return sequence_part(model, taskset, width=width, top_k=top_k, decoding=decoding)


def _read_features(model: Model) -> list[str]:
    """The features the model's reward reads: a linear reward's with a weight, an MLP's all."""
    if model.reward.kind != "linear":
        return list(model.spec.names)
    return [name for name, w in model.weights.items() if w != 0.0]


def ranked(result: SequenceResult) -> list[tuple[ScoredOrder, bool]]:
    """The result's orders best first by their reward, each with whether it is the order
    the model's decoding chose (the first the sequencer returned: under step-by-step
    decoding not always the best by reward)."""
    chosen = result.orders[0] if result.orders else None
    orders = sorted(result.orders, key=lambda o: -float(o.score))  # stable: ties keep rank
    return [(o, o is chosen) for o in orders]


def search_explained(method: str, gap: float | None) -> str:
    """How the first (chosen) order was found and how far from the best it may be, in words."""
    if method == "exact":
        return "the exact optimum: no order of this part has a higher reward"
    if method == "beam":
        how = "beam search (too many tasks to search every order)"
        if gap is None:
            return f"{how}; how far from the best possible it is is not known (MLP reward)"
        if gap == 0:
            return f"{how}; it is proven the best possible"
        return (
            f"{how}; no order of this part can have a reward more than {gap:.3f} above it "
            "(a bound, not an estimate: the true shortfall is usually far smaller)"
        )
    picks = "its step model's" if method == "steps" else "its learned ranker's"
    chosen = (
        f"step by step, {picks} best next task at each step, as the model's demonstrators "
        "chose (docs/sequencing.md, Decoding); --decoding plan picks the best whole order"
    )
    if gap is None:
        return chosen
    if gap == 0:
        return f"{chosen}; here it is also the best whole order"
    return f"{chosen}; its reward is at most {gap:.3f} below the best whole order's"


def training_report(model: Model, summary: dict) -> dict:
    """What ``cellseq train`` reports: features, the reward (weights, or the MLP's shape),
    likelihoods, the automatic choice and the cross-validated figures."""
    training = model.training
    n = len(model.spec.names)
    if model.reward.kind == "linear":
        weights = dict(sorted(model.weights.items(), key=lambda kv: -abs(kv[1])))
        reward = {
            "kind": "linear",
            "description": f"linear reward, {n} features",
            "weights": weights,
        }
    else:
        hidden = model.reward.b1.numel()
        count = sum(p.numel() for p in model.reward.parameters())
        reward = {
            "kind": "mlp",
            "hidden": hidden,
            "description": f"MLP reward: {n} features -> {hidden} tanh units -> 1, "
            f"{count} parameters",
        }
    return {
        "features": list(model.spec.names),
        "reward": reward,
        "likelihood": {
            "train log-likelihood per demo": training["train_log_likelihood_per_demo"],
            "held-out log-likelihood per demo": training["validation_log_likelihood_per_demo"],
        },
        "selection": training.get("selection"),
        "decoding": _decoding(training.get("decoding")),
        "preferences": training.get("preferences"),
        "cross_validation": training.get("cross_validation"),
        "estimator": training["estimator"],
        "rounds": training["rounds"],
        "data": summary,
    }


def _decoding(chosen: dict | None) -> dict | None:
    """How the model orders a part (a plan, or step by step) and why, without the weights."""
    if not chosen:
        return None
    return {"policy": chosen["policy"], "demo_accuracy": chosen.get("demo_accuracy")}
