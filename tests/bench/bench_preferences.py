"""The expert in the loop on the rule benchmark: held-out position accuracy after 0 to 10
answers, active questions beside random ones in one run.

Protocol (issue 27, item 3), per family and rule of the rule benchmark (tests/bench/
bench_rules.py: its families, its rules from sequencing.simulate.rules, which the library
never imports): train the model on its 6 training parts × 1 noiseless rule demo with the
defaults (`sequencing.train`: features, family and start model chosen). Then the engineer
reviews the benchmark's held-out parts: question k is about held-out part k mod H, the
model's own order of the part and another of its diverse proposals, chosen by the expected
tasks put in place (other posterior draws' orders agreeing with the answers for the
expert's, Mallows' chance of an answer), BALD on ties (active), or uniformly (random), not a pair an earlier
answer compared (`questions.ask`, as the review page asks). The model at 0 is the trained one refitted without answers (its orders
unchanged: what a refit stores for questions, a ranker's correction prior or a step model's
posterior, training does not store yet).
The expert is the rule demonstrator itself: of the two orders it prefers the one nearer its
own noiseless order of the part (Kendall τ; ties by a fair coin). After each answer the model
is refitted as SubmitPreference does (`refit.update`: features and family kept, the weight
cross-validated and raised until the answers are honoured), and its order of every held-out
part (`sequence_part`: on an answered part the best order its answers rank, `answered`) is
scored against the rule's noiseless order. Seeds are fixed (the
question and coin seeds per run), so a run is reproducible.

Target: +0.15 mean position accuracy after 10 active answers over the model at 0, and active
at or above random at every count 1..10. --quick: three rules on the shipped molds, one seed.

    .venv/bin/python tests/bench/bench_preferences.py [--quick] [--rules A,B]
        [--families A,B] [--cells 'FAMILY:RULE;FAMILY:RULE'] [--seeds 1] [--jobs 2]
        [--no-write]

(--cells: those cells alone, in place of every family × rule.)

(docs/benchmarks/preferences.md: section preferences)
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np
from bench_rules import FAMILIES, QUICK_RULES, RULES
from report import stamp, verdict, write_section

import sequencing
from sequencing.metrics import kendall_tau, position_accuracy
from sequencing.preferences import Preference
from sequencing.questions import ask
from sequencing.refit import update
from sequencing.simulate import rules
from sequencing.threads import set_torch_threads

SECTION = "preferences"
MODULES = ("sequencing",)  # the learner, its questions and refits, and the rule demonstrators
ANSWERS = 10
STRATEGIES = ("active", "random")
QUICK_FAMILIES = ("molds",)
TARGET = 0.15


@functools.cache
def setup(family: str, rule_key: str) -> dict[str, object]:
    """The cell's parts, the rule's noiseless orders, the model trained on the demos."""
    set_torch_threads()
    train_parts, held = FAMILIES[family]()
    rule = RULES[rule_key](family)
    refs = {ts.part_id: rules.rule_order(ts, rule) for ts in train_parts + held}
    demos = {ts.part_id: [refs[ts.part_id]] for ts in train_parts}
    start = time.perf_counter()
    trained = sequencing.train(train_parts, demos)
    seconds = time.perf_counter() - start
    # refitted without answers: the same orders, with what a refit stores for the next
    # question (a ranker's correction prior, a step model's posterior), which training
    # does not store
    base = update(trained, train_parts + held, demos, [])
    return {
        "train": train_parts, "held": held, "refs": refs, "demos": demos, "base": base,
        "train_seconds": seconds,
    }  # fmt: skip


def accuracy(model, setting: dict) -> float:
    """Mean position accuracy of the model's orders of the held-out parts."""
    refs = setting["refs"]
    return float(
        np.mean(
            [
                position_accuracy(
                    sequencing.sequence_part(model, ts).orders[0].order, refs[ts.part_id]
                )
                for ts in setting["held"]
            ]
        )
    )


def run(family: str, rule_key: str, strategy: str, seed: int) -> dict:
    """Accuracy after 0..ANSWERS answers, and the seconds a question and a refit took."""
    setting = setup(family, rule_key)
    held, refs = setting["held"], setting["refs"]
    parts = setting["train"] + held
    model, prefs = setting["base"], []
    scores = [accuracy(model, setting)]
    rng = np.random.default_rng([seed, STRATEGIES.index(strategy)])
    asking = refitting = 0.0
    for k in range(ANSWERS):
        ts = held[k % len(held)]
        t0 = time.perf_counter()
        answered = [p.orders for p in prefs if p.part_id == ts.part_id]
        q = ask(model, ts, strategy, seed=1000 * seed + k, answered=answered)
        a, b = q.first.order, q.second.order
        gap = kendall_tau(a, refs[ts.part_id]) - kendall_tau(b, refs[ts.part_id])
        first = gap > 0 or (gap == 0 and bool(rng.random() < 0.5))
        prefs.append(Preference.pick(ts.part_id, *((a, b) if first else (b, a))))
        t1 = time.perf_counter()
        model = update(setting["base"], parts, setting["demos"], prefs)
        t2 = time.perf_counter()
        asking, refitting = asking + t1 - t0, refitting + t2 - t1
        scores.append(accuracy(model, setting))
    weight = model.training["preferences"]["weight"]
    return {
        "scores": scores, "ask": asking / ANSWERS, "refit": refitting / ANSWERS,
        "weight": weight, "train_seconds": setting["train_seconds"],
    }  # fmt: skip


