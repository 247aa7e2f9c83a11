"""The exercise checkers of chapters 07 and 09-13 (``notebooks/_checks.py``): they accept the
reference answers and reject the wrong answers that passed them before (issue 23)."""

from __future__ import annotations

import importlib.util
import itertools
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from crm.shaping import machine_values

_PATH = Path(__file__).resolve().parents[1] / "notebooks" / "_checks.py"
_spec = importlib.util.spec_from_file_location("_checks", _PATH)
checks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(checks)
WrongAnswer = checks.WrongAnswer


def accepted(check, answer) -> bool:
    try:
        check(answer)
    except WrongAnswer:
        return False
    return True


# ----------------------------------------------------------------------------- 09.1


def label_values(machine, labels, gamma, tol=1e-12):
    """The reference: sweep until nothing changes."""
    values = {u: 0.0 for u in machine.nonterminal_states}
    while True:
        new = {}
        for u in values:
            best = -np.inf
            for label in labels:
                u2, _, reward_fn = machine.transition(u, (), label)
                later = 0.0 if machine.is_terminal(u2) else values[u2]
                best = max(best, reward_fn(None, None, None) + gamma * later)
            new[u] = best
        if max(abs(new[u] - values[u]) for u in values) < tol:
            return new
        values = new


def breadth_first_gamma_power(machine, labels, gamma):
    """gamma^(k-1), k the fewest edges to a terminal state over the labels: no rewards."""
    out = {}
    for u in machine.nonterminal_states:
        frontier, seen, k = {u}, {u}, 0
        while frontier:
            k += 1
            nxt = set()
            for v in frontier:
                for label in labels:
                    w = machine.transition(v, (), label)[0]
                    if machine.is_terminal(w):
                        out[u] = gamma ** (k - 1)
                        break
                    if w not in seen:
                        seen.add(w)
                        nxt.add(w)
                if u in out:
                    break
            if u in out:
                break
            frontier = nxt
        out.setdefault(u, 0.0)
    return out


def one_backward_sweep(machine, labels, gamma):
    """One pass from the last state to the first, no convergence loop."""
    values = {u: 0.0 for u in machine.nonterminal_states}
    for u in reversed(machine.nonterminal_states):
        best = -np.inf
        for label in labels:
            u2, _, reward_fn = machine.transition(u, (), label)
            later = 0.0 if machine.is_terminal(u2) else values[u2]
            best = max(best, reward_fn(None, None, None) + gamma * later)
        values[u] = best
    return values


def hard_coded_office_values(machine, labels, gamma):
    """The values the old checker showed, whatever the machine."""
    return {u: v for u, v in zip(machine.nonterminal_states, (0.81, 0.9, 0.9, 1.0))}


def machine_values_whatever_the_labels(machine, labels, gamma):
    return {u: v for (u, _), v in machine_values(machine, gamma).items()}


@pytest.mark.parametrize("wrong", [
    breadth_first_gamma_power, one_backward_sweep, hard_coded_office_values,
    machine_values_whatever_the_labels,
    lambda machine, labels, gamma: dict.fromkeys(machine.nonterminal_states, 0.0),
], ids=["gamma^(k-1), rewards ignored", "one backward sweep", "hard-coded values",
        "machine_values whatever the labels", "all zeros"])
def test_label_values_checker_rejects(wrong):
    assert not accepted(checks.check_label_values, wrong)


def test_label_values_checker_accepts_the_reference(capsys):
    assert accepted(checks.check_label_values, label_values)
    assert "✓" in capsys.readouterr().out


def test_the_back_edge_machine_needs_more_than_one_sweep():
    machine = checks._back_edge_machine()
    labels = checks._all_labels(machine)
    right, once = label_values(machine, labels, 0.9), one_backward_sweep(machine, labels, 0.9)
    assert right[0] == pytest.approx(0.68 / 0.19) and once[0] == pytest.approx(3.2)


# ----------------------------------------------------------------------------- 09.2


def shaping_terms(states, potential, gamma, terminal):
    phi = [0.0 if u in terminal else potential(u) for u in states]
    return [gamma * b - a for a, b in zip(phi, phi[1:])]


