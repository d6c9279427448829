"""Rule-demonstrator benchmark: can the learner pick out orders written as process rules (not as
its own reward) from one demo per part, and apply them to held-out parts?

Protocol (fixed): per family and rule, 6 training parts × 1 demo by the rule with swap noise
p (0 or 0.1, sequencing.simulate.rules), and held-out parts of the same family (4 of the shipped ten,
8 generated). Each method trains on the demos and orders the held-out parts; its order is
compared with the rule's noiseless order there. Metrics are means over held-out parts, pooled
over families. Seeds are fixed, so a run is reproducible.

Run: .venv/bin/python tests/bench/bench_rules.py [--quick] [--rules A,B] [--families A,B]
     [--methods A,B] [--section NAME] [--noise P,Q] [--untuned A,B] [--orders] [--no-write]
(docs/benchmarks/rules.md: section rules is the generated families, rules-shipped the shipped)
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from report import stamp, write_section

import sequencing
from robots.cell import load_part
from sequencing.metrics import exact_match, kendall_tau, position_accuracy
from sequencing.simulate import partgen, rules
from sequencing.tasks import TaskSet
from sequencing.threads import set_torch_threads
from service.tasksets import part_taskset

SECTION = "rules"
MODULES = ("sequencing",)  # the whole learner, and the rule demonstrators and part generators
PARTS = Path(__file__).resolve().parents[2] / "robots" / "cells" / "parts"
TRAIN_PARTS = 6
NOISE = (0.0, 0.1)
TARGETS = (
    "Targets (issue 27): position accuracy ≥ 0.8 averaged over rules and ≥ 0.6 for each rule, "
    "τ ≥ 0.85, first task ≥ 90 %, training ≤ 60 s for 10 parts × 1 demo of up to 60 tasks."
)


# --- methods: the one place to change what is compared ---------------------------------------


@dataclass(frozen=True)
class Method:
    """train(parts, demos) -> model (None: nothing to learn); order(model, part) -> order."""

    train: Callable[[list[TaskSet], dict[str, list[np.ndarray]]], object] | None
    order: Callable[[object, TaskSet], np.ndarray]
    config: object = None  # methods with equal configs (by repr) share one training run


def _cellseq() -> Method:
    """Today's defaults: features chosen automatically, the sequencer (exact or beam)."""
    config = sequencing.TrainConfig()
    return Method(
        train=lambda parts, demos: sequencing.train(parts, demos, config),
        order=lambda model, ts: sequencing.sequence_part(model, ts).orders[0].order,
        config=config,
    )


def _previous() -> Method:
    """The defaults before automatic choice: the base features, a fifth of the demos held out
    for early stopping, beam search."""
    config = sequencing.TrainConfig(features=sequencing.BASE_FEATURES, holdout=0.2)
    return Method(
        train=lambda parts, demos: sequencing.train(parts, demos, config),
        order=lambda model, ts: sequencing.beam_search(model, ts).orders[0].order,
        config=config,
    )


METHODS: dict[str, Method] = {
    "cellseq defaults": _cellseq(),
    "previous defaults": _previous(),
    "nearest neighbour": Method(None, lambda _, ts: sequencing.nearest_neighbour_order(ts)),
    "conditional logit": Method(
        sequencing.train_conditional_logit, sequencing.conditional_logit_order
    ),
}
DEMOS = "the demos themselves"

# --- families and rules ----------------------------------------------------------------------


def _shipped(family: str) -> tuple[list[TaskSet], list[TaskSet]]:
    parts = [part_taskset(load_part(p)) for p in sorted((PARTS / family).glob("*.yaml"))]
    return parts[:TRAIN_PARTS], parts[TRAIN_PARTS:]


def _generated(make: Callable[..., TaskSet], name: str, seed: int):
    def build() -> tuple[list[TaskSet], list[TaskSet]]:
        parts = [
            make(np.random.default_rng(seed + k), part_id=f"{name}-{k}")
            for k in range(TRAIN_PARTS + 8)
        ]
        return parts[:TRAIN_PARTS], parts[TRAIN_PARTS:]

    return build


