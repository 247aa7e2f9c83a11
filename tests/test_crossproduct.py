"""The cross-product env: Gymnasium contract, semantics, counterfactual consistency."""

from __future__ import annotations

import copy
import pickle
from enum import Enum, IntEnum, auto

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from helpers import BounceCount, Corridor, CorridorEvent, CorridorLF, LeftThenRight
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from crm.automaton import RewardMachine
from crm.crossproduct import CrossProduct
from crm.errors import LabellingError, ObservationError, UnknownEventError
from crm.label import LabellingFunction


def make(machine_cls=LeftThenRight, **kw):
    return CrossProduct(Corridor(**kw), machine_cls(), CorridorLF(), max_steps=50)


@pytest.mark.parametrize("machine_cls", [LeftThenRight, BounceCount])
def test_passes_gymnasium_and_sb3_checkers(machine_cls):
    gym_check_env(make(machine_cls), skip_render_check=True)
    sb3_check_env(make(machine_cls), warn=False)


def test_observation_encoding_and_space():
    env = make(BounceCount)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (1 + 3 + 1,)
    assert list(obs) == [3, 1, 0, 0, 2]  # position 3, one-hot u_0 over (0, 1, -1), counter 2
    assert env.observation_space.contains(obs)
    assert info["machine_state"] == 0 and info["counters"] == (2,) and info["events"] == frozenset()
    assert info["start"] == 3  # ground info is kept
    assert env.decode_obs(obs) == (np.array([3]), 0, (2,))
    assert env.to_ground_obs(obs).dtype == np.int64
    with pytest.raises(ObservationError, match=r"shape \(5,\), got shape \(4,\)"):
        env.to_ground_obs(obs[:4])


def test_discrete_ground_space_is_flattened():
    class AtGoal(Enum):
        GOAL = auto()

    machine = RewardMachine(state_transitions={0: {"GOAL": -1, "NOT GOAL": 0}},
                            reward_transitions={0: {"GOAL": 1, "NOT GOAL": 0}})
    env = CrossProduct(gym.make("FrozenLake-v1", is_slippery=True), machine,
                       lambda s, a, sp: {AtGoal.GOAL} if sp == 15 else set())
    gym_check_env(env)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (18,) and env.to_ground_obs(obs) == 0


def test_seeds_are_forwarded_and_runs_are_deterministic():
    def rollout(seed):
        env = make(BounceCount)
        obs, _ = env.reset(seed=seed, options={"random": True})
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(40):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(np.append(obs, r))
            if term or trunc:
                obs, _ = env.reset()
                out.append(obs)
        return np.concatenate(out)

    assert np.array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_machine_reward_terminal_and_info():
    env = make(LeftThenRight, slip=0.0)
    env.reset(seed=0)
    rewards = []
    for _ in range(3):  # 3 -> 0
        obs, r, term, trunc, info = env.step(0)
        rewards.append(r)
    assert info["machine_state"] == 1 and info["events"] == {CorridorEvent.LEFT_END}
    assert info["ground_reward"] == 0.5 and info["pos"] == 0
    assert rewards == [-0.2, -0.1, 1.0]
    for _ in range(5):
        obs, r, term, trunc, info = env.step(1)
        assert not term
    obs, r, term, trunc, info = env.step(1)
    assert term and not trunc and r == 10.0 and info["machine_state"] == -1
    assert list(obs[1:]) == [0, 0, 1]
    with pytest.raises(gym.error.ResetNeeded):
        env.step(0)


def test_ground_termination_and_max_steps():
    env = CrossProduct(Corridor(slip=0.0, terminal_at=4), LeftThenRight(), CorridorLF())
    env.reset(seed=0)
    _, _, term, trunc, info = env.step(1)
    assert term and not trunc and info["machine_state"] == 0
    env = make(LeftThenRight)
    env.reset(seed=0)
    for _ in range(50):
        _, _, term, trunc, _ = env.step(2)
    assert trunc and not term and env.steps == 50


