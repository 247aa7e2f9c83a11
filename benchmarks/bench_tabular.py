"""Tabular agents of ``crm`` against the published library (pyrewardmachines / ``pycrm``).

Run by hand (not a test)::

    pip install -e ".[bench]"
    python benchmarks/bench_tabular.py              # (a) and (b); --help for the knobs
    python benchmarks/bench_tabular.py --only a     # throughput only, about a minute

(a) Throughput: env steps per second of tabular Q-learning and counterfactual Q-learning on
    the LetterWorld counting task, ours vs pycrm's ``QLearningAgent`` /
    ``CounterfactualQLearningAgent``, in one process, the two sides alternating within each
    repeat; medians of ``--repeats``. Both sides use the same ground env class, the same task
    (the published side's machine is ``bench_core.PublishedCountTask``, built from our
    dictionaries) and the same 2 x 11 counterfactual configurations (counters 0..10), the same
    hyper-parameters (epsilon 0.1, learning rate 0.5, discount 0.9) and a zero-initialised
    table as pycrm's (``initial_q=0``). Steps are counted by the ground env on both sides.
(b) Sample efficiency on the four OfficeWorld tasks: steps until the reward per step (over
    1000-step windows) reaches 0.9 of the optimal epsilon-greedy(0.1) reward per step, computed
    exactly by :func:`crm.solve.solve`; QL vs CQL, median over ``--seeds`` seeds, beside the
    published figures (Toro Icarte et al., JAIR 2022: counterfactual learning reaches it after
    about 31k steps of the four-task office run; Q-learning stays below 0.4 at 100k).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from importlib import metadata  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crm import cli  # noqa: E402
from crm.agents import tabular  # noqa: E402
from crm.crossproduct import CrossProduct  # noqa: E402
from gridworlds.letter import LetterCountTask, LetterLF, LetterWorld  # noqa: E402

try:
    import pycrm.agents.tabular as pub_tabular
    import pycrm.agents.tabular.cql as pub_cql
    import pycrm.agents.tabular.ql as pub_ql
    import pycrm.crossproduct as pub_crossproduct
    from bench_core import PublishedCountTask, PublishedLetterLF
except ImportError:  # pragma: no cover - depends on the environment
    sys.exit(
        "bench_tabular.py compares against the published library: install it with\n"
        '    pip install -e ".[bench]"        (pyrewardmachines==1.1.1, import name pycrm)'
    )

pub_ql.tqdm = pub_cql.tqdm = lambda iterable, **kwargs: iterable  # pycrm always draws a bar
N_COUNTER_VALUES = 11  # counters 0..10: LetterCountTask's default counter_bound
HYPER = {"epsilon": 0.1, "learning_rate": 0.5, "discount_factor": 0.9}


class CountingLetterWorld(LetterWorld):
    """LetterWorld that counts its steps (the same cost on both sides)."""

    steps = 0

    def step(self, action):
        self.steps += 1
        return super().step(action)


def make_env(published: bool, max_steps: int):
    ground = CountingLetterWorld()
    if published:
        env = pub_crossproduct.CrossProduct(
            ground, PublishedCountTask(N_COUNTER_VALUES), PublishedLetterLF(), max_steps)
        env.action_space = ground.action_space  # pycrm leaves the spaces to a subclass
        return env
    machine = LetterCountTask(counter_bound=N_COUNTER_VALUES - 1)
    return CrossProduct(ground, machine, LetterLF(), max_steps=max_steps)


def throughput_run(agent: str, published: bool, episodes: int, seed: int, max_steps: int):
    """Env steps per second of one training run of ``episodes`` episodes."""
    env = make_env(published, max_steps)
    if published:
        np.random.seed(seed)  # pycrm's agents draw from the global numpy stream
        env.ground_env.reset(seed=seed)  # pycrm's reset does not forward a seed
        learner = getattr(pub_tabular, agent)(env, **HYPER)
        learn = lambda: learner.learn(total_episodes=episodes)  # noqa: E731
    else:
        learner = getattr(tabular, agent)(env, initial_q=0.0, seed=seed, **HYPER)
        learn = lambda: learner.learn(total_episodes=episodes, progress_bar=False)  # noqa: E731
    t0 = time.perf_counter()
    learn()
    return env.ground_env.steps / (time.perf_counter() - t0)


def bench_throughput(args) -> list[tuple[str, float, float]]:
    rows = []
    for agent, label in (("QLearningAgent", "Q-learning"),
                         ("CounterfactualQLearningAgent", "counterfactual Q-learning")):
        rates: dict[bool, list[float]] = {False: [], True: []}
        for repeat in range(args.repeats):
            for published in (False, True):
                rates[published].append(throughput_run(agent, published, args.episodes,
                                                       args.seed + repeat, args.max_steps))
        rows.append((label, statistics.median(rates[False]), statistics.median(rates[True])))
    return rows


def print_throughput(rows, args) -> None:
    print(f"(a) LetterWorld counting task, 2 x {N_COUNTER_VALUES} counterfactual configurations, "
          f"{args.episodes} episodes per run (time limit {args.max_steps}), medians of "
          f"{args.repeats} runs")
    header = f"| {'agent':<26} | {'ours steps/s':>12} | {'pycrm steps/s':>13} | ratio  | target |"
    print(header)
    print("|" + "|".join("-" * len(c) for c in header.split("|")[1:-1]) + "|")
    for label, ours, pub in rows:
        ratio = ours / pub
        target = 5.0 if label.startswith("counterfactual") else None
        mark = "" if target is None else f">= {target:.0f}x" + ("" if ratio >= target else " MISSED")
        print(f"| {label:<26} | {ours:>12,.0f} | {pub:>13,.0f} | {ratio:5.1f}x | {mark:<6} |")


def bench_office(args) -> None:
    t0 = time.perf_counter()
    results, optimum = cli.OFFICE.train(args.seeds, args.office_steps, 1000, args.jobs,
                                        progress=not args.quiet)
    print(f"(b) OfficeWorld, {args.seeds} seeds x {args.office_steps:,} steps per task and agent "
          f"({time.perf_counter() - t0:.0f} s with {args.jobs} process(es)); normalised = reward "
          "per step over 1000-step windows / optimal epsilon-greedy(0.1) reward per step "
          "(exact, crm.solve)")
    header = (f"| {'task':<11} | agent | steps to 0.9, median | reached | normalised at "
              f"{args.office_steps // 1000}k (median) |")
    print(header)
    print("|" + "|".join("-" * len(c) for c in header.split("|")[1:-1]) + "|")
    average: dict[str, list[np.ndarray]] = {agent: [] for agent in cli.AGENTS}
    for task in cli.OFFICE.tasks:
        for agent in cli.AGENTS:
            curves = [(at, cli._normalise(r, optimum[task]))
                      for at, r, _ in (results[task, agent, s] for s in range(args.seeds))]
            average[agent].append(np.array([x for _, x in curves]))
            reach = [cli._first_reach(at, x, 0.9) for at, x in curves]
            final = np.median([x[-1] for _, x in curves])
            print(f"| {task:<11} | {agent:<5} | {cli._steps(np.median(reach), args.office_steps):>20} "
                  f"| {sum(np.isfinite(reach)):>2}/{len(reach):<4} | {final:>25.2f} |")
    at = results[next(iter(results))][0]
    quarter = int(np.searchsorted(at, args.office_steps // 4))
    print("\nthe four tasks averaged (the published plots average the tasks' normalised curves):")
    print(f"| agent | steps to 0.9 of the task average, median | at {at[quarter] // 1000}k "
          f"| at {at[-1] // 1000}k | published (JAIR 2022) |")
    print("|-------|------------------------------------------|-------|--------"
          "|---------------------------|")
    published = {"QL": "below 0.4 at 100k", "CQL": "0.9 after about 31k steps"}
    for agent, per_task in average.items():
        mean = np.mean(per_task, axis=0)  # (seeds, points): the task average of each seed
        reach = [cli._first_reach(at, x, 0.9) for x in mean]
        print(f"| {agent:<5} | {cli._steps(np.median(reach), args.office_steps):>40} | "
              f"{np.median(mean[:, quarter]):>5.2f} | {np.median(mean[:, -1]):>6.2f} "
              f"| {published[agent]:<25} |")
    print("(task average: median over seeds of the mean of the four tasks' normalised curves.)\n"
          "As we read the JAIR set-up, its office runs learn the four tasks in one run, steps "
          "counted across the tasks: counterfactual learning updates every task's machine on "
          "each step, plain Q-learning only the current task's, so its published value at 100k "
          "compares with ours at about a quarter of that per task. Their normalising constants were computed "
          "under a bug that paid the final reward on failure; ours are exact. Compare orders "
          "of magnitude, not digits.")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", choices=("a", "b"), help="run one part only")
    parser.add_argument("--episodes", type=int, default=200, help="(a) episodes per run")
    parser.add_argument("--repeats", type=int, default=5, help="(a) runs per side (median)")
    parser.add_argument("--max-steps", type=int, default=100, help="(a) episode time limit")
    parser.add_argument("--seed", type=int, default=0, help="(a) first seed")
    parser.add_argument("--seeds", type=int, default=10, help="(b) seeds per task and agent")
    parser.add_argument("--office-steps", type=int, default=100_000,
                        help="(b) training steps per run")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="(b) parallel training processes")
    parser.add_argument("--quiet", action="store_true", help="no progress bar in (b)")
    args = parser.parse_args(argv)
    if min(args.episodes, args.repeats, args.max_steps, args.seeds, args.office_steps,
           args.jobs) < 1:
        parser.error("counts must be positive")
    print(f"python {platform.python_version()}, numpy {np.__version__}, pyrewardmachines "
          f"{metadata.version('pyrewardmachines')}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs")
    if args.only in (None, "a"):
        print_throughput(bench_throughput(args), args)
    if args.only in (None, "b"):
        bench_office(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
