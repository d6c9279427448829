"""Sequencing benchmarks: exact MaxEnt gradient, importance-sampling error, beam search, and
held-out accuracy of the learned model against the two baselines.

All data are synthetic plates (sequencing.simulate.synthetic) with demos from the simulated
Boltzmann demonstrator, so every figure can be regenerated from the seeds below.

Run: .venv/bin/python tests/bench/bench_sequencing.py  (docs/benchmarks/sequencing.md)
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import time

import numpy as np
import torch
from report import stamp, verdict, write_section

from sequencing.approx import draw_samples, log_partition_is
from sequencing.baselines import (
    conditional_logit_order,
    conditional_logit_scores,
    nearest_neighbour_order,
    nearest_neighbour_scores,
    train_conditional_logit,
)
from sequencing.beam import beam_search, exact_best
from sequencing.metrics import kendall_tau, next_task_hits
from sequencing.model import Model
from sequencing.scoring import log_likelihood, next_task_scores
from sequencing.simulate.demonstrator import Demonstrator
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS, random_plate
from sequencing.softdp import compile_exact, log_partition
from sequencing.trainable import as_module
from sequencing.trainconfig import TrainConfig
from sequencing.training import train

SECTION = "sequencing"
MODULES = ("sequencing",)  # the exact pass, sampling, beam, training, baselines, the data
THREADS = 1
HIDDEN = HIDDEN_WEIGHTS
GRID = {8: (2, 4), 10: (2, 5), 12: (3, 4), 14: (2, 7), 16: (4, 4), 50: (5, 10), 250: (10, 25)}


def _gradient_run(n: int, queue: mp.Queue) -> None:
    """In a fresh process: lattice build time, gradient time (best of 3), peak-RSS growth.

    The growth is the peak resident set after the gradients minus the one before the lattice
    was built, so it covers the lattice, its feature tensors and the autograd graph.
    """
    torch.set_num_threads(THREADS)
    model = Model.linear(HIDDEN)
    reward = as_module(model.reward)  # the fit's torch module of the weights
    part = model.compile(random_plate(np.random.default_rng(n), *GRID[n], precedence_edges=0))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    ex = compile_exact(part)
    compile_s = time.perf_counter() - start
    times = []
    for _ in range(4):
        reward.zero_grad()
        start = time.perf_counter()
        log_partition(reward, ex).backward()
        times.append(time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    queue.put((n, ex.lattice.size, compile_s, min(times[1:]), (peak - before) / 1024, peak / 1024))


def exact_gradient() -> tuple[str, dict[int, float]]:
    """The table, and log Z + gradient seconds per N."""
    ctx = mp.get_context("spawn")
    rows = []
    for n in (8, 10, 12, 14, 16):
        queue = ctx.Queue()
        proc = ctx.Process(target=_gradient_run, args=(n, queue))
        proc.start()
        rows.append(queue.get())
        proc.join()
    lines = [
        "| N | feasible sets | lattice build (s) | log Z + gradient (s) | memory for the pass (MB) "
        "| process peak RSS (MB) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for n, size, comp, grad, growth, peak in rows:
        lines.append(f"| {n} | {size} | {comp:.3f} | {grad:.3f} | {growth:.0f} | {peak:.0f} |")
    return "\n".join(lines), {row[0]: row[3] for row in rows}


def importance_error(repeats: int = 20, samples: int = 512) -> str:
    """log Ẑ - log Z over repeated draws, proposal = step softmax of the same reward."""
    model = Model.linear(HIDDEN)
    reward = as_module(model.reward)
    rng = np.random.default_rng(1)
    lines = [
        f"| N | exact log Z | bias of log Ẑ | std of log Ẑ | IS time (s), {samples} samples |",
        "| --- | --- | --- | --- | --- |",
    ]
    for n in (8, 10, 12, 14, 16):
        part = model.compile(random_plate(rng, *GRID[n], precedence_edges=2))
        with torch.no_grad():
            exact = float(log_partition(reward, compile_exact(part)))
            errors, start = [], time.perf_counter()
            for _ in range(repeats):
                draws = draw_samples(part, model.reward, samples, rng)
                errors.append(float(log_partition_is(reward, draws)) - exact)
            took = (time.perf_counter() - start) / repeats
        lines.append(
            f"| {n} | {exact:.2f} | {np.mean(errors):+.3f} | {np.std(errors):.3f} | {took:.3f} |"
        )
    return "\n".join(lines)


def beam_timing() -> tuple[str, tuple[float, float]]:
    """The table, and N = 250's seconds without and with refinement."""
    model = Model.linear(HIDDEN)
    lines = [
        "| N | beam only (s) | beam + window refinement (s) | score gain of refinement |",
        "| --- | --- | --- | --- |",
    ]
    for n in (12, 50, 250):
        ts = random_plate(np.random.default_rng(n), *GRID[n], precedence_edges=n // 10)
        beam_search(model, ts, width=32)  # warm-up
        timings = {}
        scores = {}
        for window in (0, 8):
            best = np.inf
            for _ in range(3):
                start = time.perf_counter()
                result = beam_search(model, ts, width=32, window=window)
                best = min(best, time.perf_counter() - start)
            timings[window], scores[window] = best, result.orders[0].score
        lines.append(
            f"| {n} | {timings[0]:.3f} | {timings[8]:.3f} | {scores[8] - scores[0]:+.3f} |"
        )
    return "\n".join(lines), (timings[0], timings[8])


def beam_optimality(instances: int = 200) -> tuple[str, float]:
    """The table, and the largest mean gap (a fraction) over layouts and refinements."""
    model = Model.linear(HIDDEN)
    lines = [
        "| tool layout | refinement | exact optimum found | mean gap | worst gap |",
        "| --- | --- | --- | --- | --- |",
    ]
    worst = 0.0
    for layout in ("rows", "random"):
        rng = np.random.default_rng(99)
        cases = [
            random_plate(rng, 3, 4, precedence_edges=int(rng.integers(0, 4)), tool_layout=layout)
            for _ in range(instances)
        ]
        best = [exact_best(model, ts).score for ts in cases]
        for window in (0, 8):
            got = [beam_search(model, ts, width=32, window=window).orders[0].score for ts in cases]
            gaps = np.array([(b - g) / abs(b) for b, g in zip(best, got, strict=True)])
            found = np.mean(gaps <= 1e-9 / np.abs(best))
            label = "window 8" if window else "none"
            worst = max(worst, float(gaps.mean()))
            lines.append(
                f"| {layout} | {label} | {100 * found:.1f} % | {100 * gaps.mean():.2f} % "
                f"| {100 * gaps.max():.2f} % |"
            )
    return "\n".join(lines), worst


def _accuracy_world(seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    demonstrator = Demonstrator(HIDDEN)
    shapes = [(3, 3), (2, 5), (3, 4), (2, 6), (3, 3), (2, 5), (3, 4), (2, 4)]
    parts = [
        random_plate(rng, r, c, f"t{i}", precedence_edges=int(rng.integers(0, 3)))
        for i, (r, c) in enumerate(shapes)
    ]
    demos = {p.part_id: list(demonstrator.sample(p, 25, rng)) for p in parts}
    start = time.perf_counter()
    irl = train(parts, demos, TrainConfig(features=tuple(HIDDEN), l2=1e-4))
    train_s = time.perf_counter() - start
    bc = train_conditional_logit(parts, demos, tuple(HIDDEN))
    truth = demonstrator.model()
    held = [
        random_plate(rng, r, c, f"h{i}", precedence_edges=int(rng.integers(0, 3)))
        for i, (r, c) in enumerate([(3, 4), (2, 5), (3, 3), (2, 6), (3, 4), (2, 5)])
    ]
    scorers = {
        "MaxEnt IRL": lambda p, o: next_task_scores(irl, p, o),
        "hidden reward": lambda p, o: next_task_scores(truth, p, o),
        "conditional logit (BC)": lambda p, o: conditional_logit_scores(bc, p, o),
        "nearest neighbour": nearest_neighbour_scores,
    }
    orderers = {
        "MaxEnt IRL": lambda p: beam_search(irl, p, width=32).orders[0].order,
        "hidden reward": lambda p: beam_search(truth, p, width=32).orders[0].order,
        "conditional logit (BC)": lambda p: conditional_logit_order(bc, p),
        "nearest neighbour": nearest_neighbour_order,
    }
    out: dict[str, float] = {"train_s": train_s}
    held_demos = {p.part_id: demonstrator.sample(p, 30, rng) for p in held}
    for name, score in scorers.items():
        hits = [
            next_task_hits(score(p, held_demos[p.part_id]), held_demos[p.part_id]) for p in held
        ]
        out[f"{name}/next"] = sum(h for h, _ in hits) / sum(c for _, c in hits)
        taus = [kendall_tau(orderers[name](p), d) for p in held for d in held_demos[p.part_id]]
        out[f"{name}/tau"] = float(np.mean(taus))
    for name, model in (("MaxEnt IRL", irl), ("hidden reward", truth)):
        out[f"{name}/ll"] = float(
            np.mean([log_likelihood(model, p, held_demos[p.part_id]).mean() for p in held])
        )
    return out


def held_out_accuracy(seeds: tuple[int, ...] = (11, 12, 13)) -> str:
    runs = [_accuracy_world(s) for s in seeds]
    names = ["MaxEnt IRL", "hidden reward", "conditional logit (BC)", "nearest neighbour"]

    def cell(key: str, fmt: str = "{:.1f}", scale: float = 100.0) -> str:
        values = np.array([r[key] for r in runs]) * scale
        return f"{fmt.format(values.mean())} ± {fmt.format(values.std())}"

    lines = [
        "| predictor | next-task accuracy (%) | Kendall τ of its order vs demos (×100) "
        "| log-likelihood per demo |",
        "| --- | --- | --- | --- |",
    ]
    for name in names:
        ll = cell(f"{name}/ll", "{:.2f}", 1.0) if f"{name}/ll" in runs[0] else "–"
        lines.append(f"| {name} | {cell(name + '/next')} | {cell(name + '/tau')} | {ll} |")
    train_s = np.mean([r["train_s"] for r in runs])
    lines.append("")
    lines.append(
        f"Mean ± std over seeds {list(seeds)}; each: 8 training parts (9–12 tasks) × 25 exact "
        f"MaxEnt demos, 6 held-out parts × 30 demos; MaxEnt training took {train_s:.1f} s."
    )
    return "\n".join(lines)


def budgets(gradient: dict[int, float], beam: tuple[float, float], gap: float) -> str:
    """The design budgets, each against its figure."""
    checks = [
        ("exact gradient N = 12 ≤ 0.2 s", gradient[12] <= 0.2, f"{gradient[12]:.3f} s"),
        ("N = 16 ≤ 5 s", gradient[16] <= 5.0, f"{gradient[16]:.3f} s"),
        (
            "beam N = 250, width 32 ≤ 1 s (with refinement, the default)",
            beam[1] <= 1.0,
            f"{beam[1]:.3f} s; {beam[0]:.3f} s without",
        ),
        ("mean gap to the exact optimum at N = 12 ≤ 1 %", gap <= 0.01, f"worst {100 * gap:.2f} %"),
    ]
    met = (f"{label}: {verdict(ok)} ({figure})" for label, ok, figure in checks)
    return "Budgets: " + "; ".join(met) + "."


def main() -> None:
    torch.set_num_threads(THREADS)
    gradient, gradient_s = exact_gradient()
    beam, beam_s = beam_timing()
    optimality, gap = beam_optimality()
    sections = [
        (
            "Exact MaxEnt gradient (linear reward, 9 features, no precedence: the full 2^N "
            "lattice)",
            gradient,
        ),
        ("Importance-sampled log Z against the exact pass (20 draws each)", importance_error()),
        ("Beam search, width 32 (best of 3, after a warm-up run)", beam),
        ("Beam optimality at N = 12, 200 instances, width 32", optimality),
        ("Held-out parts: MaxEnt IRL against the baselines", held_out_accuracy()),
    ]
    body = [
        f"## Sequencing\n\n{stamp(SECTION, MODULES)} Torch threads: {THREADS} (per-layer tensors "
        "are small; a second thread mostly adds barrier waits, which dominate when the machine "
        "is shared).",
        budgets(gradient_s, beam_s, gap),
    ]
    for title, table in sections:
        body.append(f"### {title}\n\n{table}")
        print(f"## {title}\n{table}\n", flush=True)
    write_section(SECTION, "\n\n".join(body))


if __name__ == "__main__":
    main()
