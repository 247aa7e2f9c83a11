"""Machines: construction checks, stepping, configurations, export, drawing."""

from __future__ import annotations

import json
from enum import Enum, auto

import numpy as np
import pytest
from helpers import BounceCount, LeftThenRight, distance_to_left

from crm.automaton import CountingRewardMachine, RewardMachine
from crm.errors import (
    CounterError,
    FormulaSyntaxError,
    MachineDefinitionError,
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


def test_counter_going_negative_at_run_time_raises():
    m = crm_({0: {"A / (NZ)": 0, "A / (Z)": -1, "NOT A / (-)": 0}},
             {0: {"A / (NZ)": (-2,), "A / (Z)": (0,), "NOT A / (-)": (0,)}}, c_0=(3,), counter_bound=3)
    assert m.transition(0, (3,), {"A"})[1] == (1,)
    with pytest.raises(CounterError, match="would be negative"):
        m.transition(0, (1,), {"A"})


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
    with pytest.raises(CounterError, match="set counter_bound=N"):
        m.counterfactual_configurations()
    bounded = counting_up(counter_bound=5)
    assert bounded.counterfactual_configurations() == [(0, (i,)) for i in range(6)]


def test_user_configurations_are_validated():
    class Bad(type(counting_up(counter_bound=1))):
        pass

    m = counting_up(counter_bound=1)
    m.counterfactual_configurations = lambda: [(-1, (0,))]
    with pytest.raises(MachineDefinitionError, match="not a non-terminal state"):
        m.configuration_arrays()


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