def test_labelling_runs_once_per_step_and_counterfactuals_reuse_it():
    calls = []

    class Counting(CorridorLF):
        def __call__(self, s, a, s_prime):
            calls.append(1)
            return super().__call__(s, a, s_prime)

    env = CrossProduct(Corridor(), BounceCount(), Counting())
    obs, _ = env.reset(seed=0)
    next_obs, *_ = env.step(0)
    assert len(calls) == 1
    env.generate_counterfactual_experience(env.to_ground_obs(obs), 0, env.to_ground_obs(next_obs))
    assert len(calls) == 1
    env.generate_counterfactual_experience(np.array([5]), 1, np.array([6]))
    assert len(calls) == 2


@pytest.mark.parametrize("machine_cls", [LeftThenRight, BounceCount])
def test_counterfactual_rows_equal_real_steps(machine_cls):
    """Every counterfactual row is what a real step from that configuration gives."""
    env = make(machine_cls, slip=0.3)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1, options={"random": True})
    checked = 0
    for _ in range(120):
        action = int(rng.integers(3))
        before = copy.deepcopy(env)
        next_obs, _, term, trunc, _ = env.step(action)
        s, s_next = env.to_ground_obs(obs), env.to_ground_obs(next_obs)
        cf_obs, cf_act, cf_next, cf_rew, cf_done, cf_info = env.generate_counterfactual_experience(
            s, action, s_next)
        configs = env.machine.counterfactual_configurations()
        assert len(cf_obs) == len(configs)
        for i, (u, c) in enumerate(configs):
            replay = copy.deepcopy(before)
            replay.u, replay.c = u, c
            assert np.array_equal(replay._get_obs(s, u, c), cf_obs[i])
            r_obs, r_rew, r_term, _, r_info = replay.step(action)
            assert np.array_equal(r_obs, cf_next[i]), (u, c)
            assert r_rew == pytest.approx(cf_rew[i])
            assert env.machine.is_terminal(r_info["machine_state"]) == cf_done[i]
            assert cf_act[i] == action
            assert cf_info[i]["machine_state"] == u and cf_info[i]["counters"] == c
            assert cf_info[i]["next_machine_state"] == r_info["machine_state"]
            checked += 1
        obs = next_obs
        if term or trunc:
            obs, _ = env.reset(options={"random": True})
    assert checked > 200


def test_custom_encoding_subclass_is_used_by_counterfactuals():
    class ScaledCP(CrossProduct):
        def _get_obs(self, ground_obs, u, c):
            return np.array([ground_obs[0] / 6, self.machine.index[u], *c], dtype=np.float32)

        def _to_ground_obs(self, obs):
            return np.array([round(obs[0] * 6)])

    env = ScaledCP(Corridor(), BounceCount(), CorridorLF())
    assert env.observation_space.shape == (3,)
    obs, _ = env.reset(seed=0)
    nxt, *_ = env.step(1)
    rows = env.generate_counterfactual_experience(env.to_ground_obs(obs), 1, env.to_ground_obs(nxt))
    assert rows[0].shape == (4, 3)
    assert set(rows[0][:, 1]) == {0.0, 1.0}


class MyCP(CrossProduct):
    pass


def test_plain_subclass_and_pickling():
    env = MyCP(Corridor(), LeftThenRight(), CorridorLF(), max_steps=10)
    env.reset(seed=0)
    env.step(0)
    clone = pickle.loads(pickle.dumps(env))
    assert [clone.step(1)[0].tolist() for _ in range(3)] == [env.step(1)[0].tolist() for _ in range(3)]


def test_unknown_event_is_reported_when_the_cross_product_is_built():
    typo = RewardMachine(state_transitions={0: {"LEFT_EDN": -1, "NOT LEFT_EDN": 0}},
                         reward_transitions={0: {"LEFT_EDN": 1, "NOT LEFT_EDN": 0}})
    with pytest.raises(UnknownEventError, match="did you mean 'LEFT_END'") as info:
        CrossProduct(Corridor(), typo, CorridorLF())
    assert info.value.state == 0 and info.value.position == 0


