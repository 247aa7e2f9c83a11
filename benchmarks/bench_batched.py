"""The batched tabular engine against the single-env path and pyrewardmachines (``pycrm``).

Run by hand (not a test)::

    pip install -e ".[bench]"
    python benchmarks/bench_batched.py                  # (a) throughput, (b) memory
    python benchmarks/bench_batched.py --sizes 1,64     # fewer batch sizes
    python benchmarks/bench_batched.py --agreement      # (c) statistical agreement (long)
    python benchmarks/bench_batched.py --kernels numpy  # the numpy kernels (default: auto)

(a) Env steps per second, in one process, the sides alternating within each repeat
    (medians and IQR over ``--repeats`` paired repeats), on OfficeWorld's coffee-and-mail
    task and CraftWorld's gem task (map 1):
    * the raw batched world alone (``BatchedWorld.step`` and the tabulated labels: the floor),
      the batched cross-product (``VectorCrossProduct.advance``, random actions) and its
      Gymnasium ``step`` (observations encoded), for N copies; the machine's share of the
      step cost is ``1 - world time / cross-product time``;
    * ``CrossProduct.step`` (ours, single env) and pycrm's ``CrossProduct.step``;
    * batched counterfactual Q-learning (learning included, N runs) against our single-run
      ``CounterfactualQLearningAgent`` and pycrm's.
(b) Memory per copy: the batched agent's tables and random buffer per run.
(c) ``--agreement``: on each office task, steps until the reward per step (1000-step windows)
    first reaches 0.9 of the optimal epsilon-greedy one, 30 single runs (seeds 0..29) against
    30 batched runs (seeds 1000..1029), QL and CQL; Mann-Whitney U and Kolmogorov-Smirnov
    p-values.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crm.agents.batched import (  # noqa: E402
    BatchedCounterfactualQLearningAgent,
    BatchedQLearningAgent,
)
from crm.agents.tabular import CounterfactualQLearningAgent, QLearningAgent  # noqa: E402
from crm.solve import solve  # noqa: E402
from gridworlds import craft, office  # noqa: E402
from gridworlds.batched import make_craft_vector, make_office_vector  # noqa: E402

try:
    import pycrm.agents.tabular.cql as pub_cql
    import pycrm.automaton as pub_automaton
    import pycrm.crossproduct as pub_crossproduct
    import pycrm.label as pub_label
except ImportError:  # pragma: no cover - depends on the environment
    sys.exit("bench_batched.py compares against the published library: install it with\n"
             '    pip install -e ".[bench]"        (pyrewardmachines==1.1.1, import name pycrm)')

pub_cql.tqdm = lambda iterable, **kwargs: iterable  # pycrm always draws a bar
HYPER = {"epsilon": 0.1, "learning_rate": 0.5, "discount_factor": 0.9}


# ----------------------------------------------------------------- the published side


class PublishedOfficeLF(pub_label.LabellingFunction):
    """OfficeLF against pycrm: the object on the next cell."""

    def object_reached(self, s, a, s_prime):
        return office.OBJECTS.get((int(s_prime[0]), int(s_prime[1])))


class PublishedCraftLF(pub_label.LabellingFunction):
    """CraftLF (map 1) against pycrm."""

    rows = craft.load_map(1)
    letters = {e.value: e for e in craft.CraftEvent}

    def object_reached(self, s, a, s_prime):
        return self.letters.get(self.rows[int(s_prime[0])][int(s_prime[1])])


def published_task(machine, events):
    """One of our reward machines, its dictionaries given to pycrm."""
    transitions = {u: {e.formula.text: e.target for e in machine.edges[u]}
                   for u in machine.nonterminal_states}
    rewards = {u: {e.formula.text: e.reward for e in machine.edges[u]}
               for u in machine.nonterminal_states}

    class Task(pub_automaton.RewardMachine):
        def __init__(self):
            super().__init__(env_prop_enum=events)

        @property
        def u_0(self):
            return machine.u_0

        def _get_state_transition_function(self):
            return transitions

        def _get_reward_transition_function(self):
            return rewards

    return Task()


WORLDS = {
    "office": dict(machine=lambda: office.CoffeeMailTask(), events=office.OfficeEvent,
                   single=lambda: office.make_office_task("CoffeeMail"),
                   ground=office.OfficeWorld, lf=PublishedOfficeLF,
                   vector=lambda n: make_office_vector(n, "CoffeeMail")),
    "craft": dict(machine=lambda: craft.task_machine("Gem"), events=craft.CraftEvent,
                  single=lambda: craft.make_craft_task("Gem", map_id=1),
                  ground=lambda: craft.CraftWorld(1), lf=PublishedCraftLF,
                  vector=lambda n: make_craft_vector(n, "Gem", map_id=1)),
}


def make_published(world: str):
    spec = WORLDS[world]
    ground = spec["ground"]()
    env = pub_crossproduct.CrossProduct(ground, published_task(spec["machine"](),
                                                               spec["events"]),
                                        spec["lf"](), 1000)
    env.action_space = ground.action_space  # pycrm leaves the spaces to a subclass
    return env


# ----------------------------------------------------------------- timings


def single_steps(env, steps: int, seed: int, published: bool = False) -> float:
    """Steps/s of random actions through a single cross-product (resets included)."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 4, size=steps)
    if published:
        env.ground_env.reset(seed=seed)
        env.reset()
    else:
        env.reset(seed=seed)
    t0 = time.process_time()
    for a in actions.tolist():
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.process_time() - t0)


