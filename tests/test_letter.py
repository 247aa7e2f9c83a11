"""LetterWorld: dynamics, labels, tasks, tabular model, rendering, registration."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gridworlds import letter
from gridworlds.letter import (
    ENV_IDS,
    GLYPHS,
    LetterBCTask,
    LetterCountTask,
    LetterEvent,
    LetterLF,
    LetterSequenceTask,
    LetterWorld,
    make_letter_task,
)

RIGHT, LEFT, UP, DOWN = LetterWorld.RIGHT, LetterWorld.LEFT, LetterWorld.UP, LetterWorld.DOWN
A_CELL, C_CELL = LetterWorld.A_POSITION, LetterWorld.C_POSITION


def obs_of(flag: int, row: int, col: int) -> np.ndarray:
    return np.array([flag, row, col], dtype=np.int64)


def walk(env: gym.Env, actions) -> list:
    """Step ``env`` through ``actions``; return the list of step results."""
    return [env.step(a) for a in actions]


# ---------------------------------------------------------------------------- dynamics


def test_reset_observation_and_spaces():
    env = LetterWorld()
    obs, info = env.reset(seed=0)
    assert info == {}
    np.testing.assert_array_equal(obs, obs_of(0, 1, 3))
    assert obs.dtype == env.observation_space.dtype
    assert env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.Discrete(4)
    np.testing.assert_array_equal(env.observation_space.low, [0, 0, 0])
    np.testing.assert_array_equal(env.observation_space.high, [1, 2, 6])


@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_gymnasium_env_checker_passes(render_mode):
    # made through the registry so that the checker also exercises every render mode
    env = gym.make("gridworlds/Letter-v0", render_mode=render_mode, disable_env_checker=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize(
    ("start", "action", "expected"),
    [
        ((1, 3), RIGHT, (1, 4)),
        ((1, 3), LEFT, (1, 2)),
        ((1, 3), UP, (0, 3)),
        ((1, 3), DOWN, (2, 3)),
        # walls are no-ops
        ((0, 3), UP, (0, 3)),
        ((2, 3), DOWN, (2, 3)),
        ((1, 0), LEFT, (1, 0)),
        ((1, 6), RIGHT, (1, 6)),
        ((0, 0), UP, (0, 0)),
        ((0, 0), LEFT, (0, 0)),
        ((2, 6), DOWN, (2, 6)),
        ((2, 6), RIGHT, (2, 6)),
        ((0, 6), RIGHT, (0, 6)),
        ((2, 0), DOWN, (2, 0)),
    ],
)
def test_moves_and_walls(start, action, expected):
    env = LetterWorld()
    env.reset(seed=0, options={"state": obs_of(1, *start)})
    obs, reward, terminated, truncated, info = env.step(action)
    np.testing.assert_array_equal(obs, obs_of(1, *expected))
    assert (reward, terminated, truncated, info) == (0.0, False, False, {})


def test_numpy_integer_actions_are_accepted():
    env = LetterWorld()
    env.reset(seed=0)
    obs, *_ = env.step(np.int64(UP))
    np.testing.assert_array_equal(obs, obs_of(0, 0, 3))
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("bad", [4, -1, 1.5, "up", None])
def test_invalid_action_raises(bad):
    env = LetterWorld()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="invalid LetterWorld action"):
        env.step(bad)


def test_step_before_reset_raises():
    with pytest.raises(gym.error.ResetNeeded):
        LetterWorld().step(0)


@pytest.mark.parametrize("p", [-0.1, 1.5, float("nan")])
def test_bad_flip_probability_raises(p):
    with pytest.raises(ValueError, match="flip_probability"):
        LetterWorld(flip_probability=p)


def test_bad_render_mode_raises():
    with pytest.raises(ValueError, match="render_mode"):
        LetterWorld(render_mode="human")


def first_visit_flips(env: LetterWorld) -> bool:
    """From a fresh reset, walk onto the A cell; return whether it showed B on arrival."""
    env.reset()
    (_, _, _, _, _), (obs, *_) = walk(env, [LEFT, LEFT])
    assert tuple(obs[1:]) == A_CELL
    return bool(obs[0])


def test_a_turns_into_b_with_probability_one_half():
    env = LetterWorld()
    env.reset(seed=123)
    n = 4000
    flips = sum(first_visit_flips(env) for _ in range(n))
    # standard error 0.5/sqrt(4000) ~= 0.0079; 0.04 is ~5 standard errors
    assert abs(flips / n - 0.5) < 0.04, flips / n


@pytest.mark.parametrize("p", [0.1, 0.8])
def test_flip_probability_parameter(p):
    env = LetterWorld(flip_probability=p)
    env.reset(seed=7)
    n = 3000
    freq = sum(first_visit_flips(env) for _ in range(n)) / n
    assert abs(freq - p) < 0.04, freq


def test_flip_probability_extremes():
    never, always = LetterWorld(flip_probability=0.0), LetterWorld(flip_probability=1.0)
    never.reset(seed=0)
    always.reset(seed=0)
    assert not any(first_visit_flips(never) for _ in range(200))
    assert all(first_visit_flips(always) for _ in range(200))


def test_b_is_permanent_until_reset_and_flip_only_on_a_cell():
    env = LetterWorld(flip_probability=1.0)
    env.reset(seed=0)
    # wander everywhere except the A cell: the flag never changes
    for obs, *_ in walk(env, [UP, RIGHT, RIGHT, RIGHT, DOWN, DOWN, LEFT, LEFT, LEFT, LEFT]):
        assert obs[0] == 0
    env.reset()
    ((obs, *_),) = walk(env, [LEFT])
    assert obs[0] == 0
    ((obs, *_),) = walk(env, [LEFT])
    assert obs[0] == 1 and tuple(obs[1:]) == A_CELL
    for obs, *_ in walk(env, [RIGHT, RIGHT, RIGHT, RIGHT, LEFT, LEFT, LEFT, LEFT]):
        assert obs[0] == 1
    obs, _ = env.reset()
    assert obs[0] == 0


def test_a_that_survives_can_flip_on_a_later_visit():
    env = LetterWorld(flip_probability=0.5)
    env.reset(seed=5)
    later_flips = 0
    for _ in range(400):
        env.reset()
        results = walk(env, [LEFT, LEFT])
        if results[-1][0][0] == 1:
            continue
        (obs_out, *_), (obs_in, *_) = walk(env, [RIGHT, LEFT])
        assert obs_out[0] == 0
        later_flips += int(obs_in[0])
    assert later_flips > 50


def rollout(seed: int, steps: int = 300) -> np.ndarray:
    env = LetterWorld()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(steps):
        obs, *_ = env.step(env.action_space.sample())
        out.append(obs)
        if len(out) % 50 == 0:
            env.reset()
    return np.array(out)


def test_determinism_for_a_seed():
    np.testing.assert_array_equal(rollout(11), rollout(11))


def test_seed_changes_the_flips():
    env = LetterWorld()
    patterns = set()
    for seed in range(8):
        env.reset(seed=seed)
        patterns.add(tuple(first_visit_flips(env) for _ in range(30)))
    assert len(patterns) == 8


def test_reset_to_an_arbitrary_state():
    env = LetterWorld()
    for i in range(env.n_states):
        obs, _ = env.reset(seed=0, options={"state": i})
        np.testing.assert_array_equal(obs, env.index_to_obs(i))
        obs2, _ = env.reset(options={"state": env.index_to_obs(i)})
        np.testing.assert_array_equal(obs2, obs)
    with pytest.raises(ValueError, match="out of range"):
        env.reset(options={"state": env.n_states})
    with pytest.raises(ValueError, match="outside the grid"):
        env.reset(options={"state": [0, 3, 0]})


# ---------------------------------------------------------------------------- tabular model


def test_index_round_trip_and_space():
    env = LetterWorld()
    assert env.n_states == 42
    seen = set()
    for i in range(env.n_states):
        obs = env.index_to_obs(i)
        assert env.observation_space.contains(obs)
        assert env.obs_to_index(obs) == i
        seen.add(tuple(obs))
    assert len(seen) == 42
    assert env.obs_to_index(np.array([1.0, 2.0, 6.0], dtype=np.float32)) == 41


@pytest.mark.parametrize("bad", [[0, 1], [2, 0, 0], [0, -1, 0], [0, 0, 7], [0, 0.5, 1]])
def test_obs_to_index_rejects_bad_observations(bad):
    with pytest.raises(ValueError):
        LetterWorld().obs_to_index(bad)


def test_index_to_obs_rejects_bad_indices():
    env = LetterWorld()
    for bad in (-1, 42, 2.5):
        with pytest.raises(ValueError):
            env.index_to_obs(bad)
    with pytest.raises(ValueError):
        env.transition_probabilities(0, 4)


def test_transition_probabilities_are_distributions():
    env = LetterWorld()
    stochastic = 0
    for i in range(env.n_states):
        for a in range(4):
            succ = env.transition_probabilities(i, a)
            assert all(p > 0 for p, _ in succ)
            assert sum(p for p, _ in succ) == pytest.approx(1.0)
            assert len({j for _, j in succ}) == len(succ)
            stochastic += len(succ) > 1
    # the A cell can be entered from 4 neighbours, only while it still shows A
    assert stochastic == 4


def test_initial_state_distribution_matches_reset():
    env = LetterWorld()
    dist = env.initial_state_distribution()
    assert dist == [(1.0, env.obs_to_index(env.reset(seed=0)[0]))]


def test_transition_model_matches_sampled_steps():
    env = LetterWorld()
    env.reset(seed=2024)
    trials = 400
    for i in range(env.n_states):
        for a in range(4):
            model = dict((j, p) for p, j in env.transition_probabilities(i, a))
            counts: dict[int, int] = {}
            n = trials if len(model) > 1 else 3
            for _ in range(n):
                env.reset(options={"state": i})
                obs, *_ = env.step(a)
                j = env.obs_to_index(obs)
                counts[j] = counts.get(j, 0) + 1
            assert set(counts) <= set(model), (i, a, counts, model)
            for j, p in model.items():
                # 0.1 is > 4 standard errors at n=400, p=0.5
                assert abs(counts.get(j, 0) / n - p) < 0.1, (i, a, counts, model)


def test_transition_model_follows_flip_probability():
    env = LetterWorld(flip_probability=0.25)
    start = env.obs_to_index(obs_of(0, 1, 2))
    succ = sorted(env.transition_probabilities(start, LEFT))
    assert succ == [
        (0.25, env.obs_to_index(obs_of(1, 1, 1))),
        (0.75, env.obs_to_index(obs_of(0, 1, 1))),
    ]
    certain = LetterWorld(flip_probability=1.0)
    assert certain.transition_probabilities(start, LEFT) == [
        (1.0, env.obs_to_index(obs_of(1, 1, 1)))
    ]


# ---------------------------------------------------------------------------- labels


def label(s, a, s_prime) -> set:
    return set(LetterLF()(np.asarray(s), a, np.asarray(s_prime)))


def test_labels():
    assert label(obs_of(0, 1, 2), LEFT, obs_of(0, 1, 1)) == {LetterEvent.A}
    assert label(obs_of(0, 1, 2), LEFT, obs_of(1, 1, 1)) == {LetterEvent.B}
    assert label(obs_of(1, 0, 1), DOWN, obs_of(1, 1, 1)) == {LetterEvent.B}
    assert label(obs_of(0, 1, 4), RIGHT, obs_of(0, 1, 5)) == {LetterEvent.C}
    assert label(obs_of(1, 1, 6), LEFT, obs_of(1, 1, 5)) == {LetterEvent.C}
    # leaving a letter cell is not seeing it
    assert label(obs_of(0, 1, 1), RIGHT, obs_of(0, 1, 2)) == set()
    assert label(obs_of(1, 1, 5), UP, obs_of(1, 0, 5)) == set()


def test_labels_every_cell():
    env = LetterWorld()
    for i in range(env.n_states):
        s_prime = env.index_to_obs(i)
        flag, row, col = (int(v) for v in s_prime)
        expected = set()
        if (row, col) == A_CELL:
            expected = {LetterEvent.B if flag else LetterEvent.A}
        elif (row, col) == C_CELL:
            expected = {LetterEvent.C}
        assert label(s_prime, 0, s_prime) == expected, s_prime


def test_labels_accept_float_observations():
    # the cross-product hands back float32 ground observations in counterfactuals
    s_prime = obs_of(1, 1, 1).astype(np.float32)
    assert label(s_prime, 0, s_prime) == {LetterEvent.B}


# ---------------------------------------------------------------------------- tasks

TO_A = [LEFT, LEFT]  # start (1,3) -> (1,1)
REENTER_A = [RIGHT, LEFT]
A_TO_C = [RIGHT, RIGHT, RIGHT, RIGHT]  # (1,1) -> (1,5)
REENTER_C = [RIGHT, LEFT]


def step_all(cp, actions):
    rewards, last = [], None
    for a in actions:
        last = cp.step(a)
        rewards.append(last[1])
        if last[2] or last[3]:
            break
    return rewards, last


def count_until_b(cp) -> int:
    """Enter the A cell until it shows B; return how many times A was seen."""
    n_a = 0
    _, last = step_all(cp, TO_A)
    while LetterEvent.B not in last[4]["events"]:
        assert last[4]["events"] == frozenset({LetterEvent.A})
        n_a += 1
        _, last = step_all(cp, REENTER_A)
    return n_a


def test_count_task_accepts_a_n_b_c_n_plus_1():
    cp = make_letter_task("count", max_steps=1000)
    cp.reset(seed=3)
    seen_n = set()
    for _episode in range(40):
        cp.reset()
        n = count_until_b(cp)
        seen_n.add(n)
        _, last = step_all(cp, A_TO_C)
        assert last[4]["events"] == frozenset({LetterEvent.C})
        # the first n C's decrement the counter and pay the step cost
        for k in range(n):
            assert not last[2], (n, k)
            assert last[4]["machine_state"] == 1
            assert last[4]["counters"] == (n - k - 1,)
            assert last[1] == pytest.approx(-0.1)
            _, last = step_all(cp, REENTER_C)
        # ... and the (n+1)-th C ends the task with +1
        assert last[2] and not last[3]
        assert last[1] == pytest.approx(1.0)
        assert last[4]["counters"] == (0,) and last[4]["machine_state"] == -1
    # the seeded episodes covered "B at once" and several longer counts
    assert 0 in seen_n and max(seen_n) >= 3


def test_count_task_counter_tracks_a_and_ignores_early_c():
    cp = make_letter_task("count", flip_probability=0.0, max_steps=1000)
    obs, info = cp.reset(seed=0)
    for k in range(1, 6):
        _, last = step_all(cp, TO_A if k == 1 else REENTER_A)
        assert last[4]["counters"] == (k,) and last[4]["machine_state"] == 0
    # C before B changes nothing
    _, last = step_all(cp, A_TO_C)
    assert last[4]["events"] == frozenset({LetterEvent.C})
    assert last[4]["counters"] == (5,) and last[4]["machine_state"] == 0 and not last[2]


def test_count_task_counterfactual_configurations():
    configs = LetterCountTask().counterfactual_configurations()
    assert configs == [(u, (k,)) for u in (0, 1) for k in range(11)]
    assert len(LetterCountTask(counter_bound=5).counterfactual_configurations()) == 12


def test_count_task_counterfactual_rows_on_a_c_step():
    cp = make_letter_task("count")
    cp.reset(seed=0)
    s, s_prime = obs_of(1, 1, 4), obs_of(1, 1, 5)  # stepping onto C
    obs, actions, next_obs, rewards, dones, infos = cp.generate_counterfactual_experience(
        s, RIGHT, s_prime
    )
    assert len(obs) == len(next_obs) == len(rewards) == len(dones) == 22
    assert actions.tolist() == [RIGHT] * 22
    rows = list(infos)
    for row, r, d in zip(rows, rewards, dones, strict=True):
        u, (k,) = row["machine_state"], row["counters"]
        if u == 0:  # C before B changes nothing
            assert (row["next_machine_state"], row["next_counters"], d) == (0, (k,), False)
            assert r == pytest.approx(-0.1)
        elif k > 0:  # C decrements
            assert (row["next_machine_state"], row["next_counters"], d) == (1, (k - 1,), False)
            assert r == pytest.approx(-0.1)
        else:  # the last C completes the task
            assert (row["next_machine_state"], d) == (-1, True)
            assert r == pytest.approx(1.0)
    assert sum(bool(d) for d in dones) == 1
    # the rows carry the ground observation and the configuration
    for o, row in zip(obs, rows, strict=True):
        ground, u, c = cp.decode_obs(o)
        np.testing.assert_array_equal(ground, s)
        assert (u, c) == (row["machine_state"], row["counters"])


def test_sequence_task_completes_when_a_survives():
    cp = make_letter_task("sequence", max_steps=1000)
    cp.reset(seed=1)
    completed = lost = 0
    for _ in range(30):
        cp.reset()
        rewards, last = step_all(cp, TO_A)
        if LetterEvent.B in last[4]["events"]:
            # B came first: A can never be seen again, so C does not finish the task
            lost += 1
            rewards, last = step_all(cp, A_TO_C + REENTER_C * 3)
            assert not last[2] and last[4]["machine_state"] == 0
            assert all(r == pytest.approx(-0.01) for r in rewards)
            continue
        assert rewards[-1] == pytest.approx(0.1) and last[4]["machine_state"] == 1
        while LetterEvent.B not in last[4]["events"]:
            rewards, last = step_all(cp, REENTER_A)
        assert rewards[-1] == pytest.approx(0.1)
        rewards, last = step_all(cp, A_TO_C)
        assert last[2] and rewards[-1] == pytest.approx(1.0)
        assert all(r == pytest.approx(-0.01) for r in rewards[:-1])
        completed += 1
    assert completed > 0 and lost > 0


def test_bc_task():
    cp = make_letter_task("bc", max_steps=1000)
    cp.reset(seed=9)
    for _ in range(10):
        cp.reset()
        count_until_b(cp)
        rewards, last = step_all(cp, A_TO_C)
        assert last[2] and rewards == [0.0, 0.0, 0.0, 1.0]


def test_bc_task_c_before_b_does_nothing():
    cp = make_letter_task("bc", flip_probability=0.0, max_steps=1000)
    cp.reset(seed=0)
    rewards, last = step_all(cp, [RIGHT, RIGHT] + REENTER_C * 3)
    assert last[4]["events"] == frozenset({LetterEvent.C})
    assert not last[2] and rewards == [0.0] * len(rewards)


def test_max_steps_truncates():
    cp = make_letter_task("bc", flip_probability=0.0, max_steps=7)
    cp.reset(seed=0)
    results = [cp.step(UP) for _ in range(7)]
    assert [r[3] for r in results] == [False] * 6 + [True]
    assert not any(r[2] for r in results)


def test_unknown_task_raises():
    with pytest.raises(ValueError, match="unknown LetterWorld task"):
        make_letter_task("abc")


@pytest.mark.parametrize("task", sorted(letter.TASKS))
def test_task_cross_products_pass_the_env_checker(task):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the count task's counter is unbounded, so its Box is honestly infinite above
        warnings.filterwarnings("ignore", message=".*maximum value is infinity")
        check_env(make_letter_task(task), skip_render_check=True)


def test_task_classes_are_exported():
    assert letter.TASKS == {
        "count": LetterCountTask,
        "sequence": LetterSequenceTask,
        "bc": LetterBCTask,
    }


# ---------------------------------------------------------------------------- rendering


def test_render_ansi():
    env = LetterWorld(render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text == (
        "+-------------+\n|. . . . . . .|\n|. A . x . C .|\n|. . . . . . .|\n+-------------+\n"
    )
    env.reset(options={"state": obs_of(1, 1, 1)})
    assert env.render().splitlines()[2] == "|. b . . . C .|"
    env.reset(options={"state": obs_of(0, 1, 5)})
    assert env.render().splitlines()[2] == "|. A . . . c .|"


def glyph_of_cell(img: np.ndarray, row: int, col: int) -> np.ndarray:
    """Read back the 5x7 letter bitmap drawn in a cell (ink = dark or pure white pixels)."""
    px = LetterWorld.CELL_PIXELS
    cell = img[row * px : (row + 1) * px, col * px : (col + 1) * px].astype(int)
    ink = (cell.max(axis=2) < 60) | (cell.min(axis=2) > 250)
    scale = px // 10
    h, w = 7 * scale, 5 * scale
    top, left = (px - h) // 2, (px - w) // 2
    block = ink[top : top + h, left : left + w]
    return block.reshape(7, scale, 5, scale).all(axis=(1, 3))


def test_render_rgb_array_shows_letters_and_agent():
    env = LetterWorld(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    px = LetterWorld.CELL_PIXELS
    assert img.shape == (3 * px, 7 * px, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(glyph_of_cell(img, *A_CELL), GLYPHS["A"])
    np.testing.assert_array_equal(glyph_of_cell(img, *C_CELL), GLYPHS["C"])
    assert not glyph_of_cell(img, 0, 0).any()
    # the agent's disc is drawn in its cell and nowhere else
    agent = np.all(img == LetterWorld.AGENT_COLOUR, axis=2)
    rows, cols = np.nonzero(agent)
    assert rows.min() // px == rows.max() // px == 1
    assert cols.min() // px == cols.max() // px == 3
    # after the flip the A cell shows a B; with the agent on it the glyph is still readable
    env.reset(options={"state": obs_of(1, 1, 1)})
    img = env.render()
    np.testing.assert_array_equal(glyph_of_cell(img, *A_CELL), GLYPHS["B"])
    assert np.all(img == LetterWorld.AGENT_COLOUR, axis=2)[px : 2 * px, px : 2 * px].sum() > 100
    # the glyphs themselves differ
    assert not np.array_equal(GLYPHS["A"], GLYPHS["B"])


def test_render_without_mode_warns_and_returns_none():
    env = LetterWorld()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_metadata():
    assert LetterWorld.metadata["render_modes"] == ["ansi", "rgb_array"]
    assert LetterWorld.metadata["render_fps"] > 0


# ---------------------------------------------------------------------------- registration


def test_register_is_idempotent_and_ids_exist():
    letter.register()
    letter.register()
    assert ENV_IDS[0] == "gridworlds/Letter-v0"
    assert len(set(ENV_IDS)) == len(ENV_IDS) >= 2
    for env_id in ENV_IDS:
        assert env_id in gym.registry


def test_bare_id_has_a_time_limit():
    env = gym.make("gridworlds/Letter-v0")
    env.reset(seed=0)
    truncated = [env.step(UP)[3] for _ in range(100)]
    assert truncated == [False] * 99 + [True]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_every_id(env_id):
    env = gym.make(env_id, render_mode="ansi")
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    assert env.observation_space.contains(obs)
    for _ in range(20):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert isinstance(float(reward), float)
        if terminated or truncated:
            obs, _ = env.reset()
    text = env.render()
    assert isinstance(text, str) and text.count("\n") == 5


def test_task_ids_accept_max_steps():
    env = gym.make("gridworlds/Letter-BC-v0", max_steps=5, flip_probability=0.0)
    env.reset(seed=0)
    assert [env.step(UP)[3] for _ in range(5)] == [False] * 4 + [True]