@pytest.mark.parametrize("wrong", [
    # the closed form the exercise asks to verify: one number, not the terms
    lambda states, potential, gamma, terminal: (
        gamma ** (len(states) - 1) * potential(states[-1]) - potential(states[0])),
    # the terms, with the terminal's own potential
    lambda states, potential, gamma, terminal: [
        gamma * potential(v) - potential(u) for u, v in zip(states, states[1:])],
    # the terms discounted (each times gamma^t)
    lambda states, potential, gamma, terminal: [
        gamma ** t * (gamma * (0.0 if v in terminal else potential(v)) - potential(u))
        for t, (u, v) in enumerate(zip(states, states[1:]))],
    # no gamma on the next potential
    lambda states, potential, gamma, terminal: [
        (0.0 if v in terminal else potential(v)) - potential(u)
        for u, v in zip(states, states[1:])],
], ids=["the closed form", "terminal potential kept", "discounted terms", "no gamma"])
def test_shaping_terms_checker_rejects(wrong):
    assert not accepted(checks.check_shaping_terms, wrong)


def test_shaping_terms_checker_accepts_the_reference():
    assert accepted(checks.check_shaping_terms, shaping_terms)


# ----------------------------------------------------------------------------- 09.3


def n_options(machine):
    pairs = set()
    for u in machine.nonterminal_states:
        for edge in machine.edges[u]:
            failure = (machine.is_terminal(edge.target) and not callable(edge.reward)
                       and edge.reward <= 0)
            if edge.target != u and not failure:
                pairs.add((u, edge.target))
    return len(pairs)


def failure_is_target_minus_two(machine):
    return len({(u, e.target) for u in machine.nonterminal_states for e in machine.edges[u]
                if e.target != u and e.target != -2})


def failure_is_reward_zero(machine):
    return len({(u, e.target) for u in machine.nonterminal_states for e in machine.edges[u]
                if e.target != u and not (machine.is_terminal(e.target) and e.reward == 0)})


def every_edge_to_another_state(machine):
    return sum(e.target != u for u in machine.nonterminal_states for e in machine.edges[u])


@pytest.mark.parametrize("wrong", [failure_is_target_minus_two, failure_is_reward_zero,
                                   every_edge_to_another_state])
def test_n_options_checker_rejects(wrong):
    assert not accepted(checks.check_n_options, wrong)


def test_n_options_checker_accepts_the_reference():
    assert accepted(checks.check_n_options, n_options)


# ----------------------------------------------------------------------------- 11.1

START, DOWN, RIGHT = 36, 2, 1


def fell(s, a, s_prime, width=12):
    start = 3 * width
    above = start - width + 1 <= s <= start - 2 and a == DOWN
    return {"FELL"} if s_prime == start and (above or (s == start and a == RIGHT)) else set()


def copied_cliff_lf(s, a, s_prime, width=12):
    """The chapter's CliffLF.fell, copied: the 12-wide cliff only."""
    above_the_cliff = 25 <= s <= 34 and a == DOWN
    off_the_start = s == START and a == RIGHT
    return {"FELL"} if s_prime == START and (above_the_cliff or off_the_start) else set()


_P = gym.make("CliffWalking-v1").unwrapped.P


def reads_the_environment_table(s, a, s_prime, width=12):
    """Gymnasium's own table: right for the 12-wide cliff only."""
    return {"FELL"} if s in _P and _P[s][a][0][2] == -100 else set()


@pytest.mark.parametrize("wrong", [copied_cliff_lf, reads_the_environment_table,
                                   lambda s, a, s_prime, width=12: set()])
def test_fell_checker_rejects(wrong):
    assert not accepted(checks.check_fell, wrong)


def test_fell_checker_accepts_the_reference():
    assert accepted(checks.check_fell, fell)


def test_the_checker_cliff_is_gymnasiums_at_width_12():
    table = checks.cliff_table(12)
    for s, moves in table.items():
        for a, (s2, fell_) in moves.items():
            [(_, s_prime, reward, _)] = _P[s][a]
            assert (int(s_prime), reward == -100) == (s2, fell_)


# ----------------------------------------------------------------------------- 11.2

NAMES = ("goal_a", "goal_b", "goal_c", "goal_d")


def test_gameable_checker_accepts_only_the_right_set():
    right = {"goal_b", "goal_c", "goal_d"}
    assert accepted(checks.check_gameable, right)
    for n in range(len(NAMES) + 1):
        for answer in itertools.combinations(NAMES, n):
            if set(answer) != right:
                assert not accepted(checks.check_gameable, set(answer)), answer


def test_gameable_checker_messages_name_no_detector():
    for answer in ({"goal_a", "goal_b", "goal_c", "goal_d"}, {"goal_b"}, {"goal_a"}):
        with pytest.raises(WrongAnswer) as info:
            checks.check_gameable(answer)
        assert not any(name in str(info.value) for name in NAMES), str(info.value)


