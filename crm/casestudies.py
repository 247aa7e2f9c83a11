"""The paper's two PuckWorld case studies (Section 3): train, evaluate, record, plot.

Case study 1 (``puck-rm``): the sequential task of :class:`gridworlds.puck.PuckSequenceRM`
(track T1, then T2, then T3) on discrete-action PuckWorld, 1000-step episodes; DQN and
CounterfactualDQN, with A2C and PPO as on-policy baselines.

Case study 2 (``puck-crm``): the counting task of :class:`gridworlds.puck.PuckCountCRM` (track
T1 n + 1 times, then T2 n + 1 times) on continuous-action PuckWorld, 100-step episodes; DDPG,
TD3, SAC and their counterfactual versions, with A2C and PPO.

One run is one algorithm on one case for one seed (:func:`train_one`). While it trains, an
evaluation callback runs the *greedy* policy (``deterministic=True``) every ``eval_every``
environment steps on ``eval_episodes`` episodes and records a learning curve: mean and spread
of the episode return, the task success rate (the episode ended in the machine's terminal
state), the mean task progress (the fraction of the task's events achieved: targets tracked
for case 1, tracked steps counted for case 2) and the episode length. The evaluation episodes
of seed ``s`` start from the same states at every evaluation point and for every algorithm
(paired comparison), and are disjoint from the training episodes.

A curve is a plain ``dict`` of numpy arrays (:data:`CURVE_KEYS`); :func:`run_case_study` runs
many algorithms and seeds (in a process pool if ``workers > 1``), writes every evaluation point
as one CSV row (:data:`CSV_COLUMNS`) and draws mean ± one standard deviation over seeds.

Hyper-parameters live in :data:`HYPERPARAMS`, one dict per case, keyed by the *standard*
algorithm: a counterfactual agent always gets exactly its standard counterpart's settings
(the only difference is the replay buffer that also receives counterfactual rows).

Budgets: :data:`CASES` gives the published budget (``published_steps``), the budget this
repository's committed results were run with (``steps``, the default) and a tiny one for
smoke runs (``fast_steps``), used when the environment variable ``CRM_FAST`` is ``"1"``.
The committed results (``notebooks/results/``) were made on a shared 2-core CPU machine:
case 1 at 50 000 steps per run, a fifth of the published 250 000 (4 algorithms x 5 seeds x
250 000 steps, at the ~100-250 steps/s measured there, would have taken about 5 hours with two
workers), case 2 at the published 50 000. The CPU-sized settings (4 envs with one gradient
step per 4 transitions, small networks and batches) are in :data:`HYPERPARAMS`; pass
``steps=`` (or ``--steps``) to run other budgets.

>>> curve = train_one(1, "CounterfactualDQN", seed=0, steps=64, eval_every=32,
...                   eval_episodes=1, eval_max_steps=20)
>>> curve["steps"].tolist(), sorted(curve) == sorted(CURVE_KEYS)
([0, 32, 64], True)
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ALGORITHMS",
    "CASES",
    "CSV_COLUMNS",
    "CURVE_KEYS",
    "HYPERPARAMS",
    "CaseStudy",
    "algorithm_label",
    "default_steps",
    "evaluate",
    "fast_mode",
    "hyperparams_for",
    "make_agent",
    "make_vec_env",
    "plot_curves",
    "read_csv",
    "run_case_study",
    "stack_curves",
    "summarize",
    "summary_table",
    "train_one",
    "write_csv",
]

# ----------------------------------------------------------------------------------------------
# Case studies
# ----------------------------------------------------------------------------------------------


def _progress_sequence(machine_state: int, counters: tuple[int, ...]) -> float:
    """Case 1: targets tracked so far, as a fraction of 3 (u0: 0, u1: 1/3, u2: 2/3, done: 1)."""
    return {0: 0.0, 1: 1 / 3, 2: 2 / 3}.get(machine_state, 1.0)


def _progress_count(n: int) -> Callable[[int, tuple[int, ...]], float]:
    """Case 2: counted tracking steps so far, as a fraction of the ``2 n + 2`` the task needs."""
    total = 2 * n + 2

    def progress(machine_state: int, counters: tuple[int, ...]) -> float:
        c0, c1 = counters
        if machine_state == 0:
            return (n - c0) / total
        if machine_state == 1:
            return (n + 1 + n - c1) / total
        return 1.0

    return progress


@dataclass(frozen=True)
class CaseStudy:
    """One case study: its env, its algorithms and its budgets (environment steps).

    The two instances are the values of :data:`CASES`; the functions of this module accept a
    case as a :class:`CaseStudy`, its number (``1``, ``2``) or its name (``"puck-rm"``,
    ``"puck-crm"``). ``progress(machine_state, counters)`` maps a final machine configuration
    to the fraction of the task achieved; ``env_kwargs`` are extra arguments of the env (use
    :func:`dataclasses.replace` to make a variant).

    Example:
        >>> c = CASES[1]
        >>> c.name, c.env_id, c.episode_steps
        ('puck-rm', 'gridworlds/PuckWorld-Sequence-v0', 1000)
        >>> c.published_steps, c.steps, c.fast_steps
        (250000, 50000, 1000)
        >>> c.progress(2, ())  # machine state u2: two of the three targets tracked
        0.6666666666666666
        >>> env = c.make_env()
        >>> env.observation_space.shape, env.action_space
        ((24,), Discrete(5))
        >>> env.close()
    """

    case: int
    name: str  #: the CLI's name, ``crm run <name>``
    title: str
    env_id: str
    episode_steps: int  #: the cross-product's ``max_steps``
    algos: tuple[str, ...]
    published_steps: int  #: the paper's budget
    steps: int  #: the budget of this repository's committed results (the default)
    eval_every: int
    eval_episodes: int
    fast_steps: int  #: the budget under ``CRM_FAST=1``
    fast_eval_every: int
    fast_eval_episodes: int
    fast_eval_max_steps: int  #: under ``CRM_FAST=1`` evaluation episodes are cut this short
    progress: Callable[[int, tuple[int, ...]], float] = field(repr=False, compare=False)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def make_env(self, **overrides: Any):
        """A fresh cross-product env of this case (``gymnasium.make`` of :attr:`env_id`).

        Args:
            **overrides: keyword arguments of the env, over :attr:`episode_steps` (as
                ``max_steps``) and :attr:`env_kwargs`.

        Returns:
            The ``gymnasium`` env (close it when done).

        Example:
            >>> env = CASES[2].make_env(max_steps=10)
            >>> obs, info = env.reset(seed=0)
            >>> obs.shape, env.action_space.shape, info["machine_state"], info["counters"]
            ((25,), (2,), 0, (10, 10))
            >>> env.close()
        """
        import gymnasium as gym

        import gridworlds  # noqa: F401  (registers the ids)

        kwargs = {"max_steps": self.episode_steps, **self.env_kwargs, **overrides}
        return gym.make(self.env_id, **kwargs)


CASES: dict[int, CaseStudy] = {
    1: CaseStudy(
        case=1,
        name="puck-rm",
        title="Case study 1: sequential task (RM), discrete PuckWorld",
        env_id="gridworlds/PuckWorld-Sequence-v0",
        episode_steps=1000,
        algos=("DQN", "CounterfactualDQN", "A2C", "PPO"),
        published_steps=250_000,
        steps=50_000,
        eval_every=2_500,
        eval_episodes=5,
        fast_steps=1_000,
        fast_eval_every=500,
        fast_eval_episodes=2,
        fast_eval_max_steps=100,
        progress=_progress_sequence,
    ),
    2: CaseStudy(
        case=2,
        name="puck-crm",
        title="Case study 2: counting task (CRM), continuous PuckWorld",
        env_id="gridworlds/PuckWorldContinuous-Count-v0",
        episode_steps=100,
        algos=(
            "DDPG", "CounterfactualDDPG", "TD3", "CounterfactualTD3", "SAC", "CounterfactualSAC",
            "A2C", "PPO",
        ),
        published_steps=50_000,
        steps=50_000,
        eval_every=2_500,
        eval_episodes=10,
        fast_steps=400,
        fast_eval_every=200,
        fast_eval_episodes=2,
        fast_eval_max_steps=100,
        progress=_progress_count(10),
    ),
}

_CASE_BY_NAME = {c.name: c for c in CASES.values()}


def _case(case: int | str | CaseStudy) -> CaseStudy:
    if isinstance(case, CaseStudy):
        return case
    if isinstance(case, str) and case in _CASE_BY_NAME:
        return _CASE_BY_NAME[case]
    try:
        return CASES[int(case)]
    except (KeyError, TypeError, ValueError):
        known = ", ".join([str(k) for k in CASES] + list(_CASE_BY_NAME))
        raise ValueError(f"unknown case study {case!r}; known: {known}") from None


def fast_mode() -> bool:
    """Whether budgets shrink to smoke-run size (``CRM_FAST=1`` in the environment).

    Returns:
        ``True`` exactly when the environment variable ``CRM_FAST`` is ``"1"``.

    Example:
        >>> from unittest import mock
        >>> with mock.patch.dict("os.environ", {"CRM_FAST": "1"}):
        ...     fast_mode()
        True
        >>> with mock.patch.dict("os.environ", {"CRM_FAST": "0"}):
        ...     fast_mode()
        False
    """
    return os.environ.get("CRM_FAST") == "1"


def default_steps(case: int | str | CaseStudy) -> int:
    """The budget a run of ``case`` gets unless told otherwise (smaller under ``CRM_FAST=1``).

    Args:
        case: a :class:`CaseStudy`, its number or its name.

    Returns:
        :attr:`CaseStudy.fast_steps` under ``CRM_FAST=1``, else :attr:`CaseStudy.steps`.

    Raises:
        ValueError: ``case`` is not a known case study.

    Example:
        >>> from unittest import mock
        >>> with mock.patch.dict("os.environ", {"CRM_FAST": "0"}):
        ...     default_steps("puck-rm"), default_steps(2)
        (50000, 50000)
        >>> with mock.patch.dict("os.environ", {"CRM_FAST": "1"}):
        ...     default_steps("puck-rm"), default_steps(2)
        (1000, 400)
    """
    c = _case(case)
    return c.fast_steps if fast_mode() else c.steps


# ----------------------------------------------------------------------------------------------
# Algorithms and hyper-parameters
# ----------------------------------------------------------------------------------------------


def _algorithm_classes() -> dict[str, type]:
    from stable_baselines3 import A2C, DDPG, DQN, PPO, SAC, TD3

    from crm.agents.sb3 import (
        CounterfactualDDPG,
        CounterfactualDQN,
        CounterfactualSAC,
        CounterfactualTD3,
    )

    return {
        "DQN": DQN, "CounterfactualDQN": CounterfactualDQN,
        "DDPG": DDPG, "CounterfactualDDPG": CounterfactualDDPG,
        "TD3": TD3, "CounterfactualTD3": CounterfactualTD3,
        "SAC": SAC, "CounterfactualSAC": CounterfactualSAC,
        "A2C": A2C, "PPO": PPO,
    }


#: every algorithm name and its standard counterpart (itself for a standard algorithm).
ALGORITHMS: dict[str, str] = {
    "DQN": "DQN", "CounterfactualDQN": "DQN",
    "DDPG": "DDPG", "CounterfactualDDPG": "DDPG",
    "TD3": "TD3", "CounterfactualTD3": "TD3",
    "SAC": "SAC", "CounterfactualSAC": "SAC",
    "A2C": "A2C", "PPO": "PPO",
}


def algorithm_label(algo: str) -> str:
    """Short name for plots and tables: ``CounterfactualDQN`` -> ``C-DQN``.

    Args:
        algo: a key of :data:`ALGORITHMS`.

    Returns:
        ``"C-"`` and the standard counterpart for a counterfactual agent, else ``algo``.

    Example:
        >>> [algorithm_label(a) for a in CASES[2].algos]
        ['DDPG', 'C-DDPG', 'TD3', 'C-TD3', 'SAC', 'C-SAC', 'A2C', 'PPO']
    """
    return "C-" + ALGORITHMS[algo] if algo.startswith("Counterfactual") else algo


#: Hyper-parameters, one dict per case, keyed by the standard algorithm (a counterfactual
#: agent gets its counterpart's). ``n_envs`` is the number of training envs (a DummyVecEnv);
#: ``action_noise_sigma`` becomes a ``NormalActionNoise`` (in [-1, 1] action units);
#: ``reward_scale`` multiplies the rewards the learner sees, real and counterfactual alike
#: (evaluation always reports the task's own returns); every
#: other key is a constructor argument of the SB3 algorithm. With ``n_envs`` envs, SB3's
#: ``train_freq=1`` means one update round per ``n_envs`` transitions. Off-policy buffers
#: count rows and are sized so that no run ever evicts (a counterfactual run stores one row
#: per machine configuration and step: 3 in case 1, 22 in case 2).
HYPERPARAMS: dict[int, dict[str, dict[str, Any]]] = {
    1: {
        "DQN": dict(
            n_envs=4,
            learning_rate=5e-4,
            buffer_size=1_000_000,
            learning_starts=2_000,
            batch_size=128,
            gamma=0.99,
            train_freq=1,
            gradient_steps=1,
            target_update_interval=2_000,
            exploration_fraction=0.2,
            exploration_initial_eps=1.0,
            exploration_final_eps=0.1,
            policy_kwargs=dict(net_arch=[128, 128]),
        ),
        "A2C": dict(n_envs=4, learning_rate=7e-4, n_steps=8, gamma=0.99,
                    policy_kwargs=dict(net_arch=[128, 128])),
        "PPO": dict(n_envs=4, learning_rate=3e-4, n_steps=512, batch_size=128, n_epochs=5,
                    gamma=0.99, policy_kwargs=dict(net_arch=[128, 128])),
    },
    2: {
        # DDPG's deterministic actor was unstable with TD3's 64-64 networks (C-DDPG solved 1
        # of 5 seeds, climbing and falling back); 256-256 solved both pilot seeds (10, 11,
        # outside the study) where 64-64 failed both, at learning rate 1e-3 and 3e-4 alike
        "DDPG": dict(
            n_envs=4, reward_scale=0.1, learning_rate=1e-3, buffer_size=1_200_000,
            learning_starts=5_000, batch_size=256, gamma=0.99, train_freq=1, gradient_steps=1,
            action_noise_sigma=0.3, policy_kwargs=dict(net_arch=[256, 256]),
        ),
        "TD3": dict(
            n_envs=4, reward_scale=0.1, learning_rate=1e-3, buffer_size=1_200_000,
            learning_starts=5_000, batch_size=256, gamma=0.99, train_freq=1, gradient_steps=1,
            action_noise_sigma=0.3, policy_kwargs=dict(net_arch=[64, 64]),
        ),
        "SAC": dict(
            n_envs=4, reward_scale=0.1, learning_rate=1e-3, buffer_size=1_200_000,
            learning_starts=5_000, batch_size=256, gamma=0.99, train_freq=1, gradient_steps=1,
            policy_kwargs=dict(net_arch=[64, 64]),
        ),
        "A2C": dict(n_envs=4, reward_scale=0.1, learning_rate=7e-4, n_steps=8, gamma=0.99,
                    policy_kwargs=dict(net_arch=[64, 64])),
        "PPO": dict(n_envs=4, reward_scale=0.1, learning_rate=3e-4, n_steps=256, batch_size=128,
                    n_epochs=5, gamma=0.99, policy_kwargs=dict(net_arch=[64, 64])),
    },
}


def hyperparams_for(case: int | str | CaseStudy, algo: str,
                    overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The settings ``algo`` is run with on ``case`` (its standard counterpart's), a copy.

    Args:
        case: a :class:`CaseStudy`, its number or its name.
        algo: one of the case's algorithms (:attr:`CaseStudy.algos`).
        overrides: entries replacing (or adding to) those of :data:`HYPERPARAMS`.

    Returns:
        A fresh dict (changing it leaves :data:`HYPERPARAMS` untouched): ``n_envs``,
        possibly ``action_noise_sigma`` and ``reward_scale``, and SB3 constructor arguments.

    Raises:
        ValueError: ``algo`` is not one of the case's algorithms.

    Example:
        >>> p = hyperparams_for("puck-rm", "CounterfactualDQN")
        >>> p == hyperparams_for(1, "DQN")  # a counterfactual agent gets its counterpart's
        True
        >>> p["n_envs"], p["learning_starts"], p["batch_size"]
        (4, 2000, 128)
        >>> hyperparams_for(2, "SAC", {"batch_size": 64})["batch_size"]
        64
        >>> hyperparams_for(1, "SAC")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: 'SAC' is not an algorithm of case study 1 (puck-rm); its algorithms are ...
    """
    c = _case(case)
    if algo not in c.algos:
        raise ValueError(
            f"{algo!r} is not an algorithm of case study {c.case} ({c.name}); "
            f"its algorithms are {', '.join(c.algos)}"
        )
    params = {k: (dict(v) if isinstance(v, dict) else v)
              for k, v in HYPERPARAMS[c.case][ALGORITHMS[algo]].items()}
    params.update(overrides or {})
    return params