def _mean(results: dict, cells, strategy: str) -> np.ndarray:
    """(ANSWERS + 1,) accuracy by count, mean over cells and seeds."""
    return np.mean([r["scores"] for c in cells for r in results[(*c, strategy)]], axis=0)


def render(results: dict, cells: list[tuple[str, str]], seeds: int, jobs: int) -> str:
    counts = range(ANSWERS + 1)
    lines = [
        "## The expert in the loop: active vs random questions on the rule benchmark",
        "",
        stamp(SECTION, MODULES),
        "Mean position accuracy of the model's orders of the rule benchmark's held-out parts "
        "(against the rule's noiseless order) after n answers about those parts, the rule "
        "demonstrator answering (the order nearer its own by Kendall τ), the model refitted "
        f"after each answer by `refit.update`; mean of {seeds} seed(s). The model at 0 is "
        "trained on 6 parts × 1 noiseless rule demo with the defaults. Protocol in the "
        "script's docstring.",
        "",
        "| family | rule | questions | " + " | ".join(f"n={c}" for c in counts) + " |",
        "|" + "---|" * (3 + len(counts)),
    ]
    for strategy in STRATEGIES:
        for cell in cells:
            row = _mean(results, [cell], strategy)
            lines.append(
                f"| {cell[0]} | {cell[1]} | {strategy} | "
                + " | ".join(f"{v:.2f}" for v in row)
                + " |"
            )
        mean = _mean(results, cells, strategy)
        lines.append(
            f"| **mean** | | {strategy} | " + " | ".join(f"**{v:.2f}**" for v in mean) + " |"
        )
    act, rnd = _mean(results, cells, "active"), _mean(results, cells, "random")
    gain = float(act[ANSWERS] - act[0])
    ahead = [float(act[c] - rnd[c]) for c in range(1, ANSWERS + 1)]
    every = all(d >= 0 for d in ahead)
    runs = [r for rs in results.values() for r in rs]
    lines += [
        "",
        f"- After {ANSWERS} active answers: {act[0]:.2f} -> {act[ANSWERS]:.2f} position "
        f"accuracy, {gain:+.2f} (target +{TARGET:.2f}: {verdict(gain >= TARGET)}"
        + ("" if gain >= TARGET else f", short by {TARGET - gain:.2f}")
        + ").",
        f"- Active at or above random at every count 1..{ANSWERS}: {verdict(every)} "
        "(active − random: " + ", ".join(f"{d:+.2f}" for d in ahead) + ").",
        f"- After {ANSWERS} random answers: {rnd[ANSWERS] - rnd[0]:+.2f}.",
        f"- Seconds (mean, {jobs} runs at once): training {np.mean([r['train_seconds'] for r in runs]):.1f}, "
        f"a question {np.mean([r['ask'] for r in runs]):.2f}, a refit {np.mean([r['refit'] for r in runs]):.2f}; "
        f"preference weight after {ANSWERS} answers: "
        + ", ".join(f"{w:g}" for w in sorted({r["weight"] for r in runs}))
        + ".",
    ]
    return "\n".join(lines)


def _choice(raw: str | None, allowed, default, name: str) -> list[str]:
    chosen = raw.split(",") if raw else list(default)
    bad = [c for c in chosen if c not in allowed]
    if bad:
        raise SystemExit(f"--{name}: unknown {', '.join(bad)} (choose from {', '.join(allowed)})")
    return chosen


def _cell(raw: str) -> tuple[str, str]:
    family, _, rule = raw.strip().partition(":")
    if family not in FAMILIES or rule not in RULES:
        raise SystemExit(
            f"--cells: {raw!r} is not FAMILY:RULE (families {', '.join(FAMILIES)}; "
            f"rules {', '.join(RULES)})"
        )
    return family, rule


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="Three rules, the shipped molds, one seed."
    )
    ap.add_argument("--rules", help="Comma-separated rule names (default: all; --quick: three).")
    ap.add_argument("--families", help="Comma-separated families (default: all; --quick: molds).")
    ap.add_argument(
        "--seeds", type=int, default=None, help="Seeds per cell (default 2; --quick 1)."
    )
    ap.add_argument(
        "--cells", help="Semicolon-separated FAMILY:RULE cells (in place of --rules, --families)."
    )
    ap.add_argument("--jobs", type=int, default=1, help="Runs at once (processes).")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    rule_keys = _choice(args.rules, RULES, QUICK_RULES if args.quick else RULES, "rules")
    families = _choice(
        args.families, FAMILIES, QUICK_FAMILIES if args.quick else FAMILIES, "families"
    )
    seeds = args.seeds or (1 if args.quick else 2)
    if seeds < 1:
        raise SystemExit(f"--seeds: at least 1, got {seeds}")
    cells = [(f, r) for f in families for r in rule_keys]
    if args.cells:
        cells = [_cell(c) for c in args.cells.split(";") if c.strip()]
    results: dict = {(*c, s): [None] * seeds for c in cells for s in STRATEGIES}
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.jobs, mp_context=spawn) as pool:
        running = {
            pool.submit(run, *key, seed): (key, seed) for key in results for seed in range(seeds)
        }
        for done in as_completed(running):
            key, seed = running[done]
            results[key][seed] = done.result()
            print(*key, seed, np.round(results[key][seed]["scores"], 2).tolist(), flush=True)
    text = render(results, cells, seeds, args.jobs)
    print(text)
    if not args.no_write:
        write_section(SECTION, text, "preferences")


if __name__ == "__main__":
    main()
