"""The main job, end to end, on the shipped example families.

For each family: a fresh store, the shipped (simulated) demonstrations ingested, a MaxEnt
model trained on them (features chosen automatically; leave-one-part-out figures of the
model and nearest neighbour over the training parts), the part of the family's example
cell — which no demonstration covered — ordered by the model, every motion planned and
timed on the observed model, and the plan validated on the ground-truth cell. The report
says how well the learned order agrees with the demonstrator's held-out demos on that unseen
part, against the nearest-neighbour baseline, and writes a folder per family: plan,
validation, summary, plots and the 3-D view of the plan (view.html).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from robots import EXAMPLE_CELLS
from robots.cell import Part, load_cell
from robots.plots import plot_joints, plot_observation, plot_top_view
from robots.robot import load_robot
from sequencing import (
    Model,
    TrainConfig,
    nearest_neighbour_order,
    next_task_scores,
    sequence_part,
)
from sequencing.baselines import nearest_neighbour_scores
from sequencing.metrics import kendall_tau, next_task_accuracy
from sequencing.threads import set_torch_threads
from service import store
from service.learning.training import read_demos, train_model
from service.planning.cellplan import PlanningError
from service.planning.planfile import write_plan
from service.planning.validated import ValidatedPlan, plan_and_validate
from service.store.ingest import ingest
from service.tasksets import part_taskset
from service.web.view3d.build import view_of_cell_plan
from service.web.view3d.page import write_html

DEMOS = EXAMPLE_CELLS / "demos"
DEMO_FOLDS = 3  # each fold retrains on 20 demos of each other part: three keep the demo short


@dataclass(frozen=True)
class Family:
    """One example: a cell, the part folder, training demos and the unseen part's demos."""

    name: str
    cell: Path
    parts: Path
    demos: Path
    heldout: Path


FAMILIES = (
    Family(
        "plates",
        EXAMPLE_CELLS / "ur5-drill-plate.yaml",
        EXAMPLE_CELLS / "parts" / "plates",
        DEMOS / "plates.jsonl",
        DEMOS / "plates-heldout.jsonl",
    ),
    Family(
        "molds",
        EXAMPLE_CELLS / "panda-layup-mold.yaml",
        EXAMPLE_CELLS / "parts" / "molds",
        DEMOS / "molds.jsonl",
        DEMOS / "molds-heldout.jsonl",
    ),
)


@dataclass(frozen=True)
class Agreement:
    """How the learned model and the baseline match the demonstrator on the unseen part."""

    demos: int
    next_task_learned: float  # next-task accuracy given the demonstrator's prefix
    next_task_nearest: float
    tau_learned: float  # mean Kendall τ of the order each proposes against the demos
    tau_nearest: float


@dataclass(frozen=True)
class FamilyRun:
    family: str
    cell: str
    part: str
    tasks: int
    demos_stored: int
    order: list[str]
    agreement: Agreement
    cross_validation: dict | None  # leave-one-part-out figures over the training parts
    result: ValidatedPlan | None  # the observed model's plan and its ground-truth validation
    failure: str
    seconds: dict[str, float]
    folder: Path

    def summary(self) -> dict:
        plan = self.result.plan if self.result else None
        report = self.result.validation if self.result else None
        return {
            "family": self.family,
            "cell": self.cell,
            "unseen_part": self.part,
            "tasks": self.tasks,
            "demos_stored": self.demos_stored,
            "order": self.order,
            "agreement": asdict(self.agreement),
            "cross_validation": self.cross_validation,
            "cycle_time": plan.cycle_time if plan else None,
            "views_taken": len(report.views) if report else 0,  # stops to look (plan.json)
            "view_time": report.view_time if report else 0.0,
            "valid": report.valid if report else False,
            "failure": self.failure,
            "seconds": self.seconds,
        }