def test_plain_callable_labelling_function_is_checked_on_its_first_label():
    typo = RewardMachine(state_transitions={0: {"LEFT_EDN": -1, "NOT LEFT_EDN": 0}},
                         reward_transitions={0: {"LEFT_EDN": 1, "NOT LEFT_EDN": 0}})
    env = CrossProduct(Corridor(slip=0.0), typo, lambda s, a, sp: {CorridorEvent.MIDDLE})
    env.reset(seed=0)
    with pytest.raises(UnknownEventError, match="did you mean 'LEFT_END'"):
        env.step(2)
    bad = CrossProduct(Corridor(), LeftThenRight(), lambda s, a, sp: {"LEFT_END"})
    bad.reset(seed=0)
    with pytest.raises(LabellingError, match="events are Enum members"):
        bad.step(0)


def test_bad_arguments_are_explained():
    from crm.errors import ArgumentTypeError, CRMError

    with pytest.raises(TypeError, match="did you pass the class"):
        CrossProduct(Corridor(), LeftThenRight, CorridorLF())
    with pytest.raises(TypeError, match="ground_env must be a gymnasium.Env"):
        CrossProduct(object(), LeftThenRight(), CorridorLF())
    # one error family: each refusal is also a CRMError (and still a TypeError)
    for args in ((object(), LeftThenRight(), CorridorLF()),
                 (Corridor(), LeftThenRight, CorridorLF()),
                 (Corridor(), LeftThenRight(), CorridorLF)):
        with pytest.raises(ArgumentTypeError):
            CrossProduct(*args)
    with pytest.raises(CRMError, match="term\\(\\) and terms\\(\\)"):
        CrossProduct(Corridor(), LeftThenRight(), CorridorLF()).set_reward_shaping(object())
    with pytest.raises(ValueError, match="max_steps must be a positive integer"):
        CrossProduct(Corridor(), LeftThenRight(), CorridorLF(), max_steps=0)


def test_ground_observation_outside_its_space_is_reported():
    class Broken(Corridor):
        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed)
            return np.array([99]), info

    env = CrossProduct(Broken(), LeftThenRight(), CorridorLF())
    with pytest.raises(ObservationError, match="outside its observation_space"):
        env.reset(seed=0)


def test_counterfactual_results_cannot_corrupt_the_cached_batches():
    """What a user gets back is theirs to change, or read-only: never the cache itself."""
    env = CrossProduct(Corridor(), BounceCount(), CorridorLF())
    env.set_counterfactual_info()
    obs, _ = env.reset(seed=0)
    nxt, _, _, _, info = env.step(1)
    s, s2 = env.to_ground_obs(obs), env.to_ground_obs(nxt)
    first = env.generate_counterfactual_experience(s, 1, s2)
    for array in first[:5]:  # obs, actions, next_obs, rewards, dones: fresh copies
        array[...] = 0
    with pytest.raises(ValueError, match="read-only"):
        first[5].next_machine_state[0] = 99
    rows = info["counterfactual"]
    with pytest.raises(ValueError, match="read-only"):
        rows.rewards[0] = 99.0
    assert copy.deepcopy(rows) is rows  # immutable, so vec envs' info copies share it
    again = env.generate_counterfactual_experience(s, 1, s2)
    assert again[0].any() and np.array_equal(again[5].next_machine_state,
                                              first[5].next_machine_state)


def test_printing_an_env_shows_what_it_is_made_of():
    env = CrossProduct(Corridor(), LeftThenRight(), CorridorLF(), max_steps=10)
    assert str(env) == repr(env)
    assert "machine=LeftThenRight" in str(env) and "max_steps=10" in str(env)


