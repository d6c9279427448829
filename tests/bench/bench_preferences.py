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
- *update*: `sequencing.refit.update`, features kept, preference weight cross-validated (what the
  review page and SubmitPreference do between answers);
- *retrain*: `sequencing.train` with the preferences, features re-chosen on demos and
  answers (what `cellseq train` does on the store).
Two experts: `rule` prefers the order nearer the rule's own (Kendall τ; ties by a fair
coin); `BT` answers at random with the Bradley–Terry chance σ(β (τ_a − τ_b)), β = 10. Two
kinds of answer, as the review page offers them: `pick`, one of a pair (`questions.ask`),
and `rank`, a full ranking of 4 proposals (`questions.ask_ranking`; the rule expert sorts
them by τ, ties at random, the BT expert draws a Plackett–Luce ranking with utilities β τ).
Every run is repeated over `--seeds` question and answer seeds (the means are over them).
For scale, the same 10 pool parts each given one full demo instead of one answer
("10 demos") bounds what 10 answers about them could teach this learner.

`--hidden` runs a diagnostic instead of the rules, in a table of its own: the expert's taste
is a hidden linear reward over the learner's own base features (the synthetic driller's
weights without the hole-diameter term), the reference and demos are its best orders, and
the BT expert answers with σ(R(a) − R(b)) over its returns (a Plackett–Luce draw of them for
a ranking), the rule expert by τ to its best order. Data from the learner's own model class:
it says whether questions and updates work where the learner can express the expert, not how
they do on real experts.

    .venv/bin/python tests/bench/bench_preferences.py [--rules a,b] [--answers pick,rank]
        [--refits update,retrain] [--seeds 2] [--jobs 2] [--counts 1,5,10,20] [--hidden]
        [--no-write]

(docs/benchmarks/preferences.md: section preferences, and preferences-hidden for --hidden)
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np
from report import stamp, write_section

import sequencing
from sequencing.features import BASE_FEATURES
from sequencing.metrics import kendall_tau, position_accuracy
from sequencing.preferences import Preference
from sequencing.proposals import returns
from sequencing.questions import ask, ask_ranking
from sequencing.refit import update
from sequencing.simulate import partgen, rules
from sequencing.simulate.demonstrator import Demonstrator
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS
from sequencing.tasks import TaskSet
from sequencing.threads import set_torch_threads

SECTIONS = {False: "preferences", True: "preferences-hidden"}  # by --hidden
MODULES = ("sequencing",)  # the learner, its questions and refits, and the rule demonstrators
TRAIN_PARTS, POOL, HELD_OUT = 6, 10, 16
COUNTS = (1, 5, 10, 20)
BETA = 10.0
RULES = {
    "greedy (highest curvature on the frontier)": lambda: rules.greedy_attribute("curvature"),
    "serpentine rows along x": lambda: rules.serpentine("x"),
    "tool-grouped then nearest": lambda: rules.tool_then_nearest(),
    "corners/edges last": lambda: rules.corners_last(),
}
# A diagnostic beside the rules: an expert whose taste is a linear reward over the learner's
# own base features (the synthetic driller's weights without the hole-diameter term).
REWARDS = {
    "hidden reward in the learner's features": {
        k: v for k, v in HIDDEN_WEIGHTS.items() if k in BASE_FEATURES
    },
}
KEYS = (*RULES, *REWARDS)
EXPERTS = ("rule", "BT")
STRATEGIES = ("active", "random")
REFITS = ("update", "retrain")
ANSWERS = ("pick", "rank")
RANKED = 4  # proposals in a ranking question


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


def utilities(expert: str, orders: list[np.ndarray], ts: TaskSet, setting: dict) -> np.ndarray:
    """What the expert ranks the orders by: τ to the reference order (rule expert); β τ, or
    under a hidden reward its returns, for the Bradley–Terry expert."""
    tau = np.array([kendall_tau(o, setting["refs"][ts.part_id]) for o in orders])
    hidden = setting["hidden"]
    if expert == "rule" or hidden is None:
        return tau if expert == "rule" else BETA * tau
    return returns(hidden, hidden.compile(ts), np.stack(orders))[0]


def prefers_first(expert: str, utility: np.ndarray, rng) -> bool:
    """Whether the expert prefers the first of two orders: the higher utility (ties by a
    fair coin) for the rule expert, with chance σ(u_a − u_b) for the BT expert."""
    gap = utility[0] - utility[1]
    if expert == "rule":
        return gap > 0 or (gap == 0 and bool(rng.random() < 0.5))
    return bool(rng.random() < 1.0 / (1.0 + np.exp(-gap)))