def run_demo(
    out: Path, say: Callable[[str], None], families: tuple[Family, ...] = FAMILIES
) -> list[FamilyRun]:
    set_torch_threads()
    return [_run(family, out / family.name, say) for family in families]


def _run(family: Family, folder: Path, say: Callable[[str], None]) -> FamilyRun:
    folder.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    clock = time.perf_counter()
    db = folder / "cellseq.db"
    db.unlink(missing_ok=True)
    box = store.open_store(f"sqlite:///{db}")
    say(f"{family.name}: ingesting {family.demos.name} into a fresh store")
    report = ingest(box, family.demos, part_files=sorted(family.parts.glob("*.yaml")))
    seconds["ingest"] = _lap(clock)
    cell = load_cell(family.cell)
    unseen = cell.part
    say(f"{family.name}: training on {report.stored} demos ({unseen.id} held out)")
    clock = time.perf_counter()
    data = store.load_training_data(box)
    if unseen.id in data.demos:
        raise ValueError(f"{family.demos}: demonstrations of {unseen.id} would not leave it unseen")
    model = train_model(data, TrainConfig(), cross_validation=True, folds=DEMO_FOLDS)
    store.save_model(box, model, family.name, data.summary)
    seconds["train"] = _lap(clock)
    clock = time.perf_counter()
    taskset = part_taskset(unseen)
    order = list(sequence_part(model, taskset).orders[0].ids)
    seconds["sequence"] = _lap(clock)
    agreement = _agreement(model, unseen, family.heldout)
    say(f"{family.name}: observing, planning {len(order)} tasks, validating on the truth")
    clock = time.perf_counter()
    robot = load_robot(cell)
    try:  # the observed model's plan, then its validation (plan_and_validate)
        result, failure = plan_and_validate(robot, cell, order), ""
    except PlanningError as e:
        result, failure = None, str(e)
    seconds["plan_and_validate"] = _lap(clock)
    run = FamilyRun(
        family.name,
        cell.name,
        unseen.id,
        len(order),
        report.stored,
        order,
        agreement,
        model.training["cross_validation"],
        result,
        failure,
        seconds,
        folder,
    )
    _write(run, robot, cell)
    return run


def _agreement(model: Model, part: Part, heldout: Path) -> Agreement:
    """How well the learned order and nearest neighbour agree with the held-out demos."""
    taskset = part_taskset(part)
    demos = np.array(read_demos(heldout, {part.id: part})[part.id])
    learned = np.array(sequence_part(model, taskset).orders[0].order)
    nearest = nearest_neighbour_order(taskset)
    return Agreement(
        demos=len(demos),
        next_task_learned=next_task_accuracy(next_task_scores(model, taskset, demos), demos),
        next_task_nearest=next_task_accuracy(nearest_neighbour_scores(taskset, demos), demos),
        tau_learned=float(np.mean([kendall_tau(learned, d) for d in demos])),
        tau_nearest=float(np.mean([kendall_tau(nearest, d) for d in demos])),
    )


def _write(run: FamilyRun, robot, cell) -> None:
    (run.folder / "summary.json").write_text(json.dumps(run.summary(), indent=2))
    if run.result is None:
        return
    plan = run.result.plan
    write_plan(plan, run.folder / "plan.json", run.result.observation())
    (run.folder / "validation.json").write_text(
        json.dumps(run.result.validation.to_json(), indent=2)
    )
    segments = [s.segment for s in plan.segments]
    plot_joints(robot, segments, run.folder / "joints.png")
    plot_top_view(robot, cell, segments, plan.order, run.folder / "task_order.png")
    observed = run.result.observed
    assert observed is not None  # the demo plans on the observed model
    plot_observation(cell, observed.observation, observed.model, run.folder / "observation.png")
    page = view_of_cell_plan(robot, cell, plan, run.result.validation, observed)
    write_html(page, run.folder / "view.html")


def _lap(start: float) -> float:
    return round(time.perf_counter() - start, 2)