def test_counterfactual_info_rows_use_a_subclass_encoding():
    """The rows SB3 agents store go through the same _get_obs as the env's observations."""
    class ScaledCP(CrossProduct):
        def _get_obs(self, ground_obs, u, c):
            return np.array([ground_obs[0] / 6, self.machine.index[u], *c], dtype=np.float32)

        def _to_ground_obs(self, obs):
            return np.array([round(obs[0] * 6)])

    env = ScaledCP(Corridor(), BounceCount(), CorridorLF())
    env.set_counterfactual_info()
    obs, _ = env.reset(seed=0)
    nxt, _, _, _, info = env.step(1)
    rows = info["counterfactual"]
    assert rows.obs.shape == (3, 3) and rows.next_obs.shape == (3, 3)
    batch = env.generate_counterfactual_experience(env.to_ground_obs(obs), 1,
                                                   env.to_ground_obs(nxt))
    real = (batch[0] == obs).all(axis=1)
    np.testing.assert_array_equal(rows.obs, batch[0][~real])
    np.testing.assert_array_equal(rows.next_obs, batch[2][~real])
    np.testing.assert_array_equal(rows.rewards, batch[3][~real])


# ----------------------------------------------------------------------------- hardening


def test_info_says_whether_the_ground_env_terminated():
    env = CrossProduct(Corridor(slip=0.0, terminal_at=6), LeftThenRight(), CorridorLF())
    _, info = env.reset(seed=0)
    assert "ground_terminated" not in info
    for action in (1, 1):  # 3 -> 5: nothing ends
        *_, terminated, _, info = env.step(action)
        assert not terminated and info["ground_terminated"] is False
    *_, terminated, _, info = env.step(1)  # 6: the ground env ends, the machine does not
    assert terminated and info["ground_terminated"] is True and info["machine_state"] == 0
    env.reset(seed=0)
    env.u = 1  # in state 1 the right end ends both, on the same step
    for action in (1, 1, 1):
        *_, terminated, _, info = env.step(action)
    assert terminated and info["ground_terminated"] is True and info["machine_state"] == -1


class Counted(Enum):
    A = 1
    B = 2


class IntCounted(IntEnum):
    A = 1
    B = 2


class OtherInt(IntEnum):
    A = 1
    B = 2


def int_machine():
    return RewardMachine(state_transitions={0: {"A": -1, "NOT A": 0}},
                         reward_transitions={0: {"A": 1, "NOT A": 0}})


@pytest.mark.parametrize("returned", [{1}, {True}, {OtherInt.A}, {Counted.A}, {1.0}, "A", {"A"}])
def test_only_members_of_the_vocabulary_are_events(returned):
    class IntLF(LabellingFunction):
        event_enum = IntCounted

        @event
        def always(self, s, a, s_prime):
            return returned

    env = CrossProduct(Corridor(), int_machine(), IntLF())
    env.reset(seed=0)
    with pytest.raises(LabellingError):
        env.step(0)


def test_int_enum_members_are_events():
    env = CrossProduct(Corridor(), int_machine(), lambda s, a, sp: {IntCounted.A})
    env.reset(seed=0)
    assert env.step(0)[2]  # terminated: A happened
    plain = CrossProduct(Corridor(), int_machine(), lambda s, a, sp: {1})
    plain.reset(seed=0)
    with pytest.raises(LabellingError, match="not their values"):
        plain.step(0)


def test_a_labelling_function_class_or_one_without_detectors_is_refused():
    with pytest.raises(TypeError, match="did you pass the class"):
        CrossProduct(Corridor(), LeftThenRight(), CorridorLF)

    class Empty(LabellingFunction):
        event_enum = CorridorEvent

        def left(self, s, a, s_prime):  # forgot @event
            return CorridorEvent.LEFT_END

    with pytest.raises(LabellingError, match="Empty has no detectors.*@event"):
        CrossProduct(Corridor(), LeftThenRight(), Empty())

    class Custom(LabellingFunction):  # its own __call__: no detectors needed
        event_enum = CorridorEvent

        def __call__(self, s, a, s_prime):
            return {CorridorEvent.LEFT_END} if s_prime[0] == 0 else set()

    CrossProduct(Corridor(), LeftThenRight(), Custom())


