"""Small ground envs and machines shared by the core tests."""

from __future__ import annotations

from enum import Enum, auto

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crm.automaton import CountingRewardMachine, RewardMachine
from crm.label import LabellingFunction


class Corridor(gym.Env):
    """Positions 0..n-1; actions 0=left, 1=right, 2=stay; a move slips (stays) w.p. ``slip``."""

    metadata = {"render_modes": ["ansi"]}

    def __init__(self, n: int = 7, slip: float = 0.2, render_mode=None, terminal_at=None):
        self.n, self.slip, self.render_mode, self.terminal_at = n, slip, render_mode, terminal_at
        self.observation_space = spaces.Box(0, n - 1, shape=(1,), dtype=np.int64)
        self.action_space = spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = int(self.np_random.integers(self.n)) if (options or {}).get("random") else self.n // 2
        return np.array([self.pos]), {"start": self.pos}

    def step(self, action):
        if self.np_random.random() >= self.slip:
            self.pos = int(np.clip(self.pos + (-1, 1, 0)[int(action)], 0, self.n - 1))
        terminated = self.terminal_at is not None and self.pos == self.terminal_at
        return np.array([self.pos]), 0.5, terminated, False, {"pos": self.pos}

    def render(self):
        return "".join("x" if i == self.pos else "." for i in range(self.n))


class CorridorEvent(Enum):
    LEFT_END = auto()
    RIGHT_END = auto()
    MIDDLE = auto()


class CorridorLF(LabellingFunction):
    @event
    def left(self, s, a, s_prime) -> CorridorEvent | None:
        return CorridorEvent.LEFT_END if s_prime[0] == 0 else None

    @event
    def right(self, s, a, s_prime) -> CorridorEvent | None:
        return CorridorEvent.RIGHT_END if s_prime[0] == 6 else None

    @event
    def middle(self, s, a, s_prime) -> CorridorEvent | None:
        return CorridorEvent.MIDDLE if s_prime[0] == 3 else None


def distance_to_left(s, a, s_prime) -> float:
    return -float(s_prime[0]) / 10


class LeftThenRight(RewardMachine):
    """Visit the left end, then the right end."""

    def _get_state_transitions(self):
        return {
            0: {"LEFT_END": 1, "NOT LEFT_END": 0},
            1: {"RIGHT_END": -1, "NOT RIGHT_END": 1},
        }

    def _get_reward_transitions(self):
        return {
            0: {"LEFT_END": 1, "NOT LEFT_END": distance_to_left},
            1: {"RIGHT_END": 10, "NOT RIGHT_END": -0.1},
        }


class BounceCount(CountingRewardMachine):
    """Touch the left end ``n`` times (counter counts down), then reach the right end."""

    c_0 = (2,)

    def _get_state_transitions(self):
        return {
            0: {"LEFT_END / (NZ)": 0, "LEFT_END / (Z)": 1, "/ (-)": 0},
            1: {"RIGHT_END / (-)": -1, "/ (-)": 1},
        }

    def _get_counter_updates(self):
        return {
            0: {"LEFT_END / (NZ)": (-1,), "LEFT_END / (Z)": (0,), "/ (-)": (0,)},
            1: {"RIGHT_END / (-)": (0,), "/ (-)": (0,)},
        }

    def _get_reward_transitions(self):
        return {
            0: {"LEFT_END / (NZ)": 1, "LEFT_END / (Z)": 2, "/ (-)": distance_to_left},
            1: {"RIGHT_END / (-)": 10, "/ (-)": 0},
        }


class Slider(gym.Env):
    """A point on [-1, 1]; the Box action in [-2, 2] moves it by ``0.1 * a`` (so scaling matters)."""

    def __init__(self, max_steps: int = 12):
        self.observation_space = spaces.Box(-1, 1, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-2, 2, shape=(1,), dtype=np.float32)
        self.max_steps = max_steps

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = np.float32(self.np_random.uniform(-0.3, 0.3))
        self.t = 0
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        self.x = np.float32(np.clip(self.x + 0.1 * float(np.asarray(action).reshape(-1)[0]), -1, 1))
        return np.array([self.x], dtype=np.float32), 0.0, False, self.t >= self.max_steps, {}


class SliderLF(LabellingFunction):
    @event
    def left(self, s, a, s_prime) -> CorridorEvent | None:
        return CorridorEvent.LEFT_END if s_prime[0] < -0.2 else None

    @event
    def right(self, s, a, s_prime) -> CorridorEvent | None:
        return CorridorEvent.RIGHT_END if s_prime[0] > 0.2 else None


def action_value(s, a, s_prime) -> float:
    """A reward that is the action itself: shows whether rewards see the env's action."""
    return float(np.asarray(a).reshape(-1)[0])


class LeftRightAction(RewardMachine):
    def _get_state_transitions(self):
        return {0: {"LEFT_END": 1, "NOT LEFT_END": 0}, 1: {"RIGHT_END": 2, "NOT RIGHT_END": 1},
                2: {"LEFT_END": -1, "NOT LEFT_END": 2}}

    def _get_reward_transitions(self):
        return {0: {"LEFT_END": 1, "NOT LEFT_END": action_value},
                1: {"RIGHT_END": 1, "NOT RIGHT_END": action_value},
                2: {"LEFT_END": 5, "NOT LEFT_END": action_value}}


def make_corridor_cp():
    from crm.crossproduct import CrossProduct

    return CrossProduct(Corridor(slip=0.1, terminal_at=None), BounceCount(), CorridorLF(), max_steps=15)


def make_slider_cp():
    from crm.crossproduct import CrossProduct

    return CrossProduct(Slider(), LeftRightAction(), SliderLF())
