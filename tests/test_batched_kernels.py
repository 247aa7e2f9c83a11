"""The batched agents' compiled kernels (crm.agents._jit, kernels="numba") against their numpy
path (kernels="numpy"): the same runs bit for bit -- rewards, episodes and every table --
for every learner, shaped and unshaped, multi-task and single-task, by steps and by
episodes; the compiled env step (crm.vector._jit) gives the numpy step's transitions; and
the choice of kernels: "auto" without numba is numpy, an explicit "numba"
without it names the extra to install."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from crm.agents.batched import (
    BatchedCounterfactualQLearningAgent,
    BatchedQLearningAgent,
    select_kernels,
)
from crm.agents.batched_hrm import BatchedHRMAgent
from crm.errors import MissingExtraError
from crm.shaping import PotentialShaping
from gridworlds.batched import (
    make_craft_multitask_vector,
    make_craft_vector,
    make_letter_vector,
    make_office_vector,
)

AGENTS = {"ql": BatchedQLearningAgent, "crm": BatchedCounterfactualQLearningAgent,
          "hrm": BatchedHRMAgent}
WORLDS = {
    "office-multitask": lambda n: make_office_vector(n, "CoffeeMail"),
    "office-single": lambda n: make_office_vector(n, "Coffee"),
    "craft-multitask": lambda n: make_craft_multitask_vector(
        n, map_id=[1 + r % 3 for r in range(n)], max_steps=200),
    "craft-single": lambda n: make_craft_vector(n, "Gem", map_id=[1 + r % 3 for r in range(n)],
                                                max_steps=200),
    "letter-count": lambda n: make_letter_vector(n, "count", max_steps=60),  # counters
}


def tables(agent):
    return [agent.q] + ([agent.controller, agent.policies] if hasattr(agent, "policies")
                        else [])


def train(family, world, kernels, episodes=None, **kwargs):
    n = 6
    env = WORLDS[world](n)
    potential = PotentialShaping.from_machine(env.machine, 0.9)
    shaping = [potential if r % 2 else None for r in range(n)]  # every other run shaped
    agent = AGENTS[family](env, seeds=range(10, 10 + n), shaping=shaping, kernels=kernels,
                           initial_q=1.0, **kwargs)
    agent.histories = []
    if episodes:
        agent.learn(total_episodes=episodes)
        agent.histories.append(agent.history)
        agent.learn(total_episodes=episodes, record_rewards=False)
    else:
        agent.learn(total_timesteps=800)
        agent.histories.append(agent.history)
        # a second call goes on from the first; without rewards (the JAIR runs' setting)
        agent.learn(total_timesteps=300, record_rewards=False)
    agent.histories.append(agent.history)
    return agent


def assert_same(a, b):
    assert (a.kernels, b.kernels) == ("numpy", "numba")
    for x, y in zip(tables(a), tables(b)):
        assert np.array_equal(x, y)
    for ha, hb in zip(a.histories, b.histories, strict=True):
        for name in ("rewards", "task_rewards", "episode_run", "episode_end",
                     "episode_return", "episode_unshaped_return", "episode_length",
                     "run_steps"):
            x, y = getattr(ha, name), getattr(hb, name)
            assert (x is None and y is None) or np.array_equal(x, y), name
    assert a.histories[-1].rewards is None and len(a.histories[-1].episode_run)
    assert np.array_equal(a.evaluate(2, seed=0).episode_length,
                          b.evaluate(2, seed=0).episode_length)


@pytest.mark.parametrize(("family", "world"), [
    (f, w) for f in AGENTS for w in WORLDS
    if not (f == "hrm" and w == "letter-count")])  # HRM: reward machines only
def test_numba_kernels_give_the_numpy_runs(family, world):
    pytest.importorskip("numba")
    kwargs = {"shape_options": True} if family == "hrm" else {}
    assert_same(train(family, world, "numpy", **kwargs),
                train(family, world, "numba", **kwargs))


@pytest.mark.parametrize("family", list(AGENTS))
def test_numba_kernels_by_episodes_and_without_option_shaping(family):
    pytest.importorskip("numba")
    # total_episodes: runs that are done wait (the kernels' inactive runs)
    assert_same(train(family, "office-multitask", "numpy", episodes=3),
                train(family, "office-multitask", "numba", episodes=3))
    if family == "hrm":
        assert_same(train(family, "craft-multitask", "numpy", failure_options=True),
                    train(family, "craft-multitask", "numba", failure_options=True))


def test_choosing_the_kernels(monkeypatch):
    env = make_office_vector(2, "Coffee")
    assert BatchedQLearningAgent(env, kernels="numpy").kernels == "numpy"
    assert select_kernels("auto", np.float32) == "numpy"  # numba runs float64 tables only
    with pytest.raises(ValueError, match="kernels must be one of"):
        BatchedQLearningAgent(env, kernels="fast")
    monkeypatch.setitem(sys.modules, "numba", None)  # numba not installed
    assert BatchedHRMAgent(env, kernels="auto").kernels == "numpy"
    with pytest.raises(MissingExtraError, match=r'numba.*pip install "crm-rl\[fast\]"'):
        BatchedCounterfactualQLearningAgent(env, kernels="numba")


def test_numba_refuses_float32_tables():
    pytest.importorskip("numba")
    with pytest.raises(ValueError, match="float64 tables only"):
        BatchedQLearningAgent(make_office_vector(2, "Coffee"), kernels="numba",
                              dtype=np.float32)


@pytest.mark.parametrize("world", ["office-multitask", "craft-multitask", "craft-single"])
def test_the_compiled_env_step_is_the_numpy_step(world):
    pytest.importorskip("numba")
    envs = [WORLDS[world](5), WORLDS[world](5)]
    envs[0].set_kernels("numpy")
    envs[1].set_kernels("numba")
    rng = np.random.default_rng(0)
    for env in envs:
        env.reset(seed=3)
    for step in range(400):
        actions = rng.integers(0, 4, size=5)
        active = None if step % 3 else rng.random(5) < 0.6  # some steps mask copies
        a, b = (env.advance(actions, active) for env in envs)
        for name, x in a._asdict().items():
            y = getattr(b, name)
            assert (x is None and y is None) or np.array_equal(x, y), (step, name)
        assert np.array_equal(envs[0].world.states, envs[1].world.states)
        assert np.array_equal(envs[0].machine_index, envs[1].machine_index)
        assert np.array_equal(envs[0].episode_steps, envs[1].episode_steps)
    assert (envs[0].kernels, envs[1].kernels) == ("numpy", "numba")
    obs = [env.step(np.ones(5, dtype=np.int64))[0] for env in envs]  # Gymnasium's step too
    assert np.array_equal(*obs)
    with pytest.raises(ValueError, match="outside"):  # the numpy path's errors
        envs[1].advance(np.full(5, 7))
