"""Wrappers between an agent and a cross-product, and which of them counterfactual agents accept.

A counterfactual agent stores, with every real transition, the same transition seen from the
other machine configurations. The cross-product computes those rows itself, *inside* any
wrapper around it: a wrapper that changes the observations or rewards the agent sees would
change the real rows only, and the replay buffer would silently mix two scales. So
counterfactual agents check the wrapper chain when they are built and refuse such wrappers.

Accepted are wrappers that change neither observations nor rewards (``TimeLimit``,
``OrderEnforcing``, ``PassiveEnvChecker``, ``RecordEpisodeStatistics``, ``RecordVideo``,
SB3's ``Monitor``, action wrappers such as ``RescaleAction``, any wrapper that overrides
neither ``step`` nor ``reset``, and any that declares ``observes_only = True``: it promises
to pass every step and reset through unchanged, only reading them -- a recorder, a logger),
and wrappers that declare
``transforms_counterfactual_rows = True``: they promise to transform the step's
``info["counterfactual"]`` rows (a :class:`~crm.crossproduct.CounterfactualRows`) exactly as
they transform the real transition. :class:`ScaleReward` is one.

>>> import gymnasium as gym
>>> from gridworlds.letter import make_letter_task
>>> env = make_letter_task("bc")
>>> print(counterfactual_wrapper_problem(gym.wrappers.RecordEpisodeStatistics(env)))
None
>>> counterfactual_wrapper_problem(gym.wrappers.TransformReward(env, lambda r: 10 * r))
'TransformReward'
>>> print(counterfactual_wrapper_problem(ScaleReward(env, 10.0)))
None
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from crm.automaton.checks import is_real
from crm.errors import CRMError

__all__ = [
    "ScaleReward",
    "counterfactual_wrapper_problem",
    "is_passive",
    "keeps_counterfactual_rows",
]

# wrappers that change neither observations nor rewards, by qualified class name (exact
# classes: a subclass may override step)
_PASSIVE = frozenset({
    "gymnasium.wrappers.common.TimeLimit",
    "gymnasium.wrappers.common.OrderEnforcing",
    "gymnasium.wrappers.common.PassiveEnvChecker",
    "gymnasium.wrappers.common.RecordEpisodeStatistics",
    "gymnasium.wrappers.rendering.RecordVideo",
    "gymnasium.wrappers.rendering.HumanRendering",
    "gymnasium.wrappers.rendering.RenderCollection",
    "stable_baselines3.common.monitor.Monitor",
})


# Compatibility shim, to be removed: the case studies' private reward-scaling wrapper
# transforms info["counterfactual"] as ScaleReward does but predates the
# transforms_counterfactual_rows declaration. Delete this entry once the experiments code
# uses crm.wrappers.ScaleReward.
def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def keeps_counterfactual_rows(wrapper: gym.Wrapper, declared: bool = True) -> bool:
    """Whether a wrapper keeps a cross-product's counterfactual rows consistent with its steps.

    Args:
        wrapper: a Gymnasium wrapper.
        declared: whether a wrapper that declares ``transforms_counterfactual_rows = True``
            counts (it does for agents that read ``info["counterfactual"]``, the SB3 agents;
            not for the tabular one, which computes its rows from the cross-product).

    Returns:
        ``True`` for wrappers that change neither observations nor rewards (see the module
        docstring) and, if ``declared``, for those that transform the rows themselves.

    Example:
        >>> import gymnasium as gym
        >>> from gridworlds.letter import make_letter_task
        >>> env = make_letter_task("bc")
        >>> keeps_counterfactual_rows(gym.wrappers.TimeLimit(env, 50))
        True
        >>> keeps_counterfactual_rows(gym.wrappers.NormalizeObservation(env))
        False
        >>> keeps_counterfactual_rows(ScaleReward(env, 2.0)), keeps_counterfactual_rows(
        ...     ScaleReward(env, 2.0), declared=False)
        (True, False)
    """
    cls = type(wrapper)
    if getattr(cls, "transforms_counterfactual_rows", False):
        return bool(declared)
    if isinstance(wrapper, gym.ActionWrapper):  # the action only: rows use the same action
        return cls.step is gym.ActionWrapper.step and cls.reset is gym.Wrapper.reset
    return is_passive(wrapper)


def is_passive(wrapper: gym.Wrapper) -> bool:
    """Whether a wrapper leaves observations, rewards, actions and dynamics alone.

    True for Gymnasium's ``TimeLimit``, ``OrderEnforcing``, ``PassiveEnvChecker``,
    ``RecordEpisodeStatistics`` and rendering wrappers, SB3's ``Monitor`` (exactly these
    classes), any wrapper that overrides neither ``step`` nor ``reset``, and any whose class
    declares ``observes_only = True`` (a recorder of one's own: it promises to return what
    the env returns, unchanged). (``TimeLimit`` only truncates: :func:`crm.solve.solve`
    reads its limit.)

    Example:
        >>> import gymnasium as gym
        >>> env = gym.make("FrozenLake-v1")           # TimeLimit, OrderEnforcing, ...
        >>> is_passive(env), is_passive(gym.wrappers.ClipAction(gym.make("Pendulum-v1")))
        (True, False)
        >>> class CountSteps(gym.Wrapper):
        ...     observes_only = True                  # reads the steps, changes nothing
        ...     def step(self, action):
        ...         self.n = getattr(self, "n", 0) + 1
        ...         return self.env.step(action)
        >>> is_passive(CountSteps(env))
        True
    """
    cls = type(wrapper)
    if _name(cls) in _PASSIVE or getattr(cls, "observes_only", False) is True:
        return True
    return cls.step is gym.Wrapper.step and cls.reset is gym.Wrapper.reset


def counterfactual_wrapper_problem(env: gym.Env, declared: bool = True) -> str | None:
    """The first wrapper between ``env`` and its cross-product that would corrupt counterfactual
    rows, by class name; ``None`` if there is none.

    Walks the wrapper chain from ``env`` inwards to the :class:`~crm.crossproduct.CrossProduct`.
    Besides the wrappers themselves (see :func:`keeps_counterfactual_rows`), the outer
    observation space must be the cross-product's.

    Args:
        env: a cross-product, or a wrapper of one.
        declared: as for :func:`keeps_counterfactual_rows`.

    Returns:
        the wrapper's class name, or ``"<the observation space>"`` when only the spaces
        differ, or ``None``.

    Example:
        >>> import gymnasium as gym
        >>> from gridworlds.letter import make_letter_task
        >>> stacked = gym.wrappers.FlattenObservation(
        ...     gym.wrappers.FrameStackObservation(make_letter_task("bc"), 2))
        >>> counterfactual_wrapper_problem(stacked)      # the outermost offender first
        'FlattenObservation'
    """
    from crm.crossproduct import CrossProduct

    inner = env
    while isinstance(inner, gym.Wrapper):
        if not keeps_counterfactual_rows(inner, declared):
            return type(inner).__name__
        inner = inner.env
    if not isinstance(inner, CrossProduct):
        return None  # not a cross-product: the agents say so themselves
    if env is not inner and env.observation_space != inner.observation_space:
        return "<the observation space>"
    return None


class ScaleReward(gym.Wrapper):
    """Multiply the rewards by a constant: the real one and the counterfactual rows' alike.

    Reward scaling is the one reward transformation that counterfactual SB3 agents often
    need (sparse machine rewards of 1 against critics that like larger ones). Unlike
    Gymnasium's ``TransformReward``, this wrapper also scales the step's
    ``info["counterfactual"]`` rows, and declares it with
    ``transforms_counterfactual_rows = True``, so counterfactual agents accept it.

    Args:
        env: a cross-product, or a wrapper of one.
        scale: the factor, a finite number.

    Raises:
        CRMError: ``scale`` is not a finite number.

    Example:
        >>> from gridworlds.letter import make_letter_task
        >>> env = ScaleReward(make_letter_task("sequence"), 10.0)
        >>> env.unwrapped.set_counterfactual_info()
        >>> _ = env.reset(seed=0)
        >>> _, reward, *_, info = env.step(1)        # a step to the left: -0.01, scaled
        >>> round(reward, 6), info["counterfactual"].rewards.round(6).tolist()
        (-0.1, [-0.1, -0.1])
    """

    transforms_counterfactual_rows: ClassVar[bool] = True

    def __init__(self, env: gym.Env, scale: float) -> None:
        if not is_real(scale) or not math.isfinite(
            scale
        ):
            raise CRMError(f"scale must be a finite number, got {scale!r}")
        super().__init__(env)
        self.scale = float(scale)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the env; scale its reward and the rewards of its counterfactual rows."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        rows = info.get("counterfactual")
        if rows is not None:
            rewards = np.multiply(rows.rewards, self.scale)
            rewards.flags.writeable = False
            info = {**info, "counterfactual": rows._replace(rewards=rewards)}
        return obs, float(reward) * self.scale, terminated, truncated, info
