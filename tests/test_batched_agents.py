"""Batched tabular learners (crm.agents.batched, crm.agents.batched_hrm) against the single
agents: the same seed gives the same run, step for step (rewards, episodes, tables, greedy
evaluation), for every learner, with shaping, counters and multi-task machines; a batch's
runs do not depend on each other; and, over independent seeds, the batched learner's
steps-to-0.9 distribution on the office tasks is the single learner's (a two-sample test at
the 1% level)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from crm.agents.batched import (
    BatchedCounterfactualQLearningAgent,
    BatchedQLearningAgent,
    pick_ties,
    row_max,
)
from crm.agents.batched_hrm import BatchedHRMAgent
from crm.agents.hrm import HRMAgent
from crm.agents.tabular import CounterfactualQLearningAgent, QLearningAgent
from crm.errors import CRMError, ObservationError
from crm.shaping import PotentialShaping, shape
from crm.solve import solve
from gridworlds.batched import (
    make_craft_multitask_vector,
    make_letter_vector,
    make_office_vector,
)
from gridworlds.craft import make_craft_multitask
from gridworlds.letter import make_letter_task
from gridworlds.office import make_office_task

PAIRS = [(QLearningAgent, BatchedQLearningAgent),
         (CounterfactualQLearningAgent, BatchedCounterfactualQLearningAgent),
         (HRMAgent, BatchedHRMAgent)]
IDS = ["ql", "cql", "hrm"]
CRAFT = ("Plank", "Gem", "Bed")

WORLDS = {
    "office-coffeemail": (lambda: make_office_task("CoffeeMail"),
                          lambda n: make_office_vector(n, "CoffeeMail")),
    "letter-count": (lambda: make_letter_task("count", max_steps=60),
                     lambda n: make_letter_vector(n, "count", max_steps=60)),
    "craft-multitask": (lambda: make_craft_multitask(map_id=1, tasks=CRAFT, max_steps=60),
                        lambda n: make_craft_multitask_vector(n, map_id=1, tasks=CRAFT,
                                                              max_steps=60)),
}


def assert_same_run(single, batched_history, r):
    mine = batched_history.run(r)
    assert np.array_equal(single.rewards, mine.rewards)
    assert np.array_equal(single.lengths, mine.lengths)
    assert np.array_equal(single.returns, mine.returns)
    assert np.array_equal(single.task_rewards, mine.task_rewards)
    assert np.array_equal(single.task_returns, mine.task_returns)


@pytest.mark.parametrize("world", list(WORLDS))
@pytest.mark.parametrize(("single_cls", "batched_cls"), PAIRS, ids=IDS)
def test_a_batched_run_is_the_single_run_with_its_seed(single_cls, batched_cls, world):
    make_single, make_vec = WORLDS[world]
    if batched_cls is BatchedHRMAgent and world == "letter-count":
        with pytest.raises(TypeError, match="reward machines"):
            batched_cls(make_vec(1))
        return
    seeds = [3, 11, 4]
    shaped = [None, "rs", "rs"]
    steps = 2500 if world != "craft-multitask" else 1200
    env = make_vec(len(seeds))
    potential = PotentialShaping.from_machine(env.machine)
    agent = batched_cls(env, seeds=seeds, shaping=[potential if s else None for s in shaped])
    history = agent.learn(total_timesteps=steps).history
    greedy = agent.evaluate(2, seed=[0, 1, 2], max_steps=150)
    for r, (seed, how) in enumerate(zip(seeds, shaped)):
        env1 = make_single()
        if how:
            shape(env1)
        single = single_cls(env1, seed=seed)
        assert_same_run(single.learn(total_timesteps=steps).history, history, r)
        assert_same_run(single.evaluate(2, seed=r, max_steps=150), greedy, r)
    # the comparison can fail: another seed is another run
    other = single_cls(make_single(), seed=5).learn(total_timesteps=steps).history
    assert not (np.array_equal(other.lengths, history.run(0).lengths)
                and np.array_equal(other.rewards, history.run(0).rewards)
                and world != "craft-multitask")  # craft: every episode times out early on


@pytest.mark.parametrize("world", ["office-coffeemail", "craft-multitask"])
def test_shaped_options_are_the_single_run_and_change_it(world):
    # JAIR's HRM+RS (shape_options=True): each option's rows are shaped with its own start
    # state's potential, on both engines alike
    make_single, make_vec = WORLDS[world]
    seeds, steps = [3, 11], 2000
    env = make_vec(len(seeds))
    potential = PotentialShaping.from_machine(env.machine)
    agent = BatchedHRMAgent(env, seeds=seeds, shaping=[None, potential], shape_options=True)
    history = agent.learn(total_timesteps=steps).history
    for r, seed in enumerate(seeds):
        env1 = make_single()
        if r:
            shape(env1)
        single = HRMAgent(env1, seed=seed, shape_options=True)
        assert_same_run(single.learn(total_timesteps=steps).history, history, r)
    unshaped_options = BatchedHRMAgent(make_vec(len(seeds)), seeds=seeds,
                                       shaping=[None, potential])
    unshaped_options.learn(total_timesteps=steps)
    assert np.array_equal(unshaped_options.policies[0], agent.policies[0])  # no shaping
    assert not np.array_equal(unshaped_options.policies[1], agent.policies[1])


def test_tables_equal_the_single_agents():
    env = make_office_vector(2, "Patrol")
    agent = BatchedCounterfactualQLearningAgent(env, seeds=[7, 8])
    agent.learn(total_timesteps=3000)
    single = CounterfactualQLearningAgent(make_office_task("Patrol"), seed=8)
    single.learn(total_timesteps=3000)
    for k, (u, c) in enumerate(single.configurations):
        column = agent.space.id_of(u, c)
        assert np.array_equal(single.q[:108, k], agent.q[1, :, column])


def test_runs_do_not_depend_on_the_rest_of_the_batch():
    a = BatchedHRMAgent(make_office_vector(4, "CoffeeMail"), seeds=[0, 1, 2, 3])
    b = BatchedHRMAgent(make_office_vector(1, "CoffeeMail"), seeds=[2])
    ha, hb = a.learn(total_timesteps=2000).history, b.learn(total_timesteps=2000).history
    assert np.array_equal(ha.run(2).rewards, hb.run(0).rewards)
    assert np.array_equal(a.policies[2], b.policies[0])
    # and the second learn call goes on from where the first stopped, as the single agent
    single = HRMAgent(make_office_task("CoffeeMail"), seed=2)
    single.learn(total_timesteps=2000)
    assert_same_run(single.learn(total_timesteps=700).history,
                    b.learn(total_timesteps=700).history, 0)


def test_learning_by_episodes_and_histories():
    agent = BatchedQLearningAgent(make_letter_vector(3, "bc"), seeds=0)
    history = agent.learn(total_episodes=4).history
    assert np.bincount(history.episode_run).tolist() == [4, 4, 4]
    for r in range(3):
        single = QLearningAgent(make_letter_task("bc"), seed=r)
        assert_same_run(single.learn(total_episodes=4).history, history, r)
    at, curves = agent.learn(total_timesteps=600).history.curves(every=200)
    assert at.tolist() == [200, 400, 600] and curves.shape == (3, 3)
    with pytest.raises(CRMError, match="record_rewards"):
        agent.learn(total_timesteps=10, record_rewards=False).history.curves()


def test_counters_beyond_the_table_grow_it():
    env = make_letter_vector(2, "count", max_steps=400)
    agent = BatchedQLearningAgent(env, seeds=[0, 1], max_counter=1)
    history = agent.learn(total_timesteps=3000).history
    assert agent.space.max_counter > 1  # it met more A's than the table had room for
    single = QLearningAgent(make_letter_task("count", max_steps=400), seed=1)
    assert_same_run(single.learn(total_timesteps=3000).history, history, 1)
    assert max(c[0] for _, c in single.configurations) > 1


def test_task_rewards_and_returns_are_the_single_runs():
    """Multi-task, shaped and unshaped runs in one batch: ``task_rewards`` / ``task_returns``
    are the task's own rewards, as the single agent's History defines them."""
    seeds, shaped = [2, 5], [False, True]
    env = make_craft_multitask_vector(2, map_id=1, tasks=CRAFT, max_steps=40)
    potential = PotentialShaping.from_machine(env.machine)
    agent = BatchedCounterfactualQLearningAgent(
        env, seeds=seeds, shaping=[potential if s else None for s in shaped])
    history = agent.learn(total_timesteps=1500).history
    assert history.task_rewards.shape == history.rewards.shape == (2, 1500)
    assert history.task_returns is history.episode_unshaped_return
    assert len(set(history.episode_task.tolist())) == len(CRAFT)  # every task met
    for r, (seed, how) in enumerate(zip(seeds, shaped)):
        env1 = make_craft_multitask(map_id=1, tasks=CRAFT, max_steps=40)
        if how:
            shape(env1)
        single = CounterfactualQLearningAgent(env1, seed=seed).learn(
            total_timesteps=1500).history
        mine = history.run(r)
        assert np.array_equal(single.task_rewards, mine.task_rewards)
        assert np.array_equal(single.task_returns, mine.task_returns)
        assert np.array_equal(single.rewards, mine.rewards)
        # shaping changes what the run learns from, not the task's rewards
        assert how == (not np.array_equal(mine.rewards, mine.task_rewards))
    at, task_curve = history.curves(every=500, task=True)
    assert np.allclose(task_curve * 500, history.task_rewards.reshape(2, 3, 500).sum(axis=2))
    # no shaping: the task's rewards are the rewards
    plain = BatchedQLearningAgent(make_office_vector(2, "Coffee")).learn(total_timesteps=50)
    assert plain.history.task_rewards is plain.history.rewards


def test_learn_returns_the_agent_and_the_old_spelling_warns():
    agent = BatchedQLearningAgent(make_office_vector(2, "Coffee"), seeds=[0, 1])
    assert agent.learn(total_timesteps=100) is agent and agent.history.total_steps == 100
    with pytest.warns(DeprecationWarning, match="total_timesteps"):
        history = agent.learn(total_steps=100)
    assert history is agent.history and history.run_steps.tolist() == [100, 100]
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="not both"):
        agent.learn(100, total_steps=100)
    with pytest.warns(DeprecationWarning):  # the old spelling runs the same steps
        old = BatchedQLearningAgent(make_office_vector(2, "Coffee"), seeds=[0, 1]).learn(
            total_steps=300)
    new = BatchedQLearningAgent(make_office_vector(2, "Coffee"), seeds=[0, 1]).learn(
        total_timesteps=300).history
    assert np.array_equal(old.rewards, new.rewards)


def test_helpers_and_errors():
    values = np.array([[1.0, 4.0, 4.0, 0.0], [2.0, 2.0, 2.0, 2.0], [0.0, -1.0, 3.0, 1.0]])
    assert row_max(values).tolist() == [4.0, 2.0, 3.0]
    choice, several = pick_ties(values, row_max(values), np.array([0.7, 0.5, 0.1]))
    assert choice.tolist() == [2, 2, 2] and several.tolist() == [True, True, False]
    with pytest.raises(TypeError, match="VectorCrossProduct"):
        BatchedQLearningAgent(make_office_task("Coffee"))
    with pytest.raises(ValueError, match="one seed per run"):
        BatchedQLearningAgent(make_office_vector(2, "Coffee"), seeds=[1])
    with pytest.raises(ValueError, match="epsilon"):
        BatchedQLearningAgent(make_office_vector(2, "Coffee"), epsilon=2)
    with pytest.raises(ValueError, match="one shaping"):
        BatchedQLearningAgent(make_office_vector(2, "Coffee"), shaping=[None])
    env = make_office_vector(2, "Coffee")
    env.set_reward_shaping(PotentialShaping.from_machine(env.machine))
    with pytest.raises(ValueError, match="not both"):
        BatchedQLearningAgent(env, shaping=[None, None])
    with pytest.raises(ValueError, match="r_max"):
        BatchedHRMAgent(make_office_vector(1, "Coffee"), r_max=-1.0)
    with pytest.raises(ValueError, match="total_timesteps"):
        BatchedQLearningAgent(make_office_vector(1, "Coffee")).learn(total_timesteps=0)

    env = make_office_vector(1, "Coffee")
    env.world.n_states = None
    with pytest.raises(ObservationError, match="tabular"):
        BatchedQLearningAgent(env)


@pytest.mark.slow  # 30 single-run learners: minutes on a loaded 2-core machine
def test_steps_to_09_distributions_agree():
    """30 single runs (seeds 0..29) against 30 batched runs of other seeds (1000..1029) on the
    office coffee task: independent samples of one distribution if the engine is right.
    Runs stop once they reached 0.9. A learning rate of 1 (the world is deterministic) and a
    milder optimism (initial Q 0.5) make that about 4k steps instead of 14k;
    benchmarks/bench_batched.py --agreement runs every office task, both learners, at the
    published settings."""
    task, every, budget, n = "Coffee", 250, 8_000, 30
    hyper = {"learning_rate": 1.0, "initial_q": 0.5}
    optimum = solve(make_office_task(task)).reward_per_step(0.1)
    single = []
    for seed in range(n):
        agent = CounterfactualQLearningAgent(make_office_task(task), seed=seed, **hyper)
        reached, t = np.inf, 0
        while t < budget:
            h = agent.learn(total_timesteps=every).history  # each call: a new episode
            t += every
            if h.rewards.mean() / optimum >= 0.9:
                reached = t
                break
        single.append(reached)
    batched = BatchedCounterfactualQLearningAgent(make_office_vector(n, task),
                                                  seeds=range(1000, 1000 + n), **hyper)
    mine = np.full(n, np.inf)
    t = 0
    while t < budget and np.isinf(mine).any():
        rate = batched.learn(total_timesteps=every).history.rewards.mean(axis=1)
        t += every
        mine = np.where(np.isinf(mine) & (rate / optimum >= 0.9), t, mine)
    single = np.array(single)
    assert np.isfinite(single).all() and np.isfinite(mine).all()
    assert stats.mannwhitneyu(single, mine).pvalue > 0.01
    assert stats.ks_2samp(single, mine).pvalue > 0.01
    # the test has power: the same runs 1000 steps later are told apart
    assert stats.mannwhitneyu(single, mine + 1000).pvalue < 0.01
