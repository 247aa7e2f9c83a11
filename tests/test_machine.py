"""Machines: construction checks, stepping, configurations, export, drawing."""

from __future__ import annotations

import json
from enum import Enum, auto

import numpy as np
import pytest
from helpers import BounceCount, LeftThenRight, distance_to_left
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crm.automaton import CountingRewardMachine, Machine, RewardMachine
from crm.errors import (
    CounterError,
    FormulaSyntaxError,
    LabellingError,
    MachineDefinitionError,
    RewardError,
    UnknownEventError,
)


def rm(transitions, rewards=None, **kw):
    rewards = rewards or {u: {f: 0 for f in row} for u, row in transitions.items()}
    return RewardMachine(state_transitions=transitions, reward_transitions=rewards, **kw)


def crm_(transitions, updates, rewards=None, **kw):
    rewards = rewards or {u: {f: 0 for f in row} for u, row in transitions.items()}
    return CountingRewardMachine(
        state_transitions=transitions, counter_updates=updates, reward_transitions=rewards, **kw
    )


# ----------------------------------------------------------------------------- construction errors


def test_incomplete_state_gives_an_example_label():
    with pytest.raises(MachineDefinitionError) as info:
        rm({0: {"A AND B": -1, "NOT A": 0}})
    msg = str(info.value)
    assert "state 0 has no formula for the events {A}" in msg
    assert "default edge 'TRUE'" in msg


def test_incomplete_crm_names_the_counter_pattern():
    with pytest.raises(MachineDefinitionError, match=r"the empty label \(no events\) with counters \(Z\)"):
        crm_({0: {"A / (-)": -1, "NOT A / (NZ)": 0}},
             {0: {"A / (-)": (0,), "NOT A / (NZ)": (-1,)}})


def test_completeness_only_asks_for_reachable_counter_patterns():
    # Listing 3 of the paper: state 1 has no edge for (T_2, c_0 != 0), which is unreachable.
    m = crm_(
        {0: {"T_1 / (Z,-)": 1, "T_1 / (NZ,-)": 0, "NOT T_1 / (-,-)": 0},
         1: {"T_2 / (Z,Z)": -1, "T_2 / (Z,NZ)": 1, "NOT T_2 / (-,-)": 1}},
        {0: {"T_1 / (Z,-)": (0, 0), "T_1 / (NZ,-)": (-1, 0), "NOT T_1 / (-,-)": (0, 0)},
         1: {"T_2 / (Z,Z)": (0, 0), "T_2 / (Z,NZ)": (0, -1), "NOT T_2 / (-,-)": (0, 0)}},
        c_0=(2, 2),
    )
    assert m.n_counters == 2
    with pytest.raises(MachineDefinitionError, match="was not reachable"):
        m.transition(1, (1, 0), {"T_2"})


def test_shadowed_and_unsatisfiable_formulas_are_rejected():
    with pytest.raises(MachineDefinitionError, match="'A AND B' in state 0 is covered"):
        rm({0: {"A": -1, "A AND B": 0, "NOT A": 0}})
    with pytest.raises(MachineDefinitionError, match="'A AND NOT A' in state 0 is never true"):
        rm({0: {"A AND NOT A": -1, "TRUE": 0}})


def test_keys_must_match_between_dicts_after_whitespace_normalisation():
    ok = RewardMachine(
        state_transitions={0: {"A  and B": -1, "NOT (A AND B)": 0}},
        reward_transitions={0: {"A AND B": 1, "not (A AND  B)": 0}},
    )
    assert ok.transition(0, (), {"A", "B"})[2](0, 0, 0) == 1.0
    with pytest.raises(MachineDefinitionError, match=r"missing \['NOT A'\]"):
        rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": 1}})
    with pytest.raises(MachineDefinitionError, match=r"missing states \[1\]"):
        rm({0: {"A": 1, "NOT A": 0}, 1: {"TRUE": -1}}, {0: {"A": 1, "NOT A": 0}})


@pytest.mark.parametrize("reward", ["ten", None, float("nan"), True, [1]])
def test_rewards_must_be_numbers_or_callables(reward):
    with pytest.raises(MachineDefinitionError, match="a reward must be a finite number or a callable"):
        rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": reward, "NOT A": 0}})


def test_decrement_requires_nz():
    with pytest.raises(CounterError, match="decrements counter 0 without requiring it to be non-zero"):
        crm_({0: {"A / (-)": 0, "NOT A / (-)": -1}}, {0: {"A / (-)": (-1,), "NOT A / (-)": (0,)}})


