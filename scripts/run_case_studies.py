#!/usr/bin/env python
"""Rerun the PuckWorld case studies (the paper's Figs. 5 and 7) and write their results.

    python scripts/run_case_studies.py --case 1 --seeds 5            # -> notebooks/results/
    python scripts/run_case_studies.py --case 2 --seeds 5 --workers 2

For case N this writes, in ``--out`` (default ``notebooks/results``):

- ``caseN_curves.csv``: one row per (algorithm, seed, evaluation point), columns
  ``crm.casestudies.CSV_COLUMNS``;
- ``caseN_curves.png``: mean ± 1 std over seeds of success rate, progress and return;
- ``caseN_summary.txt``: the final-performance table;
- ``caseN_run.json``: what was run (command, budget, seeds, hyper-parameters, wall time,
  machine, git commit), so that the committed results say how they were made; earlier
  invocations that wrote into the same CSV (``--resume``, or ``--algos`` rerunning some
  algorithms) are kept under ``"earlier"``.

The budget defaults to ``crm.casestudies.CASES[N].steps`` (tiny under ``CRM_FAST=1``).
Finished runs are appended to the CSV as they finish; ``--resume`` skips those already there.
Run it with ``nice`` on a shared machine; every worker uses one torch thread.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from crm import casestudies as cs  # noqa: E402


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                             text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "crm",
                                "gridworlds"], capture_output=True, text=True, check=True)
        return out.stdout.strip() + (" (+ uncommitted changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", required=True, help="1 / puck-rm or 2 / puck-crm")
    p.add_argument("--seeds", type=int, default=5, help="number of seeds (0 .. N-1)")
    p.add_argument("--seed-list", default=None, help="comma-separated seeds (overrides --seeds)")
    p.add_argument("--algos", default=None, help="comma-separated algorithm names (default: all)")
    p.add_argument("--steps", type=int, default=None, help="environment steps per run")
    p.add_argument("--eval-every", type=int, default=None)
    p.add_argument("--eval-episodes", type=int, default=None)
    p.add_argument("--workers", type=int, default=1, help="parallel runs (process pool)")
    p.add_argument("--out", default=str(ROOT / "notebooks" / "results"))
    p.add_argument("--resume", action="store_true", help="keep runs already in the CSV")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bars")
    p.add_argument("--plot-only", action="store_true",
                   help="train nothing: redraw the PNG and the summary from the existing CSV")
    args = p.parse_args(argv)

    case = cs._case(args.case)
    algos = case.algos if args.algos is None else tuple(a.strip() for a in args.algos.split(","))
    seeds = (list(range(args.seeds)) if args.seed_list is None
             else [int(s) for s in args.seed_list.split(",")])
    steps = cs.default_steps(case) if args.steps is None else args.steps
    out = Path(args.out)
    if args.plot_only:
        results = cs.read_csv(out / f"case{case.case}_curves.csv")[case.case]
        cs.plot_curves(results, case, path=out / f"case{case.case}_curves.png")
        table = cs.summary_table(results)
        (out / f"case{case.case}_summary.txt").write_text(table + "\n", encoding="utf-8")
        print(table)
        return 0
    print(f"{case.title}: {', '.join(algos)}; seeds {seeds}; {steps} steps per run "
          f"(published: {case.published_steps}); {args.workers} worker(s); out {out}",
          flush=True)
    t0 = time.time()
    results = cs.run_case_study(
        case.case, algos, seeds, steps, out, progress_bar=not args.no_progress,
        workers=args.workers, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
        resume=args.resume,
    )
    wall = time.time() - t0
    stem = f"case{case.case}"
    # the summary covers every run in the CSV (earlier invocations' included)
    table = cs.summary_table(cs.read_csv(out / f"{stem}_curves.csv")[case.case])
    print(table)
    (out / f"{stem}_summary.txt").write_text(table + "\n", encoding="utf-8")
    words = [sys.argv[0], *(sys.argv[1:] if argv is None else argv)]
    fast = cs.fast_mode()
    meta = {
        "command": "python " + " ".join(shlex.quote(a) for a in words),
        "case": case.case,
        "name": case.name,
        "env_id": case.env_id,
        "episode_steps": case.episode_steps,
        "steps_per_run": steps,
        "published_steps": case.published_steps,
        "seeds": seeds,
        "algos": list(algos),
        "eval_every": args.eval_every or (case.fast_eval_every if fast else case.eval_every),
        "eval_episodes": args.eval_episodes
        or (case.fast_eval_episodes if fast else case.eval_episodes),
        "hyperparams": {a: cs.hyperparams_for(case, a) for a in algos},
        "workers": args.workers,
        "resumed": args.resume,
        "wall_time_s": round(wall, 1),
        "train_time_s_mean": {a: round(float(r["wall_time"][:, -1].mean()), 1)
                              for a, r in results.items()},
        "crm_fast": fast,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "python": platform.python_version(),
        "git_commit": _git_commit(),
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    meta_path = out / f"{stem}_run.json"
    if meta_path.exists():  # earlier invocations that wrote runs into the same CSV
        earlier = json.loads(meta_path.read_text(encoding="utf-8"))
        meta["earlier"] = earlier.pop("earlier", []) + [earlier]
    meta_path.write_text(json.dumps(meta, indent=2, default=str) + "\n", encoding="utf-8")
    print(f"wrote {out / (stem + '_curves.csv')}, .png, _summary.txt, _run.json "
          f"in {wall / 60:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
