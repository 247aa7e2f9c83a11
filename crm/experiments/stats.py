"""Statistics over seeds that survive a rerun (the methods of Agarwal et al., NeurIPS 2021).

Per run, a *score* is one number: its final performance (the mean of its last evaluation
points, :meth:`~crm.experiments.results.Curves.final`) or the area under its curve
(:meth:`~crm.experiments.results.Curves.auc`). Over the seeds of an algorithm we report the
interquartile mean (IQM: the mean of the middle 50% of runs, robust to an outlier seed, more
efficient than the median) with a 95% bootstrap confidence interval (percentile method, as
``rliable``), the probability that a counterfactual agent's run beats its standard
counterpart's (ties count half; with its CI), and performance profiles (the fraction of runs
scoring above each threshold). Curves get a per-point IQM with a 95% CI band.

The bootstrap is ``scipy.stats.bootstrap``: resampling runs with replacement (for one task,
rliable's stratified bootstrap is exactly this), vectorised, from a seeded
``numpy.random.Generator``, so a table is the same each time it is computed from the same
runs. (rliable 1.2's ``StratifiedBootstrap`` draws its indices from the global
``np.random`` whatever ``random_state`` it is given, so its intervals change from one
process to the next; it also spends ~0.2 ms of Python per replication. Its IQM and
probability of improvement are the definitions used here; ``tests/test_experiments.py``
checks that the numbers agree.)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from crm.errors import ResultsError
from crm.experiments.cases import ALGORITHMS, algorithm_label
from crm.experiments.results import Curves

__all__ = [
    "METRIC_FORMATS",
    "METRIC_NAMES",
    "Estimate",
    "bootstrap_ci",
    "counterfactual_pairs",
    "curve_iqm",
    "improvement_statistic",
    "interval_estimate",
    "interval_estimates",
    "iqm",
    "performance_profile",
    "probability_of_improvement",
    "summary_table",
]

#: bootstrap replications for the tables and for curve bands and profiles
REPS, CURVE_REPS = 50_000, 10_000


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95% confidence interval.

    Example:
        >>> str(Estimate(0.5, 0.25, 0.75))
        '0.50 [0.25, 0.75]'
    """

    value: float
    low: float
    high: float

    def __str__(self) -> str:
        return self.format()

    def format(self, spec: str = ".2f") -> str:
        """``value [low, high]`` with the given number format."""
        return f"{self.value:{spec}} [{self.low:{spec}}, {self.high:{spec}}]"


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean along ``axis``: the mean after cutting ``int(n / 4)`` values at
    each end (``scipy.stats.trim_mean(x, 0.25)``, which is rliable's ``aggregate_iqm``).

    Example:
        >>> float(iqm(np.array([3.0, 1.0, 9.0, 4.0, 2.0, 100.0])))  # mean of 2, 3, 4, 9
        4.5
    """
    a = np.sort(np.asarray(x, dtype=np.float64), axis=axis)
    n = a.shape[axis]
    k = int(0.25 * n)
    return np.take(a, range(k, n - k), axis=axis).mean(axis=axis)


def improvement_statistic(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    """P(x > y) + P(x = y) / 2 over all pairs of runs along ``axis`` (the Mann-Whitney U
    statistic over ``len(x) * len(y)``: rliable's ``probability_of_improvement``), the point
    value :func:`probability_of_improvement` bootstraps.

    Example:
        >>> float(improvement_statistic(np.array([2.0, 3.0]), np.array([1.0, 2.0])))
        0.875
    """
    a = np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1)[..., :, None]
    b = np.moveaxis(np.asarray(y, dtype=np.float64), axis, -1)[..., None, :]
    return (a > b).mean(axis=(-1, -2)) + 0.5 * (a == b).mean(axis=(-1, -2))


def _matrix(scores: np.ndarray) -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim == 1:
        s = s[:, None]
    if s.ndim != 2 or len(s) == 0:
        raise ResultsError(f"scores must be one value per run (S,) or (S, K), got {s.shape}")
    return s


def bootstrap_ci(samples: Sequence[np.ndarray], statistic: Callable, reps: int = REPS,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point estimate and 95% percentile-bootstrap CI of a vectorised statistic of runs.

    Args:
        samples: one ``(S, K)`` array per group of runs (rows are runs; groups are
            resampled independently).
        statistic: ``f(*samples, axis) -> (K,)``, vectorised along ``axis``.
        reps: bootstrap replications.
        seed: the seed of the ``numpy.random.Generator``.

    Returns:
        ``(value, low, high)``, each ``(K,)``; the interval is NaN where a group has a
        single run (one run cannot be resampled) while another has more, and in a column
        with a NaN score; a column where every run scores the same has the interval
        ``[value, value]``.

    Example:
        >>> value, low, high = bootstrap_ci([np.arange(10.0)[:, None]], iqm, reps=2000)
        >>> float(value[0]), bool(low[0] < value[0] < high[0])
        (4.5, True)
    """
    from crm._extras import require

    require("crm.experiments.stats.bootstrap_ci", "experiments", "scipy")
    from scipy import stats

    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ResultsError(f"reps must be an int >= 1, got {reps!r}")
    data = [_matrix(s) for s in samples]
    value = statistic(*data, axis=0)
    if all(len(d) == 1 for d in data) or all(np.all(d == d[:1]) for d in data):
        return value, value.copy(), value.copy()  # nothing to resample
    if any(len(d) < 2 for d in data):  # one group has a single run: no interval
        nan = np.full_like(np.asarray(value, dtype=np.float64), np.nan)
        return value, nan, nan.copy()
    # columns are independent: a constant column's interval is its value; a column with a
    # missing value (NaN: e.g. no training episode had ended yet) gets none; scipy resamples
    # the rest (it warns on degenerate columns instead of answering)
    constant = np.all([(d == d[:1]).all(axis=0) for d in data], axis=0)
    todo = np.all([np.isfinite(d).all(axis=0) for d in data], axis=0) & ~constant
    low = np.where(constant, value, np.nan).astype(np.float64)
    high = low.copy()
    if todo.any():
        res = stats.bootstrap([d[:, todo] for d in data], statistic, n_resamples=reps,
                              confidence_level=0.95, method="percentile", vectorized=True,
                              axis=0, paired=False, random_state=np.random.default_rng(seed))
        low[todo] = res.confidence_interval.low
        high[todo] = res.confidence_interval.high
    return value, low, high


def interval_estimates(scores: np.ndarray, aggregate: str = "iqm", reps: int = REPS,
                       seed: int = 0) -> list[Estimate]:
    """Per column of ``scores`` (one row per run), the IQM (or ``"mean"``, ``"median"``)
    over runs with its 95% bootstrap CI.

    Example:
        >>> scores = np.array([[0.0, 1], [0.2, 1], [0.4, 1], [0.6, 1], [0.8, 1], [5.0, 1]])
        >>> e = interval_estimates(scores, reps=2000)
        >>> round(e[0].value, 3), e[0].low <= e[0].value <= e[0].high, str(e[1])
        (0.5, True, '1.00 [1.00, 1.00]')
    """
    statistics: dict[str, Callable] = {"iqm": iqm, "mean": np.mean, "median": np.median}
    if aggregate not in statistics:
        raise ResultsError(f"unknown aggregate {aggregate!r}; choose from "
                           f"{', '.join(statistics)}")
    value, low, high = bootstrap_ci([scores], statistics[aggregate], reps, seed)
    return [Estimate(float(v), float(lo), float(hi)) for v, lo, hi in zip(value, low, high)]


def interval_estimate(scores: np.ndarray, aggregate: str = "iqm", reps: int = REPS,
                      seed: int = 0) -> Estimate:
    """:func:`interval_estimates` of one score per run.

    Example:
        >>> e = interval_estimate(np.array([0.0, 0.2, 0.4, 0.6, 0.8, 5.0]), reps=2000)
        >>> round(e.value, 3), e.low <= e.value <= e.high  # IQM ignores the outlier 5.0
        (0.5, True)
    """
    return interval_estimates(np.asarray(scores, dtype=np.float64)[:, None], aggregate, reps,
                              seed)[0]


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = REPS,
                               seed: int = 0) -> list[Estimate]:
    """Per column, P(a run of X scores higher than a run of Y) (ties count half), with its
    95% CI (X's and Y's runs resampled independently).

    Example:
        >>> p = probability_of_improvement(np.array([3.0, 4, 5, 6]), np.array([1.0, 2, 3, 4]),
        ...                                reps=2000)
        >>> round(p[0].value, 4)  # 13 of 16 pairs higher, 2 ties
        0.875
    """
    value, low, high = bootstrap_ci([x, y], improvement_statistic, reps, seed)
    return [Estimate(float(v), float(lo), float(hi)) for v, lo, hi in zip(value, low, high)]


def performance_profile(scores: Mapping[str, np.ndarray], thresholds: np.ndarray,
                        reps: int = CURVE_REPS, seed: int = 0) -> dict[str, np.ndarray]:
    """Per algorithm, the fraction of runs scoring above each threshold, with its 95% CI.

    Returns:
        ``{algo: (3, len(thresholds))}``: the profile, its CI's low and high rows.

    Example:
        >>> prof = performance_profile({"A": np.array([0.1, 0.5, 0.9])}, np.array([0.0, 0.6]))
        >>> prof["A"][0].round(3).tolist()
        [1.0, 0.333]
    """
    taus = np.asarray(thresholds, dtype=np.float64)
    out = {}
    for algo, s in scores.items():
        # each threshold a column: the indicator "run above tau", averaged over runs
        above = (np.asarray(s, dtype=np.float64)[:, None] > taus[None, :]).astype(np.float64)
        out[algo] = np.vstack(bootstrap_ci([above], np.mean, reps, seed))
    return out


def curve_iqm(curves: Curves, metric: str, reps: int = CURVE_REPS,
              seed: int = 0) -> np.ndarray:
    """Per evaluation point, the IQM over seeds of ``metric`` with its 95% CI.

    Returns:
        ``(3, T)``: IQM, CI low, CI high.

    Example:
        >>> from crm.experiments.results import Curves
        >>> from crm.experiments.runs import RunSpec
        >>> ones = {m: np.ones((4, 3)) for m in ("success_rate",)}
        >>> c = Curves("SAC", RunSpec.make(2, "SAC", 0, 100), (0, 1, 2, 3), np.array([0, 50, 100]),
        ...            ones, np.zeros((4, 3)), np.zeros(4))
        >>> curve_iqm(c, "success_rate", reps=200).shape
        (3, 3)
    """
    return np.vstack(bootstrap_ci([curves[metric]], iqm, reps, seed))


def counterfactual_pairs(algos: Sequence[str]) -> list[tuple[str, str]]:
    """``(counterfactual, standard)`` pairs among ``algos``.

    Example:
        >>> counterfactual_pairs(["DQN", "CounterfactualDQN", "PPO"])
        [('CounterfactualDQN', 'DQN')]
    """
    return [(a, ALGORITHMS[a]) for a in algos if ALGORITHMS.get(a, a) != a
            and ALGORITHMS[a] in algos]


#: how the tables name a metric (others by their own name)
METRIC_NAMES = {"return_mean": "return", "success_rate": "success", "progress": "progress",
                "episode_length": "episode length", "train_return": "training return"}
#: how the tables format a metric's values (others: ``".2f"``)
METRIC_FORMATS = {"return_mean": ".0f", "episode_length": ".0f", "train_return": ".0f"}


def summary_table(curves: Mapping[str, Curves], metrics: Sequence[str], reps: int = REPS,
                  solved_at: float | None = None) -> str:
    """Markdown tables, one per metric: per algorithm the final performance and the AUC as IQM
    [95% CI] over seeds, and mean ± std; then P(counterfactual > standard) per pair on the
    first metric.

    Args:
        curves: ``{algo: Curves}`` (:func:`~crm.experiments.results.stack_runs`).
        metrics: the metrics to report (first = the primary one, used for the improvement
            probabilities).
        reps: bootstrap replications.
        solved_at: also count the seeds whose final success rate is at least this, and give
            the median step at which the success rate first reaches it once training has
            started (the step-0 evaluation of the untrained policy does not count; a seed
            that never gets there counts as beyond the budget: the median is censored, not
            biased by dropping it). Seeds whose untrained policy already reaches it are
            counted in the same cell ("k/n at step 0"): on such a task the column says little
            about learning.

    Example:
        >>> from crm.experiments.cases import Evaluation
        >>> from crm.experiments.results import stack_runs
        >>> from crm.experiments.runs import METRICS, RunResult, RunSpec
        >>> def run(algo, seed, s):
        ...     m = {k: np.zeros(3) for k in METRICS}
        ...     m["success_rate"] = np.array([0.0, s, s])
        ...     spec = RunSpec.make(2, algo, seed=seed, steps=100,
        ...                         evaluation=Evaluation(every=50, episodes=1, last=2))
        ...     return RunResult(spec, np.array([0, 50, 100]), m, np.zeros(3), 1.0)
        >>> runs = [run(a, k, v) for a, vals in (("SAC", [0, 0.1, 0.2]),
        ...         ("CounterfactualSAC", [0.8, 0.9, 1.0])) for k, v in enumerate(vals)]
        >>> table = summary_table(stack_runs(runs), ["success_rate"], reps=500, solved_at=0.9)
        >>> print(table.splitlines()[4])  # doctest: +NORMALIZE_WHITESPACE
        | SAC | 3 | 0.10 [0.02, 0.20] | 0.10 ± 0.08 | 0.07 [0.01, 0.15] | 0/3 | never (0/3) |
        >>> table.splitlines()[-1].startswith("| C-SAC > SAC | 1.00")
        True
    """
    names, fmt = METRIC_NAMES, METRIC_FORMATS
    estimates = {}
    for algo, c in curves.items():  # one bootstrap per algorithm: all its columns at once
        columns = np.column_stack([f(m) for m in metrics for f in (c.final, c.auc)])
        estimates[algo] = (columns, interval_estimates(columns, reps=reps))
    lines: list[str] = []
    for k, m in enumerate(metrics):
        n, f = names.get(m, m), fmt.get(m, ".2f")
        head = ["algorithm", "seeds", f"final {n}: IQM [95% CI]", "mean ± std",
                f"{n} AUC: IQM [95% CI]"]
        if solved_at is not None and k == 0:
            head += [f"solved (final success ≥ {solved_at:g})",
                     f"first success ≥ {solved_at:g} after step 0: median step (seeds that "
                     "get there)"]
        lines += [f"**{n}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for algo, c in curves.items():
            columns, e = estimates[algo]
            final = columns[:, 2 * k]
            row = [algorithm_label(algo), str(len(c.seeds)), e[2 * k].format(f),
                   f"{final.mean():{f}} ± {final.std():{f}}", e[2 * k + 1].format(f)]
            if solved_at is not None and k == 0:
                first = c.first_reach("success_rate", solved_at)
                median = float(np.median(first))
                untrained = int(c.untrained_reach("success_rate", solved_at).sum())
                at_zero = f"; {untrained}/{len(c.seeds)} at step 0" if untrained else ""
                row += [f"{int((c.final('success_rate') >= solved_at).sum())}/{len(c.seeds)}",
                        f"{'never' if np.isinf(median) else f'{median:,.0f}'} "
                        f"({int(np.isfinite(first).sum())}/{len(c.seeds)}{at_zero})"]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    pairs = counterfactual_pairs(list(curves))
    if pairs:
        m = metrics[0]
        lines += [f"**P(counterfactual run > standard run), {names.get(m, m)}**", "",
                  "| comparison | on the final value [95% CI] | on the AUC [95% CI] |",
                  "|---|---|---|"]
        for cf, std in pairs:
            x = np.column_stack([curves[cf].final(m), curves[cf].auc(m)])
            y = np.column_stack([curves[std].final(m), curves[std].auc(m)])
            p_final, p_auc = probability_of_improvement(x, y, reps=reps)
            lines.append(f"| {algorithm_label(cf)} > {algorithm_label(std)} | {p_final} | "
                         f"{p_auc} |")
    lines = lines[:-1] if lines and lines[-1] == "" else lines
    return "\n".join(lines)
