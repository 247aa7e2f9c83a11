"""``DispatchSubprocVecEnv``: a ``SubprocVecEnv`` whose workers compute counterfactual rows."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
from stable_baselines3.common.vec_env import SubprocVecEnv

from crm.agents.sb3._counterfactual import enable_counterfactuals


class DispatchSubprocVecEnv(SubprocVecEnv):
    """Runs cross-product envs in worker processes, each generating its own counterfactual rows.

    Every worker's env is switched to put its step's counterfactual rows in
    ``info["counterfactual"]`` (see :meth:`crm.crossproduct.CrossProduct.set_counterfactual_info`),
    so the generation runs in parallel, beside the ground step, and only the finished rows
    travel back to the learner. Counterfactual agents switch a plain ``SubprocVecEnv`` on in
    the same way; this class does it at construction, for any agent or loop.

    Args:
        env_fns: callables that each build one cross-product env.
        start_method: as for ``SubprocVecEnv``.

    >>> import gymnasium as gym, gridworlds
    >>> # "gridworlds:" makes each worker import the package that registers the id
    >>> make = lambda: gym.make("gridworlds:gridworlds/Letter-Count-v0")
    >>> envs = DispatchSubprocVecEnv([make] * 2)
    >>> _ = envs.reset()
    >>> _, _, _, infos = envs.step([0, 1])
    >>> [len(info["counterfactual"].rewards) > 0 for info in infos]
    [True, True]
    >>> envs.close()
    """

    def __init__(
        self, env_fns: Sequence[Callable[[], gym.Env]], start_method: str | None = None
    ) -> None:
        super().__init__(list(env_fns), start_method=start_method)
        try:
            enable_counterfactuals(self, type(self).__name__)
        except TypeError:
            self.close()
            raise


__all__ = ["DispatchSubprocVecEnv"]