@pytest.mark.parametrize("max_steps", [0, -3, 2.5, "10", True])
def test_max_steps_must_be_a_positive_integer(max_steps):
    from crm.errors import CRMError

    with pytest.raises(CRMError, match="max_steps must be a positive integer"):
        CrossProduct(Corridor(), LeftThenRight(), CorridorLF(), max_steps=max_steps)


def _cf_inputs(env):
    obs, _ = env.reset(seed=0)
    nxt, *_ = env.step(1)
    return obs, nxt


BAD_TRANSITIONS = {
    "cross-product observation": lambda obs, nxt, env: (obs, 1, env.to_ground_obs(nxt)),
    "next cross-product observation": lambda obs, nxt, env: (env.to_ground_obs(obs), 1, nxt),
    "off the corridor": lambda obs, nxt, env: (np.array([9]), 1, np.array([3])),
    "wrong shape": lambda obs, nxt, env: (np.array([[3]]), 1, np.array([4])),
    "not a number": lambda obs, nxt, env: (np.array(["x"]), 1, np.array([4])),
    "action out of space": lambda obs, nxt, env: (np.array([3]), 7, np.array([4])),
    "action of the wrong kind": lambda obs, nxt, env: (np.array([3]), "right", np.array([4])),
}


@pytest.mark.parametrize("case", list(BAD_TRANSITIONS))
def test_counterfactual_experience_checks_its_inputs(case):
    env = make(slip=0.0)
    obs, nxt = _cf_inputs(env)
    s, a, s2 = BAD_TRANSITIONS[case](obs, nxt, env)
    with pytest.raises(ObservationError, match=r"expected shape \((1,)?\)"):
        env.generate_counterfactual_experience(s, a, s2)


def test_counterfactual_experience_names_a_cross_product_observation():
    env = make(slip=0.0)
    obs, nxt = _cf_inputs(env)
    with pytest.raises(ObservationError, match="shape of a cross-product observation"):
        env.generate_counterfactual_experience(obs, 1, env.to_ground_obs(nxt))
    rows = env.generate_counterfactual_experience(np.array([3.0]), 1, np.array([4.0]))
    assert len(rows[0]) == 2  # a float array of the integer space is fine


@pytest.mark.parametrize("state", [7, -5, "0", None, [0], True])
def test_setting_an_unknown_machine_state_is_an_error(state):
    from crm.errors import MachineDefinitionError

    env = make()
    with pytest.raises(MachineDefinitionError, match="unknown machine state"):
        env.u = state


@pytest.mark.parametrize("counters", [(-1,), (0.5,), (1, 1), (), "1", 2])
def test_setting_bad_counters_is_an_error(counters):
    from crm.errors import CounterError

    env = make(BounceCount)
    with pytest.raises(CounterError):
        env.c = counters


def test_stepping_from_a_terminal_state_set_by_hand_is_an_error():
    from crm.errors import MachineDefinitionError

    env = make()
    env.reset(seed=0)
    env.u = -1
    with pytest.raises(MachineDefinitionError, match="is terminal"):
        env.step(0)


def test_the_counterfactual_cache_is_capped_in_bytes():
    import tracemalloc

    from gridworlds.letter import LetterCountTask, LetterLF, LetterWorld

    class SmallCache(CrossProduct):
        counterfactual_cache_bytes = 1 << 20

    machine = LetterCountTask()
    machine.counter_bound = 400  # 802 configurations: ~45 kB per cached batch
    env = SmallCache(LetterWorld(), machine, LetterLF())
    env.set_counterfactual_info()
    machine.configuration_arrays()
    env.reset(seed=0)
    env.step(0)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    for k in range(300):  # 300 real configurations: 300 batches without a cap
        env.reset(seed=k)
        env.c = (k,)
        *_, info = env.step(0)
        assert len(info["counterfactual"].rewards) == 801
    held = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert held < 2 << 20, f"{held / 2**20:.1f} MB held by a cache capped at 1 MB"


