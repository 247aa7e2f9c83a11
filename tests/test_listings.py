"""The paper's Listings 1-3, with ``pycrm.`` read as ``crm.``, run unchanged.

Only what the listings leave to the user is filled in: a small ground env with PuckWorld's
observation layout, ``_unpack_obs``/``TARGET_THRESHOLD`` and the navigation rewards.
"""

# --- Listing 1 (imports as printed) ---
from enum import Enum, auto

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# --- Listing 2 / 3 imports ---
from stable_baselines3 import DQN

from crm.automaton import CountingRewardMachine, RewardMachine
from crm.crossproduct import CrossProduct
from crm.label import LabellingFunction


class TinyPuck(gym.Env):
    """Agent moves on a line of targets: obs = agent(2) t1(2) t2(2) t3(2)."""

    def __init__(self):
        self.observation_space = spaces.Box(-1, 1, shape=(8,), dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self.targets = np.array([[-0.6, 0], [0, 0], [0.6, 0]], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.agent = np.array([self.np_random.uniform(-0.2, 0.2), 0], dtype=np.float32)
        return self.observation(), {}

    def observation(self):
        return np.concatenate([self.agent, self.targets.ravel()]).astype(np.float32)

    def step(self, action):
        self.agent[0] = np.clip(self.agent[0] + (-0.1, 0.0, 0.1)[int(action)], -1, 1)
        return self.observation(), 0.0, False, False, {}


# 1. Define high-level events
class PuckWorldEvent(Enum):
    T_1, T_2, T_3 = auto(), auto(), auto()


# 2. Implement the Labelling Function to detect events
class PuckWorldLF(LabellingFunction):
    TARGET_THRESHOLD = 0.15

    def _unpack_obs(self, obs):
        return obs[0:2], obs[2:4], obs[4:6], obs[6:8]

    @event
    def on_track_t1(self, s, a, s_prime) -> PuckWorldEvent | None:
        agent_pos, t1_pos, _, _ = self._unpack_obs(s_prime)
        if np.linalg.norm(agent_pos - t1_pos) < self.TARGET_THRESHOLD:
            return PuckWorldEvent.T_1

    @event
    def on_track_t2(self, s, a, s_prime) -> PuckWorldEvent | None:
        agent_pos, _, t2_pos, _ = self._unpack_obs(s_prime)
        if np.linalg.norm(agent_pos - t2_pos) < self.TARGET_THRESHOLD:
            return PuckWorldEvent.T_2

    @event
    def on_track_t3(self, s, a, s_prime) -> PuckWorldEvent | None:
        agent_pos, _, _, t3_pos = self._unpack_obs(s_prime)
        if np.linalg.norm(agent_pos - t3_pos) < self.TARGET_THRESHOLD:
            return PuckWorldEvent.T_3


class _Navigation:
    def _nav(self, s_prime, i, offset):
        return -float(np.linalg.norm(s_prime[0:2] - s_prime[2 * i: 2 * i + 2])) - offset

    def _nav_to_t1_reward(self, s, a, s_prime):
        return self._nav(s_prime, 1, 10)

    def _nav_to_t2_reward(self, s, a, s_prime):
        return self._nav(s_prime, 2, 5)

    def _nav_to_t3_reward(self, s, a, s_prime):
        return self._nav(s_prime, 3, 0)


# 3. Define the Reward Machine for Case Study 1.
class PuckWorldRM(_Navigation, RewardMachine):
    def _get_state_transitions(self) -> dict:
        return {
            0: {"T_1": 1, "NOT T_1": 0},
            1: {"T_2": 2, "NOT T_2": 1},
            2: {"T_3": -1, "NOT T_3": 2},  # -1 is a terminal state
        }

    def _get_reward_transitions(self) -> dict:
        return {
            0: {"T_1": 10, "NOT T_1": self._nav_to_t1_reward},
            1: {"T_2": 10, "NOT T_2": self._nav_to_t2_reward},
            2: {"T_3": 1000, "NOT T_3": self._nav_to_t3_reward},
        }


# 4. Define the cross-product environment (default observation encoding)
class PuckWorldCP(CrossProduct):
    pass


# Listing 3
class PuckWorldCRM(_Navigation, CountingRewardMachine):
    c_0 = (3, 3)  # "initialized to n" (the listing leaves n to the user)

    def _get_state_transitions(self) -> dict:
        return {
            0: {
                "T_1 / (Z,-)": 1,
                "T_1 / (NZ,-)": 0,
                "NOT T_1 / (-,-)": 0,
            },
            1: {
                "T_2 / (Z,Z)": -1,
                "T_2 / (Z,NZ)": 1,
                "NOT T_2 / (-,-)": 1,
            },
        }

    def _get_counter_updates(self) -> dict:
        return {
            0: {
                "T_1 / (Z,-)": (0, 0),
                "T_1 / (NZ,-)": (-1, 0),
                "NOT T_1 / (-,-)": (0, 0),
            },
            1: {
                "T_2 / (Z,Z)": (0, 0),
                "T_2 / (Z,NZ)": (0, -1),
                "NOT T_2 / (-,-)": (0, 0),
            },
        }

    def _get_reward_transitions(self) -> dict:
        return {
            0: {
                "T_1 / (Z,-)": 10,
                "T_1 / (NZ,-)": 10,
                "NOT T_1 / (-,-)": self._nav_to_t1_reward,
            },
            1: {
                "T_2 / (Z,Z)": 10,
                "T_2 / (Z,NZ)": 10,
                "NOT T_2 / (-,-)": self._nav_to_t2_reward,
            },
        }


def test_listing_1_and_2_cross_product_trains_with_sb3():
    # Listing 2, "Instantiate components" and "Compile into a cross-product environment"
    ground_env = TinyPuck()
    labelling_function = PuckWorldLF()
    reward_machine = PuckWorldRM()
    cross_product_env = PuckWorldCP(
        ground_env=ground_env,
        machine=reward_machine,
        lf=labelling_function,
        max_steps=60,
    )
    # Option 1: Train a standard SB3 agent (does not use counterfactuals)
    agent = DQN("MlpPolicy", env=cross_product_env, learning_starts=50, seed=0)
    agent.learn(total_timesteps=200)

    obs, _ = cross_product_env.reset(seed=0)
    rewards = [cross_product_env.step(0)[1] for _ in range(8)]  # walk left onto T_1
    assert 10.0 in rewards


def test_listing_3_crm_counts_tracked_steps():
    env = PuckWorldCP(ground_env=TinyPuck(), machine=PuckWorldCRM(), lf=PuckWorldLF(),
                      max_steps=200)
    _, info = env.reset(seed=0)
    tracked = []
    for _ in range(100):  # go to T_1 and stay there until its counter is zero, then T_2
        target = env.ground_env.targets[0 if info["machine_state"] == 0 else 1][0]
        x = env.ground_env.agent[0]
        action = 0 if x > target + 0.05 else 2 if x < target - 0.05 else 1
        _, r, term, _, info = env.step(action)
        tracked.append(r == 10)
        if term:
            break
    assert term and info["machine_state"] == -1
    assert sum(tracked) == 8  # n + 1 tracked steps for each target, n = 3
    cf = env.generate_counterfactual_experience(*_transition(env))
    assert len(cf[0]) == len(PuckWorldCRM().counterfactual_configurations()) == 8


def _transition(env):
    s = env.ground_env.observation()
    return s, 1, s
