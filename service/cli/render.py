"""How the commands print their results for a person (tables and lines on the terminal);
``--json`` prints the same results as documents instead."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rich import box
from rich.console import Console
from rich.table import Table

if TYPE_CHECKING:
    from robots.validation import ValidationReport
    from service.demo.run import FamilyRun
    from service.planning.checks import CellCheck, PartCheck

out = Console()
err = Console(stderr=True)


def print_check(report: CellCheck, detail: bool) -> None:
    out.print(
        f"cell [bold]{report.cell}[/]: robot {report.robot} ({plural(report.dof, 'joint')}), "
        f"part {report.part}, {plural(len(report.tasks), 'task')}, "
        f"[bold]{report.reachable}[/] reachable without collision"
    )
    if report.static_contacts:
        out.print(
            f"fixed base contacts (expected, not re-checked): {', '.join(report.static_contacts)}"
        )
    if not detail:
        return
    table = Table(
        "task", "tool", "status", "IK", "clear mm", "closest / colliding pair", box=box.SIMPLE_HEAD
    )
    for t in report.tasks:
        if t.reachable:
            status, pair = "[green]free", t.closest or ""
            clearance = f"{t.clearance * 1000:.1f}"
        elif t.rejected:
            status, pair, clearance = "[red]collides", "; ".join(t.rejected[0]), "-"
        else:
            status, pair, clearance = "[yellow]no IK", "", "-"
        table.add_row(t.id, t.tool, status, str(t.solutions), clearance, pair)
    out.print(table)


def print_part_check(report: PartCheck) -> None:
    out.print(f"[green]valid[/] part {report.part}: {plural(report.tasks, 'task')}")
    facts = {
        "tools": ", ".join(report.tools),
        "attributes": ", ".join(f"{k} ({n})" for k, n in report.attributes.items()) or "none",
        "categories": ", ".join(f"{k} ({n})" for k, n in report.categories.items()) or "none",
        "neighbors": f"{report.edge_neighbors} edge pairs"
        + (" (weighted)" if report.weighted_edges else "")
        + f", {report.corner_neighbors} corner pairs",
        "precedence": f"{report.precedence} after-edges",
        "geometry": "yes" if report.geometry else "none (sequencing only)",
        "candidate features": str(report.candidate_features),
    }
    for key, value in facts.items():
        out.print(f"  {key}: {value}")


def print_training(report: dict) -> None:
    from sequencing.metrics import METRICS as CV_METRICS

    out.print(f"trained -> {report.get('model', '')} {report.get('stored', '')}".rstrip())
    reward = report["reward"]
    if reward["kind"] == "linear":
        table = Table("feature", "weight", title=reward["description"])
        for feature, weight in reward["weights"].items():
            table.add_row(feature, f"{weight:+.3f}")
        out.print(table)
    else:
        out.print(f"{reward['description']}; features: {', '.join(report['features'])}")
    for key, value in report["likelihood"].items():
        if value is not None:
            out.print(f"{key}: {value:.3f}")
    decoding = report.get("decoding")
    if decoding and decoding["demo_accuracy"]:
        accuracy, policy = decoding["demo_accuracy"], decoding["policy"]
        shares = ", ".join(f"{name} {value:.3f}" for name, value in accuracy.items())
        out.print(
            f"orders: by {policy} ({DECODINGS.get(policy, policy)}), the family whose orders "
            f"matched more demo positions with each part left out ({shares}; a tie goes "
            "to steps, then plan)"
        )
    prefs = report.get("preferences")
    if prefs:
        choice = prefs["weight_choice"]
        how = "given" if choice is None else "cross-validated" if choice["scores"] else "default"
        out.print(
            f"preferences: {prefs['count']} ({plural(prefs['factors'], 'choice')}), weight "
            f"{prefs['weight']:g} demo steps each ({how}), log-likelihood per choice "
            f"{prefs['train_log_likelihood_per_factor']:.3f}"
        )
    cv = report.get("cross_validation")
    if cv:
        table = Table(
            "held out",
            *(m.replace("_", " ") for m in CV_METRICS),
            title=f"leave-one-part-out: {plural(cv['folds'], 'fold')}, "
            f"{plural(cv['demos'], 'demo')}",
        )
        for method, values in cv["methods"].items():
            table.add_row(method.replace("_", " "), *(f"{values[m]:.2f}" for m in CV_METRICS))
        out.print(table)


def print_orders(part: str, tasks: int, method: str, gap: float | None, orders: list[dict]) -> None:
    """``cellseq sequence``: how the order was chosen, then the orders best first."""
    from service.learning.training import search_explained

    how = search_explained(method, gap)
    out.print(f"part {part}, {plural(tasks, 'task')}: {how}", highlight=False, soft_wrap=True)
    out.print("orders, best reward first (* the one the model chooses):", highlight=False)
    for k, o in enumerate(orders, start=1):
        mark = "*" if o["chosen"] else " "
        out.print(
            f"{mark}{k}. reward {o['reward']:.3f}: {' '.join(o['order'])}",
            highlight=False,
            soft_wrap=True,
        )


def plural(count: int, noun: str, many: str | None = None) -> str:
    """ "1 answer", "2 answers" (``many`` for an irregular plural)."""
    return f"{count} {noun if count == 1 else many or noun + 's'}"


DECODINGS = {
    "plan": "the best whole order by the reward",
    "steps": "the step model's best next task at each step",
    "ranker": "the learned ranker's best next task at each step",
}


def print_observation(observation: dict) -> None:
    voxels = ", ".join(f"{k.removeprefix('voxels:')} {v}" for k, v in observation["voxels"].items())
    views = plural(len(observation["views"]), "view")
    out.print(f"observed model ({observation['policy']}): {views}, voxels: {voxels}")
    for v in observation.get("views_taken", []):
        seen = f"revealed {v['revealed_voxels']} of {v['region_voxels']} unknown voxels"
        out.print(f"  {v['name']} for {v['reason']}: {v['duration']:.2f} s, {seen}")


def print_validation(report: ValidationReport) -> None:
    verdict = "[green]VALID" if report.valid else "[red]INVALID"
    step = f"{plural(report.samples, 'sample')} at <= {report.step * 1000:g} ms"
    out.print(f"{verdict}[/]  cycle time {report.cycle_time:.2f} s, {step}")
    out.print(clearances(report), highlight=False, soft_wrap=True)
    if report.views:
        taken = plural(len(report.views), "view")
        out.print(f"{taken} taken, {report.view_time:.2f} s of the cycle")
    if report.collisions:
        table = Table("segment", "from s", "to s", "robot", "obstacle", "hidden")
        for c in report.collisions:
            table.add_row(
                str(c.segment),
                f"{c.t_start:.3f}",
                f"{c.t_end:.3f}",
                c.a,
                c.b,
                "yes" if c.hidden else "",
            )
        out.print(table)
    limits = Table("limit", "worst over the plan", "joint", "at s", box=box.SIMPLE_HEAD)
    for c in report.limits:
        style = "" if c.holds(report.limit_tolerance) else "[red]"
        limits.add_row(
            c.quantity, f"{style}{limit_use(c.quantity, c.worst_ratio)}", c.joint, f"{c.t:.3f}"
        )
    out.print(limits)
    for label, items in (
        ("task pose", report.task_pose_errors),
        ("precedence", report.precedence_violations),
        ("missing task", report.missing_tasks),
        ("repeated task", report.repeated_tasks),
        ("unknown task", report.unknown_tasks),
        ("continuity", report.continuity_errors),
        ("order", report.order_errors),
    ):
        for item in items:
            out.print(f"[red]{label}:[/] {item}")


def clearances(report: ValidationReport) -> str:
    """The least clearance on the motions between tasks and at the tasks, apart: at a task
    the tool's tip is next to what holds the part, so one figure would hide the transits'."""

    def figure(distance: float, pair: str) -> str:
        return f"{distance * 1000:.1f} mm ({pair})" if math.isfinite(distance) else "-"

    transit = figure(report.transit_clearance, report.transit_clearance_pair)
    task = figure(report.task_clearance, report.task_clearance_pair)
    return f"min clearance on transits {transit}, at tasks {task}"


def limit_use(quantity: str, ratio: float) -> str:
    """A limit check's worst ratio in words: a position's ratio is 1 + the excursion past its
    range over the range (1: never outside), the others' the peak over the limit."""
    if quantity == "position":
        if ratio <= 1.0:
            return "inside the range"
        return f"{(ratio - 1.0) * 100:.2f} % of the range outside it"
    return f"{ratio * 100:.1f} % of the limit"


