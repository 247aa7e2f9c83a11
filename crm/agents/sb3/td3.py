"""``CounterfactualTD3``: SB3's TD3, also learning from counterfactual experience."""

from stable_baselines3 import TD3

from crm.agents.sb3._counterfactual import CounterfactualMixin, CounterfactualReplayBuffer


class CounterfactualTD3(CounterfactualMixin, TD3):
    """Drop-in replacement of :class:`stable_baselines3.TD3` for cross-product envs.

    Same constructor, ``learn``, ``save``/``load``, callbacks and ``progress_bar``; each
    step also stores the transition as seen from every other machine configuration.

    >>> import gymnasium as gym, gridworlds
    >>> env = gym.make("gridworlds/PuckWorldContinuous-Count-v0")
    >>> agent = CounterfactualTD3("MlpPolicy", env, learning_starts=16, batch_size=16, seed=0)
    >>> _ = agent.learn(total_timesteps=32)
    >>> agent.replay_buffer.counterfactual_rows_added > 0
    True
    """


__all__ = ["CounterfactualTD3", "CounterfactualReplayBuffer"]