def test_counter_arity_is_checked_everywhere():
    with pytest.raises(CounterError, match="has 1 value.*2 counter"):
        crm_({0: {"A / (-,-)": 0, "NOT A / (-,-)": -1}},
             {0: {"A / (-,-)": (1,), "NOT A / (-,-)": (0, 0)}})
    with pytest.raises(FormulaSyntaxError, match="1 counter condition.*2 counter"):
        crm_({0: {"A / (-,-)": 0, "NOT A / (-)": -1}},
             {0: {"A / (-,-)": (1, 0), "NOT A / (-)": (0,)}})
    with pytest.raises(FormulaSyntaxError, match="2 counter condition.*1 counter"):
        crm_({0: {"A / (-,-)": 0, "NOT A / (-,-)": -1}},
             {0: {"A / (-,-)": (1, 0), "NOT A / (-,-)": (0, 0)}}, c_0=(0,))


def test_bad_shapes_and_targets():
    with pytest.raises(MachineDefinitionError, match="state ids must be integers"):
        rm({"start": {"TRUE": -1}})
    with pytest.raises(MachineDefinitionError, match="the target state must be an integer"):
        rm({0: {"TRUE": "end"}})
    with pytest.raises(MachineDefinitionError, match="u_0=5 has no state transitions"):
        rm({0: {"TRUE": -1}}, u_0=5)
    with pytest.raises(MachineDefinitionError, match="has no states"):
        rm({})
    with pytest.raises(MachineDefinitionError, match="has no state transitions: define _get_state_transitions"):
        RewardMachine()
    with pytest.raises(MachineDefinitionError, match="but a RewardMachine has no counters"):
        rm({0: {"TRUE / (-)": -1}})
    with pytest.raises(MachineDefinitionError, match="a machine without counters is a RewardMachine"):
        crm_({0: {"TRUE": -1}}, {0: {"TRUE": ()}})


class Ev(Enum):
    T_1 = auto()
    T_2 = auto()


def test_formulas_checked_against_a_given_vocabulary():
    with pytest.raises(UnknownEventError, match="did you mean 'T_2'") as info:
        rm({0: {"T_1": 1, "NOT T_1": 0}, 1: {"T_3": -1, "NOT T_3": 1}}, events=Ev)
    assert info.value.state == 1
    assert rm({0: {"T_1": -1, "NOT T_1": 0}}, env_prop_enum=Ev).events == ["T_1"]


# ----------------------------------------------------------------------------- stepping


def test_reward_machine_steps_and_terminates():
    m = LeftThenRight()
    assert m.states == [0, 1, -1] and m.terminal_states == [-1]
    u, c, r = m.transition(0, (), {"MIDDLE"})
    assert (u, c) == (0, ()) and r(None, None, [4]) == distance_to_left(None, None, [4])
    u, c, r = m.transition(0, (), {"LEFT_END"})
    assert u == 1 and r(0, 0, 0) == 1.0
    u, c, r = m.transition(1, (), {"RIGHT_END", "MIDDLE"})
    assert u == -1 and m.is_terminal(u) and r(0, 0, 0) == 10.0
    with pytest.raises(MachineDefinitionError, match="state -1 is terminal"):
        m.transition(-1, (), set())
    with pytest.raises(MachineDefinitionError, match="unknown machine state 7"):
        m.transition(7, (), set())


def test_counting_machine_counts():
    m = BounceCount()
    u, c = m.u_0, m.c_0
    trace = []
    for events in [{"LEFT_END"}, set(), {"LEFT_END"}, {"LEFT_END"}, {"MIDDLE"}, {"RIGHT_END"}]:
        u, c, r = m.transition(u, c, events)
        trace.append((u, c, r(0, 0, [0])))
    assert trace == [(0, (1,), 1.0), (0, (1,), -0.0), (0, (0,), 1.0), (1, (0,), 2.0),
                     (1, (0,), 0.0), (-1, (0,), 10.0)]


@pytest.mark.parametrize("decrement", [-2, -3, -10])
@pytest.mark.parametrize("counter", [0, 1])
def test_a_decrement_larger_than_one_is_refused_at_construction(decrement, counter):
    # NZ only guarantees a counter of at least 1: a larger decrement could make it negative,
    # and the configuration search would then enumerate negative counters for ever
    update = [0, 0]
    update[counter] = decrement
    with pytest.raises(CounterError, match=f"decrements counter {counter} by {-decrement}"):
        crm_({0: {"A / (NZ,NZ)": 0, "A / (-,-)": -1, "NOT A / (-,-)": 0}},
             {0: {"A / (NZ,NZ)": tuple(update), "A / (-,-)": (0, 0), "NOT A / (-,-)": (0, 0)}},
             c_0=(3, 3))


@pytest.mark.parametrize("c_0", [(-1,), (1.5,), (True,), ("1",), (None,), 3, "1", {0: 1}])
def test_initial_counters_must_be_non_negative_integers(c_0):
    with pytest.raises(CounterError, match="c_0 must be a sequence of non-negative integers"):
        counting_up(c_0=c_0, counter_bound=3)


