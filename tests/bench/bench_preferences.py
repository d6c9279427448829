"""The expert in the loop: held-out position accuracy after 0, 1, 5, 10, 20 answers, active
questions against random ones, with simulated experts.

Protocol, per rule of the learning benchmark (tests/bench/bench_rules.py, the rule
demonstrators written from issue 11's text) on generated layup molds: 6 training parts, one
noiseless rule demo each, train the model (`sequencing.train`, automatic features); then
questions about the training parts in turn (question k on part k mod 6), each a pair of the
part's diverse proposals chosen by BALD (active) or uniformly (random) with the current
model; the expert answers; at 1, 5, 10 and 20 answers the model is updated on the demos and
every answer so far (`maxent.update`: features kept, preference weight cross-validated) and
scored on 8 held-out parts against the rule's noiseless order. Two experts: `rule` prefers
the order nearer the rule's own (Kendall τ; ties by a fair coin); `BT` answers at random
with the Bradley–Terry chance σ(β (τ_a − τ_b)), β = 10.

    .venv/bin/python tests/bench/bench_preferences.py [--rules a,b] [--no-write]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from report import stamp, write_section

import sequencing
from sequencing import partgen, rules
from sequencing.maxent import update
from sequencing.metrics import kendall_tau, position_accuracy
from sequencing.preferences import Preference
from sequencing.questions import ask
from sequencing.tasks import TaskSet

TRAIN_PARTS, HELD_OUT = 6, 8
COUNTS = (1, 5, 10, 20)
BETA = 10.0
RULES = {
    "greedy (highest curvature on the frontier)": lambda: rules.greedy_attribute("curvature"),
    "serpentine rows along x": lambda: rules.serpentine("x"),
    "tool-grouped then nearest": lambda: rules.tool_then_nearest(),
    "corners/edges last": lambda: rules.corners_last(),
}
EXPERTS = ("rule", "BT")
STRATEGIES = ("active", "random")


def family(seed: int = 5000) -> tuple[list[TaskSet], list[TaskSet]]:
    parts = [
        partgen.layup_mold(np.random.default_rng(seed + k), f"pm-{k}", n_range=(12, 40))
        for k in range(TRAIN_PARTS + HELD_OUT)
    ]
    return parts[:TRAIN_PARTS], parts[TRAIN_PARTS:]


def held_out_accuracy(model, parts: list[TaskSet], refs: dict[str, np.ndarray]) -> float:
    return float(
        np.mean(
            [
                position_accuracy(
                    sequencing.sequence_part(model, ts).orders[0].order, refs[ts.part_id]
                )
                for ts in parts
            ]
        )
    )


def answer(expert: str, a: np.ndarray, b: np.ndarray, ref: np.ndarray, rng) -> bool:
    """Whether the expert prefers a to b."""
    gap = kendall_tau(a, ref) - kendall_tau(b, ref)
    if expert == "rule":
        return gap > 0 or (gap == 0 and bool(rng.random() < 0.5))
    return bool(rng.random() < 1.0 / (1.0 + np.exp(-BETA * gap)))


def setup(rule_key: str) -> dict[str, object]:
    """The rule's parts, references and demos, and the model trained on them (shared by the
    experts and strategies of one rule)."""
    rule = RULES[rule_key]()
    train_parts, held = family()
    refs = {ts.part_id: rules.rule_order(ts, rule) for ts in train_parts + held}
    demos = {ts.part_id: [refs[ts.part_id]] for ts in train_parts}
    start = time.perf_counter()
    base = sequencing.train(train_parts, demos)
    return {
        "train_parts": train_parts, "held": held, "refs": refs, "demos": demos, "base": base,
        "train_seconds": time.perf_counter() - start,
        "score": held_out_accuracy(base, held, refs),
    }  # fmt: skip


def run(rule_key: str, expert: str, strategy: str, setting: dict) -> dict[str, object]:
    train_parts, held, refs = setting["train_parts"], setting["held"], setting["refs"]
    demos, base = setting["demos"], setting["base"]
    seconds = {"train": setting["train_seconds"], "ask": 0.0, "update": 0.0}
    scores = {0: setting["score"]}
    model, prefs = base, []
    rng = np.random.default_rng([list(RULES).index(rule_key), EXPERTS.index(expert)])
    for count in COUNTS:
        while len(prefs) < count:
            ts = train_parts[len(prefs) % TRAIN_PARTS]
            t0 = time.perf_counter()
            q = ask(model, ts, strategy, seed=len(prefs))
            seconds["ask"] += time.perf_counter() - t0
            a, b = q.first.order, q.second.order
            better, worse = (a, b) if answer(expert, a, b, refs[ts.part_id], rng) else (b, a)
            prefs.append(Preference.pick(ts.part_id, better, worse))
        t0 = time.perf_counter()
        model = update(base, train_parts, demos, prefs)
        seconds["update"] += time.perf_counter() - t0
        scores[count] = held_out_accuracy(model, held, refs)
    weight = model.training["preferences"]["weight"]
    return {"scores": scores, "seconds": seconds, "weight": weight}


def render(results: dict, rule_keys: list[str]) -> str:
    counts = (0, *COUNTS)
    lines = [
        "## The expert in the loop: active vs random questions",
        "",
        stamp("python tests/bench/bench_preferences.py"),
        "Held-out position accuracy (8 generated molds of 12–40 regions, against the rule's "
        "noiseless order) after n answers; the model at 0 is trained on 6 parts × 1 noiseless "
        "rule demo. Protocol in the script's docstring. Target (issue 14): +0.15 with 10 active "
        "answers over the model at 0, and active ahead of random at every count.",
        "",
        "| rule | expert | questions | " + " | ".join(f"n = {c}" for c in counts) + " | weight |",
        "|" + "---|" * (4 + len(counts)),
    ]
    for expert in EXPERTS:
        for strategy in STRATEGIES:
            rows = [results[r, expert, strategy] for r in rule_keys]
            for r, res in zip(rule_keys, rows, strict=True):
                cells = " | ".join(f"{res['scores'][c]:.2f}" for c in counts)
                lines.append(f"| {r} | {expert} | {strategy} | {cells} | {res['weight']:g} |")
            mean = " | ".join(f"{np.mean([x['scores'][c] for x in rows]):.2f}" for c in counts)
            lines.append(f"| **mean** | {expert} | {strategy} | {mean} | |")
    lines.append("")
    for expert in EXPERTS:
        act = {
            c: np.mean([results[r, expert, "active"]["scores"][c] for r in rule_keys])
            for c in counts
        }
        rnd = {
            c: np.mean([results[r, expert, "random"]["scores"][c] for r in rule_keys])
            for c in counts
        }
        gain = act[10] - act[0]
        ahead = all(act[c] >= rnd[c] for c in COUNTS)
        lines.append(
            f"- {expert} expert: active {gain:+.2f} after 10 answers "
            f"({'met' if gain >= 0.15 else 'NOT met'}); active ahead of random at every count: "
            f"{'yes' if ahead else 'no'} ("
            + ", ".join(f"n={c}: {act[c] - rnd[c]:+.2f}" for c in COUNTS)
            + ")."
        )
    timing = [res["seconds"] for res in results.values()]
    per_ask = sum(t["ask"] for t in timing) / (len(timing) * COUNTS[-1])
    per_update = sum(t["update"] for t in timing) / (len(timing) * len(COUNTS))
    lines.append(
        f"- Seconds: training {np.mean([t['train'] for t in timing]):.1f} per run, a question "
        f"{per_ask:.2f}, an update {per_update:.1f} (mean)."
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rules", help="Comma-separated rule names (default: all).")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rule_keys = args.rules.split(",") if args.rules else list(RULES)
    results = {}
    for rule_key in rule_keys:
        setting = setup(rule_key)
        for expert in EXPERTS:
            for strategy in STRATEGIES:
                res = run(rule_key, expert, strategy, setting)
                results[rule_key, expert, strategy] = res
                print(rule_key, expert, strategy, res, flush=True)
    text = render(results, rule_keys)
    print(text)
    if not args.no_write:
        write_section("preferences", text)


if __name__ == "__main__":
    main()