def why(report: ValidationReport) -> str:
    if report.collisions:
        first = report.collisions[0]
        hidden = " (hidden)" if first.hidden else ""
        at = f"{first.a} <-> {first.b}{hidden} at {first.t_start:.2f} s"
        return f"{plural(len(report.collisions), 'collision')}, first {at}"
    broken = [c.quantity for c in report.limits if not c.holds(report.limit_tolerance)]
    problems = (
        broken
        + report.task_pose_errors
        + report.precedence_violations
        + report.continuity_errors
        + report.order_errors
    )
    problems += [f"missing {t}" for t in report.missing_tasks] + [
        f"repeated {t}" for t in report.repeated_tasks
    ]
    return "; ".join(problems[:3])


def print_plan(summary: dict, report: ValidationReport) -> None:
    """``cellseq plan``: how the plan saw the cell, the order, the times and the verdict."""
    if summary["observation"]:
        print_observation(summary["observation"])
    order = summary["order"]
    changes = plural(summary["tool_changes"], "tool change")
    tasks = plural(len(order), "task")
    out.print(f"order ({tasks}, {changes}): {' '.join(order)}", soft_wrap=True)
    out.print(
        f"{plural(summary['segments'], 'segment')}, cycle time "
        f"[bold]{summary['cycle_time']:.1f} s[/] -> {summary['plan']}"
    )
    laps = ", ".join(f"{name} {seconds:.2f}" for name, seconds in summary["seconds"].items())
    out.print(f"wall {summary['wall_time']:.2f} s: {laps}", highlight=False, soft_wrap=True)
    verdict = "[green]valid[/]" if report.valid else f"[red]invalid[/]: {why(report)}"
    out.print(f"in the ground-truth cell: {verdict}")
    out.print(clearances(report), highlight=False, soft_wrap=True)
    if summary["validation"] is not None:
        out.print(f"validation -> {summary['validation']}")
    if summary["view"] is not None:
        out.print(f"3-D view -> {summary['view']}")