def rank(expert: str, utility: np.ndarray, rng) -> tuple[int, ...]:
    """The expert's ranking, best first: by utility (ties at random) for the rule expert, a
    Plackett–Luce draw (Gumbel-max) for the BT expert."""
    if expert == "rule":
        return tuple(int(i) for i in np.lexsort((rng.random(len(utility)), -utility)))
    return tuple(int(i) for i in np.argsort(-(utility + rng.gumbel(size=len(utility)))))


def put(
    kind: str, expert: str, strategy: str, model, ts, setting, seed: int, rng, answered
) -> Preference:
    """One question of the kind about the part (not one of the `answered` orders again, as
    the review page asks), and the expert's answer to it."""
    if kind == "pick":
        q = ask(model, ts, strategy, seed=seed, answered=answered)
        a, b = q.first.order, q.second.order
        first = prefers_first(expert, utilities(expert, [a, b], ts, setting), rng)
        return Preference.pick(ts.part_id, *((a, b) if first else (b, a)))
    asked = ask_ranking(model, ts, RANKED, strategy, seed=seed, answered=answered)
    orders = [p.order for p in asked.proposals]
    ranking = rank(expert, utilities(expert, orders, ts, setting), rng)
    return Preference(ts.part_id, tuple(tuple(int(t) for t in o) for o in orders), ranking)


def setup(rule_key: str) -> dict[str, object]:
    """The rule's parts, references and demos, the model trained on them (shared by the
    experts and strategies of one rule), and the 10-demos reference."""
    train_parts, pool, held = family()
    hidden = Demonstrator(REWARDS[rule_key]).model() if rule_key in REWARDS else None
    if hidden is None:
        rule = RULES[rule_key]()
        refs = {ts.part_id: rules.rule_order(ts, rule) for ts in train_parts + pool + held}
    else:
        refs = {
            ts.part_id: sequencing.sequence_part(hidden, ts).orders[0].order
            for ts in train_parts + pool + held
        }
    demos = {ts.part_id: [refs[ts.part_id]] for ts in train_parts}
    start = time.perf_counter()
    base = sequencing.train(train_parts, demos)
    seconds = time.perf_counter() - start
    shown = train_parts + pool
    with_pool = sequencing.train(shown, {ts.part_id: [refs[ts.part_id]] for ts in shown})
    return {
        "train_parts": train_parts, "pool": pool, "held": held, "refs": refs, "demos": demos,
        "base": base, "hidden": hidden, "train_seconds": seconds,
        "score": held_out_scores(base, held, refs),
        "ten_demos": held_out_scores(with_pool, held, refs),
    }  # fmt: skip


def run(
    rule_key: str,
    kind: str,
    expert: str,
    strategy: str,
    seed: int,
    setting: dict,
    refits,
    counts: tuple[int, ...] = COUNTS,
) -> dict:
    """Scores after each count of answers, per refit, for one kind of answer, expert,
    strategy and seed. Questions are asked under the updated model (the review page's
    loop), or under the retrained one where only `retrain` is measured."""
    train_parts, pool, held = setting["train_parts"], setting["pool"], setting["held"]
    refs, demos, base = setting["refs"], setting["demos"], setting["base"]
    seconds = {"ask": 0.0, "update": 0.0, "retrain": 0.0}
    scores = {refit: {0: setting["score"]} for refit in refits}
    chosen: dict[str, tuple[float, float]] = {}  # refit -> (weight, β) at the last count
    model, prefs = base, []
    rng = np.random.default_rng(
        [KEYS.index(rule_key), ANSWERS.index(kind), EXPERTS.index(expert), seed]
    )
    for count in counts:
        while len(prefs) < count:
            ts = pool[len(prefs) % POOL]
            t0 = time.perf_counter()
            q_seed = 1000 * seed + len(prefs)
            answered = [p.orders for p in prefs if p.part_id == ts.part_id]
            prefs.append(put(kind, expert, strategy, model, ts, setting, q_seed, rng, answered))
            seconds["ask"] += time.perf_counter() - t0
        parts = train_parts + pool[: min(count, POOL)]
        fitted = {}
        for refit in refits:
            t0 = time.perf_counter()
            fitted[refit] = (
                update(base, parts, demos, prefs)
                if refit == "update"
                else sequencing.train(parts, demos, preferences=prefs)
            )
            seconds[refit] += time.perf_counter() - t0
            scores[refit][count] = held_out_scores(fitted[refit], held, refs)
            record = fitted[refit].training["preferences"]
            chosen[refit] = (record["weight"], record["rationality"])
        model = fitted.get("update", fitted.get("retrain"))
    return {"scores": scores, "seconds": seconds, "chosen": chosen}


