"""Learning curves of C-SAC on case study 2 with either counterfactual replay buffer design.

Run by hand (not a test)::

    python benchmarks/buffer_curves.py --seeds 0 1 2 3 4 --steps 15000 \
        --out benchmarks/results/issue24/buffer_curves

For each seed, one run with the factored buffer (``replay_buffer_kwargs={"factored":
True}``, the default) and one with full rows (``False``), back to back, at the case's C-SAC
settings (``crm.experiments.agents.HYPERPARAMS``) and a reduced budget and evaluation
(``--steps``, ``--every``, ``--episodes``; the case's own is 50,000 steps, every 2,500 with
20 episodes). The runs are ``crm.experiments.runs.train_run`` runs, deterministic for a
spec. Reported: per seed, the final value of each metric (the mean of the last ``--last``
evaluation points) for both designs and their difference; over seeds, the mean paired
difference with a 95% t interval; the largest difference between the two curves at any
point; and whether the curves are identical.
"""

from __future__ import annotations

import os

os.environ["OMP_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crm.experiments.agents import agent_config  # noqa: E402
from crm.experiments.cases import Evaluation  # noqa: E402
from crm.experiments.runs import METRICS, RunSpec, train_run  # noqa: E402

ALGO = "CounterfactualSAC"
DESIGNS = ("factored", "full")


def spec_for(seed: int, design: str, args) -> RunSpec:
    config = agent_config(2, ALGO, {"replay_buffer_kwargs": {"factored": design == "factored"}})
    evaluation = Evaluation(every=args.every, episodes=args.episodes, last=args.last)
    return RunSpec.make(2, ALGO, seed=seed, steps=args.steps, evaluation=evaluation,
                        config=config)


def t_interval(diffs: list[float]) -> tuple[float, float, float]:
    """Mean and 95% t interval of paired differences (a zero-width interval when they are
    all equal)."""
    d = np.asarray(diffs, dtype=float)
    mean = float(d.mean())
    if len(d) < 2 or float(d.std(ddof=1)) == 0.0:
        return mean, mean, mean
    half = float(stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)))
    return mean, mean - half, mean + half


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=15_000)
    parser.add_argument("--every", type=int, default=2_500)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--last", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None,
                        help="write <out>.json (every curve) and <out>.md (the tables)")
    args = parser.parse_args(argv)

    results: dict[int, dict[str, object]] = {}
    for k, seed in enumerate(args.seeds):
        order = DESIGNS if k % 2 == 0 else DESIGNS[::-1]
        for design in order:
            t0 = time.process_time()
            results.setdefault(seed, {})[design] = train_run(spec_for(seed, design, args))
            print(f"seed {seed} {design}: {time.process_time() - t0:.0f} CPU s", file=sys.stderr,
                  flush=True)

    lines = [f"C-SAC, case study 2 (puck-crm), {args.steps} steps, evaluation every "
             f"{args.every} steps ({args.episodes} greedy episodes), final = mean of the last "
             f"{args.last} points; seeds {args.seeds}", ""]
    lines.append("| metric | seed | factored | full rows | difference |")
    lines.append("|---|---|---|---|---|")
    summary = {}
    identical = True
    largest = 0.0
    for metric in METRICS:
        diffs = []
        for seed in args.seeds:
            a, b = (results[seed][d] for d in DESIGNS)
            fa, fb = a.final(metric), b.final(metric)  # type: ignore[attr-defined]
            diffs.append(fa - fb)
            ca, cb = a.metrics[metric], b.metrics[metric]  # type: ignore[attr-defined]
            identical &= bool(np.array_equal(ca, cb, equal_nan=True))
            gap = np.nanmax(np.abs(ca - cb)) if np.isfinite(ca - cb).any() else 0.0
            largest = max(largest, float(gap))
            lines.append(f"| {metric} | {seed} | {fa:.4f} | {fb:.4f} | {fa - fb:+.4f} |")
        mean, lo, hi = t_interval(diffs)
        summary[metric] = {"mean_difference": mean, "ci95": [lo, hi]}
    lines += ["", "| metric | mean paired difference (factored - full) | 95% t interval |",
              "|---|---|---|"]
    for metric, s in summary.items():
        lo, hi = s["ci95"]
        lines.append(f"| {metric} | {s['mean_difference']:+.4f} | [{lo:+.4f}, {hi:+.4f}] |")
    lines += ["", f"curves identical at every point, every metric and seed: {identical}; "
              f"largest difference at any point: {largest:.3g}"]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".md").write_text(text + "\n")
        args.out.with_suffix(".json").write_text(json.dumps({
            "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
            "summary": summary, "identical": identical,
            "runs": {f"{seed}/{d}": results[seed][d].to_dict()  # type: ignore[attr-defined]
                     for seed in args.seeds for d in DESIGNS},
        }, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
