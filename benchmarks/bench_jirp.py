"""Learning while acting: JIRPAgent against counterfactual and plain Q-learning on the office tasks.

For each office task and seed, four learners get the same step budget and are evaluated by
the same protocol:

* ``JIRP``: :class:`crm.agents.jirp.JIRPAgent`, given the rewards and labels only (it infers
  the machine);
* ``CQL``: :class:`crm.agents.tabular.CounterfactualQLearningAgent` with the true machine;
* ``QL``: :class:`crm.agents.tabular.QLearningAgent` on the cross-product with the true machine;
* ``random``: the uniformly random policy (no learning), the floor.

All share the tabular defaults (epsilon 0.1, learning rate 0.5, discount 0.9, initial Q 1).
Every ``--every`` training steps (a ``learn`` call each, so an episode is cut there, for every
learner alike) the greedy policy runs ``--eval-episodes`` episodes of at most
``--eval-cap`` steps on a fresh task env; an episode scores ``optimal steps / steps`` if it
completes the task within the cap, else 0 (the greedy reward per step normalised by the
optimum's: 1 is optimal; the optimal steps come from :func:`crm.solve.solve`). The random
policy is evaluated the same way at the same points. Per run the *final* score is the mean
of the last ``--final`` evaluation points, and *steps to 0.9* the first point whose score,
averaged with the two before it, is at least 0.9.

Each (task, learner, seed) run is written atomically (tmp file + os.replace) to
``benchmarks/results/jirp/<task>-<learner>-<seed>.json`` and skipped when present, so the
script resumes where it stopped. The report (``benchmarks/jirp_results.md``) gives per task
and learner the IQM of the final score over seeds with its 95% bootstrap CI
(:mod:`crm.experiments.stats`; over the four tasks, a stratified bootstrap: seeds resampled
within each task), the median steps to 0.9 and how many seeds reached it, and for JIRP the
number of relearns, the final hypothesis's states, the fraction of seeds whose final
hypothesis is ``equivalent`` to the task's machine on the world's labels, and the time spent
in ``learn_machine``.

    PYTHONPATH=. OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_jirp.py --jobs 2

``--report`` only rewrites the report from the runs on disk.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results", "jirp")
REPORT = os.path.join(HERE, "jirp_results.md")
CURVES = os.path.join(HERE, "results", "jirp_curves.png")
TASKS = ["Coffee", "Mail", "CoffeeMail", "Patrol"]
LEARNERS = ["JIRP", "CQL", "QL", "random"]
OPTIMAL_STEPS = {"Coffee": 15, "Mail": 29, "CoffeeMail": 29, "Patrol": 30}  # checked in run()


def _path(task, learner, seed):
    return os.path.join(RESULTS, f"{task}-{learner}-{seed}.json")


def _greedy_scores(agent, learner, task, episodes, cap, rng):
    """Mean score of ``episodes`` greedy episodes (at most ``cap`` steps each)."""
    from gridworlds.office import make_office_task

    env = make_office_task(task)
    scores = []
    for i in range(episodes):
        obs, info = env.reset(seed=i)
        state = None
        score = 0.0
        for t in range(1, cap + 1):
            if learner == "random":
                action = int(rng.integers(env.action_space.n))
            elif learner == "JIRP":
                action, state = agent.predict(obs, state, info=info, deterministic=True)
                if agent.hypothesis.is_terminal(state):
                    break  # the hypothesis has ended, the task has not: a failure
            else:
                action, _ = agent.predict(obs, info=info, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                if terminated and reward > 0:
                    score = OPTIMAL_STEPS[task] / t
                break
        scores.append(score)
    return float(np.mean(scores))


def run(task, learner, seed, steps, every, episodes, cap):
    """One run: the evaluation curve, and JIRP's hypothesis record."""
    from crm.agents.jirp import JIRPAgent
    from crm.agents.tabular import CounterfactualQLearningAgent, QLearningAgent
    from crm.automaton import equivalent
    from crm.solve import solve
    from gridworlds.office import TASKS as MACHINES
    from gridworlds.office import OfficeEvent, make_office_task

    expected = solve(make_office_task(task)).statistics().episode_length
    assert round(expected) == OPTIMAL_STEPS[task], (task, expected)
    t0 = time.perf_counter()
    cls = {"JIRP": JIRPAgent, "CQL": CounterfactualQLearningAgent, "QL": QLearningAgent}
    agent = cls[learner](make_office_task(task), seed=seed) if learner in cls else None
    rng = np.random.default_rng(seed)
    at, scores = [], []
    for done in range(every, steps + 1, every):
        if agent is not None:
            agent.learn(total_timesteps=every)
        at.append(done)
        scores.append(_greedy_scores(agent, learner, task, episodes, cap, rng))
    out = {"task": task, "learner": learner, "seed": seed, "steps": steps, "every": every,
           "eval_episodes": episodes, "eval_cap": cap, "optimal_steps": OPTIMAL_STEPS[task],
           "at": at, "scores": scores, "seconds": round(time.perf_counter() - t0, 2)}
    if learner == "JIRP":
        labels = [set()] + [{e} for e in OfficeEvent]
        out.update(
            relearns=[{"step": r.step, "states": r.states, "counterexamples": r.counterexamples,
                       "carried": r.carried, "seconds": r.seconds} for r in agent.relearns],
            hypothesis_states=len(agent.hypothesis.nonterminal_states),
            equivalent=bool(equivalent(agent.hypothesis, MACHINES[task](), labels)),
            learn_seconds=round(sum(r.seconds for r in agent.relearns), 2),
            hypothesis=agent.hypothesis.to_dict())
    path = _path(task, learner, seed)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(out, fh, indent=1, default=str)
    os.replace(tmp, path)
    return out


