"""The batched agents' numpy and numba kernels on the JAIR protocol's batches, step for step.

Run by hand (not a test)::

    pip install -e ".[fast]"
    python benchmarks/bench_kernels.py                       # every batch of both commands
    python benchmarks/bench_kernels.py --world craft --batches crm-multi,hrm-multi
    python benchmarks/bench_kernels.py --compile             # the first-call compile cost

Each batch is the one ``crm run office-jair`` / ``crm run craft-jair --maps 1-10`` trains
(the same task sets, seeds, shapings and agent settings: ``crm.experiments.jair``'s
``JAIR_AGENT_KWARGS``), built once per side. A repeat times ``learn`` over ``--steps``
protocol steps (CPU time, ``time.process_time``) with ``kernels="numpy"`` and then
``kernels="numba"``, the order reversing every repeat, after a warm-up call on both; it
prints microseconds per protocol step (all runs of the batch), medians (IQR) over the
repeats and the paired ratio. Both sides' Q tables are compared after each repeat
(``np.array_equal``): a difference stops the script.

``--compile``: in fresh processes, the first ``learn`` call of a small batch of every family
(wall time, numba's import included in the first) with numba's on-disk cache cleared (the
compile cost) and again with the cache warm.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crm.agents import batched, batched_hrm  # noqa: E402
from crm.experiments import jair  # noqa: E402
from crm.shaping import PotentialShaping  # noqa: E402

# the batches of the two commands: (name, family, experiments)
BATCHES = {
    "office": [("ql", "ql", (True, False)), ("crm", "crm", (True, False)),
               ("hrm", "hrm", (True, False))],
    "craft": [("ql", "ql", (True, False)), ("crm-multi", "crm", (True,)),
              ("crm-single", "crm", (False,)), ("hrm-multi", "hrm", (True,)),
              ("hrm-single", "hrm", (False,))],
}


def make_agent(world: str, family: str, experiments: tuple[bool, ...], seeds: int,
               kernels: str, maps: tuple[int, ...]):
    """The agent of one batch of ``crm run <world>-jair``, as ``_run_batched_parts`` builds
    it."""
    methods = [family, f"{family}-rs"]
    sets = [ts for multi in experiments for ts in jair._task_sets(world, multi, maps)]
    # parts outermost (as the command): experiments, then methods, task sets, seeds
    runs = [(m, ts, s) for multi in experiments for m in methods
            for ts in jair._task_sets(world, multi, maps) for s in range(seeds)]
    env = sets[0].make_vector(len(runs), [ts.layout for _, ts, _ in runs])
    potential = PotentialShaping.from_machine(env.machine, 0.9)
    shaping = [potential if m.endswith("-rs") else None for m, _, _ in runs]
    module = batched_hrm if family == "hrm" else batched
    cls = getattr(module, jair._AGENT_OF[family])
    return cls(env, discount_factor=0.9, seeds=[s for *_, s in runs], shaping=shaping,
               kernels=kernels, **jair.JAIR_AGENT_KWARGS[family])


def tables(agent) -> list[np.ndarray]:
    return [agent.q] + ([agent.controller, agent.policies] if hasattr(agent, "policies")
                        else [])


def timed(agent, steps: int) -> float:
    t0 = time.process_time()
    agent.learn(total_timesteps=steps, record_rewards=False)
    return (time.process_time() - t0) / steps * 1e6


def fmt(values: list[float]) -> str:
    q = np.percentile(values, [25, 50, 75])
    return f"{q[1]:,.0f} ({q[0]:,.0f}-{q[2]:,.0f})"


def bench(args) -> None:
    maps = tuple(range(1, 11))
    names = args.batches.split(",") if args.batches else None
    worlds = ["office", "craft"] if args.world == "both" else [args.world]
    print("| batch | runs | numpy us/step | numba us/step | paired numpy / numba |")
    print("|---|---:|---:|---:|---:|")
    for world in worlds:
        seeds = 60 if world == "office" else 6
        steps = args.steps or (1000 if world == "office" else 600)
        for name, family, experiments in BATCHES[world]:
            if names and name not in names:
                continue
            agents = {k: make_agent(world, family, experiments, seeds, k, maps)
                      for k in ("numpy", "numba")}
            for agent in agents.values():
                agent.learn(total_timesteps=20, record_rewards=False)  # compile, warm caches
            times: dict[str, list[float]] = {"numpy": [], "numba": []}
            for repeat in range(args.repeats):
                order = ("numpy", "numba") if repeat % 2 == 0 else ("numba", "numpy")
                for k in order:
                    times[k].append(timed(agents[k], steps))
                for x, y in zip(tables(agents["numpy"]), tables(agents["numba"])):
                    if not np.array_equal(x, y):
                        sys.exit(f"{world} {name}: the tables differ after repeat {repeat}")
            ratio = np.median(np.array(times["numpy"]) / np.array(times["numba"]))
            print(f"| {world} {name} | {agents['numpy'].n_runs} | {fmt(times['numpy'])} | "
                  f"{fmt(times['numba'])} | {ratio:.2f}x |", flush=True)


_COMPILE = """
import time, numpy as np
from gridworlds.batched import make_craft_multitask_vector
from crm.agents.batched import BatchedQLearningAgent, BatchedCounterfactualQLearningAgent
from crm.agents.batched_hrm import BatchedHRMAgent
from crm.shaping import PotentialShaping
out = []
for cls in (BatchedQLearningAgent, BatchedCounterfactualQLearningAgent, BatchedHRMAgent):
    env = make_craft_multitask_vector(4, map_id=1)
    shaping = [None, None, *[PotentialShaping.from_machine(env.machine, 0.9)] * 2]
    agent = cls(env, seeds=range(4), shaping=shaping, kernels="numba")
    t0 = time.perf_counter()
    agent.learn(total_timesteps=50, record_rewards=False)
    out.append(time.perf_counter() - t0)
print(" ".join(f"{x:.2f}" for x in out))
"""


def compile_cost(args) -> None:
    root = Path(batched.__file__).parents[1]  # crm/
    jit_dirs = [root / "agents" / "__pycache__", root / "vector" / "__pycache__"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    print("| numba cache | QL first learn (s) | CRM | HRM |")
    print("|---|---:|---:|---:|")
    for _ in range(args.repeats):
        for label in ("cold", "warm"):
            if label == "cold":  # numba's cache files of crm/agents/_jit.py, crm/vector/_jit.py
                for jit_dir in jit_dirs:
                    for f in jit_dir.glob("_jit.*.nb[ci]"):
                        f.unlink()
            line = subprocess.run([sys.executable, "-c", _COMPILE], env=env, check=True,
                                  capture_output=True, text=True).stdout.split()
            print(f"| {label} | " + " | ".join(line) + " |", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", choices=("office", "craft", "both"), default="both")
    parser.add_argument("--batches", default="", help="comma-separated batch names")
    parser.add_argument("--steps", type=int, default=0,
                        help="protocol steps per timing (default 1000 office, 600 craft)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--compile", action="store_true", help="the compile cost instead")
    args = parser.parse_args(argv)
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}, load average {os.getloadavg()[0]:.1f}")
    if args.compile:
        compile_cost(args)
    else:
        bench(args)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
