"""``CounterfactualDQN``: SB3's DQN, also learning from counterfactual experience."""

from stable_baselines3 import DQN

from crm.agents.sb3._counterfactual import CounterfactualMixin


class CounterfactualDQN(CounterfactualMixin, DQN):
    """Drop-in replacement of :class:`stable_baselines3.DQN` for cross-product envs.

    Same constructor, ``learn``, ``save``/``load``, callbacks and ``progress_bar``; each
    step also stores the transition as seen from every other machine configuration.
    Wrappers between the agent and the cross-product that change observations or rewards
    are refused when the agent is built (see :mod:`crm.wrappers`); scale rewards with
    :class:`crm.wrappers.ScaleReward`.

    Starter hyper-parameters: SB3's DQN defaults are tuned for long Atari runs (a target
    update every 10 000 steps, exploration over the first 10% of the budget, one gradient
    step per 4 transitions); on a small task with a sparse machine reward they may learn
    nothing. A start that works there::

        CounterfactualDQN("MlpPolicy", env, learning_rate=1e-3, target_update_interval=250,
                          exploration_fraction=0.3, train_freq=1, learning_starts=1000,
                          batch_size=64)

    On LetterWorld's "see B, then C" (``gridworlds/Letter-BC-v0``: reward 1 on completion,
    0 otherwise, 100-step episodes) these settings solved the task in 3 of 3 seeds within
    30 000 steps (greedy success 1.0, about 7 steps an episode), SB3's defaults in none
    (``benchmarks/bench_starter_dqn.py``). The PuckWorld case study's settings are in
    ``crm.experiments.agents.HYPERPARAMS``.

    >>> import gymnasium as gym, gridworlds
    >>> env = gym.make("gridworlds/Letter-Sequence-v0")
    >>> agent = CounterfactualDQN("MlpPolicy", env, learning_starts=16, batch_size=16, seed=0)
    >>> _ = agent.learn(total_timesteps=32)
    >>> agent.replay_buffer.counterfactual_rows_added > 0
    True
    """


__all__ = ["CounterfactualDQN"]