def _mean(runs: list[dict], refit: str, count: int, metric: int = 0) -> float:
    """Mean over seeds of position accuracy (metric 0) or Kendall τ (1)."""
    return float(np.mean([r["scores"][refit][count][metric] for r in runs]))


def _pair(x) -> str:
    return "{:.2f} · {:.2f}".format(*x)


def _counts(results: dict) -> tuple[int, ...]:
    """The answer counts the runs were scored at (--counts), 0 not included."""
    run = next(r for runs in results.values() for r in runs)
    return tuple(sorted(c for c in next(iter(run["scores"].values())) if c))


def _table(results: dict, settings: dict, rule_keys, kind: str, refit: str) -> list[str]:
    counts = (0, *_counts(results))
    lines = [
        "",
        f"Answers *{kind}*, refit by *{refit}*:",
        "",
        "| rule | expert | questions | " + " | ".join(f"n = {c}" for c in counts) + " | 10 demos |",
        "|" + "---|" * (4 + len(counts)),
    ]
    ten_mean = _pair(np.mean([settings[r]["ten_demos"] for r in rule_keys], axis=0))
    for expert in EXPERTS:
        for strategy in STRATEGIES:
            per_rule = []
            for r in rule_keys:
                runs = results[r, kind, expert, strategy]
                cells = [[_mean(runs, refit, c, m) for m in (0, 1)] for c in counts]
                per_rule.append(cells)
                row = " | ".join(_pair(x) for x in cells)
                ten = _pair(settings[r]["ten_demos"])
                lines.append(f"| {r} | {expert} | {strategy} | {row} | {ten} |")
            mean = " | ".join(_pair(x) for x in np.mean(per_rule, axis=0))
            lines.append(f"| **mean** | {expert} | {strategy} | {mean} | {ten_mean} |")
    return lines


def _verdict(results: dict, settings: dict, rule_keys, kind: str, refit: str, expert: str) -> str:
    """Issue 14's two targets for one setting, in a line."""
    act, rnd = (
        {
            c: np.mean([_mean(results[r, kind, expert, s], refit, c) for r in rule_keys])
            for c in (0, *_counts(results))
        }
        for s in STRATEGIES
    )
    gain = act[10] - act[0]
    ahead = all(act[c] >= rnd[c] for c in _counts(results))
    tau = np.mean([_mean(results[r, kind, expert, "active"], refit, 10, 1) for r in rule_keys])
    tau0 = np.mean([settings[r]["score"][1] for r in rule_keys])
    return (
        f"- {kind}, {refit}, {expert} expert: active {gain:+.2f} position accuracy "
        f"({tau - tau0:+.2f} τ) after 10 answers ({'met' if gain >= 0.15 else 'NOT met'}); "
        f"active ahead of random at every count: {'yes' if ahead else 'no'} ("
        + ", ".join(f"n={c}: {act[c] - rnd[c]:+.2f}" for c in _counts(results))
        + ")."
    )


def render(
    results: dict, settings: dict, rule_keys, kinds, refits, seeds: int, jobs: int, hidden: bool
) -> str:
    reference = "the hidden reward's best order" if hidden else "the rule's noiseless order"
    lines = [
        "## The expert in the loop: "
        + ("an expert in the learner's own family" if hidden else "active vs random questions"),
        "",
        stamp(SECTIONS[hidden], MODULES),
        f"Held-out position accuracy · Kendall τ ({HELD_OUT} generated molds of 12–40 "
        f"regions, against {reference}) after n answers about {POOL} new "
        f"parts, mean of {seeds} question and answer seeds; an answer is a pick of one of "
        f"two orders or a ranking of {RANKED}; the model at 0 is trained on 6 parts × 1 "
        + ("demo (the hidden reward's best order)" if hidden else "noiseless rule demo")
        + "; '10 demos': the 10 new parts each given a full demo instead. "
        "Protocol in the script's docstring. Target (issue 14): +0.15 with 10 active answers "
        "over the model at 0, and active ahead of random at every count.",
    ]
    for kind in kinds:
        for refit in refits:
            lines += _table(results, settings, rule_keys, kind, refit)
    lines.append("")
    for kind in kinds:
        for refit in refits:
            for expert in EXPERTS:
                lines.append(_verdict(results, settings, rule_keys, kind, refit, expert))
    ten = np.mean([settings[r]["ten_demos"] - settings[r]["score"] for r in rule_keys], axis=0)
    lines.append(
        f"- 10 demos instead of 10 answers: {ten[0]:+.2f} position accuracy, {ten[1]:+.2f} τ "
        "over the model at 0."
    )
    train_s = np.mean([s["train_seconds"] for s in settings.values()])
    timing = f"- Seconds: training {train_s:.1f} per rule"
    for kind in kinds:
        runs = [run for key, rs in results.items() if key[1] == kind for run in rs]
        counts = _counts(results)
        per_ask = sum(r["seconds"]["ask"] for r in runs) / (len(runs) * counts[-1])
        per = {k: sum(r["seconds"][k] for r in runs) / (len(runs) * len(counts)) for k in refits}
        timing += f"; {kind}: a question {per_ask:.2f}, " + ", ".join(
            f"{'an' if k == 'update' else 'a'} {k} {v:.1f}" for k, v in per.items()
        )
    lines.append(timing + f" (mean; {jobs} runs at once).")
    return "\n".join(lines)


