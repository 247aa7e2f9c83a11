"""JIRPAgent: a hypothesis machine learnt from rewards and labels while acting."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from crm.agents.jirp import JIRPAgent, Relearn, matching_states
from crm.automaton import RewardMachine, equivalent
from crm.errors import (
    ArgumentError,
    ArgumentTypeError,
    FeedbackError,
    InconsistentTracesError,
    ObservationError,
)
from gridworlds.office import TASKS, OfficeEvent, make_office_task

pytest.importorskip("pysat")

LABELS = [set()] + [{e} for e in OfficeEvent]


def _greedy_successes(agent: JIRPAgent, episodes: int = 5) -> int:
    history = agent.evaluate(episodes, seed=0)
    return int(np.sum((history.returns > 0) & (history.lengths < 1000)))


def test_coffee_hypothesis_is_the_task_and_the_policy_succeeds():
    agent = JIRPAgent(make_office_task("Coffee"), seed=0).learn(total_timesteps=20_000)
    assert equivalent(agent.hypothesis, TASKS["Coffee"](), LABELS)
    assert agent.relearns and agent.relearns[-1].states == 2
    assert _greedy_successes(agent) == 5


def test_predict_tracks_the_hypothesis_state():
    env = make_office_task("Coffee")
    agent = JIRPAgent(env, seed=0).learn(total_timesteps=20_000)
    obs, info = env.reset(seed=0)
    state, done, total, states = None, False, 0.0, set()
    while not done:
        action, state = agent.predict(obs, state, info=info, deterministic=True)
        states.add(state)
        obs, reward, terminated, truncated, info = env.step(action)
        total, done = total + reward, terminated or truncated
    assert total == 1.0 and states == {0, 1}  # went through both hypothesis states


def _run(seed: int) -> JIRPAgent:
    return JIRPAgent(make_office_task("Mail"), seed=seed).learn(total_timesteps=8000)


def test_same_seed_same_run():
    a, b, c = _run(3), _run(3), _run(4)
    fields = [(r.step, r.episode, r.states, r.counterexamples, r.carried) for r in a.relearns]
    assert fields == [(r.step, r.episode, r.states, r.counterexamples, r.carried)
                      for r in b.relearns]
    assert a.hypothesis.to_dict() == b.hypothesis.to_dict()
    assert np.array_equal(a.learner.q, b.learner.q)
    assert np.array_equal(a.history.rewards, b.history.rewards)
    assert a.counterexamples == b.counterexamples
    assert not np.array_equal(a.history.lengths, c.history.lengths)  # the seed matters


def test_matching_states_rule():
    old = RewardMachine(edges=[(0, "O", -1, 1), (0, "NOT O", 0, 0)])
    new = RewardMachine(edges=[(0, "C", 1, 0), (0, "NOT C", 0, 0),
                               (1, "O", -1, 1), (1, "NOT O", 1, 0)])
    assert matching_states(new, old, [set(), {"C"}, {"O"}]) == {1: 0}
    # on labels without C, the new state 0 never moves and never pays: unlike old state 0
    assert matching_states(new, old, [set(), {"O"}]) == {1: 0}
    # on labels without O the old machine never pays, so both new states behave like it
    assert matching_states(new, old, [set(), {"C"}]) == {0: 0, 1: 0}
    assert matching_states(old, new, [set(), {"C"}, {"O"}]) == {0: 1}


def test_q_values_are_carried_over_by_the_rule():
    """At each change of hypothesis: matched states get the old state's Q-values, the
    others start at initial_q."""
    agent = JIRPAgent(make_office_task("Mail"), seed=0, initial_q=0.5)
    carried = fresh = 0
    for _ in range(300):
        old_learner, old_hypothesis = agent.learner, agent.hypothesis
        agent.learn(total_episodes=1)
        if agent.learner is old_learner:
            continue
        new_learner, new_hypothesis = agent.learner, agent.hypothesis
        matches = matching_states(new_hypothesis, old_hypothesis, agent.labels)
        assert agent.relearns[-1].carried == len(matches)
        obs, info = new_learner.env.reset(seed=0)
        for v in new_hypothesis.nonterminal_states:
            _, k_new = new_learner.q_index(obs, {**info, "machine_state": v, "counters": ()})
            rows = new_learner.q[:, k_new]
            if v in matches:
                old_obs, old_info = old_learner.env.reset(seed=0)
                _, k_old = old_learner.q_index(
                    old_obs, {**old_info, "machine_state": matches[v], "counters": ()})
                assert np.array_equal(rows, old_learner.q[:, k_old])
                assert not np.all(rows == 0.5)  # something learnt was carried
                carried += 1
            else:
                assert np.all(rows == 0.5)
                fresh += 1
        if carried and fresh:
            break
    assert carried and fresh, "no relearn both carried and reset Q-values in 300 episodes"


def _first_disagreement(hypothesis, trace):
    """The 1-based step where ``hypothesis`` pays or ends differently from ``trace``."""
    u = hypothesis.u_0
    for t, (label, reward, ended) in enumerate(trace, 1):
        u, _, pay = hypothesis.transition(u, (), label)
        if abs(pay(None, None, None) - reward) > 1e-9 or hypothesis.is_terminal(u) != ended:
            return t
    return None


def test_counterexamples_are_the_episodes_that_contradict_the_hypothesis():
    agent = JIRPAgent(make_office_task("Mail"), seed=2)
    added = 0
    for _ in range(150):
        before, n = agent.hypothesis, len(agent.counterexamples)
        agent.learn(total_episodes=1)
        if len(agent.counterexamples) > n:
            added += 1
            trace = agent.counterexamples[-1]
            # kept up to the first step the old hypothesis got wrong; the new one fits it
            assert _first_disagreement(before, trace) == len(trace)
            assert _first_disagreement(agent.hypothesis, trace) is None
        else:
            assert agent.hypothesis is before
    assert added >= 3
    # once the hypothesis is the task, no episode contradicts it
    done = JIRPAgent(make_office_task("Coffee"), seed=0).learn(total_timesteps=20_000)
    n = len(done.counterexamples)
    done.learn(total_timesteps=5000)
    assert len(done.counterexamples) == n


def test_without_inference_it_is_q_learning_on_the_world():
    agent = JIRPAgent(make_office_task("Coffee"), seed=0, infer=False)
    agent.learn(total_timesteps=3000)
    assert agent.relearns == [] and agent.counterexamples == []
    assert len(agent.hypothesis.nonterminal_states) == 1


def test_relearn_records():
    agent = JIRPAgent(make_office_task("Coffee"), seed=0).learn(total_timesteps=20_000)
    steps = [r.step for r in agent.relearns]
    assert steps == sorted(steps) and all(0 < s <= 20_000 for s in steps)
    assert [r.counterexamples for r in agent.relearns] == list(range(1, len(steps) + 1))
    assert all(isinstance(r, Relearn) for r in agent.relearns)
    assert agent.num_timesteps == 20_000 and agent.history.rewards.size == 20_000


# ----------------------------------------------------------------------------- bad input


def test_non_numeric_reward():
    env = gym.wrappers.TransformReward(make_office_task("Coffee"), lambda r: "one")
    with pytest.raises(FeedbackError, match="must be a finite number"):
        JIRPAgent(env, seed=0).learn(total_timesteps=10)


def test_label_outside_the_events():
    agent = JIRPAgent(make_office_task("Coffee"), events=["COFFEE", "OFFICE"], seed=0)
    with pytest.raises(FeedbackError, match="not one of the agent's events"):
        agent.learn(total_timesteps=5000)


class _EveryOtherEpisodePays(gym.Wrapper):
    """Pays 0.5 on the first step of every second episode: not a function of the labels."""

    episodes = 0

    def reset(self, **kwargs):
        self.episodes += 1
        self.t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        bonus = 0.5 if self.t == 1 and self.episodes % 2 == 0 else 0.0
        return obs, reward + bonus, terminated, truncated, {**info, "events": set()}


def test_inconsistent_rewards():
    agent = JIRPAgent(_EveryOtherEpisodePays(make_office_task("Coffee")), seed=0)
    with pytest.raises(InconsistentTracesError, match="not a function of the labels"):
        agent.learn(total_timesteps=5000)


class _NoEvents(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {}


def test_missing_events():
    agent = JIRPAgent(_NoEvents(make_office_task("Coffee")), seed=0)
    with pytest.raises(FeedbackError, match="no 'events'"):
        agent.learn(total_timesteps=10)


def test_bad_arguments():
    with pytest.raises(ArgumentError, match="max_states"):
        JIRPAgent(make_office_task("Coffee"), max_states=0)
    with pytest.raises(ArgumentError, match="epsilon"):
        JIRPAgent(make_office_task("Coffee"), epsilon=2.0)
    with pytest.raises(ArgumentError, match="pass events="):
        JIRPAgent(gym.make("FrozenLake-v1"))
    with pytest.raises(ArgumentTypeError, match="Discrete action space"):
        JIRPAgent(gym.make("MountainCarContinuous-v0"), events=["A"])
    with pytest.raises(ObservationError, match="obs_to_index"):
        JIRPAgent(gym.make("CartPole-v1"), events=["A"])
    with pytest.raises(ArgumentError, match="total_timesteps"):
        JIRPAgent(make_office_task("Coffee")).learn(total_timesteps=0)
    agent = JIRPAgent(make_office_task("Coffee"))
    obs, _ = make_office_task("Coffee").reset(seed=0)
    with pytest.raises(FeedbackError, match="give the step's info"):
        agent.predict(obs, 0)
