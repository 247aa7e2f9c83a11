"""crm.wrappers: which wrappers keep counterfactual rows consistent, and ScaleReward."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import make_corridor_cp, make_slider_cp

from crm.errors import CRMError
from crm.wrappers import (
    ScaleReward,
    counterfactual_wrapper_problem,
    is_passive,
    keeps_counterfactual_rows,
)


class Renamed(gym.Wrapper):  # adds a method, overrides nothing a step returns
    def describe(self):
        return "renamed"


class SubclassedTimeLimit(gym.wrappers.TimeLimit):  # may do anything in step: not trusted
    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward + 1, terminated, truncated, info


class Declares(gym.Wrapper):
    transforms_counterfactual_rows = True


class Records(gym.Wrapper):  # overrides step, but only reads it, and says so
    observes_only = True

    def step(self, action):
        self.last = self.env.step(action)
        return self.last


# name: (wrap, keeps rows, keeps rows for a learner that ignores declarations, passive)
WRAPPERS = {
    "TimeLimit": (lambda e: gym.wrappers.TimeLimit(e, 10), True, True, True),
    "OrderEnforcing": (gym.wrappers.OrderEnforcing, True, True, True),
    "RecordEpisodeStatistics": (gym.wrappers.RecordEpisodeStatistics, True, True, True),
    "Renamed": (Renamed, True, True, True),
    "RescaleAction": (lambda e: gym.wrappers.RescaleAction(make_slider_cp(), -1, 1), True, True,
                      False),
    "Declares": (Declares, True, False, True),
    "Records": (Records, True, True, True),
    "ScaleReward": (lambda e: ScaleReward(e, 2.0), True, False, False),
    "TransformReward": (lambda e: gym.wrappers.TransformReward(e, lambda r: r), False, False,
                        False),
    "NormalizeObservation": (gym.wrappers.NormalizeObservation, False, False, False),
    "SubclassedTimeLimit": (lambda e: SubclassedTimeLimit(e, 10), False, False, False),
}


@pytest.mark.parametrize("name", list(WRAPPERS))
def test_wrapper_classification(name):
    wrap, keeps, keeps_undeclared, passive = WRAPPERS[name]
    wrapper = wrap(make_corridor_cp())
    assert keeps_counterfactual_rows(wrapper) == keeps
    assert keeps_counterfactual_rows(wrapper, declared=False) == keeps_undeclared
    assert is_passive(wrapper) == passive


@pytest.mark.parametrize("name", [n for n in WRAPPERS if n != "RescaleAction"])
def test_the_problem_of_a_chain_is_its_first_offending_wrapper(name):
    wrap, keeps, _, _ = WRAPPERS[name]
    assert (counterfactual_wrapper_problem(wrap(make_corridor_cp())) is None) == keeps


def test_the_outermost_offender_is_named_and_spaces_are_compared():
    env = gym.wrappers.RecordEpisodeStatistics(
        gym.wrappers.TransformReward(make_corridor_cp(), lambda r: r))
    assert counterfactual_wrapper_problem(env) == "TransformReward"
    assert counterfactual_wrapper_problem(make_corridor_cp()) is None

    class Reshaped(gym.Wrapper):  # changes the space without overriding step or reset
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = gym.spaces.Box(-1, 1, (3,))

    assert counterfactual_wrapper_problem(Reshaped(make_corridor_cp())) == "<the observation space>"


def test_scale_reward_scales_the_reward_and_the_rows_and_keeps_them_read_only():
    inner = make_corridor_cp()
    env = ScaleReward(inner, -3.0)
    inner.set_counterfactual_info()
    twin = make_corridor_cp()
    twin.set_counterfactual_info()
    env.reset(seed=4)
    twin.reset(seed=4)
    for action in [0, 0, 0, 1, 2, 1]:
        _, reward, *_, info = env.step(action)
        _, twin_reward, *_, twin_info = twin.step(action)
        assert reward == pytest.approx(-3.0 * twin_reward)
        rows, twin_rows = info["counterfactual"], twin_info["counterfactual"]
        np.testing.assert_allclose(rows.rewards, -3.0 * twin_rows.rewards)
        np.testing.assert_array_equal(rows.obs, twin_rows.obs)
        np.testing.assert_array_equal(rows.dones, twin_rows.dones)
        assert not rows.rewards.flags.writeable


@pytest.mark.parametrize("scale", [float("nan"), float("inf"), "2", True, None])
def test_scale_reward_needs_a_finite_number(scale):
    with pytest.raises(CRMError, match="scale must be a finite number"):
        ScaleReward(make_corridor_cp(), scale)
