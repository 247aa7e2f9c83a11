"""The evaluation protocol of the JAIR reward-machine paper, for one method on one task set.

Toro Icarte et al. (`JAIR 2022 <https://arxiv.org/abs/2010.03950>`_) report learning curves
of *normalised reward*:

1. each finished episode's reward per step (episode reward / episode length) is divided by
   its task's reward per step under the optimal policy run epsilon-greedily with
   ``epsilon = 0.1``, from the exact solver. By default that is the same statistic as the
   curve's, the expected reward per step *of an episode*
   (:meth:`crm.solve.Solution.episode_reward_per_step`), so that the epsilon-greedy optimal
   policy scores 1; ``normaliser="rate"`` uses the long-run rate ``E[return] / E[length]``
   (:meth:`crm.solve.Solution.reward_per_step`) instead, under which it scores less than 1
   (0.96 on the office coffee task, 0.88 on coffee-and-mail: short failed episodes count
   as much as long successful ones in a per-episode mean);
2. the curve is the running mean of that over the last ``window`` finished episodes,
   sampled every 1% of training (0 before the first episode ends);
3. the plotted band is the 25th, 50th and 75th percentile over runs (seeds, and maps for
   CraftWorld).

Multi-task runs draw the task of each episode round-robin over one ground env
(:class:`~crm.multitask.MultiTaskCrossProduct`); each episode is normalised by its own
task. The methods are tabular Q-learning on the cross-product (``"ql"``), counterfactual
Q-learning (``"crm"``), hierarchical RMs (``"hrm"``), each also with automated reward
shaping (``"-rs"``, :func:`crm.shaping.shape`). Rewards are the task's own (unshaped) in
the curves, whatever the agent learns from.

:func:`run_protocol` runs the protocol for a list of seeds (and task sets, e.g. one per
CraftWorld map) and returns :class:`ProtocolCurves`; :func:`run_one` runs one of its runs,
:func:`normalised_curve` turns recorded episodes into a curve, :func:`read_published_curve`
reads the paper's summary files for comparison.

>>> from gridworlds.office import CoffeeTask, MailTask, OfficeLF, OfficeWorld
>>> office = TaskSet("office-2", OfficeWorld, lambda: [CoffeeTask(), MailTask()], OfficeLF,
...                  task_names=("coffee", "mail"))
>>> curves = run_protocol(office, "crm", seeds=[0, 1], total_steps=3000, window=50)
>>> curves.runs.shape, curves.steps[:3].tolist(), curves.percentiles.shape
((2, 100), [30, 60, 90], (3, 100))
>>> sorted(round(v, 4) for v in curves.normalisers.values())  # 1/29, 1/15 without exploring
[0.0223, 0.0525]
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from crm.automaton.machine import Machine
from crm.crossproduct import CrossProduct

__all__ = [
    "METHODS",
    "WINDOWS",
    "ProtocolCurves",
    "TaskSet",
    "normalised_curve",
    "read_published_curve",
    "run_one",
    "run_protocol",
]

#: the methods of the paper's tabular experiments.
METHODS = ("ql", "ql-rs", "crm", "crm-rs", "hrm", "hrm-rs")
#: the running-mean windows of the paper: (world, multi-task?) -> episodes.
WINDOWS = {("office", True): 400, ("office", False): 100,
           ("craft", True): 1000, ("craft", False): 100}


@dataclass(frozen=True)
class TaskSet:
    """The tasks of one experiment over one ground world (one run's environment).

    Attributes:
        name: a name for the set (e.g. ``"office"`` or ``"craft-M3"``).
        make_ground: builds the ground env (a fresh one per run).
        make_machines: builds the task machines, in round-robin order (fresh per run).
        make_lf: builds the labelling function.
        task_names: one name per task (default ``"0"``, ``"1"``, ...).
        max_steps: the episode time limit (the paper: 1000).

    Example:
        >>> from gridworlds.office import PatrolTask, OfficeLF, OfficeWorld
        >>> single = TaskSet("office-t4", OfficeWorld, lambda: [PatrolTask()], OfficeLF)
        >>> single.names, single.multi_task
        (('0',), False)
    """

    name: str
    make_ground: Callable[[], gym.Env]
    make_machines: Callable[[], Sequence[Machine]]
    make_lf: Callable[[], Any]
    task_names: tuple[str, ...] | None = None
    max_steps: int = 1000

    @property
    def names(self) -> tuple[str, ...]:
        """The task names."""
        if self.task_names is not None:
            return tuple(self.task_names)
        return tuple(str(i) for i in range(len(self.make_machines())))

    @property
    def multi_task(self) -> bool:
        """Whether the set has more than one task."""
        return len(self.names) > 1

    def make_env(self) -> CrossProduct:
        """The run's env: a cross-product, or a round-robin multi-task one."""
        machines = list(self.make_machines())
        if len(machines) == 1:
            return CrossProduct(self.make_ground(), machines[0], self.make_lf(),
                                max_steps=self.max_steps)
        from crm.multitask import MultiTaskCrossProduct

        return MultiTaskCrossProduct(self.make_ground(), machines, self.make_lf(),
                                     max_steps=self.max_steps, names=self.names)

    def normalisers(self, epsilon: float = 0.1, discount_factor: float = 0.9,
                    statistic: str = "episode") -> dict[str, float]:
        """Each task's reward per step of the epsilon-greedy optimal policy (exact solver).

        Args:
            epsilon: the exploration rate of the optimal policy.
            discount_factor: the discount the policy is optimal for.
            statistic: ``"episode"`` (the mean over episodes of return / length) or
                ``"rate"`` (the long-run ``E[return] / E[length]``).

        Example:
            >>> from gridworlds.office import CoffeeTask, OfficeLF, OfficeWorld
            >>> coffee = TaskSet("t1", OfficeWorld, lambda: [CoffeeTask()], OfficeLF)
            >>> [round(coffee.normalisers(statistic=s)["0"], 4) for s in ("episode", "rate")]
            [0.0525, 0.0548]
        """
        from crm.solve import solve

        if statistic not in ("episode", "rate"):
            raise ValueError(f"statistic must be 'episode' or 'rate', got {statistic!r}")
        out = {}
        for name, machine in zip(self.names, self.make_machines()):
            env = CrossProduct(self.make_ground(), machine, self.make_lf(),
                               max_steps=self.max_steps)
            solution = solve(env, discount_factor)
            out[name] = (solution.episode_reward_per_step(epsilon) if statistic == "episode"
                         else solution.reward_per_step(epsilon))
        return out


@dataclass(frozen=True)
class ProtocolCurves:
    """Normalised-reward curves of one method on one or more task sets, over runs.

    Attributes:
        method: the method (one of :data:`METHODS`).
        task_sets: the names of the task sets run.
        seeds: the seeds run (each on every task set).
        steps: the sample points, in training steps (every 1% of training).
        runs: one curve per run (task set x seed, task sets outermost), shape
            ``(n_runs, n_points)``.
        normalisers: ``{"<task set>/<task>": reward per step}`` of every task.
        percentiles: the 25th, 50th and 75th percentile over runs, shape ``(3, n_points)``.

    Example:
        >>> curves = ProtocolCurves("crm", ("a",), (0, 1), np.array([10, 20]),
        ...                         np.array([[0.2, 0.8], [0.4, 1.0]]), {})
        >>> curves.percentiles[1].round(6).tolist(), curves.first_reaching(0.85)
        ([0.3, 0.9], 20)
        >>> round(curves.median_at(15), 6)
        0.3
    """

    method: str
    task_sets: tuple[str, ...]
    seeds: tuple[int, ...]
    steps: np.ndarray
    runs: np.ndarray
    normalisers: dict[str, float]
    percentiles: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "percentiles",
                           np.percentile(self.runs, [25, 50, 75], axis=0))

    def first_reaching(self, level: float = 0.9, percentile: int = 50) -> int | None:
        """The first sample point where the 25th/50th/75th percentile reaches ``level``."""
        row = self.percentiles[{25: 0, 50: 1, 75: 2}[percentile]]
        hits = np.flatnonzero(row >= level)
        return int(self.steps[hits[0]]) if len(hits) else None

    def median_at(self, step: int) -> float:
        """The median at the last sample point not after ``step``."""
        i = np.searchsorted(self.steps, step, side="right") - 1
        return float(self.percentiles[1, max(i, 0)])