def test_the_checkers_source_shows_no_answer_set():
    text = _PATH.read_text()
    assert "wanted = {" not in text and '{"goal_b", "goal_c", "goal_d"}' not in text


# ----------------------------------------------------------------------------- 10.2


@pytest.mark.parametrize("wrong", [
    lambda returns, lengths: float(np.mean(np.array(returns) / np.array(lengths))),
    lambda returns, lengths: sum(returns) / len(lengths),
], ids=["the mean of the tasks' rates", "return per task"])
def test_round_robin_checker_rejects(wrong):
    assert not accepted(checks.check_round_robin_rate, wrong)


def test_round_robin_checker_accepts_the_reference():
    assert accepted(checks.check_round_robin_rate, lambda r, n: sum(r) / sum(n))


# ----------------------------------------------------------------------------- 12.1, 12.2


@pytest.mark.parametrize("wrong", [
    "F A AND F B",                                   # the order forgotten
    "F (A AND X F B)",                               # the decorations forgotten
    "NOT DECORATION U (A AND X F B)",                # no decoration before A only
    "NOT DECORATION U B",                            # A forgotten
    "NOT DECORATION U (B AND X (NOT DECORATION U A))",  # the order swapped
    "G NOT DECORATION",                              # refused: no good prefix
    "F (A AND",                                      # malformed
    42,
])
def test_a_then_b_checker_rejects(wrong):
    assert not accepted(checks.check_a_then_b, wrong)


@pytest.mark.parametrize("right", [
    "NOT DECORATION U (A AND X (NOT DECORATION U B))",
    "(NOT DECORATION) UNTIL (A AND NEXT ((NOT DECORATION) UNTIL B))",
])
def test_a_then_b_checker_accepts(right):
    assert accepted(checks.check_a_then_b, right)


@pytest.mark.parametrize("wrong", [
    "NOT DECORATION U (MAIL AND X (NOT DECORATION U OFFICE))",  # the mail task
    # a spill leaves "fetch the mail again" open: the formula does not fail
    "NOT DECORATION U (MAIL AND X ((NOT DECORATION AND NOT COFFEE) U OFFICE))",
    # coffee forbidden before the mail too
    "(NOT DECORATION AND NOT COFFEE) U (MAIL AND X ((NOT DECORATION AND NOT COFFEE) U "
    "OFFICE))",
    # refused: G has no good prefix
    "NOT DECORATION U (MAIL AND X (NOT DECORATION U OFFICE)) AND G NOT COFFEE",
])
def test_mail_spills_checker_rejects(wrong):
    assert not accepted(checks.check_mail_spills, wrong)


def test_mail_spills_checker_accepts_the_reference():
    assert accepted(checks.check_mail_spills, "(NOT DECORATION AND NOT MAIL) U (MAIL AND X "
                                              "((NOT DECORATION AND NOT COFFEE) U OFFICE))")


def test_formula_checkers_do_not_show_their_formulas():
    text = _PATH.read_text()
    assert "X (NOT DECORATION U B)" not in text and "NOT COFFEE) U OFFICE" not in text


# ----------------------------------------------------------------------------- 13.1, 13.2

#: exercise 13.1 runs the learner: the learn extra (python-sat)
needs_pysat = pytest.mark.skipif(importlib.util.find_spec("pysat") is None,
                                 reason="exercise 13.1 needs python-sat (the learn extra)")

CO, MA, OF, NO = {"COFFEE"}, {"MAIL"}, {"OFFICE"}, set()
FORCING = [
    [(CO, 0), (MA, 0), (OF, 1, True)],
    [(MA, 0), (CO, 0), (OF, 0), (MA, 0), (OF, 1, True)],
    [(OF, 0), (MA, 0), (OF, 0), (CO, 0), (OF, 0), (CO, 0), (MA, 0), (CO, 0), (OF, 1, True)],
    [(NO, 0), (CO, 0), (NO, 0), (MA, 0), (MA, 0), (NO, 0), (OF, 1, True)],
]


@pytest.mark.parametrize("wrong", [
    [FORCING[0]],                                     # one trace: "the office pays"
    FORCING[:2],                                      # two: still too small a machine
    [[(CO, 0), (MA, 1), (OF, 1, True)]],              # a reward the task does not pay
    [[(CO, 0), (MA, 0), (OF, 1)]],                    # the task ended there
    [[(CO, 0), (MA, 0), (OF, 1, True), (NO, 0)]],     # goes on after the end
    [[({"COFFEE", "MAIL"}, 0)]],                      # two objects at once
    FORCING + [FORCING[0]] * 3,                       # more than six traces
    "COFFEE MAIL OFFICE",
])
@needs_pysat
def test_forcing_traces_checker_rejects(wrong):
    assert not accepted(checks.check_forcing_traces, wrong)