FAMILIES: dict[str, Callable[[], tuple[list[TaskSet], list[TaskSet]]]] = {
    "plates": lambda: _shipped("plates"),
    "molds": lambda: _shipped("molds"),
    "gen-molds": _generated(partgen.layup_mold, "gen-mold", 1000),
    "gen-panels": _generated(partgen.fastener_panel, "gen-panel", 2000),
}
# The attribute the greedy rule follows on each family.
GREEDY_ATTRIBUTE = {
    "plates": "diameter",
    "molds": "curvature",
    "gen-molds": "curvature",
    "gen-panels": "diameter",
}
RULES: dict[str, Callable[[str], rules.Rule]] = {
    "greedy (highest attribute on the frontier)": lambda f: rules.greedy_attribute(
        GREEDY_ATTRIBUTE[f]
    ),
    "centre-out": lambda f: rules.centre_out(),
    "outside-in": lambda f: rules.centre_out(outward=False),
    "serpentine rows along x": lambda f: rules.serpentine("x"),
    "tool-grouped then nearest": lambda f: rules.tool_then_nearest(),
    "corners/edges last": lambda f: rules.corners_last(),
    "tack four extremes then fill": lambda f: rules.tack_then_fill(),
    # Written without seeing the learner's features (issue 27, item 5):
    "raster columns from the datum end": lambda f: rules.raster_columns(),
    "spiral inward": lambda f: rules.spiral_inward(),
    "alternate ends inward": lambda f: rules.alternate_ends(),
    "attribute bands (highest first)": lambda f: rules.attribute_bands(GREEDY_ATTRIBUTE[f]),
}
# Families whose cells were not looked at while the learner was last changed (--untuned):
# their figures are the untuned ones.
UNTUNED: tuple[str, ...] = ()
SHOW_ORDERS = False  # --orders: print each held-out part's orders (reporting only)
QUICK_RULES = ("greedy (highest attribute on the frontier)", "centre-out", "corners/edges last")
QUICK_FAMILIES = ("molds", "gen-panels")

# --- measuring -------------------------------------------------------------------------------