def normalised_curve(
    ends: np.ndarray,
    rates: np.ndarray,
    total_steps: int,
    window: int,
    n_points: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """The running mean of normalised episode rewards, sampled ``n_points`` times.

    Args:
        ends: the training step at which each episode ended (non-decreasing).
        rates: each episode's normalised reward per step.
        total_steps: the training budget.
        window: the running mean covers the last ``window`` episodes ended by a sample point.
        n_points: the number of sample points, evenly spaced up to ``total_steps``.

    Returns:
        ``(steps, values)``; a value is 0 before the first episode ends.

    Example:
        >>> steps, values = normalised_curve(np.array([3, 5, 9]), np.array([0.0, 0.5, 1.0]),
        ...                                  total_steps=10, window=2, n_points=5)
        >>> steps.tolist(), values.tolist()
        ([2, 4, 6, 8, 10], [0.0, 0.0, 0.25, 0.25, 0.75])
    """
    ends, rates = np.asarray(ends), np.asarray(rates, dtype=np.float64)
    steps = np.round(np.arange(1, n_points + 1) * total_steps / n_points).astype(np.int64)
    done = np.searchsorted(ends, steps, side="right")  # episodes ended by each point
    total = np.concatenate([[0.0], np.cumsum(rates)])
    first = np.maximum(done - window, 0)
    count = done - first
    values = np.where(count > 0, (total[done] - total[first]) / np.maximum(count, 1), 0.0)
    return steps, values


class _EpisodeRecorder(gym.Wrapper):
    """Records, per finished episode: the step it ended at, its task, its unshaped reward
    and length (the agent sees the env unchanged)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.ends: list[int] = []
        self.tasks: list[str] = []
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self._t = 0
        self._ret = 0.0
        self._len = 0
        self._task = "0"

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._ret, self._len = 0.0, 0
        self._task = str(info.get("task", "0"))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        self._ret += float(info.get("unshaped_reward", reward))
        self._len += 1
        if terminated or truncated:
            self.ends.append(self._t)
            self.tasks.append(self._task)
            self.returns.append(self._ret)
            self.lengths.append(self._len)
        return obs, reward, terminated, truncated, info


def _agent(method: str, env: gym.Env, seed: int, gamma: float, kwargs: dict) -> Any:
    from crm.agents.hrm import HRMAgent
    from crm.agents.tabular import CounterfactualQLearningAgent, QLearningAgent

    cls = {"ql": QLearningAgent, "crm": CounterfactualQLearningAgent,
           "hrm": HRMAgent}[method.removesuffix("-rs")]
    return cls(env, discount_factor=gamma, seed=seed, **kwargs)


def _check(method: str, total_steps: Any, window: Any) -> None:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    for name, value in (("total_steps", total_steps), ("window", window)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


def run_one(
    task_set: TaskSet,
    method: str,
    seed: int,
    total_steps: int,
    window: int,
    *,
    discount_factor: float = 0.9,
    agent_kwargs: dict | None = None,
    normalisers: dict[str, float] | None = None,
    n_points: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """One run of the protocol: train ``method`` on ``task_set`` with ``seed``.

    Args:
        task_set: the tasks and world.
        method: one of :data:`METHODS`.
        seed: the agent's seed (it also seeds the env's first reset).
        total_steps: the training budget in steps.
        window: the running-mean window in episodes (see :data:`WINDOWS`).
        discount_factor: the agents' (and the shaping's) discount.
        agent_kwargs: more keyword arguments of the agent (``epsilon``, ``learning_rate``,
            ``initial_q``, ...).
        normalisers: the tasks' normalisers (default: :meth:`TaskSet.normalisers`).
        n_points: the number of sample points.

    Returns:
        ``(steps, values)`` of the run's normalised-reward curve.

    Raises:
        ValueError: an unknown method or a non-positive budget or window.

    Example:
        >>> from gridworlds.office import CoffeeTask, OfficeLF, OfficeWorld
        >>> coffee = TaskSet("t1", OfficeWorld, lambda: [CoffeeTask()], OfficeLF)
        >>> steps, values = run_one(coffee, "crm-rs", seed=0, total_steps=1000, window=10,
        ...                         n_points=4)
        >>> steps.tolist(), len(values)
        ([250, 500, 750, 1000], 4)
    """
    _check(method, total_steps, window)
    if normalisers is None:
        normalisers = task_set.normalisers(discount_factor=discount_factor)
    env = task_set.make_env()
    if method.endswith("-rs"):
        from crm.shaping import shape

        shape(env, discount_factor)
    recorder = _EpisodeRecorder(env)
    agent = _agent(method, recorder, seed, discount_factor, dict(agent_kwargs or {}))
    agent.learn(total_timesteps=int(total_steps))
    rates = np.array([r / n / normalisers[t] for r, n, t in
                      zip(recorder.returns, recorder.lengths, recorder.tasks)])
    return normalised_curve(np.array(recorder.ends, dtype=np.int64), rates, int(total_steps),
                            int(window), n_points)


def run_protocol(
    task_sets: TaskSet | Sequence[TaskSet],
    method: str,
    seeds: Sequence[int],
    total_steps: int,
    window: int,
    *,
    discount_factor: float = 0.9,
    agent_kwargs: dict | None = None,
    n_points: int = 100,
    normaliser: str = "episode",
) -> ProtocolCurves:
    """Run the JAIR protocol: ``method`` on every task set with every seed.

    Args:
        task_sets: one :class:`TaskSet` or several (e.g. one per CraftWorld map); every
            (task set, seed) pair is one run.
        method: one of :data:`METHODS`.
        seeds: the seeds.
        total_steps: the training budget of each run, in steps.
        window: the running-mean window in episodes (the paper's: :data:`WINDOWS`).
        discount_factor: the agents' discount (the paper: 0.9).
        agent_kwargs: more keyword arguments of the agents.
        n_points: the number of sample points (the paper: every 1% of training).
        normaliser: ``"episode"`` or ``"rate"`` (see the module docstring and
            :meth:`TaskSet.normalisers`).

    Returns:
        the :class:`ProtocolCurves`.

    Raises:
        ValueError: an unknown method, no seeds, or a non-positive budget or window.

    Example:
        Q-learning on the office coffee task, three seeds, a tiny budget:

        >>> from gridworlds.office import CoffeeTask, OfficeLF, OfficeWorld
        >>> coffee = TaskSet("office-t1", OfficeWorld, lambda: [CoffeeTask()], OfficeLF)
        >>> curves = run_protocol(coffee, "ql", seeds=[0, 1, 2], total_steps=2000, window=10,
        ...                       n_points=20)
        >>> curves.runs.shape, curves.seeds, curves.task_sets
        ((3, 20), (0, 1, 2), ('office-t1',))
    """
    _check(method, total_steps, window)
    sets = [task_sets] if isinstance(task_sets, TaskSet) else list(task_sets)
    seeds = tuple(int(s) for s in seeds)
    if not seeds or not sets:
        raise ValueError("give at least one seed and one task set")
    curves, norms, steps = [], {}, None
    for ts in sets:
        normalisers = ts.normalisers(discount_factor=discount_factor, statistic=normaliser)
        norms.update({f"{ts.name}/{t}": v for t, v in normalisers.items()})
        for seed in seeds:
            steps, values = run_one(ts, method, seed, total_steps, window,
                                    discount_factor=discount_factor, agent_kwargs=agent_kwargs,
                                    normalisers=normalisers, n_points=n_points)
            curves.append(values)
    return ProtocolCurves(method, tuple(ts.name for ts in sets), seeds, steps,
                          np.array(curves), norms)


def read_published_curve(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read one of the paper's summary files (steps in thousands, 25th, 50th, 75th percentile).

    Args:
        path: a tab-separated file, one line per sample point.

    Returns:
        ``(steps, percentiles)``: steps in training steps, percentiles of shape
        ``(3, n_points)`` (25th, 50th, 75th).

    Raises:
        ValueError: a line without four numbers (the message names the line).

    Example:
        >>> import tempfile, os
        >>> with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
        ...     _ = f.write("1.0\\t0.1\\t0.2\\t0.3\\n2.0\\t0.4\\t0.5\\t0.6\\n")
        >>> steps, bands = read_published_curve(f.name)
        >>> steps.tolist(), bands[1].tolist()
        ([1000, 2000], [0.2, 0.5])
        >>> os.remove(f.name)
    """
    rows = []
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != 4:
            raise ValueError(f"{path}, line {number}: expected four numbers (steps in "
                             f"thousands, 25th, 50th, 75th percentile), got {line!r}")
        rows.append(values)
    data = np.array(rows).reshape(-1, 4)
    return np.round(data[:, 0] * 1000).astype(np.int64), data[:, 1:].T