def print_demo(runs: list[FamilyRun]) -> None:
    """The demo's families side by side, learned against the baselines, then the stops to
    look and the report folders."""
    from service.demo.run import comparison_lines

    table = Table(
        "family",
        "unseen part",
        "cycle s",
        "views (s)",
        "plan s",
        "validation",
    )
    for r in runs:
        if r.result is None:
            verdict, cycle, views = f"[red]no plan: {r.failure}", "-", "-"
        else:
            report = r.result.validation
            verdict = "[green]valid" if report.valid else f"[red]invalid: {why(report)}"
            cycle = f"{r.result.plan.cycle_time:.1f}"
            views = f"{len(report.views)} ({report.view_time:.1f})"
        table.add_row(
            r.family,
            f"{r.part} ({plural(r.tasks, 'task')})",
            cycle,
            views,
            f"{r.seconds['plan_and_validate']:.1f}",
            verdict,
        )
    out.print(table)
    for r in runs:  # learned beside the baselines (service.demo.run.comparison_lines)
        out.print("\n".join(comparison_lines(r)), highlight=False)
    for r in runs:  # the stops to look, which the narrow table's column only counts
        observed = r.result.observed if r.result is not None else None
        if observed is not None and observed.views_taken:
            taken = observed.views_taken
            seconds = sum(v.duration for v in taken)
            reasons = "; ".join(f"{v.name} ({v.sensor}) for {v.reason}" for v in taken)
            out.print(
                f"{r.family}: {plural(len(taken), 'view')} taken, "
                f"{seconds:.1f} s of the "
                f"{r.result.plan.cycle_time:.1f} s cycle: {reasons}"
            )
    out.print(f"reports: {', '.join(str(r.folder) for r in runs)}")