def _reward_scale_wrapper():
    import gymnasium as gym

    class RewardScale(gym.Wrapper):
        """Multiplies the reward the learner sees, *and* the rewards of the step's
        counterfactual rows, by ``scale`` (the task's rewards are untouched elsewhere)."""

        def __init__(self, env, scale: float) -> None:
            super().__init__(env)
            self.scale = float(scale)

        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            rows = info.get("counterfactual")
            if rows is not None:
                info["counterfactual"] = rows._replace(rewards=rows.rewards * self.scale)
            return obs, reward * self.scale, terminated, truncated, info

    return RewardScale


def make_vec_env(case: int | str | CaseStudy, n_envs: int, seed: int, reward_scale: float = 1.0):
    """``n_envs`` training envs of ``case`` in a ``DummyVecEnv`` (each in a ``Monitor``).

    Env ``i`` is reset with seed ``seed * 1000 + i`` first (then continues its own stream).

    Args:
        case: a :class:`CaseStudy`, its number or its name.
        n_envs: number of envs.
        seed: the run's seed.
        reward_scale: if not 1, multiplies the rewards the learner sees (real and
            counterfactual); the envs' ``Monitor`` then records the scaled rewards.

    Returns:
        The ``DummyVecEnv`` (close it when done).

    Example:
        >>> venv = make_vec_env("puck-crm", n_envs=2, seed=0)
        >>> venv.num_envs, venv.reset().shape, venv.action_space
        (2, (2, 25), Box(-1.0, 1.0, (2,), float32))
        >>> venv.close()
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    c = _case(case)
    if reward_scale == 1.0:
        fns = [lambda: Monitor(c.make_env()) for _ in range(n_envs)]
    else:
        scale_cls = _reward_scale_wrapper()
        fns = [lambda: Monitor(scale_cls(c.make_env(), reward_scale)) for _ in range(n_envs)]
    venv = DummyVecEnv(fns)
    venv.seed(seed * 1000)
    return venv


def make_agent(case: int | str | CaseStudy, algo: str, seed: int, env=None,
               overrides: Mapping[str, Any] | None = None, verbose: int = 0):
    """A fresh SB3 (or counterfactual) agent for ``case`` with the case's hyper-parameters.

    Args:
        case: a :class:`CaseStudy`, its number or its name.
        algo: one of the case's algorithms.
        seed: the agent's seed (and, if ``env`` is not given, its envs').
        env: the training env; default: ``make_vec_env(case, n_envs, seed, reward_scale)``
            with the hyper-parameters' ``n_envs`` and ``reward_scale`` (both unused when
            ``env`` is given).
        overrides: entries replacing those of :data:`HYPERPARAMS` (see
            :func:`hyperparams_for`).
        verbose: SB3's verbosity.

    Returns:
        The untrained model (on the CPU, ``"MlpPolicy"``).

    Raises:
        ValueError: ``algo`` is not one of the case's algorithms.

    Example:
        >>> model = make_agent(1, "CounterfactualDQN", seed=0)
        >>> type(model).__name__, type(model.replay_buffer).__name__, model.n_envs
        ('CounterfactualDQN', 'CounterfactualReplayBuffer', 4)
        >>> model = make_agent(2, "TD3", seed=0, overrides={"n_envs": 1})
        >>> model.n_envs, type(model.action_noise).__name__
        (1, 'NormalActionNoise')
    """
    c = _case(case)
    params = hyperparams_for(c, algo, overrides)
    n_envs = int(params.pop("n_envs", 1))
    sigma = params.pop("action_noise_sigma", None)
    reward_scale = float(params.pop("reward_scale", 1.0))
    if env is None:
        env = make_vec_env(c, n_envs, seed, reward_scale)
    if sigma is not None:
        from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

        dim = int(np.prod(env.action_space.shape))
        noise = NormalActionNoise(np.zeros(dim), np.full(dim, float(sigma)))
        params["action_noise"] = (VectorizedActionNoise(noise, env.num_envs)
                                  if env.num_envs > 1 else noise)
    cls = _algorithm_classes()[algo]
    return cls("MlpPolicy", env, seed=seed, device="cpu", verbose=verbose, **params)


# ----------------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------------

#: the keys of a learning curve (every value a 1-D numpy array, one entry per eval point).
CURVE_KEYS: tuple[str, ...] = (
    "steps", "return_mean", "return_std", "success_rate", "progress", "episode_length",
    "wall_time",
)


def _eval_seed(seed: int, episode: int) -> int:
    # disjoint from the training envs' seeds (seed * 1000 + i) for any seed < 10**6
    return 10**9 + seed * 1000 + episode


def evaluate(model, case: int | str | CaseStudy, seed: int, episodes: int,
             max_steps: int | None = None, envs: list | None = None) -> dict[str, float]:
    """Run the greedy policy of ``model`` on ``episodes`` evaluation episodes of ``case``.

    The episodes are played side by side (one batched policy call per step); episode ``j``
    of seed ``s`` always starts from ``reset(seed=10**9 + 1000 s + j)``. ``max_steps``
    cuts episodes short (default: the case's episode length).

    Args:
        model: anything with SB3's ``predict(obs, deterministic=True)`` (batched).
        case: a :class:`CaseStudy`, its number or its name.
        seed: the run's seed (picks the episodes' start states).
        episodes: number of episodes.
        max_steps: cut every episode after this many steps (at most the case's length).
        envs: ``episodes`` envs of ``case`` to reuse (default: fresh ones).

    Returns:
        ``return_mean``, ``return_std``, ``success_rate``, ``progress``, ``episode_length``
        (floats; means over the episodes, ``return_std`` their spread).

    Example:
        >>> model = make_agent(1, "DQN", seed=0)  # untrained: it tracks no target
        >>> out = evaluate(model, 1, seed=0, episodes=2, max_steps=20)
        >>> sorted(out)
        ['episode_length', 'progress', 'return_mean', 'return_std', 'success_rate']
        >>> out["success_rate"], out["progress"], out["episode_length"]
        (0.0, 0.0, 20.0)
    """
    c = _case(case)
    limit = c.episode_steps if max_steps is None else min(int(max_steps), c.episode_steps)
    if envs is None:
        envs = [c.make_env() for _ in range(episodes)]
    obs = np.stack([env.reset(seed=_eval_seed(seed, j))[0] for j, env in enumerate(envs)])
    machine = envs[0].unwrapped.machine
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    success = np.zeros(episodes, dtype=bool)
    progress = np.zeros(episodes)
    alive = np.ones(episodes, dtype=bool)
    last_info: list[dict] = [{} for _ in range(episodes)]
    for _ in range(limit):
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        actions, _ = model.predict(obs[idx], deterministic=True)
        for k, j in enumerate(idx):
            o, r, terminated, truncated, info = envs[j].step(actions[k])
            obs[j] = o
            returns[j] += float(r)
            lengths[j] += 1
            last_info[j] = info
            if terminated or truncated:
                alive[j] = False
    for j in range(episodes):
        info = last_info[j]
        u, cnt = info.get("machine_state", machine.u_0), tuple(info.get("counters", ()))
        success[j] = machine.is_terminal(u)
        progress[j] = c.progress(u, cnt)
    return {
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "success_rate": float(success.mean()),
        "progress": float(progress.mean()),
        "episode_length": float(lengths.mean()),
    }


def _curve_callback(case: CaseStudy, seed: int, eval_every: int, eval_episodes: int,
                    eval_max_steps: int | None, total: int, progress_bar: bool, desc: str,
                    on_eval: Callable[[dict[str, float]], Any] | None = None):
    """An SB3 callback evaluating every ``eval_every`` steps (and at 0 and at the end)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class LearningCurve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.points: list[dict[str, float]] = []
            self.next_eval = 0
            self.envs: list | None = None
            self.bar = None
            self.start = 0.0
            self.eval_time = 0.0

        def _record(self) -> None:
            t0 = time.perf_counter()
            if self.envs is None:
                self.envs = [case.make_env() for _ in range(eval_episodes)]
            point = evaluate(self.model, case, seed, eval_episodes, eval_max_steps, self.envs)
            self.eval_time += time.perf_counter() - t0
            point["steps"] = float(self.num_timesteps)
            point["wall_time"] = time.perf_counter() - self.start - self.eval_time
            self.points.append(point)
            if on_eval is not None:
                on_eval(dict(point))
            self.next_eval = (self.num_timesteps // eval_every + 1) * eval_every
            if self.bar is not None:
                self.bar.set_postfix(success=f"{point['success_rate']:.2f}",
                                     ret=f"{point['return_mean']:.0f}", refresh=False)

        def _on_training_start(self) -> None:
            self.start = time.perf_counter()
            if progress_bar:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, desc=desc, unit="step", leave=False,
                                dynamic_ncols=True)
            self._record()

        def _on_step(self) -> bool:
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            if self.num_timesteps >= self.next_eval and self.num_timesteps < total:
                self._record()
            return True

        def _on_training_end(self) -> None:
            if not self.points or self.points[-1]["steps"] != self.num_timesteps:
                self._record()
            if self.bar is not None:
                self.bar.close()
            for env in self.envs or ():
                env.close()

    return LearningCurve()


def train_one(
    case: int | str | CaseStudy,
    algo: str,
    seed: int,
    steps: int | None = None,
    *,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
    eval_max_steps: int | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    progress_bar: bool = False,
    csv_path: str | os.PathLike | None = None,
    on_eval: Callable[[dict[str, float]], Any] | None = None,
    return_model: bool = False,
):
    """Train ``algo`` on ``case`` for ``steps`` environment steps with seed ``seed``.

    Defaults come from :data:`CASES` (the smoke-run budget under ``CRM_FAST=1``);
    ``hyperparams`` overrides entries of :data:`HYPERPARAMS`. The run is deterministic for a
    seed (single-threaded torch on the CPU). If ``csv_path`` is given the curve's rows are
    appended to that CSV (header written if the file is new). ``on_eval`` is called with
    each evaluation point (a dict of :data:`CURVE_KEYS` -> float) as it is recorded.

    Short budgets are adapted so that the run trains: ``learning_starts`` is lowered to
    ``steps // 4`` if it would not be reached, and an on-policy rollout (``n_steps`` per env,
    and ``batch_size``) is shrunk to fit in ``steps``.

    Args:
        case: a :class:`CaseStudy`, its number or its name.
        algo: one of the case's algorithms.
        seed: the run's seed (agent, training envs and evaluation episodes).
        steps: environment steps (default: :func:`default_steps`).
        eval_every: environment steps between evaluation points.
        eval_episodes: evaluation episodes per point.
        eval_max_steps: cut evaluation episodes after this many steps.
        hyperparams: overrides of :data:`HYPERPARAMS` (see :func:`hyperparams_for`).
        progress_bar: show a ``tqdm`` bar.
        csv_path: append the curve's rows (:data:`CSV_COLUMNS`) to this CSV.
        on_eval: called with each evaluation point.
        return_model: also return the trained model.

    Returns:
        The learning curve: :data:`CURVE_KEYS` -> 1-D arrays; ``steps`` are the environment
        steps of the eval points (0, ``eval_every``, 2 ``eval_every``, ..., ``steps``);
        ``wall_time`` is training time (evaluation excluded) in seconds. With
        ``return_model=True``, the pair ``(curve, trained model)``.

    Raises:
        ValueError: ``steps < 1``, or ``algo`` is not one of the case's algorithms.

    Example:
        >>> import tempfile
        >>> points = []
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = Path(tmp) / "curves.csv"
        ...     curve, model = train_one(
        ...         "puck-crm", "CounterfactualTD3", seed=0, steps=32, eval_every=16,
        ...         eval_episodes=1, eval_max_steps=8, csv_path=path, on_eval=points.append,
        ...         return_model=True)
        ...     lines = path.read_text().splitlines()
        >>> curve["steps"].tolist(), curve["episode_length"].tolist()
        ([0, 16, 32], [8.0, 8.0, 8.0])
        >>> len(points), len(lines)  # one point per evaluation; a header and one row each
        (3, 4)
        >>> model.replay_buffer.counterfactual_rows_added  # 21 other configurations per step
        672
    """
    import torch

    torch.set_num_threads(1)
    c = _case(case)
    fast = fast_mode()
    total = int(default_steps(c) if steps is None else steps)
    if total < 1:
        raise ValueError(f"steps must be >= 1, got {total}")
    every = int(eval_every or (c.fast_eval_every if fast else c.eval_every))
    n_eval = int(eval_episodes or (c.fast_eval_episodes if fast else c.eval_episodes))
    if eval_max_steps is None and fast:
        eval_max_steps = c.fast_eval_max_steps
    overrides = dict(hyperparams or {})
    # never let learning start after the end of a short run (smoke runs must train)
    params = hyperparams_for(c, algo, overrides)
    if "learning_starts" in params and params["learning_starts"] >= total:
        overrides["learning_starts"] = max(1, total // 4)
    if "n_steps" in params:  # on-policy: a rollout must fit in the budget
        n_envs = int(params.get("n_envs", 1))
        if params["n_steps"] * n_envs > total:
            overrides["n_steps"] = max(2, total // (2 * n_envs))
            if "batch_size" in params:  # one full mini-batch per epoch
                overrides["batch_size"] = overrides["n_steps"] * n_envs
    model = make_agent(c, algo, seed, overrides=overrides)
    callback = _curve_callback(c, seed, every, n_eval, eval_max_steps, total, progress_bar,
                               desc=f"{algorithm_label(algo)} seed {seed}", on_eval=on_eval)
    model.learn(total_timesteps=total, callback=callback)
    model.get_env().close()
    points = callback.points
    curve = {key: np.array([p[key] for p in points], dtype=np.float64) for key in CURVE_KEYS}
    curve["steps"] = curve["steps"].astype(np.int64)
    if csv_path is not None:
        write_csv(_rows(c.case, algo, seed, curve), csv_path, append=True)
    return (curve, model) if return_model else curve


# ----------------------------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------------------------

#: the columns of a results CSV, one row per (algorithm, seed, evaluation point).
CSV_COLUMNS: tuple[str, ...] = ("case", "algo", "seed") + CURVE_KEYS


def _rows(case: int, algo: str, seed: int, curve: Mapping[str, np.ndarray]) -> list[dict]:
    n = len(curve["steps"])
    return [
        {"case": case, "algo": algo, "seed": seed,
         **{k: (int(curve[k][i]) if k == "steps" else float(curve[k][i])) for k in CURVE_KEYS}}
        for i in range(n)
    ]


def write_csv(rows: Iterable[Mapping[str, Any]], path: str | os.PathLike,
              append: bool = False) -> Path:
    """Write result rows (dicts with :data:`CSV_COLUMNS`) to ``path``.

    Floats are written with ``repr`` (read back exactly); keys not in :data:`CSV_COLUMNS` are
    ignored. Missing folders are made.

    Args:
        rows: one dict per (algorithm, seed, evaluation point).
        path: the CSV file.
        append: add to an existing file (the header is written only when the file is new or
            empty) instead of replacing it.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Example:
        >>> import tempfile
        >>> rows = [dict(case=1, algo="DQN", seed=0, steps=s, return_mean=-500.0 + s,
        ...              return_std=0.0, success_rate=s / 100, progress=s / 100,
        ...              episode_length=1000.0, wall_time=s / 10) for s in (0, 50, 100)]
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = write_csv(rows[:2], Path(tmp) / "results" / "case1_curves.csv")
        ...     path = write_csv(rows[2:], path, append=True)
        ...     lines = path.read_text().splitlines()
        >>> lines[0]
        'case,algo,seed,steps,return_mean,return_std,success_rate,progress,episode_length,wall_time'
        >>> lines[-1]
        '1,DQN,0,100,-400.0,0.0,1.0,1.0,1000.0,10.0'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not append or not path.exists() or path.stat().st_size == 0
    with path.open("w" if not append else "a", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS, lineterminator="\n")
        if new:
            writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v)
                             for k, v in row.items() if k in CSV_COLUMNS})
    return path


def read_csv(path: str | os.PathLike) -> dict[int, dict[str, dict[str, np.ndarray]]]:
    """Read a results CSV: ``{case: {algo: stacked curves}}`` (see :func:`stack_curves`).

    Args:
        path: a CSV written by :func:`write_csv` (or :func:`run_case_study`); rows may come
            in any order.

    Returns:
        ``{case: {algo: stacked curves}}``, seeds sorted, each run's points sorted by step.

    Raises:
        ValueError: the file's header is not :data:`CSV_COLUMNS`.

    Example:
        >>> import tempfile
        >>> rows = [dict(case=2, algo="CounterfactualSAC", seed=seed, steps=s,
        ...              return_mean=0.0, return_std=0.0, success_rate=seed * s / 200,
        ...              progress=0.0, episode_length=100.0, wall_time=0.0)
        ...         for seed in (1, 0) for s in (0, 100)]
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     results = read_csv(write_csv(rows, Path(tmp) / "case2_curves.csv"))
        >>> r = results[2]["CounterfactualSAC"]
        >>> r["seeds"].tolist(), r["steps"].tolist(), r["success_rate"].tolist()
        ([0, 1], [0, 100], [[0.0, 0.0], [0.0, 0.5]])
    """
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
            raise ValueError(f"{path}: columns {reader.fieldnames}, expected {list(CSV_COLUMNS)}")
        runs: dict[tuple[int, str, int], list[dict]] = {}
        for row in reader:
            key = (int(row["case"]), row["algo"], int(row["seed"]))
            runs.setdefault(key, []).append(row)
    out: dict[int, dict[str, dict[int, dict[str, np.ndarray]]]] = {}
    for (case, algo, seed), rows in runs.items():
        rows.sort(key=lambda r: int(r["steps"]))
        curve = {k: np.array([float(r[k]) for r in rows]) for k in CURVE_KEYS}
        curve["steps"] = curve["steps"].astype(np.int64)
        out.setdefault(case, {}).setdefault(algo, {})[seed] = curve
    return {case: {algo: stack_curves(by_seed) for algo, by_seed in algos.items()}
            for case, algos in out.items()}


def stack_curves(by_seed: Mapping[int, Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Stack per-seed curves: ``seeds`` (S,), ``steps`` (T,), every other key (S, T).

    Curves of different lengths (a run cut short) are cut to the shortest.

    Args:
        by_seed: ``{seed: curve}`` (curves as :func:`train_one` returns them).

    Returns:
        The stacked curves, seeds sorted; ``steps`` are the first seed's.

    Example:
        >>> import numpy as np
        >>> def curve(n):
        ...     c = {k: np.zeros(n) for k in CURVE_KEYS}
        ...     c["steps"] = np.arange(n) * 50
        ...     return c
        >>> r = stack_curves({1: curve(3), 0: curve(2)})  # seed 1 went one point further
        >>> r["seeds"].tolist(), r["steps"].tolist(), r["success_rate"].shape
        ([0, 1], [0, 50], (2, 2))
    """
    seeds = sorted(by_seed)
    t = min(len(by_seed[s]["steps"]) for s in seeds)
    out: dict[str, np.ndarray] = {"seeds": np.array(seeds, dtype=np.int64),
                                  "steps": np.asarray(by_seed[seeds[0]]["steps"][:t])}
    for k in CURVE_KEYS:
        if k != "steps":
            out[k] = np.stack([np.asarray(by_seed[s][k][:t], dtype=np.float64) for s in seeds])
    return out


_stack = stack_curves


# ----------------------------------------------------------------------------------------------
# Running many, summarising, plotting
# ----------------------------------------------------------------------------------------------


def _worker_init() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def _train_job(job: tuple) -> tuple[str, int, dict[str, np.ndarray]]:
    case, algo, seed, steps, kwargs = job
    return algo, seed, train_one(case, algo, seed, steps, **kwargs)


def run_case_study(
    case: int | str,
    algos: Sequence[str] | None = None,
    seeds: int | Sequence[int] = 5,
    steps: int | None = None,
    out_dir: str | os.PathLike | None = None,
    progress_bar: bool = True,
    *,
    workers: int = 1,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
    eval_max_steps: int | None = None,
    hyperparams: Mapping[str, Mapping[str, Any]] | None = None,
    resume: bool = False,
    plot: bool = True,
) -> dict[str, dict[str, np.ndarray]]:
    """Train every algorithm in ``algos`` (default: all of the case's) for every seed.

    ``seeds`` is a count (seeds ``0 .. seeds-1``) or a list. ``workers > 1`` runs the runs in
    a process pool (spawned, one torch thread each). If ``out_dir`` is given, every finished
    run's rows are appended to ``out_dir/case<N>_curves.csv`` as it finishes (so an
    interrupted study keeps what it finished; with ``resume=True`` runs already in that file
    are not run again, otherwise they are replaced; runs of other algorithms or seeds in the
    file are kept) and the figure ``case<N>_curves.png`` of every run in the file is drawn at
    the end.
    ``hyperparams`` maps a (standard) algorithm name to overrides of :data:`HYPERPARAMS`.

    Args:
        case: the case study's number or name.
        algos: the algorithms to run (default: :attr:`CaseStudy.algos`).
        seeds: a count (seeds ``0 .. seeds-1``) or a list of seeds.
        steps: environment steps per run (default: :func:`default_steps`).
        out_dir: the folder of the CSV and the figure; ``None`` writes nothing.
        progress_bar: show ``tqdm`` bars.
        workers: processes running runs in parallel.
        eval_every, eval_episodes, eval_max_steps: as in :func:`train_one`.
        hyperparams: ``{standard algorithm: overrides}``; a counterfactual agent gets its
            counterpart's.
        resume: keep (and do not rerun) the runs already in ``out_dir``'s CSV; without it
            an existing CSV is replaced.
        plot: draw ``case<N>_curves.png`` (only with ``out_dir``).

    Returns:
        ``{algo: stacked curves}``: ``seeds`` (S,), ``steps`` (T,), and every other
        :data:`CURVE_KEYS` entry as an (S, T) array.

    Raises:
        ValueError: an unknown case or algorithm, or no seeds.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     results = run_case_study(
        ...         "puck-rm", ["DQN", "CounterfactualDQN"], seeds=2, steps=64, out_dir=tmp,
        ...         progress_bar=False, eval_every=32, eval_episodes=1, eval_max_steps=8,
        ...         plot=False)  # the default, plot=True, also draws case1_curves.png
        ...     files = sorted(p.name for p in Path(tmp).iterdir())
        ...     back = read_csv(Path(tmp) / "case1_curves.csv")[1]
        >>> files, list(results)
        (['case1_curves.csv'], ['DQN', 'CounterfactualDQN'])
        >>> r = results["CounterfactualDQN"]
        >>> r["seeds"].tolist(), r["steps"].tolist(), r["success_rate"].shape
        ([0, 1], [0, 32, 64], (2, 3))
        >>> all((back[a][k] == results[a][k]).all() for a in results for k in CURVE_KEYS)
        True
    """
    c = _case(case)
    algos = tuple(c.algos if algos is None else algos)
    for a in algos:
        hyperparams_for(c, a)  # validates the name
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("no seeds to run")
    csv_path = None if out_dir is None else Path(out_dir) / f"case{c.case}_curves.csv"
    done: dict[str, dict[int, dict[str, np.ndarray]]] = {a: {} for a in algos}
    others: dict[str, dict[int, dict[str, np.ndarray]]] = {}  # runs in the file, not ours
    if csv_path is not None and csv_path.exists():
        previous = read_csv(csv_path).get(c.case, {})
        for a, stacked in previous.items():
            for i, s in enumerate(stacked["seeds"]):
                curve = {k: (stacked[k] if k == "steps" else stacked[k][i]) for k in CURVE_KEYS}
                if a in done and int(s) in seed_list:
                    if resume:
                        done[a][int(s)] = curve
                else:
                    others.setdefault(a, {})[int(s)] = curve

    def runs_in_file() -> dict[str, dict[int, dict[str, np.ndarray]]]:
        """The file's runs: the other ones and this call's, in a stable order."""
        order = list(c.algos) + [a for a in {**others, **done} if a not in c.algos]
        return {a: {**others.get(a, {}), **done.get(a, {})} for a in order}

    def write_runs(runs: Mapping[str, Mapping[int, Mapping[str, np.ndarray]]]) -> None:
        write_csv([r for a in runs for s in sorted(runs[a]) for r in
                   _rows(c.case, a, s, runs[a][s])], csv_path)

    if csv_path is not None and csv_path.exists():
        write_runs(runs_in_file())  # the runs this call (re)makes are appended as they finish
    kwargs = dict(eval_every=eval_every, eval_episodes=eval_episodes,
                  eval_max_steps=eval_max_steps)
    jobs = [
        (c.case, a, s, steps,
         {**kwargs, "hyperparams": (hyperparams or {}).get(ALGORITHMS[a])})
        for s in seed_list for a in algos if s not in done[a]
    ]
    from tqdm.auto import tqdm

    outer = tqdm(total=len(jobs), desc=f"case {c.case} runs", unit="run",
                 disable=not progress_bar or not jobs)

    def finish(algo: str, seed: int, curve: dict[str, np.ndarray]) -> None:
        done[algo][seed] = curve
        if csv_path is not None:
            write_csv(_rows(c.case, algo, seed, curve), csv_path, append=True)
        outer.set_postfix(last=f"{algorithm_label(algo)}/{seed}", refresh=False)
        outer.update(1)

    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            job[4]["progress_bar"] = progress_bar
            finish(*_train_job(job))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                 initializer=_worker_init) as pool:
            futures = [pool.submit(_train_job, job) for job in jobs]
            for fut in as_completed(futures):
                finish(*fut.result())
    outer.close()
    results = {a: stack_curves(done[a]) for a in algos if done[a]}
    if csv_path is not None:
        # rewrite in a stable order (algorithm, seed, step), whatever the finishing order;
        # runs of other algorithms or seeds already in the file are kept
        runs = runs_in_file()
        write_runs(runs)
        if plot:
            plot_curves({a: stack_curves(r) for a, r in runs.items() if r}, c,
                        path=csv_path.with_suffix(".png"))
    return results


def summarize(results: Mapping[str, Mapping[str, np.ndarray]], last: int = 1,
              solved_at: float = 0.9) -> dict[str, dict[str, float]]:
    """Performance per algorithm, mean and std over seeds.

    ``success``, ``progress``, ``return``: of the last ``last`` eval points (averaged);
    ``auc``: the area under the success-rate curve divided by the budget (1 = solved from the
    first step; a sample-efficiency summary); ``best``: the highest success rate any eval
    point reached; ``solved``: the fraction of seeds whose final success rate is at least
    ``solved_at``; ``ever_solved``: the fraction of seeds that reached ``solved_at`` at some
    eval point; ``steps_to_solve``: the mean over seeds of the first eval step reaching
    ``solved_at`` (``nan`` if some seed never did).

    Args:
        results: ``{algo: stacked curves}`` (as :func:`run_case_study` or :func:`read_csv`
            give them).
        last: number of final eval points averaged for ``success``, ``progress`` and
            ``return``.
        solved_at: the success rate that counts as solved.

    Returns:
        ``{algo: {name: float}}``: ``seeds``, ``steps`` (the last eval step),
        ``success_mean``/``_std``, ``progress_mean``/``_std``, ``return_mean``/``_std``,
        ``auc_mean``/``_std``, ``best_mean``/``_std``, ``solved``, ``ever_solved``,
        ``steps_to_solve`` and ``wall_time_mean`` (training seconds).

    Example:
        >>> import numpy as np
        >>> def curve(success):
        ...     c = {k: np.zeros(3) for k in CURVE_KEYS}
        ...     c["steps"], c["success_rate"] = np.array([0, 50, 100]), np.array(success)
        ...     return c
        >>> results = {"CounterfactualSAC": stack_curves({0: curve([0.0, 1.0, 0.8]),
        ...                                               1: curve([0.0, 0.0, 1.0])})}
        >>> s = summarize(results)["CounterfactualSAC"]
        >>> round(s["success_mean"], 3), round(s["auc_mean"], 3), s["best_mean"]
        (0.9, 0.475, 1.0)
        >>> s["solved"], s["ever_solved"], s["steps_to_solve"]  # seed 1 solves at the end
        (0.5, 1.0, 75.0)
    """
    out = {}
    for algo, r in results.items():
        succ = r["success_rate"][:, -last:].mean(axis=1)
        prog = r["progress"][:, -last:].mean(axis=1)
        ret = r["return_mean"][:, -last:].mean(axis=1)
        steps = r["steps"].astype(np.float64)
        span = steps[-1] - steps[0]
        auc = (np.trapezoid(r["success_rate"], steps, axis=1) / span if span > 0
               else r["success_rate"][:, -1])
        best = r["success_rate"].max(axis=1)
        reached = r["success_rate"] >= solved_at
        first = [r["steps"][np.argmax(row)] if row.any() else math.nan for row in reached]
        out[algo] = {
            "seeds": float(len(r["seeds"])),
            "steps": float(r["steps"][-1]),
            "success_mean": float(succ.mean()), "success_std": float(succ.std()),
            "progress_mean": float(prog.mean()), "progress_std": float(prog.std()),
            "return_mean": float(ret.mean()), "return_std": float(ret.std()),
            "auc_mean": float(auc.mean()), "auc_std": float(auc.std()),
            "best_mean": float(best.mean()), "best_std": float(best.std()),
            "solved": float((succ >= solved_at).mean()),
            "ever_solved": float(reached.any(axis=1).mean()),
            "steps_to_solve": float(np.mean(first)),
            "wall_time_mean": float(r["wall_time"][:, -1].mean()),
        }
    return out


def summary_table(results: Mapping[str, Mapping[str, np.ndarray]], last: int = 1,
                  solved_at: float = 0.9) -> str:
    """:func:`summarize` as a plain-text table (mean ± std over seeds).

    Args:
        results, last, solved_at: as in :func:`summarize`.

    Returns:
        The table: a header, a rule, one line per algorithm and a legend line.

    Example:
        >>> import numpy as np
        >>> def curve(success):
        ...     c = {k: np.zeros(3) for k in CURVE_KEYS}
        ...     c["steps"], c["success_rate"] = np.array([0, 50, 100]), np.array(success)
        ...     return c
        >>> results = {"CounterfactualSAC": stack_curves({0: curve([0.0, 1.0, 0.8]),
        ...                                               1: curve([0.0, 0.0, 1.0])})}
        >>> table = summary_table(results).splitlines()
        >>> table[0].split()[:6]
        ['algorithm', 'seeds', 'steps', 'final', 'success', 'progress']
        >>> print(table[2])  # doctest: +NORMALIZE_WHITESPACE
        C-SAC        2    100   0.90 ± 0.10 0.00 ± 0.00     0.0 ± 0.0
            0.47 ± 0.22 1.00 ± 0.00  50%  100%       0
    """
    s = summarize(results, last, solved_at)
    head = (f"{'algorithm':<8} {'seeds':>5} {'steps':>6} {'final success':>13} "
            f"{'progress':>11} {'return':>16} {'success AUC':>11} {'best':>11} "
            f"{'solved':>6} {'ever':>5} {'train s':>7}")
    lines = [head, "-" * len(head)]
    for algo, v in s.items():
        lines.append(
            f"{algorithm_label(algo):<8} {int(v['seeds']):>5} {int(v['steps']):>6} "
            f"{v['success_mean']:>6.2f} ± {v['success_std']:<4.2f} "
            f"{v['progress_mean']:>4.2f} ± {v['progress_std']:<4.2f} "
            f"{v['return_mean']:>7.1f} ± {v['return_std']:<6.1f} "
            f"{v['auc_mean']:>4.2f} ± {v['auc_std']:<4.2f} "
            f"{v['best_mean']:>4.2f} ± {v['best_std']:<4.2f} "
            f"{v['solved']:>6.0%} {v['ever_solved']:>5.0%} {v['wall_time_mean']:>7.0f}"
        )
    lines.append(f"(final: the last {'eval point' if last == 1 else f'{last} eval points'}; "
                 f"solved: final success >= {solved_at:g}; ever: some eval point >= "
                 f"{solved_at:g}; mean ± std over seeds)")
    return "\n".join(lines)


_COLOURS = {"DQN": "#1f77b4", "DDPG": "#9467bd", "TD3": "#2ca02c", "SAC": "#1f77b4",
            "A2C": "#7f7f7f", "PPO": "#ff7f0e"}


def plot_curves(results: Mapping[str, Mapping[str, np.ndarray]],
                case: int | str | CaseStudy | None = None,
                path: str | os.PathLike | None = None,
                metrics: Sequence[str] = ("success_rate", "progress", "return_mean"),
                axes: Sequence[Any] | None = None, dpi: float = 110):
    """Mean ± one std over seeds of each algorithm's learning curve, one panel per metric.

    Counterfactual agents are solid lines, their standard counterparts dashed in the same
    colour. Returns the matplotlib ``Figure``; saves it to ``path`` (PNG) if given. Uses no
    pyplot state unless ``axes`` (from pyplot) are passed.

    Args:
        results: ``{algo: stacked curves}``.
        case: the case study, for the figure's title (default: no title).
        path: save the figure there (folders are made).
        metrics: the :data:`CURVE_KEYS` entries to draw, one panel each.
        axes: draw on these axes (one per metric) instead of a new figure.
        dpi: the new figure's resolution.

    Returns:
        The ``matplotlib.figure.Figure``.

    Example:
        >>> import numpy as np
        >>> def curve(success):
        ...     c = {k: np.zeros(3) for k in CURVE_KEYS}
        ...     c["steps"], c["success_rate"] = np.array([0, 50, 100]), np.array(success)
        ...     return c
        >>> results = {algo: stack_curves({0: curve([0.0, 0.5, 1.0]), 1: curve([0, 0, 0.5])})
        ...            for algo in ("DQN", "CounterfactualDQN")}
        >>> fig = plot_curves(results, case=1, metrics=("success_rate", "episode_length"))
        >>> [ax.get_title() for ax in fig.axes]
        ['task success rate', 'episode length']
        >>> [text.get_text() for text in fig.axes[0].get_legend().get_texts()]
        ['DQN (n=2)', 'C-DQN (n=2)']
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    titles = {"success_rate": "task success rate", "progress": "task progress",
              "return_mean": "episode return", "episode_length": "episode length"}
    if axes is None:
        fig = Figure(figsize=(4.6 * len(metrics), 3.6), dpi=dpi, layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    else:
        fig = axes[0].figure
    for ax, metric in zip(axes, metrics):
        for algo, r in results.items():
            base = ALGORITHMS.get(algo, algo)
            counterfactual = algo != base
            colour = _COLOURS.get(base)
            x = r["steps"]
            y = r[metric]
            mean, std = y.mean(axis=0), y.std(axis=0)
            low, high = mean - std, mean + std
            if metric in ("success_rate", "progress"):  # rates: the band stays in [0, 1]
                low, high = np.clip(low, 0, 1), np.clip(high, 0, 1)
            label = f"{algorithm_label(algo)} (n={y.shape[0]})"
            ax.plot(x, mean, color=colour, lw=2 if counterfactual else 1.5,
                    ls="-" if counterfactual or base in ("A2C", "PPO") else "--", label=label)
            ax.fill_between(x, low, high, color=colour, alpha=0.15, lw=0)
        ax.set_xlabel("environment steps")
        ax.set_title(titles.get(metric, metric))
        ax.grid(alpha=0.3)
        if metric in ("success_rate", "progress"):
            ax.set_ylim(-0.03, 1.03)
    axes[0].legend(fontsize=8, loc="best")
    if case is not None:
        fig.suptitle(_case(case).title + " — greedy evaluation, mean ± 1 std over seeds",
                     fontsize=10)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
    return fig
