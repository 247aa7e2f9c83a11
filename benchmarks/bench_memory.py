"""Memory of ``crm``'s two big structures: a machine's compiled table and the counterfactual cache.

Run by hand (not a test)::

    python benchmarks/bench_memory.py             # --help for the knobs

(a) Building a reward machine that mentions ``--events`` events (default 24, the largest
    table ``crm`` compiles: 1 state x 2**24 labels): the peak of ``tracemalloc`` during
    construction (numpy's buffers included), the bytes the finished machine keeps, and the
    peak resident set size of a fresh process that only builds it.
(b) The counterfactual cache of a ``CrossProduct``: LetterWorld's counting task with
    ``counter_bound`` ``--bound`` (``2 * (bound + 1)`` configurations), stepped with
    counterfactual info on from ``--configurations`` different real configurations (each
    one a new cache entry): the memory still held after the loop (``tracemalloc``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crm.automaton import RewardMachine  # noqa: E402


def wide_machine(n_events: int) -> RewardMachine:
    """One state; the episode ends when any of ``n_events`` events happens."""
    any_event = " OR ".join(f"E{i}" for i in range(n_events))
    return RewardMachine(
        state_transitions={0: {any_event: -1, "TRUE": 0}},
        reward_transitions={0: {any_event: 1.0, "TRUE": 0.0}},
    )


def build_peak(n_events: int) -> dict:
    gc.collect()
    tracemalloc.start()
    machine = wide_machine(n_events)
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"events": n_events, "table_cells": int(machine.table.size),
            "tracemalloc_peak_MB": round(peak / 2**20, 1),
            "kept_after_build_MB": round(current / 2**20, 1)}


def build_rss(n_events: int) -> tuple[float, float]:
    """Peak RSS (MB) of a fresh interpreter that builds the machine, and its growth in the build.

    Read from ``VmHWM`` in ``/proc/self/status`` (``ru_maxrss`` is inherited from the parent).
    """
    root = str(Path(__file__).resolve().parents[1])
    code = (
        f"import sys; sys.path.insert(0, {root!r})\n"
        "from benchmarks.bench_memory import wide_machine, peak_rss\n"
        "before = peak_rss()\n"
        f"wide_machine({n_events})\n"
        "print(before, peak_rss())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    return round(float(out[1]), 1), round(float(out[1]) - float(out[0]), 1)


def peak_rss() -> float:
    """This process's peak resident set size in MB (``VmHWM``; Linux only)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def cache_held(bound: int, configurations: int) -> dict:
    from crm.crossproduct import CrossProduct
    from gridworlds.letter import LetterCountTask, LetterLF, LetterWorld

    machine = LetterCountTask()
    machine.counter_bound = bound
    env = CrossProduct(LetterWorld(), machine, LetterLF())
    env.set_counterfactual_info()
    env.reset(seed=0)
    machine.configuration_arrays()  # the configuration set itself is not the cache
    gc.collect()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    for k in range(configurations):
        env.reset(seed=k)
        env.c = (k % (bound + 1),)
        env.u = machine.nonterminal_states[(k // (bound + 1)) % 2]
        env.step(0)
    held = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    return {"configurations_in_set": 2 * (bound + 1), "real_configurations_stepped":
            configurations, "cache_held_MB": round(held / 2**20, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=24)
    parser.add_argument("--bound", type=int, default=1000)
    parser.add_argument("--configurations", type=int, default=1500)
    args = parser.parse_args()
    rss, delta = build_rss(args.events)  # first, in a fresh process
    result = {"build": build_peak(args.events)}
    result["build"]["fresh_process_peak_rss_MB"] = rss
    result["build"]["rss_growth_during_build_MB"] = delta
    result["cache"] = cache_held(args.bound, args.configurations)
    result["python"] = sys.version.split()[0]
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
