"""The factored counterfactual replay buffer: the rows, the samples and the learning of the
full-row design, with each ground transition stored once."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from helpers import make_corridor_cp, make_slider_cp
from scipy import stats
from stable_baselines3.common.vec_env import DummyVecEnv

from crm.agents.sb3 import CounterfactualDQN, CounterfactualReplayBuffer, CounterfactualSAC
from crm.crossproduct import CounterfactualRows
from crm.errors import CRMError

torch.set_num_threads(1)

FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def feed(buffers, steps, n_envs, seed=0, max_rows=6, g=3, width=7, record=None,
         real_pair=False, first_id=0):
    """The same random steps into every buffer; each row's reward is its id.

    ``record``: a dict that gets, for every row id, the row as a sample must give it
    (``obs``, ``next_obs``, ``action``, ``done`` with a real row's time-out not terminal)
    and ``group``, the id of its ground transition; ``real_pair``: the rows say the real
    row's machine columns (as a cross-product's do) instead of leaving them to be read
    from the observations.
    """
    rng = np.random.default_rng(seed)
    row_id = first_id
    group = 1 + max((r["group"] for r in (record or {}).values()), default=-1)
    for _ in range(steps):
        real_obs = rng.normal(size=(n_envs, width)).astype(np.float32)
        real_next = rng.normal(size=(n_envs, width)).astype(np.float32)
        real_obs[:, g:] = rng.integers(0, 2, (n_envs, width - g))
        real_next[:, g:] = rng.integers(0, 2, (n_envs, width - g))
        reward = np.arange(row_id, row_id + n_envs, dtype=float)
        row_id += n_envs
        infos, cf = [], []
        for e in range(n_envs):
            k = int(rng.integers(0, max_rows + 1)) if rng.random() < 0.8 else 0
            pair = rng.integers(0, 3, (2, k, width - g)).astype(np.float32)
            rewards = np.arange(row_id, row_id + k, dtype=float)
            row_id += k
            dones = rng.integers(0, 2, k).astype(bool)
            rows = CounterfactualRows.of_batch(
                real_obs[e, :g], real_next[e, :g], pair, rewards, dones,
                np.stack([real_obs[e, g:], real_next[e, g:]]) if real_pair else None)
            infos.append({"counterfactual": rows,
                          "TimeLimit.truncated": bool(rng.random() < 0.1)})
            cf.append((pair, rewards, dones))
        action = rng.integers(0, 4, (n_envs, 1))
        done = rng.integers(0, 2, n_envs).astype(float)
        for buffer in buffers:
            buffer.add(real_obs, real_next, action, reward, done, infos)
        if record is not None:
            for e in range(n_envs):
                timeout = infos[e]["TimeLimit.truncated"]
                record[reward[e]] = dict(obs=real_obs[e], next_obs=real_next[e],
                                         action=action[e], done=done[e] * (1 - timeout),
                                         group=group + e, real=True)
                pair, rewards, dones = cf[e]
                for j, i in enumerate(rewards):
                    record[i] = dict(obs=np.concatenate([real_obs[e, :g], pair[0, j]]),
                                     next_obs=np.concatenate([real_next[e, :g], pair[1, j]]),
                                     action=action[e], done=float(dones[j]), group=group + e,
                                     real=False)
        group += n_envs
    return row_id


def same(a, b) -> bool:
    """Whether two ``ReplayBufferSamples`` hold equal tensors of equal dtypes."""
    return all((x is None and y is None) or (x.dtype == y.dtype and torch.equal(x, y))
               for x, y in zip(a, b, strict=True))


def pair_of_buffers(size, n_envs, width=7):
    space = spaces.Box(-1e6, 1e6, (width,), np.float32)
    return [CounterfactualReplayBuffer(size, space, spaces.Discrete(4), device="cpu",
                                       n_envs=n_envs, factored=f) for f in (True, False)]


@pytest.mark.parametrize("n_envs", [1, 3])
@pytest.mark.parametrize("size", [5, 17, 64, 4000])
def test_factored_rows_are_the_full_rows(size, n_envs):
    """Row for row, slot for slot, across wrap-arounds and growth of the ground ring."""
    factored, full = pair_of_buffers(size, n_envs)
    for step in range(1, 120, 17):
        feed([factored, full], 17, n_envs, seed=step)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(factored, name), getattr(full, name),
                                          err_msg=name)
        assert (factored.pos, factored.full, factored.size()) == (full.pos, full.full,
                                                                   full.size())


def test_reused_batches_are_stored_as_full_rows_and_samples_own_their_memory():
    """Rows whose batch arrays are the same objects step after step (as a cross-product's
    are: the buffer then reuses the step's plan, looked up by their identities) are stored
    as full rows store them, mixed with rows of new arrays; a sample's tensors are its own
    (a later sample leaves them as they were)."""
    factored, full = pair_of_buffers(64, 2)
    rng = np.random.default_rng(0)
    g, width = 3, 7
    pairs = [rng.integers(0, 3, (2, k, width - g)).astype(np.float32) for k in (2, 0, 3)]
    reals = [rng.integers(0, 2, (2, width - g)).astype(np.float32) for _ in pairs]
    for array in pairs + reals:
        array.flags.writeable = False
    for step in range(200):
        obs = rng.normal(size=(2, width)).astype(np.float32)
        nxt = rng.normal(size=(2, width)).astype(np.float32)
        infos = []
        for e in range(2):
            j = int(rng.integers(0, 3))
            fresh = step % 7 == 0  # now and then equal arrays that are new objects
            pair, real = (pairs[j].copy(), reals[j].copy()) if fresh else (pairs[j], reals[j])
            obs[e, g:], nxt[e, g:] = real
            k = pair.shape[1]
            rows = CounterfactualRows.of_batch(obs[e, :g].copy(), nxt[e, :g].copy(), pair,
                                               rng.normal(size=k),
                                               rng.integers(0, 2, k).astype(bool), real)
            infos.append({"counterfactual": rows,
                          "TimeLimit.truncated": bool(rng.random() < 0.2)})
        action = rng.integers(0, 4, (2, 1))
        done = rng.integers(0, 2, 2).astype(float)
        for buffer in (factored, full):
            buffer.add(obs, nxt, action, np.full(2, float(step)), done, infos)
        if step % 25 == 24:
            for name in FIELDS:
                np.testing.assert_array_equal(getattr(factored, name), getattr(full, name),
                                              err_msg=name)
    assert factored._store is not None and factored._store._step_plans
    for seed in range(3):
        np.random.seed(seed)
        a = factored.sample(32)
        np.random.seed(seed)
        assert same(a, full.sample(32))
        kept = [None if x is None else x.clone() for x in a]
        factored.sample(32)
        assert same(a, kept)


@pytest.mark.parametrize("size", [17, 4000])
def test_samples_are_those_of_full_rows(size):
    """With the same random state, sample() draws the same rows and builds the same arrays."""
    factored, full = pair_of_buffers(size, 2)
    feed([factored, full], 300, 2)
    for seed in range(5):
        np.random.seed(seed)
        a = factored.sample(64)
        np.random.seed(seed)
        b = full.sample(64)
        assert same(a, b)


def draws(buffer, seed, batches=100, batch_size=512):
    """Row ids (a row's reward is its id) of many sampled batches."""
    np.random.seed(seed)
    return np.concatenate([buffer.sample(batch_size).rewards.numpy()[:, 0]
                           for _ in range(batches)])


def counts(ids, held):
    """How often each row id of ``held`` was drawn."""
    drawn, n = np.unique(ids, return_counts=True)
    out = np.zeros(len(held))
    where = {i: k for k, i in enumerate(held)}
    for i, c in zip(drawn, n, strict=True):
        out[where[i]] = c
    return out


def same_distribution(ids, other, held) -> float:
    """p-value of a chi-square test that two samples of row ids have one distribution."""
    table = np.stack([counts(ids, held), counts(other, held)])
    return stats.chi2_contingency(table[:, table.sum(axis=0) > 0]).pvalue


def wrong_designs(record, held, size, rng):
    """Row ids drawn as a wrong design would draw them, from the same rows held."""
    groups = np.array([record[i]["group"] for i in held])
    real = np.array([record[i]["real"] for i in held])
    order = np.argsort(groups, kind="stable")
    _, first, per_group = np.unique(groups[order], return_index=True, return_counts=True)
    g = rng.integers(0, len(first), size)  # a ground transition, then one of its rows
    two_stage = held[order][first[g] + (rng.random(size) * per_group[g]).astype(int)]
    real_half = np.where(real, 0.5, 1.0)  # a real row drawn half as often as the others
    return {
        "a ground transition uniformly, then a row of it uniformly": two_stage,
        "the real rows dropped": rng.choice(held[~real], size),
        "the real rows half as likely": rng.choice(held, size, p=real_half / real_half.sum()),
    }


@pytest.mark.parametrize("real_pair", [False, True])
def test_sampled_rows_have_the_distribution_of_full_rows(real_pair):
    """Chi-square tests over row identities: the factored buffer's draws against the
    full-row buffer's (other random draws, the same rows), and against uniform over the rows
    held; then the same tests on draws of wrong designs, which they must reject."""
    record: dict = {}
    factored, full = pair_of_buffers(251, 2)
    feed([factored, full], 400, 2, record=record, real_pair=real_pair)
    held = np.asarray(full.rewards[:, 0])
    assert len(set(held)) == len(held) == 251  # wrapped around: the newest 251 rows
    ours, theirs = draws(factored, 0), draws(full, 1)
    assert set(ours) <= set(held)
    assert same_distribution(ours, theirs, held) > 1e-3
    assert stats.chisquare(counts(ours, held)).pvalue > 1e-3
    wrong = wrong_designs(record, held, len(ours), np.random.default_rng(0))
    for name, ids in wrong.items():
        assert same_distribution(ids, theirs, held) < 1e-6, name
        assert stats.chisquare(counts(ids, held)).pvalue < 1e-6, name


@pytest.mark.parametrize("real_pair", [False, True])
@pytest.mark.parametrize("size", [17, 4000])
def test_sampled_rows_are_the_rows_added(size, real_pair):
    """Each sampled row is the row as added (observations, action, reward, done with a real
    row's time-out not terminal), recomputed here from the steps, not from a buffer; and the
    rows held are the newest ``size``."""
    record: dict = {}
    factored, _ = pair_of_buffers(size, 2)
    total = feed([factored], 300, 2, record=record, real_pair=real_pair)
    newest = set(range(max(0, total - size), total))
    np.random.seed(0)
    for _ in range(8):
        batch = factored.sample(64)
        for k, i in enumerate(batch.rewards.numpy()[:, 0]):
            assert i in newest
            row = record[i]
            np.testing.assert_array_equal(batch.observations[k].numpy(), row["obs"])
            np.testing.assert_array_equal(batch.next_observations[k].numpy(), row["next_obs"])
            np.testing.assert_array_equal(batch.actions[k].numpy(), row["action"])
            assert batch.dones[k, 0].item() == row["done"]


def test_factored_storage_is_smaller():
    factored, full = pair_of_buffers(4000, 2, width=20)
    feed([factored, full], 400, 2, g=16, width=20, max_rows=12)
    assert factored.nbytes() < full.nbytes() / 2


def test_rows_of_another_encoding_after_factored_rows_are_refused():
    factored, _ = pair_of_buffers(100, 1)
    feed([factored], 3, 1)
    built = CounterfactualRows(np.zeros((1, 7)), np.zeros((1, 7)), np.zeros(1), np.zeros(1))
    with pytest.raises(CRMError, match="factored"):
        factored.add(np.zeros((1, 7)), np.zeros((1, 7)), np.zeros((1, 1)), np.zeros(1),
                     np.zeros(1), [{"counterfactual": built}])


def test_rows_of_another_encoding_from_the_start_are_stored_as_full_rows():
    factored, _ = pair_of_buffers(100, 1)
    built = CounterfactualRows(np.ones((2, 7)), np.ones((2, 7)), np.zeros(2), np.zeros(2))
    factored.add(np.zeros((1, 7)), np.zeros((1, 7)), np.zeros((1, 1)), np.zeros(1),
                 np.zeros(1), [{"counterfactual": built}])
    assert factored.size() == 3 and factored.observations[1:3, 0].tolist() == [[1.0] * 7] * 2


AGENTS = {"dqn": (CounterfactualDQN, make_corridor_cp), "sac": (CounterfactualSAC, make_slider_cp)}


@pytest.mark.slow  # SB3 training, as in tests/test_sb3_agents.py
@pytest.mark.parametrize("name", list(AGENTS))
def test_both_designs_learn_the_same(name):
    """Same seed, either design: the same samples, so the same network after learning."""
    cls, make = AGENTS[name]
    params, buffers = [], []
    for factored in (True, False):
        agent = cls("MlpPolicy", DummyVecEnv([make] * 2), buffer_size=300, batch_size=16,
                    learning_starts=30, seed=0, device="cpu",
                    replay_buffer_kwargs={"factored": factored})
        agent.learn(total_timesteps=240)
        assert agent.replay_buffer.full  # the wrap-around is part of what is compared
        params.append([p.detach().clone() for p in agent.policy.parameters()])
        buffers.append(agent.replay_buffer)
    for name in FIELDS:  # the real rows' machine columns come from the env's real_pair
        np.testing.assert_array_equal(getattr(buffers[0], name), getattr(buffers[1], name))
    assert all(torch.equal(x, y) for x, y in zip(*params, strict=True))


@pytest.mark.slow  # SB3 training
def test_save_and_load_replay_buffer(tmp_path):
    """SB3's save_replay_buffer / load_replay_buffer: a wrapped-around factored buffer comes
    back with the same rows and samples, and goes on storing (and sampling) as the original
    does when both are given the same further steps."""
    agent = CounterfactualDQN("MlpPolicy", DummyVecEnv([make_corridor_cp] * 2), buffer_size=150,
                              learning_starts=1000, seed=0, device="cpu")
    agent.learn(total_timesteps=100)
    assert agent.replay_buffer.full and agent.replay_buffer.factored
    agent.save_replay_buffer(tmp_path / "buffer.pkl")
    other = CounterfactualDQN("MlpPolicy", DummyVecEnv([make_corridor_cp] * 2),
                              buffer_size=150, seed=1, device="cpu")
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    buffers = (agent.replay_buffer, other.replay_buffer)
    assert buffers[1].factored and buffers[1].nbytes() == buffers[0].nbytes()

    def check_same():
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(buffers[1], name), getattr(buffers[0], name))
        for seed in range(3):
            np.random.seed(seed)
            a = buffers[0].sample(32)
            np.random.seed(seed)
            b = buffers[1].sample(32)
            assert same(a, b)

    check_same()
    venv = DummyVecEnv([make_corridor_cp] * 2)  # the same further steps into both
    venv.env_method("set_counterfactual_info", True)
    venv.seed(3)
    obs = venv.reset()
    rng = np.random.default_rng(3)
    for _ in range(40):
        actions = rng.integers(0, 3, 2)
        next_obs, rewards, dones, infos = venv.step(actions)
        for buffer in buffers:
            buffer.add(obs, next_obs, actions.reshape(2, 1), rewards, dones, infos)
        obs = next_obs
    assert buffers[1].counterfactual_rows_added == buffers[0].counterfactual_rows_added
    check_same()


@pytest.mark.slow
def test_case_two_learns_the_same_with_either_design():
    """Case study 2 (continuous PuckWorld x counting machine, C-SAC at its settings), a
    short budget: the factored buffer gives the same network as full rows."""
    from crm.experiments.agents import agent_config, build_model

    params = []
    for factored in (True, False):
        config = agent_config(2, "CounterfactualSAC", {
            "learning_starts": 200, "buffer_size": 5000,
            "replay_buffer_kwargs": {"factored": factored}})
        model = build_model(2, "CounterfactualSAC", seed=0, config=config)
        model.learn(total_timesteps=800)
        params.append([p.detach().clone() for p in model.policy.parameters()])
    assert all(torch.equal(x, y) for x, y in zip(*params, strict=True))