def _lockstep_cases():
    from gridworlds.letter import LetterCountTask, LetterLF, LetterWorld
    from gridworlds.office import CoffeeMailTask, OfficeLF, OfficeWorld

    return {
        "letter count": (LetterWorld, LetterCountTask, LetterLF),
        "office coffee-mail": (OfficeWorld, CoffeeMailTask, OfficeLF),
        "corridor bounce": (Corridor, BounceCount, CorridorLF),
    }


@pytest.mark.parametrize("case", list(_lockstep_cases()))
def test_steps_agree_with_the_machine_step_by_step(case):
    """Every step (whatever is cached) equals the machine's own transition on the ground
    env's transition; the observations handed out are the caller's to change."""
    world, task, lf_cls = _lockstep_cases()[case]
    env = CrossProduct(world(), task(), lf_cls(), max_steps=40)
    shadow, machine, lf = world(), task(), lf_cls()
    eye = np.eye(len(machine.states), dtype=np.float32)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    s, _ = shadow.reset(seed=3)
    u, c, t = machine.u_0, tuple(machine.c_0), 0
    for _ in range(3000):
        a = int(rng.integers(env.action_space.n))
        obs[:] = -7.0  # the caller may write into what it was given
        obs, reward, terminated, truncated, info = env.step(a)
        s_next, *_ = shadow.step(a)
        events = lf(s, a, s_next)
        u_next, c_next, reward_fn = machine.transition(u, c, events)
        expected = np.concatenate([np.asarray(s_next, np.float32).ravel(),
                                   eye[machine.states.index(u_next)],
                                   np.asarray(c_next, np.float32)])
        assert np.array_equal(obs, expected)
        assert reward == reward_fn(s, a, s_next)
        assert info["events"] == frozenset(events)
        assert (info["machine_state"], info["counters"]) == (u_next, c_next)
        t += 1
        assert terminated == machine.is_terminal(u_next)
        assert truncated == (t >= 40)
        u, c, s = u_next, c_next, s_next
        if terminated or truncated:
            obs, _ = env.reset()
            s, _ = shadow.reset()
            u, c, t = machine.u_0, tuple(machine.c_0), 0


def test_errors_and_reward_callables_are_never_cached():
    calls = []

    def paid(s, a, s_prime):
        calls.append(s_prime)
        return 0.5

    rm = RewardMachine(
        state_transitions={0: {"LEFT_END": 0, "NOT LEFT_END": 0}},
        reward_transitions={0: {"LEFT_END": paid, "NOT LEFT_END": 0.0}},
    )
    env = CrossProduct(Corridor(slip=0.0), rm, CorridorLF(), max_steps=1000)
    env.reset(seed=0)
    for _ in range(6):
        env.step(0)  # walk left, then stay at the left end: LEFT_END every step there
    n = len(calls)
    assert n >= 3 and [env.step(0)[1] for _ in range(3)] == [0.5, 0.5, 0.5]
    assert len(calls) == n + 3  # the callable ran on every step, none was remembered

    flaky = {"bad": False}

    def lf(s, a, s_prime):
        return {"LEFT_END"} if flaky["bad"] else {CorridorEvent.LEFT_END}

    env = CrossProduct(Corridor(slip=0.0), LeftThenRight(), lf, max_steps=1000)
    env.reset(seed=0)
    env.step(1)
    env.step(0)
    flaky["bad"] = True
    for _ in range(2):  # refused every time, not only the first
        with pytest.raises(LabellingError):
            env.step(0)


