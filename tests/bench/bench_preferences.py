"""The expert in the loop: held-out position accuracy after 0, 1, 5, 10, 20 answers, active
questions against random ones, with simulated experts.

Protocol, per rule of the learning benchmark (tests/bench/bench_rules.py, the rule
demonstrators written from issue 11's text) on generated layup molds: 6 training parts, one
noiseless rule demo each, train the model (`sequencing.train`, automatic features). Then the
engineer reviews the robot's proposals for new parts: question k is about pool part k mod 10
(10 generated parts with no demo), a pair of the part's diverse proposals chosen by BALD
(active) or uniformly (random) with the current model; the expert answers. At 1, 5, 10 and
20 answers the model is refitted on the demos and every answer so far in two ways, each
scored on 16 held-out parts against the rule's noiseless order:
- *update*: `maxent.update`, features kept, preference weight cross-validated (what the
  review page and SubmitPreference do between answers);
- *retrain*: `sequencing.train` with the preferences, features re-chosen on demos and
  answers (what `cellseq train` does on the store).
Two experts: `rule` prefers the order nearer the rule's own (Kendall τ; ties by a fair
coin); `BT` answers at random with the Bradley–Terry chance σ(β (τ_a − τ_b)), β = 10. Every
run is repeated over `--seeds` question and answer seeds (the means are over them). For
scale, the same 10 pool parts each given one full demo instead of one answer
("10 demos") bounds what 10 answers about them could teach this learner.

    .venv/bin/python tests/bench/bench_preferences.py [--rules a,b] [--seeds 2] [--no-write]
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

TRAIN_PARTS, POOL, HELD_OUT = 6, 10, 16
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
REFITS = ("update", "retrain")


def family(seed: int = 5000) -> tuple[list[TaskSet], list[TaskSet], list[TaskSet]]:
    """Training, pool (questions) and held-out parts: generated molds of 12–40 regions."""
    parts = [
        partgen.layup_mold(np.random.default_rng(seed + k), f"pm-{k}", n_range=(12, 40))
        for k in range(TRAIN_PARTS + POOL + HELD_OUT)
    ]
    return parts[:TRAIN_PARTS], parts[TRAIN_PARTS : TRAIN_PARTS + POOL], parts[-HELD_OUT:]


def held_out_scores(model, parts: list[TaskSet], refs: dict[str, np.ndarray]) -> np.ndarray:
    """(position accuracy, Kendall τ) of the model's orders against the rule's, mean over parts."""
    scores = []
    for ts in parts:
        order = sequencing.sequence_part(model, ts).orders[0].order
        scores.append(
            (position_accuracy(order, refs[ts.part_id]), kendall_tau(order, refs[ts.part_id]))
        )
    return np.mean(scores, axis=0)


def answer(expert: str, a: np.ndarray, b: np.ndarray, ref: np.ndarray, rng) -> bool:
    """Whether the expert prefers a to b."""
    gap = kendall_tau(a, ref) - kendall_tau(b, ref)
    if expert == "rule":
        return gap > 0 or (gap == 0 and bool(rng.random() < 0.5))
    return bool(rng.random() < 1.0 / (1.0 + np.exp(-BETA * gap)))


def setup(rule_key: str) -> dict[str, object]:
    """The rule's parts, references and demos, the model trained on them (shared by the
    experts and strategies of one rule), and the 10-demos reference."""
    rule = RULES[rule_key]()
    train_parts, pool, held = family()
    refs = {ts.part_id: rules.rule_order(ts, rule) for ts in train_parts + pool + held}
    demos = {ts.part_id: [refs[ts.part_id]] for ts in train_parts}
    start = time.perf_counter()
    base = sequencing.train(train_parts, demos)
    seconds = time.perf_counter() - start
    shown = train_parts + pool
    with_pool = sequencing.train(shown, {ts.part_id: [refs[ts.part_id]] for ts in shown})
    return {
        "train_parts": train_parts, "pool": pool, "held": held, "refs": refs, "demos": demos,
        "base": base, "train_seconds": seconds, "score": held_out_scores(base, held, refs),
        "ten_demos": held_out_scores(with_pool, held, refs),
    }  # fmt: skip


def run(rule_key: str, expert: str, strategy: str, seed: int, setting: dict) -> dict:
    """Scores after each count of answers, per refit, for one expert, strategy and seed."""
    train_parts, pool, held = setting["train_parts"], setting["pool"], setting["held"]
    refs, demos, base = setting["refs"], setting["demos"], setting["base"]
    seconds = {"ask": 0.0, "update": 0.0, "retrain": 0.0}
    scores = {refit: {0: setting["score"]} for refit in REFITS}
    chosen: dict[str, tuple[float, float]] = {}  # refit -> (weight, β) at the last count
    model, prefs = base, []
    rng = np.random.default_rng([list(RULES).index(rule_key), EXPERTS.index(expert), seed])
    for count in COUNTS:
        while len(prefs) < count:
            ts = pool[len(prefs) % POOL]
            t0 = time.perf_counter()
            q = ask(model, ts, strategy, seed=1000 * seed + len(prefs))
            seconds["ask"] += time.perf_counter() - t0
            a, b = q.first.order, q.second.order
            better, worse = (a, b) if answer(expert, a, b, refs[ts.part_id], rng) else (b, a)
            prefs.append(Preference.pick(ts.part_id, better, worse))
        parts = train_parts + pool[: min(count, POOL)]
        t0 = time.perf_counter()
        model = update(base, parts, demos, prefs)
        t1 = time.perf_counter()
        retrained = sequencing.train(parts, demos, preferences=prefs)
        seconds["update"] += t1 - t0
        seconds["retrain"] += time.perf_counter() - t1
        for refit, m in (("update", model), ("retrain", retrained)):
            scores[refit][count] = held_out_scores(m, held, refs)
            record = m.training["preferences"]
            chosen[refit] = (record["weight"], record["rationality"])
    return {"scores": scores, "seconds": seconds, "chosen": chosen}


def _mean(runs: list[dict], refit: str, count: int, metric: int = 0) -> float:
    """Mean over seeds of position accuracy (metric 0) or Kendall τ (1)."""
    return float(np.mean([r["scores"][refit][count][metric] for r in runs]))


def _cell(runs: list[dict], refit: str, count: int) -> str:
    return f"{_mean(runs, refit, count):.2f} · {_mean(runs, refit, count, 1):.2f}"


def render(results: dict, settings: dict, rule_keys: list[str], seeds: int) -> str:
    counts = (0, *COUNTS)
    lines = [
        "## The expert in the loop: active vs random questions",
        "",
        stamp(f"python tests/bench/bench_preferences.py --seeds {seeds}"),
        f"Held-out position accuracy · Kendall τ ({HELD_OUT} generated molds of 12–40 "
        f"regions, against the rule's noiseless order) after n answers about {POOL} new "
        f"parts, mean of {seeds} "
        "question and answer seeds; the model at 0 is trained on 6 parts × 1 noiseless rule "
        "demo; '10 demos': the 10 new parts each given a full demo instead. Protocol in the "
        "script's docstring. Target (issue 14): +0.15 with 10 active answers over the model "
        "at 0, and active ahead of random at every count.",
    ]
    for refit in REFITS:
        lines += [
            "",
            f"Refit by *{refit}*:",
            "",
            "| rule | expert | questions | "
            + " | ".join(f"n = {c}" for c in counts)
            + " | 10 demos |",
            "|" + "---|" * (4 + len(counts)),
        ]
        for expert in EXPERTS:
            for strategy in STRATEGIES:
                for r in rule_keys:
                    runs = results[r, expert, strategy]
                    cells = " | ".join(_cell(runs, refit, c) for c in counts)
                    ten = "{:.2f} · {:.2f}".format(*settings[r]["ten_demos"])
                    lines.append(f"| {r} | {expert} | {strategy} | {cells} | {ten} |")
                per_rule = [
                    [
                        [_mean(results[r, expert, strategy], refit, c, m) for m in (0, 1)]
                        for c in counts
                    ]
                    for r in rule_keys
                ]
                mean = " | ".join("{:.2f} · {:.2f}".format(*x) for x in np.mean(per_rule, axis=0))
                ten = "{:.2f} · {:.2f}".format(
                    *np.mean([settings[r]["ten_demos"] for r in rule_keys], axis=0)
                )
                lines.append(f"| **mean** | {expert} | {strategy} | {mean} | {ten} |")
    lines.append("")
    for refit in REFITS:
        for expert in EXPERTS:
            act, rnd = (
                {
                    c: np.mean([_mean(results[r, expert, s], refit, c) for r in rule_keys])
                    for c in counts
                }
                for s in STRATEGIES
            )
            gain = act[10] - act[0]
            ahead = all(act[c] >= rnd[c] for c in COUNTS)
            tau = np.mean([_mean(results[r, expert, "active"], refit, 10, 1) for r in rule_keys])
            tau0 = np.mean([settings[r]["score"][1] for r in rule_keys])
            lines.append(
                f"- {refit}, {expert} expert: active {gain:+.2f} position accuracy "
                f"({tau - tau0:+.2f} τ) after 10 answers "
                f"({'met' if gain >= 0.15 else 'NOT met'}); active ahead of random at every "
                f"count: {'yes' if ahead else 'no'} ("
                + ", ".join(f"n={c}: {act[c] - rnd[c]:+.2f}" for c in COUNTS)
                + ")."
            )
    ten = np.mean([settings[r]["ten_demos"] - settings[r]["score"] for r in rule_keys], axis=0)
    lines.append(
        f"- 10 demos instead of 10 answers: {ten[0]:+.2f} position accuracy, {ten[1]:+.2f} τ "
        "over the model at 0."
    )
    timing = [run["seconds"] for runs in results.values() for run in runs]
    per_ask = sum(t["ask"] for t in timing) / (len(timing) * COUNTS[-1])
    per = {k: sum(t[k] for t in timing) / (len(timing) * len(COUNTS)) for k in REFITS}
    train_s = np.mean([s["train_seconds"] for s in settings.values()])
    lines.append(
        f"- Seconds: training {train_s:.1f} per rule, a question {per_ask:.2f}, an update "
        f"{per['update']:.1f}, a retrain {per['retrain']:.1f} (mean)."
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rules", help="Comma-separated rule names (default: all).")
    ap.add_argument("--seeds", type=int, default=2, help="Question and answer seeds per run.")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rule_keys = args.rules.split(",") if args.rules else list(RULES)
    results, settings = {}, {}
    for rule_key in rule_keys:
        settings[rule_key] = setting = setup(rule_key)
        print(rule_key, "base", setting["score"], "10 demos", setting["ten_demos"], flush=True)
        for expert in EXPERTS:
            for strategy in STRATEGIES:
                runs = [run(rule_key, expert, strategy, s, setting) for s in range(args.seeds)]
                results[rule_key, expert, strategy] = runs
                for r in runs:
                    print(rule_key, expert, strategy, r["scores"], r["chosen"], flush=True)
    text = render(results, settings, rule_keys, args.seeds)
    print(text)
    if not args.no_write:
        write_section("preferences", text)


if __name__ == "__main__":
    main()