def batched_steps(env, steps: int, seed: int, how: str, kernels: str = "auto") -> float:
    """Env steps/s of N copies: ``world`` (world + labels), ``advance`` or ``step``."""
    env.set_kernels(kernels)
    n = env.num_envs
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 4, size=(steps, n))
    env.reset(seed=seed)
    world, lf = env.world, env.lf
    t0 = time.process_time()
    if how == "world":
        for a in actions:
            before = world.states
            world.step(a)
            lf(before, a, world.states)
    elif how == "advance":
        for a in actions:
            env.advance(a)
    else:
        for a in actions:
            env.step(a)
    return n * steps / (time.process_time() - t0)


def single_learner(world: str, steps: int, seed: int, published: bool) -> float:
    if published:
        env = make_published(world)
        np.random.seed(seed)  # pycrm's agents draw from the global numpy stream
        env.ground_env.reset(seed=seed)
        agent = pub_cql.CounterfactualQLearningAgent(env, **HYPER)
        counter = {"n": 0}
        step = env.ground_env.step

        def counted(a):
            counter["n"] += 1
            return step(a)

        env.ground_env.step = counted
        t0 = time.process_time()
        while counter["n"] < steps:
            agent.learn(total_episodes=1)
        return counter["n"] / (time.process_time() - t0)
    agent = CounterfactualQLearningAgent(WORLDS[world]["single"](), seed=seed)
    t0 = time.process_time()
    agent.learn(total_timesteps=steps, progress_bar=False)
    return steps / (time.process_time() - t0)


def batched_learner(world: str, n: int, steps: int, seed: int, kernels: str = "auto"
                    ) -> tuple[float, int]:
    dtype = np.float32 if world == "craft" and n > 1024 else np.float64
    if dtype != np.float64 and kernels == "numba":
        kernels = "auto"  # the agent's compiled loops are float64 only; the env's step runs
    agent = BatchedCounterfactualQLearningAgent(WORLDS[world]["vector"](n),
                                                seeds=range(seed, seed + n), dtype=dtype,
                                                kernels=kernels)
    agent.learn(total_timesteps=min(50, steps), record_rewards=False)  # warm the caches
    t0 = time.process_time()
    agent.learn(total_timesteps=steps, record_rewards=False)
    return n * steps / (time.process_time() - t0), agent.memory_per_run()


def summary(values: list[float]) -> tuple[float, float, float]:
    q = np.percentile(values, [25, 50, 75])
    return float(q[1]), float(q[0]), float(q[2])


def fmt(values: list[float]) -> str:
    median, lo, hi = summary(values)
    return f"{median:,.0f} ({lo:,.0f}-{hi:,.0f})"


