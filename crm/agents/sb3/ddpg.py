"""``CounterfactualDDPG``: SB3's DDPG, also learning from counterfactual experience."""

from stable_baselines3 import DDPG

from crm.agents.sb3._counterfactual import CounterfactualMixin


class CounterfactualDDPG(CounterfactualMixin, DDPG):
    """Drop-in replacement of :class:`stable_baselines3.DDPG` for cross-product envs.

    Same constructor, ``learn``, ``save``/``load``, callbacks and ``progress_bar``; each
    step also stores the transition as seen from every other machine configuration.
    Wrappers between the agent and the cross-product that change observations or rewards
    are refused when the agent is built (see :mod:`crm.wrappers`); scale rewards with
    :class:`crm.wrappers.ScaleReward`.

    Starter hyper-parameters: SB3's defaults are tuned for long runs. The settings of the
    PuckWorld counting case study (``crm run puck-crm``, 50 000 steps, 4 envs in a
    ``DummyVecEnv``) are a tested start on a small task with sparse machine rewards::

        env = DummyVecEnv([lambda: Monitor(ScaleReward(make_env(), 0.1))] * 4)
        CounterfactualDDPG("MlpPolicy", env, learning_rate=1e-3, learning_starts=5_000,
            batch_size=256, train_freq=1, gradient_steps=1, gamma=0.99,
            action_noise=NormalActionNoise(np.zeros(2), 0.3 * np.ones(2)),
            policy_kwargs=dict(net_arch=[256, 256]))

    With them C-DDPG ended at 0.96 ± 0.05 greedy success over 5 seeds, DDPG at 0.00
    (``notebooks/results/README.md``).

    >>> import gymnasium as gym, gridworlds
    >>> env = gym.make("gridworlds/PuckWorldContinuous-Count-v0")
    >>> agent = CounterfactualDDPG("MlpPolicy", env, learning_starts=16, batch_size=16, seed=0)
    >>> _ = agent.learn(total_timesteps=32)
    >>> agent.replay_buffer.counterfactual_rows_added > 0
    True
    """


__all__ = ["CounterfactualDDPG"]
