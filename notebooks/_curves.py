"""Learning curves over seeds, for the chapters that compare learners (09 and 10).

A chapter imports these (``from _curves import learning_curves, plot_curves, summarise``)
instead of carrying its own copy: train one agent per method and seed, normalise each run's
reward per step, print the median and interquartile range of "steps to a level" and of the
final reward, and draw median curves with interquartile bands. The file sits beside the
chapters, as ``_checks.py`` does: the chapters' Colab cell clones the repository and moves
into ``notebooks/``, so both are importable there too.

>>> import numpy as np
>>> at = np.array([1000, 2000, 3000, 4000])
>>> first_reach(at, np.array([0.2, 0.95, 0.5, 1.0]), level=0.9)
2000.0
>>> median_iqr([1500, 2500, np.inf])
'2.5k [1.5k, never]'
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "first_reach",
    "learning_curves",
    "median_iqr",
    "plot_curves",
    "round_robin_optimum",
    "summarise",
]


def learning_curves(make_agent: Callable[[str, int], Any], methods: Iterable[str],
                    seeds: Sequence[int], n_steps: int, every: int,
                    reference: tuple[float, float] = (0.0, 1.0)):
    """Train ``make_agent(method, seed)`` for ``n_steps`` per method and seed.

    Each run's curve is the task's own reward per step (``History.curve(every, task=True)``:
    under shaping, not the reward the agent learns from), normalised as
    ``(rate - low) / (high - low)`` with ``reference = (low, high)``: ``(0, optimum)`` makes 1
    the optimum, ``(random policy, optimum)`` also makes 0 the random policy.

    Returns:
        ``(at, curves, agents)``: the steps of the points, ``{method: array (seeds x
        points)}`` and ``{(method, seed): trained agent}``.
    """
    low, high = reference
    curves, agents = {}, {}
    for method in methods:
        runs = []
        for seed in seeds:
            agent = make_agent(method, seed)
            history = agent.learn(total_timesteps=n_steps, progress_bar=False).history
            at, rate = history.curve(every=every, task=True)
            runs.append((rate - low) / (high - low))
            agents[method, seed] = agent
        curves[method] = np.array(runs)
    return at, curves, agents


def first_reach(at: np.ndarray, curve: np.ndarray, level: float = 0.9) -> float:
    """The first step at which ``curve`` reaches ``level`` (``inf`` if it never does)."""
    hit = np.flatnonzero(curve >= level)
    return float(at[hit[0]]) if hit.size else np.inf


def median_iqr(values: Iterable[float]) -> str:
    """``'median [25th, 75th]'`` of some step counts, in thousands (``inf``: ``'never'``)."""
    values = np.asarray(list(values), dtype=float)
    never = 10 * max(1.0, np.nanmax(values[np.isfinite(values)], initial=1.0))
    # "nearest": a quantile is one of the runs (interpolating towards the stand-in for
    # "never" would invent a step count); with 5 seeds the quartiles are runs anyway
    q = np.percentile(np.where(np.isfinite(values), values, never), [50, 25, 75],
                      method="nearest")

    def fmt(v: float) -> str:
        return "never" if v >= never else f"{v / 1000:.1f}k"

    return f"{fmt(q[0])} [{fmt(q[1])}, {fmt(q[2])}]"


def summarise(at: np.ndarray, curves: dict[str, np.ndarray], n_steps: int,
              level: float = 0.9) -> None:
    """Print, per method, the steps to ``level`` and the final normalised reward.

    "Final" is the mean over the last fifth of training; both are median [IQR] over seeds.
    """
    print(f"{'method':<7} {'steps to ' + str(level) + ': median [IQR]':>30} "
          f"{'final reward: median [IQR]':>30}")
    tail = at > 0.8 * n_steps
    for method, runs in curves.items():
        reach = [first_reach(at, r, level) for r in runs]
        final = np.percentile(runs[:, tail].mean(axis=1), [50, 25, 75])
        print(f"{method:<7} {median_iqr(reach):>30} "
              f"{final[0]:>14.2f} [{final[1]:.2f}, {final[2]:.2f}]")


def plot_curves(at: np.ndarray, curves: dict[str, np.ndarray], title: str,
                colours: dict[str, str]):
    """Median curves over seeds with interquartile bands, the legend below.

    The figure is 4.8 inches wide: with the chapters' 11-point text its labels are still
    about 11 px on a 390-px phone screen. Returns ``(fig, ax)``.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.8, 4.0), layout="constrained")
    for method, runs in curves.items():
        q25, q50, q75 = np.percentile(runs, [25, 50, 75], axis=0)
        ax.plot(at, q50, color=colours[method], label=method)
        ax.fill_between(at, q25, q75, color=colours[method], alpha=0.15)
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set(title=title, xlabel="training steps", ylabel="normalised reward per step",
           ylim=(-0.05, 1.25))
    ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1000:g}k" if x else "0")
    fig.legend(loc="outside lower center", ncols=3, frameon=False)
    return fig, ax


def round_robin_optimum(make_task_env: Callable[[str], Any], names: Iterable[str],
                        gamma: float, epsilon: float) -> float:
    """The epsilon-greedy optimal reward per step of running the tasks ``names`` in turn.

    Each task is solved exactly (``crm.solve``); how its episodes' expected returns and
    lengths combine into one rate is chapter 10's exercise 2.
    """
    from crm.solve import solve

    stats = [solve(make_task_env(name), gamma).statistics(epsilon) for name in names]
    return sum(s.episode_return for s in stats) / sum(s.episode_length for s in stats)