def bench(args) -> None:
    sizes = [int(s) for s in args.sizes.split(",")]
    for world in args.worlds.split(","):
        single = {k: [] for k in ("ours", "pycrm", "cql", "pycrm-cql")}
        batched = {n: {k: [] for k in ("world", "advance", "step", "cql")} for n in sizes}
        memory = {}
        for repeat in range(args.repeats):
            seed = args.seed + repeat
            single["ours"].append(single_steps(WORLDS[world]["single"](), args.steps, seed))
            single["pycrm"].append(single_steps(make_published(world), args.steps, seed, True))
            single["cql"].append(single_learner(world, args.learn_steps, seed, False))
            single["pycrm-cql"].append(single_learner(world, args.learn_steps // 4, seed,
                                                      True))
            for n in sizes:
                steps = max(20, min(args.steps, args.budget // n))
                env = WORLDS[world]["vector"](n)
                for how in ("world", "advance", "step"):
                    batched[n][how].append(batched_steps(env, steps, seed, how, args.kernels))
                rate, memory[n] = batched_learner(world, n, max(20, min(
                    args.learn_steps, args.budget // (4 * n))), seed, args.kernels)
                batched[n]["cql"].append(rate)
            print(f"  {world}: repeat {repeat + 1}/{args.repeats} done", file=sys.stderr,
                  flush=True)
        base_cql = statistics.median(single["cql"])
        base_step = statistics.median(single["ours"])
        print(f"\n### {world} ({'coffee and mail' if world == 'office' else 'gem, map 1'}), "
              f"medians (IQR) of {args.repeats} paired repeats, env steps/s\n")
        print(f"single env: ours `CrossProduct.step` {fmt(single['ours'])}, pycrm "
              f"{fmt(single['pycrm'])}; counterfactual Q-learning: ours {fmt(single['cql'])}, "
              f"pycrm {fmt(single['pycrm-cql'])}\n")
        print("| N | raw batched world | batched `advance` | batched `step` (obs) | machine's "
              "share | x single `step` | batched CQL (learning) | x single CQL | x pycrm CQL |"
              " memory per copy |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for n in sizes:
            b = batched[n]
            share = 1 - statistics.median(
                [w / a for w, a in zip(b["advance"], b["world"])])
            print(f"| {n} | {fmt(b['world'])} | {fmt(b['advance'])} | {fmt(b['step'])} | "
                  f"{share:.0%} | {statistics.median(b['advance']) / base_step:.1f}x | "
                  f"{fmt(b['cql'])} | {statistics.median(b['cql']) / base_cql:.1f}x | "
                  f"{statistics.median(b['cql']) / statistics.median(single['pycrm-cql']):.0f}x"
                  f" | {memory[n] / 1024:.1f} KiB |")


# ----------------------------------------------------------------- agreement


def agreement(args) -> None:
    from scipy import stats

    every, budget, n = 1000, args.agreement_steps, 30
    print(f"\n### statistical agreement: steps to 0.9 ({every}-step windows, budget "
          f"{budget:,}), {n} single runs (seeds 0..{n - 1}) vs {n} batched runs (seeds "
          f"1000..{999 + n})\n")
    print("| task | agent | single median | batched median | Mann-Whitney p | KS p |")
    print("|---|---|---:|---:|---:|---:|")
    for task in office.TASKS:
        optimum = solve(office.make_office_task(task)).reward_per_step(0.1)
        for single_cls, batched_cls in ((QLearningAgent, BatchedQLearningAgent),
                                        (CounterfactualQLearningAgent,
                                         BatchedCounterfactualQLearningAgent)):
            single = []
            for seed in range(n):
                h = single_cls(office.make_office_task(task), seed=seed).learn(
                    total_timesteps=budget, progress_bar=False).history
                at, rate = h.curve(every=every)
                hit = np.flatnonzero(rate / optimum >= 0.9)
                single.append(at[hit[0]] if len(hit) else 2 * budget)
            agent = batched_cls(make_office_vector(n, task), seeds=range(1000, 1000 + n))
            at, rates = agent.learn(total_timesteps=budget).history.curves(every=every)
            mine = []
            for rate in rates:
                hit = np.flatnonzero(rate / optimum >= 0.9)
                mine.append(at[hit[0]] if len(hit) else 2 * budget)
            p_mw = stats.mannwhitneyu(single, mine).pvalue
            p_ks = stats.ks_2samp(single, mine).pvalue
            print(f"| {task} | {single_cls.__name__} | {np.median(single):,.0f} | "
                  f"{np.median(mine):,.0f} | {p_mw:.2f} | {p_ks:.2f} |", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", default="office,craft")
    parser.add_argument("--sizes", default="1,64,1024,8192", help="batch sizes N")
    parser.add_argument("--steps", type=int, default=3000,
                        help="steps of a random-action run (fewer for large N)")
    parser.add_argument("--learn-steps", type=int, default=4000,
                        help="training steps of a learner run (fewer for large N)")
    parser.add_argument("--budget", type=int, default=800_000,
                        help="copy-steps per batched run (steps = budget / N)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kernels", choices=("auto", "numpy", "numba"), default="auto",
                        help="the batched engine's kernels (bench_kernels.py compares them)")
    parser.add_argument("--agreement", action="store_true", help="run (c) instead")
    parser.add_argument("--agreement-steps", type=int, default=100_000)
    args = parser.parse_args(argv)
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}, load average {os.getloadavg()[0]:.1f}")
    if args.agreement:
        agreement(args)
    else:
        bench(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
