"""The agents of the case studies: their settings (:class:`AgentConfig`) and how a model is built.

:data:`HYPERPARAMS` holds one :class:`AgentConfig` per (case, algorithm). A counterfactual agent
and its standard counterpart are tuned with the same search and the same budget
(:mod:`crm.experiments.tune`); where a setting was tuned, the comment beside it names the
study. Settings are sized for a CPU: several training envs in one process, one gradient
step per round of env steps, small networks and batches.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crm.errors import ArgumentError
from crm.experiments.cases import ALGORITHMS, CaseStudy, get_case
from crm.wrappers import ScaleReward

__all__ = [
    "HYPERPARAMS",
    "AgentConfig",
    "agent_config",
    "build_model",
    "make_training_envs",
]


@dataclass(frozen=True)
class AgentConfig:
    """How one algorithm is run: our knobs, and the SB3 constructor's own keyword arguments.

    Example:
        >>> cfg = AgentConfig(n_envs=2, sb3=dict(learning_rate=1e-3))
        >>> cfg.with_overrides({"learning_rate": 3e-4, "n_envs": 4}).sb3["learning_rate"]
        0.0003
        >>> cfg.with_overrides({"n_envs": 4}).n_envs
        4
        >>> AgentConfig.from_dict(cfg.to_dict()) == cfg
        True
    """

    n_envs: int = 1  #: training envs (in one process); SB3's ``train_freq`` counts rounds
    #: multiplies every reward the learner sees, real and counterfactual (evaluation reports
    #: the task's own returns)
    reward_scale: float = 1.0
    #: standard deviation of a ``NormalActionNoise`` (in ``[-1, 1]`` action units), or None
    action_noise_sigma: float | None = None
    sb3: Mapping[str, Any] = field(default_factory=dict)  #: SB3 constructor arguments

    def with_overrides(self, overrides: Mapping[str, Any] | None) -> AgentConfig:
        """A copy with fields or SB3 arguments replaced (keys not naming a field go to
        :attr:`sb3`; ``net_arch`` goes into ``policy_kwargs``)."""
        if not overrides:
            return self
        ours = {f.name for f in dataclasses.fields(self)} - {"sb3"}
        sb3 = _copy(self.sb3)
        changes: dict[str, Any] = {}
        for key, value in overrides.items():
            if key in ours:
                changes[key] = value
            elif key == "net_arch":
                sb3.setdefault("policy_kwargs", {})["net_arch"] = list(value)
            else:
                sb3[key] = value
        return dataclasses.replace(self, sb3=sb3, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON records)."""
        return {"n_envs": self.n_envs, "reward_scale": self.reward_scale,
                "action_noise_sigma": self.action_noise_sigma, "sb3": _copy(self.sb3)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AgentConfig:
        """The inverse of :meth:`to_dict`."""
        return cls(**{**data, "sb3": _copy(data.get("sb3", {}))})


def _copy(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (_copy(v) if isinstance(v, Mapping) else list(v) if isinstance(v, (list, tuple))
                else v) for k, v in d.items()}


def _dqn(**sb3: Any) -> AgentConfig:
    base = dict(learning_rate=5e-4, buffer_size=1_000_000, learning_starts=2_000, batch_size=128,
                gamma=0.99, train_freq=1, gradient_steps=1, target_update_interval=2_000,
                exploration_fraction=0.2, exploration_initial_eps=1.0, exploration_final_eps=0.1,
                policy_kwargs=dict(net_arch=[128, 128]))
    return AgentConfig(n_envs=4, sb3={**base, **sb3})


def _continuous(net: int, noise: float | None, **sb3: Any) -> AgentConfig:
    base = dict(learning_rate=1e-3, buffer_size=1_200_000, learning_starts=5_000,
                batch_size=256, tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1,
                policy_kwargs=dict(net_arch=[net, net]))
    return AgentConfig(n_envs=4, reward_scale=0.1, action_noise_sigma=noise, sb3={**base, **sb3})


#: ``{case: {algorithm: AgentConfig}}``: the settings the committed results ran with. Where
#: a setting was tuned, the study's best trial is named; the search started from ``_dqn`` and
#: ``_continuous`` (case 1's final epsilon 0.1 is the published one). Off-policy buffers count
#: rows and are sized so that no run evicts (a counterfactual run stores one row per machine
#: configuration and step: 3 in case 1, 22 in case 2).
HYPERPARAMS: dict[int, dict[str, AgentConfig]] = {
    1: {
        # Optuna, tuning/puck-rm-DQN.json: trial 3
        "DQN": _dqn(learning_rate=0.0006466422717414558, batch_size=64,
                    target_update_interval=5000, exploration_fraction=0.48364824222546315,
                    gamma=0.99),
        # Optuna, tuning/puck-rm-CounterfactualDQN.json: trial 8
        "CounterfactualDQN": _dqn(learning_rate=0.0007502183431271276, batch_size=128,
                                  target_update_interval=2000,
                                  exploration_fraction=0.08518334864960475, gamma=0.995,
                                  policy_kwargs=dict(net_arch=[256, 256])),
        "A2C": AgentConfig(n_envs=4, sb3=dict(learning_rate=7e-4, n_steps=8, gamma=0.99,
                                              policy_kwargs=dict(net_arch=[128, 128]))),
        "PPO": AgentConfig(n_envs=4, sb3=dict(learning_rate=3e-4, n_steps=512, batch_size=128,
                                              n_epochs=5, gamma=0.99,
                                              policy_kwargs=dict(net_arch=[128, 128]))),
    },
    2: {
        # Optuna, tuning/puck-crm-DDPG.json: trial 0 (trial 0 is the previous settings)
        "DDPG": _continuous(
            256, 0.3, learning_rate=0.001, batch_size=256, tau=0.005, gamma=0.99),
        # Optuna, tuning/puck-crm-CounterfactualDDPG.json: trial 8
        "CounterfactualDDPG": _continuous(
            256, 0.13228636688960618, learning_rate=0.0014710889638559412, batch_size=256,
            tau=0.005, gamma=0.99),
        # Optuna, tuning/puck-crm-TD3.json: trial 12
        "TD3": _continuous(
            256, 0.1881115776853397, learning_rate=0.0006471751990822734, batch_size=128, tau=0.02,
            gamma=0.99),
        # Optuna, tuning/puck-crm-CounterfactualTD3.json: trial 11
        "CounterfactualTD3": _continuous(
            256, 0.4282913037961155, learning_rate=0.00039990979352918485, batch_size=256,
            tau=0.005, gamma=0.99),
        # Optuna, tuning/puck-crm-SAC.json: trial 12
        "SAC": _continuous(
            256, None, learning_rate=0.0026502176910748166, batch_size=128, tau=0.001, gamma=0.98),
        # Optuna, tuning/puck-crm-CounterfactualSAC.json: trial 10
        "CounterfactualSAC": _continuous(
            128, None, learning_rate=0.001937140073654502, batch_size=256, tau=0.02, gamma=0.95),
        "A2C": AgentConfig(n_envs=4, reward_scale=0.1,
                           sb3=dict(learning_rate=7e-4, n_steps=8, gamma=0.99,
                                    policy_kwargs=dict(net_arch=[64, 64]))),
        "PPO": AgentConfig(n_envs=4, reward_scale=0.1,
                           sb3=dict(learning_rate=3e-4, n_steps=256, batch_size=128, n_epochs=5,
                                    gamma=0.99, policy_kwargs=dict(net_arch=[64, 64]))),
    },
}


def agent_config(case: int | str | CaseStudy, algo: str,
                 overrides: Mapping[str, Any] | None = None) -> AgentConfig:
    """The settings ``algo`` runs with on ``case``, with ``overrides`` applied.

    Raises:
        ArgumentError: ``algo`` is not one of the case's algorithms.

    Example:
        >>> agent_config("puck-rm", "CounterfactualDQN").sb3["exploration_final_eps"]
        0.1
        >>> agent_config(2, "SAC", {"batch_size": 64}).sb3["batch_size"]
        64
        >>> agent_config(1, "SAC")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        crm.errors.ArgumentError: 'SAC' is not an algorithm of case study 1 (puck-rm); ...
    """
    c = get_case(case)
    if algo not in c.algos:
        raise ArgumentError(
            f"{algo!r} is not an algorithm of case study {c.case} ({c.name}); "
            f"its algorithms are {', '.join(c.algos)}"
        )
    return HYPERPARAMS[c.case][algo].with_overrides(overrides)


def make_training_envs(case: int | str | CaseStudy, n_envs: int, seed: int,
                       reward_scale: float = 1.0):
    """``n_envs`` training envs of ``case`` in a vec env (each in a ``Monitor``).

    The vec env is a :class:`crm.agents.sb3.vec.ShallowInfoVecEnv`: SB3's ``DummyVecEnv``
    without its deep copy of every step's infos, which the cross-product (a new info dict
    each step, never changed once returned) does not need; what is learnt is the same.
    Env ``i`` is reset with seed ``seed * 1000 + i`` first (then continues its own stream).
    With ``reward_scale != 1`` each env is wrapped in :class:`crm.wrappers.ScaleReward`, which
    scales the real reward and the step's counterfactual rows alike.

    Example:
        >>> venv = make_training_envs("puck-crm", n_envs=2, seed=0)
        >>> venv.num_envs, venv.reset().shape, venv.action_space
        (2, (2, 25), Box(-1.0, 1.0, (2,), float32))
        >>> venv.close()
    """
    from stable_baselines3.common.monitor import Monitor

    from crm.agents.sb3.vec import ShallowInfoVecEnv

    c = get_case(case)

    def make():
        env = c.make_env()
        return Monitor(env if reward_scale == 1.0 else ScaleReward(env, reward_scale))

    venv = ShallowInfoVecEnv([make for _ in range(n_envs)])
    venv.seed(seed * 1000)
    return venv


def _algorithm_class(algo: str) -> type:
    import stable_baselines3

    from crm.agents import sb3 as counterfactual

    if algo.startswith("Counterfactual"):
        return getattr(counterfactual, algo)
    return getattr(stable_baselines3, ALGORITHMS[algo])


def build_model(case: int | str | CaseStudy, algo: str, seed: int,
                config: AgentConfig | None = None, env=None, verbose: int = 0):
    """A fresh SB3 (or counterfactual) model of ``algo`` for ``case``.

    Args:
        case: a :class:`CaseStudy`, its number or its name.
        algo: one of the case's algorithms.
        seed: the model's seed (and, if ``env`` is not given, its envs').
        config: the settings (default: :func:`agent_config`).
        env: the training env; default: :func:`make_training_envs` with the config's
            ``n_envs`` and ``reward_scale``.
        verbose: SB3's verbosity.

    Returns:
        The untrained model (``"MlpPolicy"`` on the CPU).

    Example:
        >>> model = build_model(1, "CounterfactualDQN", seed=0)
        >>> type(model).__name__, type(model.replay_buffer).__name__, model.n_envs
        ('CounterfactualDQN', 'CounterfactualReplayBuffer', 4)
        >>> model = build_model(2, "TD3", seed=0, config=agent_config(2, "TD3", {"n_envs": 1}))
        >>> model.n_envs, type(model.action_noise).__name__
        (1, 'NormalActionNoise')
    """
    c = get_case(case)
    config = agent_config(c, algo) if config is None else config
    if env is None:
        env = make_training_envs(c, config.n_envs, seed, config.reward_scale)
    kwargs = _copy(config.sb3)
    if config.action_noise_sigma is not None:
        from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

        dim = int(np.prod(env.action_space.shape))
        noise = NormalActionNoise(np.zeros(dim), np.full(dim, float(config.action_noise_sigma)))
        kwargs["action_noise"] = (VectorizedActionNoise(noise, env.num_envs)
                                  if env.num_envs > 1 else noise)
    return _algorithm_class(algo)("MlpPolicy", env, seed=seed, device="cpu", verbose=verbose,
                                  **kwargs)