def _reach(at, scores, level=0.9, window=3):
    s = np.asarray(scores, dtype=float)
    smooth = np.array([s[max(0, i - window + 1):i + 1].mean() for i in range(len(s))])
    hit = np.flatnonzero(smooth >= level)
    return float(at[hit[0]]) if len(hit) else np.inf


def plot_curves(runs, path):
    """Per task, each learner's greedy score over training: IQM over seeds with its 95%
    bootstrap band (the curves the table's columns summarise)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from crm.experiments.stats import bootstrap_ci, iqm

    fig, axes = plt.subplots(1, len(TASKS), figsize=(12, 3.2), sharey=True)
    for ax, task in zip(axes, TASKS):
        for learner in LEARNERS:
            rs = [r for (t, le, _), r in sorted(runs.items()) if t == task and le == learner]
            if not rs:
                continue
            at = np.array(rs[0]["at"], dtype=float)
            scores = np.array([r["scores"] for r in rs], dtype=float)
            value, low, high = bootstrap_ci([scores], iqm, reps=2_000)
            (line,) = ax.plot(at, value, label=f"{learner} (n={len(rs)})")
            ax.fill_between(at, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_title(task)
        ax.set_xlabel("training steps")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("greedy score (optimal / steps)")
    axes[-1].legend(loc="lower right", fontsize=8)
    fig.suptitle("JIRP (no machine given) vs counterfactual Q-learning with the true machine, "
                 "Q-learning and random play: IQM over seeds, 95% bootstrap band", fontsize=10)
    fig.tight_layout()
    fig.savefig(path + ".tmp.png", dpi=100)
    plt.close(fig)
    os.replace(path + ".tmp.png", path)


def report(final_points, command):
    from crm.experiments.stats import bootstrap_ci, interval_estimate, iqm

    runs = {}
    for name in sorted(os.listdir(RESULTS)):
        if name.endswith(".json"):
            with open(os.path.join(RESULTS, name)) as fh:
                r = json.load(fh)
            runs[r["task"], r["learner"], r["seed"]] = r
    if not runs:
        return "no runs yet\n"
    any_run = next(iter(runs.values()))
    lines = [
        "# JIRPAgent on the office tasks (`bench_jirp.py`)", "",
        f"Command: `{command}`", "",
        f"Budget: {any_run['steps']:,} training steps per run; greedy evaluation every "
        f"{any_run['every']:,} steps, {any_run['eval_episodes']} episodes of at most "
        f"{any_run['eval_cap']} steps, each scoring optimal steps / steps on success, else 0; "
        f"final = mean of the last {final_points} evaluation points; steps to 0.9 = first "
        "point whose 3-point trailing mean is >= 0.9. IQM over seeds with a 95% bootstrap CI "
        "(`crm.experiments.stats`; the all-tasks row resamples seeds within each task).", "",
        "| task | learner | seeds | final score, IQM [95% CI] | steps to 0.9, median | "
        "reached | relearns, median | hypothesis states, median | equivalent | "
        "learn_machine s, median | run s, median |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    plot_curves(runs, CURVES)
    lines[6:6] = [f"![learning curves](results/{os.path.basename(CURVES)})", ""]
    finals = {}
    for learner in LEARNERS:
        for task in TASKS:
            rs = [r for (t, le, _), r in sorted(runs.items()) if t == task and le == learner]
            if not rs:
                continue
            final = np.array([np.mean(r["scores"][-final_points:]) for r in rs])
            finals.setdefault(learner, {})[task] = final
            reach = np.array([_reach(r["at"], r["scores"]) for r in rs])
            ok = np.isfinite(reach)
            median_reach = (f"{np.median(reach):,.0f}" if ok.sum() * 2 > len(rs)
                            else f"> {rs[0]['steps']:,}")
            est = interval_estimate(final, reps=20_000)
            row = [task, learner, str(len(rs)), est.format(".2f"), median_reach,
                   f"{ok.sum()}/{len(rs)}"]
            if learner == "JIRP":
                row += [f"{np.median([len(r['relearns']) for r in rs]):.0f}",
                        f"{np.median([r['hypothesis_states'] for r in rs]):.0f}",
                        f"{sum(r['equivalent'] for r in rs)}/{len(rs)}",
                        f"{np.median([r['learn_seconds'] for r in rs]):.1f}"]
            else:
                row += ["-", "-", "-", "-"]
            row.append(f"{np.median([r['seconds'] for r in rs]):.1f}")
            lines.append("| " + " | ".join(row) + " |")
    lines += ["", "All four tasks (stratified bootstrap: seeds resampled within each task). The "
              "IQM of the pooled runs drops the lowest quarter, which can be a whole task; the "
              "mean of the four task means does not:", "",
              "| learner | final score, IQM of all runs [95% CI] | mean of task means [95% CI] "
              "| runs |", "|---|---|---|---:|"]

    def pooled_iqm(*xs, axis):
        return iqm(np.concatenate(xs, axis=axis), axis=axis)

    def task_mean(*xs, axis):
        return np.mean([np.mean(x, axis=axis) for x in xs], axis=0)

    for learner, per_task in finals.items():
        groups = [v[:, None] for v in per_task.values()]
        cells = []
        for statistic in (pooled_iqm, task_mean):
            value, low, high = bootstrap_ci(groups, statistic, reps=20_000)
            cells.append(f"{value[0]:.2f} [{low[0]:.2f}, {high[0]:.2f}]")
        lines.append(f"| {learner} | {cells[0]} | {cells[1]} | "
                     f"{sum(len(v) for v in per_task.values())} |")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="*", default=TASKS)
    parser.add_argument("--learners", nargs="*", default=LEARNERS)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--every", type=int, default=2_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--eval-cap", type=int, default=100)
    parser.add_argument("--final", type=int, default=5, help="evaluation points averaged")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--report", action="store_true", help="only rewrite the report")
    args = parser.parse_args()
    os.makedirs(RESULTS, exist_ok=True)
    if not args.report:
        todo = [(t, le, s) for le in args.learners for t in args.tasks
                for s in range(args.seeds) if not os.path.exists(_path(t, le, s))]
        # the long JIRP runs first, so that the pool ends on short ones
        todo.sort(key=lambda k: (k[1] != "JIRP", k[0] not in ("Patrol", "CoffeeMail")))
        print(f"{len(todo)} runs to do", flush=True)
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = {pool.submit(run, t, le, s, args.steps, args.every, args.eval_episodes,
                                   args.eval_cap): (t, le, s) for t, le, s in todo}
            for f in as_completed(futures):
                r = f.result()
                print(futures[f], f"final {np.mean(r['scores'][-args.final:]):.2f}",
                      f"{r['seconds']} s", r.get("equivalent", ""), flush=True)
    command = ("PYTHONPATH=. OMP_NUM_THREADS=1 nice -n 5 python benchmarks/bench_jirp.py "
               f"--steps {args.steps} --every {args.every} --seeds {args.seeds} "
               f"--eval-episodes {args.eval_episodes} --eval-cap {args.eval_cap} "
               f"--final {args.final} --jobs {args.jobs}")
    text = report(args.final, command)
    if os.path.exists(REPORT):  # keep the hand-written reading of the numbers
        with open(REPORT) as fh:
            old = fh.read()
        if "\n## Reading" in old:
            text += old[old.index("\n## Reading"):]
    with open(REPORT + ".tmp", "w") as fh:
        fh.write(text)
    os.replace(REPORT + ".tmp", REPORT)
    print(text)


if __name__ == "__main__":
    main()