@needs_pysat
def test_forcing_traces_checker_accepts_the_reference():
    assert accepted(checks.check_forcing_traces, FORCING)


def consistent(machine, traces):
    for trace in traces:
        u = machine.u_0
        for step in trace:
            if machine.is_terminal(u):
                return False
            u, _, reward_fn = machine.transition(u, (), set(step[0]))
            ended = len(step) == 3 and bool(step[2])
            if reward_fn(None, None, None) != step[1] or machine.is_terminal(u) != ended:
                return False
    return True


def rewards_only(machine, traces):
    """Ignores where the traces end."""
    for trace in traces:
        u = machine.u_0
        for step in trace:
            if machine.is_terminal(u):
                return False
            u, _, reward_fn = machine.transition(u, (), set(step[0]))
            if reward_fn(None, None, None) != step[1]:
                return False
    return True


def total_return(machine, traces):
    """Compares each trace's return only, and ignores where the machine ends."""
    for trace in traces:
        u, total = machine.u_0, 0.0
        for step in trace:
            if machine.is_terminal(u):
                break
            u, _, reward_fn = machine.transition(u, (), set(step[0]))
            total += reward_fn(None, None, None)
        if total != sum(step[1] for step in trace):
            return False
    return True


def ends_early_is_fine(machine, traces):
    """Stops replaying a trace when the machine ends, as if the rest did not matter."""
    for trace in traces:
        u = machine.u_0
        for step in trace:
            if machine.is_terminal(u):
                break
            u, _, reward_fn = machine.transition(u, (), set(step[0]))
            ended = len(step) == 3 and bool(step[2])
            if reward_fn(None, None, None) != step[1] or machine.is_terminal(u) != ended:
                return False
    return True


def first_trace_only(machine, traces):
    return consistent(machine, traces[:1])


@pytest.mark.parametrize("wrong", [rewards_only, total_return, ends_early_is_fine,
                                   first_trace_only, lambda machine, traces: True])
def test_consistent_checker_rejects(wrong):
    assert not accepted(checks.check_consistent, wrong)


def test_consistent_checker_accepts_the_reference():
    assert accepted(checks.check_consistent, consistent)


# ----------------------------------------------------------------------------- 07.1, 07.2


def episode_return(k1, k2, k3, d):
    """The reference: each leg's navigation reward on all its steps but the last, then the
    progress reward."""
    return (k1 - 1) * -(d + 10) + 10 + (k2 - 1) * -(d + 5) + 10 + (k3 - 1) * -d + 1000


@pytest.mark.parametrize("wrong", [
    # every step of a leg pays the navigation reward, the tracking step too
    lambda k1, k2, k3, d: k1 * -(d + 10) + 10 + k2 * -(d + 5) + 10 + k3 * -d + 1000,
    # the offsets of u0 and u1 forgotten (distance only)
    lambda k1, k2, k3, d: (k1 + k2 + k3 - 3) * -d + 1020,
    # the same offset in every state
    lambda k1, k2, k3, d: (k1 + k2 + k3 - 3) * -(d + 10) + 1020,
    # the final reward forgotten
    lambda k1, k2, k3, d: episode_return(k1, k2, k3, d) - 1000,
], ids=["nav-on-tracking-step", "no-offsets", "one-offset", "no-final-reward"])
def test_episode_return_checker_rejects(wrong):
    assert not accepted(checks.check_episode_return, wrong)


def test_episode_return_checker_accepts_the_reference():
    assert accepted(checks.check_episode_return, episode_return)


@pytest.mark.parametrize("wrong", [
    (lambda steps: 4 * steps, lambda steps: steps),   # a row for the terminal state too
    (lambda steps: steps, lambda steps: steps),       # no counterfactual rows
    (lambda steps: 3 * steps, lambda steps: 3 * steps),  # DQN stores rows it never sees
], ids=["terminal-row", "no-counterfactual", "dqn-counterfactual"])
def test_buffer_rows_checker_rejects(wrong):
    assert not accepted(lambda fns: checks.check_buffer_rows(*fns), wrong)


def test_buffer_rows_checker_accepts_the_reference():
    assert accepted(lambda fns: checks.check_buffer_rows(*fns),
                    (lambda steps: 3 * steps, lambda steps: steps))