@pytest.mark.parametrize("c_0", [(-1,), (2.0,)])
def test_initial_counters_given_as_a_class_attribute_are_checked_too(c_0):
    class Counting(CountingRewardMachine):
        def _get_state_transitions(self):
            return {0: {"A / (-)": 0, "/ (-)": 0}}

        def _get_counter_updates(self):
            return {0: {"A / (-)": (1,), "/ (-)": (0,)}}

        def _get_reward_transitions(self):
            return {0: {"A / (-)": 0, "/ (-)": 0}}

    Counting.c_0 = c_0
    with pytest.raises(CounterError, match="c_0"):
        Counting()


@pytest.mark.parametrize("bound", [-1, 2.5, "3", True, [3]])
def test_counter_bound_must_be_a_non_negative_integer(bound):
    with pytest.raises(CounterError, match="counter_bound must be a non-negative integer or None"):
        counting_up(counter_bound=bound)


@pytest.mark.parametrize("u_0", [1.5, "0", True, [0]])
def test_initial_state_must_be_an_integer(u_0):
    with pytest.raises(MachineDefinitionError, match="u_0"):
        rm({0: {"TRUE": -1}}, u_0=u_0)


@pytest.mark.parametrize("counters", [(-1,), (1.5,), (True,), "1", 1])
def test_transition_refuses_counters_that_are_not_non_negative_integers(counters):
    m = counting_up(counter_bound=3)
    with pytest.raises(CounterError):
        m.transition(0, counters, {"A"})


def test_first_matching_formula_wins():
    m = rm({0: {"A": 1, "B": 2, "TRUE": 0}, 1: {"TRUE": -1}, 2: {"TRUE": -1}})
    assert m.transition(0, (), {"A", "B"})[0] == 1
    assert m.transition(0, (), {"B"})[0] == 2
    assert m.transition(0, (), {"C"})[0] == 0  # unmentioned events are ignored


def test_batched_step_equals_single_steps():
    m = BounceCount()
    u_idx, counters = m.configuration_arrays()
    for events in [set(), {"LEFT_END"}, {"RIGHT_END"}, {"LEFT_END", "RIGHT_END"}]:
        nu, nc, edges = m.step_batch(u_idx, counters, m.label_bits(events))
        for i in range(len(u_idx)):
            u, c, _ = m.transition(m.states[u_idx[i]], tuple(counters[i]), events)
            assert (m.states[nu[i]], tuple(nc[i])) == (u, c)


