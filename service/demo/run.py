"""The main job, end to end, on the shipped example families.

For each family: a fresh store, the shipped demonstrations ingested (simulated people with
shop habits, service.demo.demogen), a MaxEnt model trained on them (features chosen
automatically; leave-one-part-out figures of the model and the baselines over the training
parts), the part of the family's example cell — which no demonstration covered — ordered by
the model, every motion planned and timed on the observed model, and the plan validated on
the ground-truth cell. The report sets the learned order beside nearest neighbour and the
conditional logit, on that unseen part (against its held-out demos) and in cross-validation:
position accuracy, Kendall τ and first task, as ratios, and whether learned leads both
baselines by `TARGET_LEAD` position accuracy, computed from those figures. It writes a folder
per family: plan, validation, summary, plots and the 3-D view of the plan (view.html).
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
from sequencing.baselines import (
    conditional_logit_order,
    conditional_logit_scores,
    nearest_neighbour_scores,
    train_conditional_logit,
)
from sequencing.evaluation import order_scores
from sequencing.metrics import next_task_accuracy
from sequencing.tasks import TaskSet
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
METHODS = ("learned", "nearest_neighbour", "conditional_logit")
BASELINES = METHODS[1:]
SHOWN = ("position_accuracy", "kendall_tau", "first_task")  # the figures set side by side
TARGET_LEAD = 0.15  # issue 27: learned ≥ each baseline + 0.15 position accuracy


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
    """How each method's order matches the held-out demos of the unseen part: per method,
    next-task accuracy (given the demonstrator's prefix) and the mean `order_scores` of the
    one order it proposes against each demo."""

    demos: int
    methods: dict[str, dict[str, float]]


@dataclass(frozen=True)
class Lead:
    """Learned against one baseline on one scope (the unseen part, or cross-validation)."""

    scope: str
    baseline: str
    learned: float  # position accuracy
    baseline_value: float

    @property
    def lead(self) -> float:
        return self.learned - self.baseline_value

    @property
    def met(self) -> bool:
        return self.lead >= TARGET_LEAD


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
            "leads": [{**asdict(x), "lead": x.lead, "met": x.met} for x in self.leads()],
            "cycle_time": plan.cycle_time if plan else None,
            "views_taken": len(report.views) if report else 0,  # stops to look (plan.json)
            "view_time": report.view_time if report else 0.0,
            "valid": report.valid if report else False,
            "failure": self.failure,
            "seconds": self.seconds,
        }

    def figures(self) -> dict[str, dict[str, dict[str, float]]]:
        """scope ("unseen part", "cross-validation") -> method -> metric, as measured."""
        scopes = {"unseen part": self.agreement.methods}
        if self.cross_validation:
            scopes["cross-validation"] = self.cross_validation["methods"]
        return scopes

    def leads(self) -> list[Lead]:
        """Learned's position accuracy against each baseline's, per scope."""
        return [
            Lead(scope, b, m["learned"]["position_accuracy"], m[b]["position_accuracy"])
            for scope, m in self.figures().items()
            for b in BASELINES
        ]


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
    agreement = _agreement(model, data.tasksets, data.demos, unseen, family.heldout)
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


def _agreement(
    model: Model, tasksets: list[TaskSet], demos: dict, part: Part, heldout: Path
) -> Agreement:
    """The learned order, nearest neighbour and the conditional logit (trained on the same
    demos and features as the model) against the held-out demos of the unseen part."""
    taskset = part_taskset(part)
    held = np.array(read_demos(heldout, {part.id: part})[part.id])
    logit = train_conditional_logit(tasksets, demos, tuple(model.spec.names))
    proposed = {
        "learned": (
            sequence_part(model, taskset).orders[0].order,
            next_task_scores(model, taskset, held),
        ),
        "nearest_neighbour": (
            nearest_neighbour_order(taskset),
            nearest_neighbour_scores(taskset, held),
        ),
        "conditional_logit": (
            conditional_logit_order(logit, taskset),
            conditional_logit_scores(logit, taskset, held),
        ),
    }
    methods = {}
    for name, (order, scores) in proposed.items():
        rows = [order_scores(order, demo) for demo in held]
        methods[name] = {
            "next_task_accuracy": next_task_accuracy(scores, held),
            **{key: float(np.mean([r[key] for r in rows])) for key in rows[0]},
        }
    return Agreement(demos=len(held), methods=methods)


NAMES = {"learned": "learned", "nearest_neighbour": "NN", "conditional_logit": "CL"}
LABELS = {
    "position_accuracy": "position accuracy",
    "kendall_tau": "Kendall τ",
    "first_task": "first task",
}


def comparison_lines(run: FamilyRun) -> list[str]:
    """The methods side by side per scope (`SHOWN` figures, learned's ratio to each baseline)
    and, per scope, the verdict on `TARGET_LEAD`, computed from the figures above it."""
    head = f"{'':20}" + "".join(f"{NAMES[m]:>9}" for m in METHODS)
    head += "".join(f"{'learned ÷ ' + NAMES[b]:>14}" for b in BASELINES)
    lines = []
    leads = run.leads()
    for scope, methods in run.figures().items():
        count = run.agreement.demos if scope == "unseen part" else run.cross_validation["demos"]
        where = f"unseen part {run.part}" if scope == "unseen part" else "cross-validation"
        lines += [f"{run.family}, {where} ({count} demos):", head]
        for key in SHOWN:
            row = f"  {LABELS[key]:18}" + "".join(f"{methods[m][key]:9.2f}" for m in METHODS)
            row += "".join(
                f"{_ratio(methods['learned'][key], methods[b][key]):>14}" for b in BASELINES
            )
            lines.append(row)
        mine = [x for x in leads if x.scope == scope]
        gaps = ", ".join(f"{NAMES[x.baseline]} {x.lead:+.2f}" for x in mine)
        met = all(x.met for x in mine)
        lines.append(
            f"  learned's lead in position accuracy: {gaps} "
            f"(target +{TARGET_LEAD:.2f} over both): {'met' if met else 'NOT met'}"
        )
    return lines


def _ratio(value: float, baseline: float) -> str:
    """value ÷ baseline, or "-" where the baseline is not positive (a ratio says nothing)."""
    return f"{value / baseline:.2f}×" if baseline > 0 else "-"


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
