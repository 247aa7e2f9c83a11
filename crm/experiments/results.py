"""Finished runs gathered into curves per algorithm, and written as one CSV.

:func:`stack_runs` aligns the runs of each algorithm by the *step values* of their
evaluation points and refuses to mix runs whose settings (other than the seed) or whose
evaluation steps differ: a curve is never an average over different budgets.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crm.errors import ResultsError
from crm.experiments.runs import METRICS, RunResult, RunSpec

__all__ = ["CSV_COLUMNS", "Curves", "read_csv", "stack_runs", "write_csv"]


@dataclass(frozen=True)
class Curves:
    """The runs of one algorithm, stacked: one row per seed, one column per evaluation point.

    Example:
        >>> import numpy as np
        >>> from crm.experiments.runs import RunSpec
        >>> def run(seed, success):
        ...     metrics = {m: np.zeros(3) for m in METRICS}
        ...     metrics["success_rate"] = np.array(success)
        ...     spec = RunSpec.make(2, "SAC", seed=seed, steps=100)
        ...     return RunResult(spec, np.array([0, 50, 100]), metrics, np.zeros(3), 1.0)
        >>> curves = stack_runs([run(1, [0, 1, 1.0]), run(0, [0, 0, 0.5])])["SAC"]
        >>> curves.seeds, curves.steps.tolist(), curves["success_rate"].shape
        ((0, 1), [0, 50, 100], (2, 3))
        >>> curves.final("success_rate", last=2).tolist()  # mean of the last two points
        [0.25, 1.0]
        >>> curves.first_reach("success_rate", 0.9).tolist()  # seed 0 never gets there
        [inf, 50.0]
        >>> curves.untrained_reach("success_rate", 0.9).tolist()  # step 0: neither
        [False, False]
    """

    algo: str
    spec: RunSpec  #: the first seed's spec (every run shares it but for the seed)
    seeds: tuple[int, ...]
    steps: np.ndarray  #: (T,) environment steps of the evaluation points
    metrics: Mapping[str, np.ndarray]  #: :data:`~crm.experiments.runs.METRICS` -> (S, T)
    train_seconds: np.ndarray  #: (S, T)
    cpu_seconds: np.ndarray  #: (S,)

    def __getitem__(self, metric: str) -> np.ndarray:
        return self.metrics[metric]

    def final(self, metric: str, last: int | None = None) -> np.ndarray:
        """Final performance per seed: the mean of the last ``last`` points (default: the
        spec's ``evaluation.last``)."""
        k = self.spec.evaluation.last if last is None else last
        return self.metrics[metric][:, -k:].mean(axis=1)

    def auc(self, metric: str) -> np.ndarray:
        """Per seed: the area under the curve divided by the budget (the mean value over
        training; a sample-efficiency summary)."""
        x = self.steps.astype(np.float64)
        y = self.metrics[metric]
        measured = np.isfinite(y).all(axis=0)  # train_return has no value before an episode
        x, y = x[measured], y[:, measured]
        if len(x) == 0:
            return np.full(len(y), np.nan)
        span = x[-1] - x[0]
        return np.trapezoid(y, x, axis=1) / span if span > 0 else y[:, -1]

    def first_reach(self, metric: str, level: float) -> np.ndarray:
        """Per seed: the first evaluation step after training started (step > 0) at which
        ``metric`` is at least ``level`` (``inf`` for a seed that never gets there: censored,
        not dropped).

        The evaluation at step 0 scores the untrained policy: a task that policy already
        passes would otherwise be "reached at step 0" by every seed (see
        :meth:`untrained_reach` for how many seeds that is)."""
        hit = (self.metrics[metric] >= level) & (self.steps > 0)
        first = self.steps[np.argmax(hit, axis=1)].astype(np.float64)
        return np.where(hit.any(axis=1), first, np.inf)

    def untrained_reach(self, metric: str, level: float) -> np.ndarray:
        """Per seed: whether the evaluation at step 0 (before any training) already scores
        ``metric`` at least ``level`` (all False when the curves have no step-0 point)."""
        if len(self.steps) == 0 or self.steps[0] != 0:
            return np.zeros(len(self.seeds), dtype=bool)
        return self.metrics[metric][:, 0] >= level


def stack_runs(results: Iterable[RunResult]) -> dict[str, Curves]:
    """Group runs by algorithm and stack their curves (algorithms in first-seen order).

    Raises:
        ResultsError: two runs of one algorithm differ in a setting other than the seed, or
            in their evaluation steps (the message names the runs and the differences); or
            there are two runs of one algorithm and seed.

    Example:
        >>> from crm.experiments.runs import RunSpec
        >>> def run(seed, steps):
        ...     spec = RunSpec.make(2, "SAC", seed=seed, steps=steps)
        ...     x = np.array([0, steps])
        ...     return RunResult(spec, x, {m: np.zeros(2) for m in METRICS}, np.zeros(2), 1.0)
        >>> sorted(stack_runs([run(0, 100), run(1, 100)]))
        ['SAC']
        >>> try:  # a 200-step run cannot be averaged with 100-step ones
        ...     stack_runs([run(0, 100), run(1, 200)])
        ... except ValueError as e:
        ...     print("refused:", "steps" in str(e))
        refused: True
    """
    by_algo: dict[str, list[RunResult]] = {}
    for r in results:
        by_algo.setdefault(r.spec.algo, []).append(r)
    out = {}
    for algo, runs in by_algo.items():
        runs = sorted(runs, key=lambda r: r.spec.seed)
        first = runs[0]
        seeds = [r.spec.seed for r in runs]
        if len(set(seeds)) != len(seeds):
            twice = sorted({s for s in seeds if seeds.count(s) > 1})
            raise ResultsError(f"{algo}: seed(s) {twice} given more than once (a copy of a "
                               f"run file?); each run counts once")
        for r in runs[1:]:
            same = RunSpec.from_dict({**r.spec.to_dict(), "seed": first.spec.seed})
            if same != first.spec:
                diff = "; ".join(d for d in first.spec.differences(r.spec)
                                 if not d.startswith("seed:"))
                raise ResultsError(f"{algo}: seeds {first.spec.seed} and {r.spec.seed} were run "
                                 f"with different settings ({diff}); their curves cannot be "
                                 f"averaged")
            if not np.array_equal(r.steps, first.steps):
                raise ResultsError(
                    f"{algo}: seed {r.spec.seed} was evaluated at other steps than seed "
                    f"{first.spec.seed} ({_span(r.steps)} vs {_span(first.steps)}); curves are "
                    f"aligned by step value, so they cannot be stacked")
        out[algo] = Curves(
            algo=algo, spec=first.spec, seeds=tuple(r.spec.seed for r in runs),
            steps=first.steps.copy(),
            metrics={m: np.stack([r.metrics[m] for r in runs]) for m in METRICS},
            train_seconds=np.stack([r.train_seconds for r in runs]),
            cpu_seconds=np.array([r.cpu_seconds for r in runs]),
        )
    return out


def _span(steps: np.ndarray) -> str:
    return f"{len(steps)} points, {int(steps[0])}..{int(steps[-1])}" if len(steps) else "none"


#: the columns of a results CSV, one row per (algorithm, seed, evaluation point).
CSV_COLUMNS: tuple[str, ...] = ("case", "variant", "algo", "seed", "steps", *METRICS,
                                "train_seconds")


#: the columns of the CSVs written before ``train_return`` was recorded (read as NaN)
_CSV_COLUMNS_BEFORE_TRAIN_RETURN = tuple(c for c in CSV_COLUMNS if c != "train_return")


def write_csv(results: Iterable[RunResult], path: str | os.PathLike) -> Path:
    """Write runs as one CSV (rows sorted by algorithm, seed and step; floats exact).

    The CSV is for reading the numbers elsewhere; the run files remain the record.

    Example:
        >>> import tempfile
        >>> from crm.experiments.runs import RunSpec
        >>> spec = RunSpec.make(1, "DQN", seed=0, steps=10)
        >>> run = RunResult(spec, np.array([0, 10]), {m: np.ones(2) for m in METRICS},
        ...                 np.array([0.0, 2.5]), 3.0)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = write_csv([run], Path(tmp) / "curves.csv")
        ...     lines = path.read_text().splitlines()
        ...     back = read_csv(path)
        >>> lines[0]
        'case,variant,algo,seed,steps,return_mean,return_std,success_rate,progress,episode_length,train_return,train_seconds'
        >>> lines[2]
        'puck-rm,sparse,DQN,0,10,1.0,1.0,1.0,1.0,1.0,1.0,2.5'
        >>> back["DQN"][0]["steps"].tolist()
        [0, 10]
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    runs = sorted(results, key=lambda r: (r.spec.algo, r.spec.seed))
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for r in runs:
            for i, step in enumerate(r.steps):
                writer.writerow([r.spec.case, r.spec.variant, r.spec.algo, r.spec.seed, int(step),
                                 *(repr(float(r.metrics[m][i])) for m in METRICS),
                                 repr(float(r.train_seconds[i]))])
    os.replace(tmp, path)
    return path


def read_csv(path: str | os.PathLike) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """Read a CSV of :func:`write_csv`: ``{algo: {seed: {column: array}}}``.

    Raises:
        ResultsError: the header is not :data:`CSV_COLUMNS`.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = Path(tmp) / "other.csv"
        ...     _ = path.write_text("algo,seed,reward" + chr(10))
        ...     try:
        ...         read_csv(path)
        ...     except ValueError as e:
        ...         print(str(e).split(": ", 1)[1][:44])
        columns ['algo', 'seed', 'reward'], expected
    """
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) not in (CSV_COLUMNS, _CSV_COLUMNS_BEFORE_TRAIN_RETURN):
            raise ResultsError(f"{path}: columns {reader.fieldnames}, expected {list(CSV_COLUMNS)}")
        rows: dict[str, dict[int, list[dict]]] = {}
        for row in reader:
            rows.setdefault(row["algo"], {}).setdefault(int(row["seed"]), []).append(row)
    out: dict[str, dict[int, dict[str, np.ndarray]]] = {}
    for algo, seeds in rows.items():
        for seed, points in seeds.items():
            points.sort(key=lambda p: int(p["steps"]))
            out.setdefault(algo, {})[seed] = {
                "steps": np.array([int(p["steps"]) for p in points], dtype=np.int64),
                **{k: np.array([float(p.get(k, "nan")) for p in points])
                   for k in (*METRICS, "train_seconds")},
            }
    return out