def test_each_reward_callable_runs_once_per_batch():
    calls = []

    def shaped(s, a, s_prime):
        calls.append(1)
        return -1.5

    m = rm({0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
           {0: {"A": 1, "NOT A": shaped}, 1: {"B": 5, "NOT B": shaped}})
    u_idx, counters = m.configuration_arrays()
    _, _, edges = m.step_batch(u_idx, counters, m.label_bits(set()))
    assert list(m.rewards(edges, 0, 0, 0)) == [-1.5, -1.5]
    assert len(calls) == 1


# ----------------------------------------------------------------------------- subclass API


def test_published_method_names_and_property_initial_values():
    class Published(CountingRewardMachine):
        def __init__(self, n):
            self.n = n
            super().__init__()

        @property
        def u_0(self):
            return 0

        @property
        def c_0(self):
            return (self.n,)

        def _get_state_transition_function(self):
            return {0: {"A / (NZ)": 0, "A / (Z)": -1, "NOT A / (-)": 0}}

        def _get_counter_transition_function(self):
            return {0: {"A / (NZ)": (-1,), "A / (Z)": (0,), "NOT A / (-)": (0,)}}

        def _get_reward_transition_function(self):
            return {0: {"A / (NZ)": 0, "A / (Z)": 1, "NOT A / (-)": 0}}

        def sample_counter_configurations(self):
            return [(0,), (1,), (2,)]

    m = Published(2)
    assert m.c_0 == (2,)
    assert m.counterfactual_configurations() == [(0, (0,)), (0, (1,)), (0, (2,))]


def test_c_0_read_before_it_can_be_computed_is_explained():
    class Late(CountingRewardMachine):
        def __init__(self):
            super().__init__()
            self.n = 3

        @property
        def c_0(self):
            return (self.n,)

        def _get_state_transitions(self):
            return {0: {"/ (-)": -1}}

        def _get_counter_updates(self):
            return {0: {"/ (-)": (0,)}}

        def _get_reward_transitions(self):
            return {0: {"/ (-)": 0}}

    with pytest.raises(MachineDefinitionError, match="before calling super"):
        Late()


# ----------------------------------------------------------------------------- configurations


def test_default_configurations_are_the_reachable_ones():
    assert BounceCount().counterfactual_configurations() == [
        (0, (0,)), (0, (1,)), (0, (2,)), (1, (0,))]
    assert LeftThenRight().counterfactual_configurations() == [(0, ()), (1, ())]


def counting_up(**kw):
    return crm_({0: {"A / (-)": 0, "B / (Z)": -1, "B / (NZ)": 0, "/ (-)": 0}},
                {0: {"A / (-)": (1,), "B / (Z)": (0,), "B / (NZ)": (-1,), "/ (-)": (0,)}}, **kw)


def test_unbounded_counters_need_a_bound():
    m = counting_up()
    with pytest.raises(CounterError, match=r"counter 0 grows \(it reached 9999\); set counter_bound=N"):
        m.counterfactual_configurations()
    bounded = counting_up(counter_bound=5)
    assert bounded.counterfactual_configurations() == [(0, (i,)) for i in range(6)]


@pytest.mark.parametrize(("configs", "error", "fragment"), [
    ([(-1, (0,))], MachineDefinitionError, "not a non-terminal state"),
    ([(0.0, (0,))], MachineDefinitionError, "not a non-terminal state"),
    ([(0, (-1,))], CounterError, "non-negative integers"),
    ([(0, (0.5,))], CounterError, "non-negative integers"),
    ([(0, (True,))], CounterError, "non-negative integers"),
    ([(0, (1, 0))], CounterError, "has 2 counter value"),
    ([(0, 1)], CounterError, "non-negative integers"),
    ([(0, (1,)), (0, (1,))], MachineDefinitionError, "listed twice"),
    ([0], MachineDefinitionError, "not a pair"),
    ([(0, (1,), 2)], MachineDefinitionError, "not a pair"),
])
def test_user_configurations_are_validated(configs, error, fragment):
    m = counting_up(counter_bound=1)
    m.counterfactual_configurations = lambda: configs
    with pytest.raises(error, match=fragment):
        m.configuration_arrays()


@pytest.mark.parametrize("samples", [[(-1,)], [(0.5,)], [[1, 2]]])
def test_sampled_counter_configurations_are_validated(samples):
    m = counting_up(counter_bound=1)
    m.sample_counter_configurations = lambda: samples
    with pytest.raises(CounterError):
        m.configuration_arrays()


def test_a_sampler_that_never_ends_is_cut_off():
    import itertools

    m = counting_up(counter_bound=1)
    m.sample_counter_configurations = lambda: ((i,) for i in itertools.count())
    with pytest.raises(CounterError, match="more than 10000"):
        m.counterfactual_configurations()


def test_the_configuration_search_is_bounded_even_with_a_counter_bound():
    # two counters up to 10**6 each: a bound, but 10**12 configurations
    m = crm_({0: {"A / (-,-)": 0, "B / (-,-)": 0, "/ (-,-)": 0}},
             {0: {"A / (-,-)": (1, 0), "B / (-,-)": (0, 1), "/ (-,-)": (0, 0)}},
             counter_bound=10**6)
    with pytest.raises(CounterError, match=r"counter 0 grows.*counter 1 grows.*lower counter_bound"):
        m.counterfactual_configurations()
    m.max_configurations = 30
    with pytest.raises(CounterError, match="more than 30"):
        m.counterfactual_configurations()


# ----------------------------------------------------------------------------- export and drawing


def test_dict_and_json_round_trip_with_named_callables():
    m = BounceCount()
    data = m.to_dict()
    assert data["kind"] == "crm" and data["c_0"] == [2]
    assert data["transitions"]["0"][2]["reward"] == {"callable": "distance_to_left"}
    text = json.dumps(data)
    back = CountingRewardMachine.from_json(text, rewards={"distance_to_left": distance_to_left})
    assert back.to_dict() == data
    for u, c in back.counterfactual_configurations():
        for events in [set(), {"LEFT_END"}, {"RIGHT_END"}]:
            a, b = m.transition(u, c, events), back.transition(u, c, events)
            assert a[:2] == b[:2] and a[2](0, 0, [3]) == b[2](0, 0, [3])
    plain = rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": 2.5, "NOT A": 0}})
    assert RewardMachine.from_dict(plain.to_dict()).to_dict() == plain.to_dict()
    # a vocabulary given on import is checked, from JSON as from a dict
    with pytest.raises(UnknownEventError, match="'A'"):
        RewardMachine.from_json(plain.to_json(), events=["B", "C"])
    assert RewardMachine.from_json(plain.to_json(), events=["A", "B"]).to_dict() == plain.to_dict()


def test_export_refuses_unnamed_callables_and_import_names_missing_ones():
    m = rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": lambda s, a, sp: 1, "NOT A": 0}})
    with pytest.raises(MachineDefinitionError, match="has no usable name"):
        m.to_dict()
    data = BounceCount().to_dict()
    with pytest.raises(MachineDefinitionError, match="'distance_to_left' was not given.*closest 'distance_to_lef'"):
        CountingRewardMachine.from_dict(data, rewards={"distance_to_lef": distance_to_left})
    with pytest.raises(MachineDefinitionError, match="not a RewardMachine"):
        RewardMachine.from_dict(data, rewards={"distance_to_left": distance_to_left})


def test_drawing():
    dot = BounceCount().to_dot()
    assert '"0" -> "1" [label="LEFT_END / (Z) | r = 2"]' in dot
    assert "c += (-1)" in dot and "doublecircle" in dot and "distance_to_left" in dot
    ax = LeftThenRight().draw()
    texts = [t.get_text() for t in ax.texts]
    assert any("RIGHT_END | r = 10" in t for t in texts)
    assert len(ax.patches) >= 4
    import matplotlib.pyplot as plt

    plt.close("all")


def test_tables_are_arrays():
    m = BounceCount()
    assert m.table.shape == (2, 4, 2)  # states x 2**2 events x 2**1 zero patterns
    assert m.table.dtype == np.int32
    assert (m.table >= 0).all()


# ----------------------------------------------------------------------------- formula keys


@pytest.mark.parametrize("key", [1, None, ("A",), b"A"])
def test_formula_keys_must_be_strings(key):
    with pytest.raises(MachineDefinitionError, match="formulas are strings"):
        rm({0: {key: -1, "TRUE": 0}}, {0: {key: 1, "TRUE": 0}})


@pytest.mark.parametrize("twin", ["A  AND B", "a_1 and B".replace("a_1", "A"), "A AND\tB"])
def test_the_same_formula_twice_after_normalisation_is_refused(twin):
    with pytest.raises(MachineDefinitionError, match="are the same formula"):
        rm({0: {"A AND B": -1, twin: 0, "TRUE": 0}})


# ----------------------------------------------------------------------------- reward callables


def three(s, a, s_prime):
    return 1.0


class Bonus:
    def __call__(self, s, a, s_prime):
        return 2.0

    def method(self, s, a, s_prime):
        return 3.0


GOOD_CALLABLES = [three, Bonus(), Bonus().method, lambda *args: 1.0,
                  lambda s, a, s_prime, extra=0: 1.0, __import__("functools").partial(
                      lambda k, s, a, s_prime: k, 4.0)]
BAD_CALLABLES = [lambda s: 1.0, lambda s, a: 1.0, lambda s, a, s_prime, t: 1.0,
                 lambda *, s, a, s_prime: 1.0, float, int, Bonus, len]


@pytest.mark.parametrize("fn", GOOD_CALLABLES)
def test_reward_callables_that_take_the_transition_are_accepted(fn):
    m = rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": fn, "NOT A": 0}})
    assert np.isfinite(m.transition(0, (), {"A"})[2](0, 0, 0))


@pytest.mark.parametrize("fn", BAD_CALLABLES)
def test_reward_callables_that_cannot_take_the_transition_are_refused(fn):
    with pytest.raises(RewardError, match="state 0, formula 'A'"):
        rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": fn, "NOT A": 0}})


@pytest.mark.parametrize("value", [None, "1.0", float("nan"), float("inf"), True, np.bool_(True),
                                   [1.0], np.array([1.0, 2.0]), object(), 1j])
def test_a_reward_callable_returning_no_finite_number_is_named(value):
    def bonus(s, a, s_prime):
        return value

    m = rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": 1, "NOT A": bonus}})
    edge = m.edge_index(0, (), m.label_bits(set()))
    for call in (lambda: m.reward(edge, 0, 0, 0), lambda: m.rewards(np.array([edge]), 0, 0, 0)):
        with pytest.raises(RewardError, match=r"bonus of state 0, formula 'NOT A', returned"):
            call()


@pytest.mark.parametrize("value", [1, np.float32(0.5), np.int64(2), np.array(0.25),
                                   np.array([0.75], dtype=np.float32)])
def test_numeric_reward_values_are_accepted_as_floats(value):
    m = rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": 1, "NOT A": lambda s, a, sp: value}})
    edge = m.edge_index(0, (), 0)
    assert m.reward(edge, 0, 0, 0) == pytest.approx(float(np.asarray(value).reshape(())))
    assert isinstance(m.reward(edge, 0, 0, 0), float)


# ----------------------------------------------------------------------------- labels


class Other(Enum):
    T_1 = auto()


@pytest.mark.parametrize("events", ["T_1", b"T_1", 3, {1}, {True}, {Other.T_1}, {"T_3"}, {None}])
def test_labels_outside_a_known_vocabulary_are_refused(events):
    m = rm({0: {"T_1": -1, "NOT T_1": 0}}, events=Ev)
    with pytest.raises(LabellingError):
        m.transition(0, (), events)


def test_labels_by_member_or_name_and_unmentioned_events_without_a_vocabulary():
    m = rm({0: {"T_1": -1, "NOT T_1": 0}}, events=Ev)
    assert m.transition(0, (), {Ev.T_1})[0] == m.transition(0, (), {"T_1"})[0] == -1
    assert m.transition(0, (), {"T_2"})[0] == 0  # in the vocabulary, not mentioned
    free = rm({0: {"T_1": -1, "NOT T_1": 0}})  # no vocabulary: unmentioned names are ignored
    assert free.transition(0, (), {"ANYTHING"})[0] == 0
    with pytest.raises(LabellingError, match="the string 'T_1'"):
        free.transition(0, (), "T_1")


# ----------------------------------------------------------------------------- export names


def test_to_dict_refuses_different_callables_that_share_a_name():
    def make(value):
        def bonus(s, a, s_prime):
            return value
        return bonus

    m = rm({0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
           {0: {"A": make(1.0), "NOT A": 0}, 1: {"B": make(2.0), "NOT B": 0}})
    with pytest.raises(MachineDefinitionError, match="both named 'bonus'"):
        m.to_dict()
    same = make(1.0)
    shared = rm({0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
                {0: {"A": 0, "NOT A": same}, 1: {"B": 1, "NOT B": same}})
    assert shared.to_dict()["transitions"]["1"][1]["reward"] == {"callable": "bonus"}
    owner = Bonus()  # the same method of the same object, fetched twice, is one callable
    methods = rm({0: {"A": -1, "NOT A": 0}}, {0: {"A": owner.method, "NOT A": owner.method}})
    assert methods.to_dict()["transitions"]["0"][0]["reward"] == {"callable": "method"}


def _good_data():
    return BounceCount().to_dict()


def _edit(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        if value is KeyError:
            del target[path[-1]]
        else:
            target[path[-1]] = value
        return data
    return change


MALFORMED = {
    "not a dict": lambda d: [d],
    "unknown top key": _edit(("kind_",), "crm"),
    "no transitions": _edit(("transitions",), KeyError),
    "transitions a list": _edit(("transitions",), []),
    "state id not a number": lambda d: {**d, "transitions": {"zero": d["transitions"]["0"]}},
    "state id twice": lambda d: {**d, "transitions": {**d["transitions"],
                                                      " 1": d["transitions"]["1"]}},
    "rows a dict": _edit(("transitions", "1"), {"formula": "/ (-)"}),
    "row a string": _edit(("transitions", "1", 0), "RIGHT_END / (-)"),
    "row without reward": _edit(("transitions", "1", 0, "reward"), KeyError),
    "misspelt row key": lambda d: _edit(("transitions", "1", 0, "rewrad"), 1)(
        _edit(("transitions", "1", 0, "reward"), KeyError)(d)),
    "formula not a string": _edit(("transitions", "1", 0, "formula"), 7),
    "target a string": _edit(("transitions", "1", 0, "to"), "-1"),
    "target a float": _edit(("transitions", "1", 0, "to"), -1.0),
    "callable name not a string": _edit(("transitions", "0", 2, "reward"), {"callable": 3}),
    "callable misspelt key": _edit(("transitions", "0", 2, "reward"), {"calable": "f"}),
    "formula twice": _edit(("transitions", "1", 1, "formula"), "RIGHT_END  / (-)"),
    "negative c_0": _edit(("c_0",), [-2]),
    "fractional c_0": _edit(("c_0",), [1.5]),
    "c_0 a number": _edit(("c_0",), 2),
    "negative counter_bound": _edit(("counter_bound",), -1),
    "counter_bound a string": _edit(("counter_bound",), "3"),
    "fractional counter_bound": _edit(("counter_bound",), 2.5),
    "u_0 a string": _edit(("u_0",), "0"),
    "u_0 a float": _edit(("u_0",), 0.0),
    "update with a float": _edit(("transitions", "0", 0, "update"), [-1.0]),
    "update a string": _edit(("transitions", "0", 0, "update"), "-1"),
    "state_names a list": _edit(("state_names",), ["start"]),
    "unknown kind": _edit(("kind",), "dfa"),
    "c_0 in a reward machine": lambda d: {**rm({0: {"TRUE": -1}}).to_dict(), "c_0": [0]},
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_machine_data_is_a_crm_error(case):
    from crm.errors import CRMError

    data = MALFORMED[case](json.loads(json.dumps(_good_data())))
    with pytest.raises(CRMError) as info:
        CountingRewardMachine.from_dict(data, rewards={"distance_to_left": distance_to_left})
    assert type(info.value) is not CRMError and str(info.value)


@pytest.mark.parametrize("text", ["{", "", "[1, 2", 5, None])
def test_from_json_needs_json_text(text):
    with pytest.raises(MachineDefinitionError):
        Machine.from_json(text)


# ----------------------------------------------------------------------------- memory


def test_a_machine_with_many_events_keeps_no_list_copy_of_its_table():
    import tracemalloc

    any_event = " OR ".join(f"E{i}" for i in range(20))
    tracemalloc.start()
    m = rm({0: {any_event: -1, "TRUE": 0}})
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert m.table.nbytes == 4 << 20  # 2**20 labels, int32
    # the table itself, plus small temporaries: a Python-list mirror would add ~70 MB
    assert current < m.table.nbytes + (2 << 20)
    assert peak < 2 * m.table.nbytes + (4 << 20)
    assert m.transition(0, (), {"E19"})[0] == -1 and m.transition(0, (), set())[0] == 0


# ----------------------------------------------------------------------------- random machines

FUZZ_EVENTS = ("A", "B", "C")


@st.composite
def random_machine_spec(draw):
    """Dicts of a random machine: mostly well-formed, sometimes broken in one of many ways."""
    n_counters = draw(st.integers(0, 2))
    n_states = draw(st.integers(1, 4))
    # "break something" draws, rarely true (hypothesis favours the first element)
    rare = st.sampled_from([False] * 29 + [True])
    sometimes = st.sampled_from([False] * 4 + [True])

    def formula():
        events = draw(st.lists(st.sampled_from(FUZZ_EVENTS), max_size=2, unique=True))
        text = " AND ".join(e if draw(st.booleans()) else f"NOT {e}" for e in events)
        conds = tuple(draw(st.sampled_from(["Z", "NZ", "-"])) for _ in range(n_counters))
        if not n_counters:
            return text or "TRUE", conds
        return f"{text} / ({', '.join(conds)})", conds

    def update(conds):
        if draw(rare):
            return draw(st.sampled_from([(1,) * (n_counters + 1), (0.5,) * n_counters, None,
                                         tuple(draw(st.integers(-3, 2)) for _ in conds)]))
        return tuple(draw(st.integers(-1 if c == "NZ" else 0, 1)) for c in conds)

    def reward():
        if draw(rare):
            return draw(st.sampled_from([float("nan"), "1", None, True, lambda s, a, sp: 1.0,
                                         lambda s: 1.0, float]))
        return draw(st.one_of(st.integers(-3, 3), st.floats(-2, 2)))

    delta_u, delta_r, delta_c = {}, {}, {}
    for u in range(n_states):
        rows = {}
        for _ in range(draw(st.integers(1, 3))):
            text, conds = formula()
            rows.setdefault(text, conds)
        if not draw(sometimes):  # a trailing default edge, as users write them
            default = "/ (" + ", ".join("-" * n_counters) + ")" if n_counters else "TRUE"
            rows.setdefault(default, ("-",) * n_counters)
        delta_u[u] = {t: draw(st.integers(-2, n_states)) for t in rows}
        delta_r[u] = {t: reward() for t in rows}
        delta_c[u] = {t: update(conds) for t, conds in rows.items()}
    kwargs = {}
    if n_counters:
        kwargs["counter_updates"] = delta_c
        if draw(st.booleans()):
            kwargs["c_0"] = (draw(st.sampled_from([(1,) * (n_counters + 1), (1.5,) * n_counters,
                                                   (-1,) * n_counters]))
                             if draw(sometimes) else tuple(draw(st.integers(0, 3))
                                                      for _ in range(n_counters)))
        kwargs["counter_bound"] = draw(st.sampled_from([None, 0, 1, 3, 6, -1, 2.5]))
    if draw(sometimes):
        kwargs["u_0"] = draw(st.sampled_from([n_states, -1, 0.5, n_states - 1]))
    cls = CountingRewardMachine if n_counters else RewardMachine
    return cls, dict(state_transitions=delta_u, reward_transitions=delta_r, **kwargs)


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang("the machine's construction or configuration search did not finish in 10 s")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_machine_spec())
def test_random_machines_build_and_finish_their_configuration_search_or_raise_a_crm_error(spec):
    import signal

    from crm.automaton.machine import MAX_CONFIGURATIONS
    from crm.errors import CRMError

    cls, kwargs = spec
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, 10.0)
    try:
        try:
            m = cls(**kwargs)
        except CRMError:
            return
        try:
            configs = m.counterfactual_configurations()
            u_idx, counters = m.configuration_arrays()
        except CRMError:
            return
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert 0 < len(configs) <= MAX_CONFIGURATIONS
    assert (counters >= 0).all()
    bound = getattr(m, "counter_bound", None)
    if bound is not None:
        assert counters.max(initial=0) <= max(bound, *m.c_0, 0)
    # every reachable configuration has an edge for every label, and counters stay >= 0 (a
    # reward machine's configurations are all its non-terminal states, reachable or not: an
    # unreachable state may lack edges, and its rows are then left out)
    reachable = np.ones(len(u_idx), dtype=bool)
    if not m.n_counters:
        seen, todo = {m.u_0}, [m.u_0]
        while todo:
            u = todo.pop()
            for label in range(1 << len(m.events)):
                v = m.states[m.step_index(m.index[u], (), label)[1]]
                if not m.is_terminal(v) and v not in seen:
                    seen.add(v)
                    todo.append(v)
        reachable = np.array([m.states[i] in seen for i in u_idx])
    for label in range(1 << len(m.events)):
        next_u, next_c, edges = m.step_batch(u_idx, counters, label)
        assert (edges[reachable] >= 0).all() and (next_c >= 0).all()


# ---------------------------------------------------------------------------- edge rows


def test_from_edges_builds_the_machine_the_dictionaries_build():
    from crm.automaton import equivalent

    rows = [(0, "A / (-)", 0, 0.0, (1,)), (0, "B / (NZ)", 0, 0.0, (-1,)),
            (0, "B / (Z)", -1, 1.0, (0,)), (0, "/ (-)", 0, -0.1, (0,))]
    by_rows = CountingRewardMachine.from_edges(rows, counter_bound=3)
    by_dicts = CountingRewardMachine(
        state_transitions={0: {f: t for _, f, t, _, _ in rows}},
        reward_transitions={0: {f: r for _, f, _, r, _ in rows}},
        counter_updates={0: {f: c for _, f, _, _, c in rows}},
        counter_bound=3,
    )
    assert [(e.formula, e.target, e.reward, e.update) for e in by_rows.edges[0]] == [
        (e.formula, e.target, e.reward, e.update) for e in by_dicts.edges[0]]
    assert equivalent(by_rows, by_dicts, counter_bound=3)
    again = CountingRewardMachine.from_edges(
        [e for u in by_rows.nonterminal_states for e in by_rows.edges[u]], counter_bound=3)
    assert again.to_dict() == by_rows.to_dict()  # Edge objects are rows too


def test_a_subclass_can_define_its_edges_as_rows():
    class Coffee(RewardMachine):
        def _get_edges(self):
            return [(0, "C", 1, 0), (0, "NOT C", 0, 0), (1, "O", -1, 1), (1, "NOT O", 1, 0)]

    rm = Coffee()
    assert rm.transition(1, (), {"O"})[0] == -1 and rm.events == ["C", "O"]
    with pytest.raises(MachineDefinitionError, match="not both"):
        Coffee(state_transitions={0: {"TRUE": -1}}, edges=[(0, "TRUE", -1, 0)])


@pytest.mark.parametrize("rows, match", [
    ([(0, "A", 1)], r"edge row 0 is \(0, 'A', 1\); write \(source, formula, target, reward\)"),
    ([(0, "A", -1, 0), (0, " A ", -1, 1)], "two edges with formula"),
    ([("0", "A", -1, 0)], "source state is an integer"),
    ([(0, 3, -1, 0)], "formula is a string"),
    ([], "empty"),
    ("A -> B", "list of rows"),
    ([(0, "TRUE", -1, "x")], "reward"),
])
def test_malformed_edge_rows_are_refused(rows, match):
    with pytest.raises(MachineDefinitionError, match=match):
        RewardMachine.from_edges(rows)


def test_a_counting_row_needs_its_update():
    with pytest.raises(MachineDefinitionError, match="end with the counter update"):
        CountingRewardMachine.from_edges([(0, "A / (-)", -1, 1)])


def test_a_subclass_of_a_row_defined_task_overrides_one_dictionary():
    """Shipped tasks are rows (``_get_edges``); the paper's style still works on them: a
    subclass overrides one dictionary and calls ``super()`` (notebook 03 does this)."""
    from gridworlds.office import CoffeeTask

    def closer(s, a, s_prime):
        return 0.5

    class Shaped(CoffeeTask):
        def _get_reward_transitions(self):
            rewards = super()._get_reward_transitions()
            rewards[1]["NOT OFFICE AND NOT DECORATION"] = closer
            return rewards

    base, shaped = CoffeeTask(), Shaped()
    assert base._get_state_transitions() == shaped._get_state_transitions()
    assert shaped.transition(1, (), set())[2] is closer
    assert base.transition(1, (), set())[2] is not closer  # the parent is left as it was
    assert shaped.transition(0, (), {"COFFEE"})[0] == base.transition(0, (), {"COFFEE"})[0]