def _choice(raw: str | None, allowed: tuple[str, ...], name: str) -> list[str]:
    chosen = raw.split(",") if raw else list(allowed)
    bad = [c for c in chosen if c not in allowed]
    if bad:
        raise SystemExit(f"--{name}: unknown {', '.join(bad)} (choose from {', '.join(allowed)})")
    return chosen


@functools.cache
def _setting(rule_key: str) -> dict[str, object]:
    """A worker's `setup` of a rule, made once per process."""
    set_torch_threads()
    return setup(rule_key)


def job(
    key: tuple[str, str, str, str], seed: int, refits: list[str], counts: tuple[int, ...]
) -> tuple[dict, dict]:
    """One run in a worker: (the rule's figures the report needs, the run)."""
    setting = _setting(key[0])
    summary = {k: setting[k] for k in ("score", "ten_demos", "train_seconds")}
    return summary, run(*key, seed, setting, refits, counts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rules", help="Comma-separated rule names (default: all).")
    ap.add_argument("--answers", help="Comma-separated kinds of answer: pick, rank (default both).")
    ap.add_argument("--refits", help="Comma-separated refits: update, retrain (default both).")
    ap.add_argument("--seeds", type=int, default=2, help="Question and answer seeds per run.")
    ap.add_argument("--jobs", type=int, default=1, help="Runs at once (processes).")
    ap.add_argument(
        "--hidden",
        action="store_true",
        help="The diagnostic: an expert with a hidden reward in the learner's features, "
        "instead of the rules (its own table).",
    )
    ap.add_argument(
        "--counts",
        default=",".join(map(str, COUNTS)),
        help="Answer counts to score at, comma-separated, 10 among them (default 1,5,10,20).",
    )
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    try:
        counts = tuple(sorted({int(c) for c in args.counts.split(",")}))
    except ValueError:
        raise SystemExit(
            f"--counts: whole numbers separated by commas, got {args.counts!r}"
        ) from None
    if 10 not in counts or counts[0] < 1:
        raise SystemExit(f"--counts: counts of at least 1, 10 among them, got {args.counts!r}")
    rule_keys = _choice(args.rules, tuple(RULES), "rules") if not args.hidden else list(REWARDS)
    kinds = _choice(args.answers, ANSWERS, "answers")
    refits = _choice(args.refits, REFITS, "refits")
    keys = [
        (r, kind, expert, strategy)
        for r in rule_keys
        for kind in kinds
        for expert in EXPERTS
        for strategy in STRATEGIES
    ]
    results: dict = {key: [None] * args.seeds for key in keys}
    settings: dict = {}
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.jobs, mp_context=spawn) as pool:
        running = {
            pool.submit(job, key, seed, refits, counts): (key, seed)
            for key in keys
            for seed in range(args.seeds)
        }
        for done in as_completed(running):
            (key, seed), (summary, result) = running[done], done.result()
            settings[key[0]] = summary
            results[key][seed] = result
            print(*key, seed, summary["score"], result["scores"], result["chosen"], flush=True)
    text = render(results, settings, rule_keys, kinds, refits, args.seeds, args.jobs, args.hidden)
    print(text)
    if not args.no_write:
        write_section(SECTIONS[args.hidden], text, "preferences")


if __name__ == "__main__":
    main()