@pytest.mark.parametrize("container", [set, frozenset, list, tuple])
def test_cached_steps_follow_a_labelling_function_that_changes_its_mind(container):
    """A step is looked up by the observation reached and used only when the events are the
    recorded ones: a labelling function that gives other events for the same observation
    (here: every other call), in any collection, is followed step by step, as is a machine
    configuration set by hand."""
    calls = {"n": 0}

    def flaky(s, a, s_prime):
        calls["n"] += 1
        events = CorridorLF()(s, a, s_prime)
        return container(events if calls["n"] % 2 else events - {CorridorEvent.LEFT_END})

    env = CrossProduct(Corridor(), BounceCount(), flaky, max_steps=30)
    shadow, machine = Corridor(), BounceCount()
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=5)
    s, _ = shadow.reset(seed=5)
    u, c, t = machine.u_0, tuple(machine.c_0), 0
    eye = np.eye(len(machine.states), dtype=np.float32)

    def encoded(s, u, c):
        return np.concatenate([np.asarray(s, np.float32).ravel(),
                               eye[machine.states.index(u)], np.asarray(c, np.float32)])

    assert np.array_equal(obs, encoded(s, u, c))
    for k in range(2000):
        a = int(rng.integers(3))
        if k % 97 == 50 and not machine.is_terminal(u):  # a configuration set by hand
            env.c = c = (int(rng.integers(3)),)
        obs, reward, terminated, truncated, info = env.step(a)
        s_next, *_ = shadow.step(a)
        calls["n"] -= 1  # the shadow labelling below is the same call again
        events = flaky(s, a, s_next)
        u_next, c_next, reward_fn = machine.transition(u, c, events)
        assert np.array_equal(obs, encoded(s_next, u_next, c_next))
        obs[:] = -1.0  # the caller's to change
        assert info["events"] == frozenset(events)
        assert (info["machine_state"], info["counters"]) == (u_next, c_next)
        assert reward == reward_fn(s, a, s_next)
        t += 1
        assert terminated == machine.is_terminal(u_next) and truncated == (t >= 30)
        u, c, s = u_next, c_next, s_next
        if terminated or truncated:
            obs, _ = env.reset()
            s, _ = shadow.reset()
            u, c, t = machine.u_0, tuple(machine.c_0), 0
            assert np.array_equal(obs, encoded(s, u, c))
            obs[:] = -1.0


def test_every_reset_observation_is_checked_until_seen():
    """A start observation is checked with gymnasium's test until one with the same dtype,
    shape and values has passed it: a bad one is refused every time, after good ones too,
    and so is one of another shape with the same bytes."""
    starts = iter([np.array([3]), np.array([3]), np.array([99]), np.array([99]),
                   np.array([[3]]), np.array([3], dtype=np.int32), np.array([3])])

    class Scripted(Corridor):
        def reset(self, *, seed=None, options=None):
            _, info = super().reset(seed=seed)
            obs = next(starts)
            self.pos = int(obs.reshape(-1)[0]) % self.n
            return obs, info

    env = CrossProduct(Scripted(), LeftThenRight(), CorridorLF())
    env.reset(seed=0)
    env.reset()
    for _ in range(3):  # [99] twice; [[3]]: the bytes of [3], another shape
        with pytest.raises(ObservationError, match="outside its observation_space"):
            env.reset()
    obs, _ = env.reset()  # an int32 [3] is inside the int64 box (gymnasium casts it)
    assert obs.tolist() == env.reset()[0].tolist()


def test_a_labelling_function_set_later_is_the_one_called():
    env = CrossProduct(Corridor(slip=0.0), LeftThenRight(), CorridorLF())
    env.reset(seed=0)
    assert env.step(0)[-1]["events"] == frozenset()  # 3 -> 2
    env.lf = lambda s, a, s_prime: {CorridorEvent.MIDDLE}
    assert env.step(0)[-1]["events"] == frozenset({CorridorEvent.MIDDLE})
    env.lf = CorridorLF()
    assert env.step(0)[-1]["events"] == frozenset({CorridorEvent.LEFT_END})  # 1 -> 0