def _scores(predicted: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """pos accuracy, τ, exact, first task."""
    return np.array(
        [
            position_accuracy(predicted, reference),
            kendall_tau(predicted, reference),
            float(exact_match(predicted, reference)),
            float(predicted[0] == reference[0]),
        ]
    )


def run_cell(
    family: str, rule_key: str, noise: float, methods: dict[str, Method]
) -> dict[str, tuple[np.ndarray, float]]:
    """Per method: (held-out parts × 4 scores, training seconds) for one family, rule, noise;
    under DEMOS the training demos against the rule's noiseless order on their own parts."""
    fi, ri = list(FAMILIES).index(family), list(RULES).index(rule_key)
    rule = RULES[rule_key](family)
    train_parts, held_out = FAMILIES[family]()
    demos = {
        ts.part_id: [rules.demonstrate(ts, rule, np.random.default_rng([fi, ri, k]), noise)]
        for k, ts in enumerate(train_parts)
    }
    references = [rules.rule_order(ts, rule) for ts in held_out]
    own = [_scores(demos[ts.part_id][0], rules.rule_order(ts, rule)) for ts in train_parts]
    out: dict[str, tuple[np.ndarray, float]] = {DEMOS: (np.stack(own), 0.0)}
    shared: dict[str, tuple[object, float]] = {}  # one training run per distinct config
    for name, method in methods.items():
        model, seconds = None, 0.0
        if method.train is not None:
            key = repr(method.config) if method.config is not None else name
            if key not in shared:
                start = time.perf_counter()
                trained = method.train(train_parts, demos)
                shared[key] = (trained, time.perf_counter() - start)
            model, seconds = shared[key]
        orders = [method.order(model, ts) for ts in held_out]
        scores = np.stack([_scores(o, r) for o, r in zip(orders, references, strict=True)])
        if SHOW_ORDERS:
            _print_orders(
                f"{family} / {rule_key} / {noise:g} / {name}", held_out, orders, references
            )
        out[name] = (scores, seconds)
    return out


def _print_orders(
    title: str, parts: list[TaskSet], orders: list[np.ndarray], references: list[np.ndarray]
) -> None:
    """Each part's reference order and, under it, the method's: a task in its reference place
    as '.', else its id, so the misplaced tasks stand out."""
    for ts, order, ref in zip(parts, orders, references, strict=True):
        print(f"{title} / {ts.part_id}: position accuracy {position_accuracy(order, ref):.2f}")
        print("  rule  : " + " ".join(ts.ids[i] for i in ref))
        marks = (
            "." * len(ts.ids[i]) if i == j else ts.ids[i] for i, j in zip(order, ref, strict=True)
        )
        print("  method: " + " ".join(marks), flush=True)


def training_at_target_size(methods: dict[str, Method]) -> dict[str, float]:
    """Seconds to train each method on 10 generated molds of 48–60 regions × 1 demo."""
    parts = [
        partgen.layup_mold(np.random.default_rng(3000 + k), f"big-{k}", n_range=(48, 60))
        for k in range(10)
    ]
    rule = rules.greedy_attribute("curvature")
    demos = {ts.part_id: [rules.rule_order(ts, rule)] for ts in parts}
    seconds = {}
    for name, method in methods.items():
        if method.train is not None:
            start = time.perf_counter()
            method.train(parts, demos)
            seconds[name] = time.perf_counter() - start
    return seconds


# --- the report ------------------------------------------------------------------------------


def _cell(scores: np.ndarray) -> str:
    pos, tau, exact, first = scores.mean(axis=0)
    return f"{pos:.2f} · {tau:.2f} · {100 * exact:.0f} · {100 * first:.0f}"


def _verdicts(results: dict, name: str, rule_keys: list[str], families: list[str]) -> list[str]:
    """One line per noise level: how `name` stands against the targets (training aside)."""
    out = []
    for noise in NOISE:
        per_rule = np.array(
            [
                np.concatenate([results[f, r, noise][name][0] for f in families]).mean(axis=0)
                for r in rule_keys
            ]
        )
        pos, tau, _, first = per_rule.mean(axis=0)
        checks = {
            f"mean position accuracy {pos:.2f} ≥ 0.8": pos >= 0.8,
            f"worst rule {per_rule[:, 0].min():.2f} ≥ 0.6": per_rule[:, 0].min() >= 0.6,
            f"τ {tau:.2f} ≥ 0.85": tau >= 0.85,
            f"first task {100 * first:.0f} % ≥ 90 %": first >= 0.9,
        }
        marks = "; ".join(f"{text} {'met' if ok else 'NOT met'}" for text, ok in checks.items())
        out.append(f"- {name}, noise {noise:g}: {marks}.")
    return ["", *out]


def render(
    results: dict, methods: dict[str, Method], families: list[str], rule_keys: list[str],
    timing: dict | None,
) -> str:  # fmt: skip
    names = list(methods)
    head = "| rule | noise | " + " | ".join(names) + " |\n" + "| --- " * (2 + len(names)) + "|"
    lines = [
        "Each cell: position accuracy · Kendall τ · exact order % · first task % on the held-out "
        "parts, against the rule's **noiseless** order; training demos carry the stated swap "
        f"noise. Families: {', '.join(families)}; {TRAIN_PARTS} training parts × 1 demo each.",
        "",
        head,
    ]
    for noise in NOISE:
        pooled = {name: [] for name in names}
        for rule_key in rule_keys:
            per_method = {
                name: np.concatenate([results[f, rule_key, noise][name][0] for f in families])
                for name in names
            }
            for name in names:
                pooled[name].append(per_method[name].mean(axis=0, keepdims=True))
            row = " | ".join(_cell(per_method[n]) for n in names)
            lines.append(f"| {rule_key} | {noise:g} | {row} |")
        mean = " | ".join(_cell(np.concatenate(pooled[n])) for n in names)
        lines.append(f"| **mean over rules** | {noise:g} | {mean} |")
    for noise in NOISE[1:]:
        own = np.concatenate([r[DEMOS][0] for (_, _, p), r in results.items() if p == noise])
        lines.append(
            f"\nAt noise {noise:g} the training demos themselves score {_cell(own)} against the "
            "noiseless order on their own parts (how much the noise alone moves an order)."
        )
    lines += ["", TARGETS, *_verdicts(results, names[0], rule_keys, families), ""]
    if untuned := [f for f in UNTUNED if f in families]:
        lines += [
            f"Over the families not looked at while the learner was changed ({', '.join(untuned)};"
            " the others' figures were measured on data it was tuned against):",
            *_verdicts(results, names[0], rule_keys, untuned)[1:],
            "",
        ]
    lines += [
        f"Position accuracy per family (noise {' / '.join(f'{p:g}' for p in NOISE)}):",
        "",
        "| rule | family | " + " | ".join(names) + " |",
        "| --- " * (2 + len(names)) + "|",
    ]
    for rule_key in rule_keys:
        for f in families:
            cells = [
                " / ".join(
                    f"{results[f, rule_key, noise][n][0][:, 0].mean():.2f}" for noise in NOISE
                )
                for n in names
            ]
            lines.append(f"| {rule_key} | {f} | " + " | ".join(cells) + " |")
    lines += ["", "Training seconds per run (6 parts × 1 demo; mean / max over runs):", ""]
    configs = [repr(m.config) for m in methods.values() if m.config is not None]
    for name in (n for n, m in methods.items() if m.train is not None):
        secs = [r[name][1] for r in results.values()]
        note = ""
        if configs.count(repr(methods[name].config)) > 1:
            note = " (equal configs: one run shared by the methods that have it)"
        lines.append(f"- {name}: {np.mean(secs):.1f} / {np.max(secs):.1f} s{note}")
    if timing:
        lines += ["", "At the target size (10 generated molds of 48–60 regions × 1 demo):", ""]
        lines += [f"- {name}: {s:.1f} s" for name, s in timing.items()]
    return "\n".join(lines)


def main() -> None:
    global NOISE, UNTUNED, SHOW_ORDERS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 rules on 2 families")
    parser.add_argument("--rules", help="comma-separated rule names (default: all)")
    parser.add_argument("--families", help=f"comma-separated, from {', '.join(FAMILIES)}")
    parser.add_argument("--methods", help=f"comma-separated, from {', '.join(METHODS)}")
    parser.add_argument(
        "--section", default=SECTION, help=f"the section written (default {SECTION})"
    )
    parser.add_argument("--no-write", action="store_true", help="print, leave docs alone")
    parser.add_argument(
        "--noise", help=f"comma-separated swap noise levels (default: {', '.join(map(str, NOISE))})"
    )
    parser.add_argument(
        "--orders", action="store_true", help="print each held-out part's orders against the rule's"
    )
    parser.add_argument(
        "--untuned",
        help="comma-separated families not looked at while tuning: their verdicts apart",
    )
    args = parser.parse_args()
    SHOW_ORDERS = args.orders
    if args.untuned:
        UNTUNED = tuple(args.untuned.split(","))
    if args.noise:  # the noise levels every table and verdict below goes over
        NOISE = tuple(float(p) for p in args.noise.split(","))
    threads = set_torch_threads()
    rule_keys = args.rules.split(",") if args.rules else list(QUICK_RULES if args.quick else RULES)
    families = (
        args.families.split(",")
        if args.families
        else list(QUICK_FAMILIES if args.quick else FAMILIES)
    )
    chosen = args.methods.split(",") if args.methods else list(METHODS)
    if unknown := [m for m in chosen if m not in METHODS]:
        sys.exit(f"unknown method {unknown}; methods: {list(METHODS)}")
    methods = {name: METHODS[name] for name in chosen}
    unknown = [r for r in rule_keys if r not in RULES] + [f for f in families if f not in FAMILIES]
    if unknown:
        sys.exit(f"unknown rule or family {unknown}; rules: {list(RULES)}")
    start = time.perf_counter()
    results = {}
    for f in families:
        for rule_key in rule_keys:
            for noise in NOISE:
                cell = results[f, rule_key, noise] = run_cell(f, rule_key, noise, methods)
                scores = ", ".join(f"{n} {_cell(cell[n][0])} ({cell[n][1]:.0f} s)" for n in methods)
                elapsed = time.perf_counter() - start
                print(f"{f} / {rule_key} / {noise:g} at {elapsed:.0f} s: {scores}", flush=True)
    timing = None if args.quick else training_at_target_size(methods)
    table = render(results, methods, families, rule_keys, timing)
    total = time.perf_counter() - start
    title = "Rule demonstrators" + ("" if args.section == SECTION else f": {', '.join(families)}")
    section = (
        f"## {title}\n\n{stamp(args.section, MODULES)} Torch threads: {threads}; the run took "
        f"{total / 60:.1f} min.\n\n{table}"
    )
    print(section)
    if not args.no_write:
        write_section(args.section, section, "rules")


if __name__ == "__main__":
    main()
