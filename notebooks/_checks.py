"""The exercise checkers of chapters 07, 09, 10 (exercise 2) and 11-13, out of sight.

A chapter imports its checkers from here (``from _checks import check_label_values``), so
that the cells above an answer cell do not show the expected values. A checker calls the
answer on cases it builds itself -- machines with back edges, rewards other than 1, negative
failure edges and the JAIR "falls-off" office machine; cliffs of several widths -- and
compares it with a reference computed here. It prints ✓, or raises :class:`WrongAnswer` with
a message that says what to look at (never the expected answer itself).

``tests/test_exercise_checks.py`` feeds every checker the reference answers and the known
wrong ones.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

__all__ = [
    "WrongAnswer",
    "check_buffer_rows",
    "check_episode_return",
    "check_fell",
    "check_gameable",
    "check_label_values",
    "check_n_options",
    "check_round_robin_rate",
    "check_shaping_terms",
    "cliff_table",
    "expect",
]


class WrongAnswer(Exception):
    """What a checker raises for a wrong answer; the message says what to look at."""


def expect(ok: bool, message: str) -> None:
    """Raise ``WrongAnswer(message)`` unless ``ok`` (not ``assert``, which ``python -O`` skips)."""
    if not ok:
        raise WrongAnswer(message)


def _not_attempted(exercise: int, what: str = "your function") -> None:
    print(f"Exercise {exercise}: not attempted yet — replace None by {what}.")


# ============================================================================ chapter 09


def _all_labels(machine: Any) -> list[set[str]]:
    """Every set of the machine's events (as names)."""
    events = machine.events
    return [set(c) for n in range(len(events) + 1) for c in itertools.combinations(events, n)]


def _reference_values(machine: Any, labels: list[set[str]], gamma: float,
                      tol: float = 1e-12) -> dict[int, float]:
    """Value iteration over the machine's non-terminal states, the labels restricted."""
    values = dict.fromkeys(machine.nonterminal_states, 0.0)
    for _ in range(100_000):
        new = {}
        for u in values:
            best = -np.inf
            for label in labels:
                u2, _, reward_fn = machine.transition(u, (), label)
                later = 0.0 if machine.is_terminal(u2) else values[u2]
                best = max(best, float(reward_fn(None, None, None)) + gamma * later)
            new[u] = best
        if max(abs(new[u] - values[u]) for u in values) < tol:
            return new
        values = new
    raise RuntimeError("the reference value iteration did not converge")


def _back_edge_machine() -> Any:
    """Rewards 0.5, 0.2 and 3 (none is 1), an edge back to the start and a failure that
    costs -1 (into the terminal -3): the best policy loops through the back edge."""
    from crm.automaton import RewardMachine

    return RewardMachine(
        state_transitions={0: {"A": 1, "B": -3, "TRUE": 0},
                           1: {"A": 0, "C": -1, "TRUE": 1}},
        reward_transitions={0: {"A": 0.5, "B": -1.0, "TRUE": 0.0},
                            1: {"A": 0.2, "C": 3.0, "TRUE": 0.0}})


def _chain_machine() -> Any:
    """Four stages whose rewards grow (0.1, 0.2, 0.4, then 2 at the end), a step back from
    stage 2 to stage 1, and a failure edge paying -2."""
    from crm.automaton import RewardMachine

    return RewardMachine(
        state_transitions={0: {"A": 1, "TRUE": 0},
                           1: {"B": 2, "D": -2, "TRUE": 1},
                           2: {"A": 1, "C": 3, "TRUE": 2},
                           3: {"D": -1, "TRUE": 3}},
        reward_transitions={0: {"A": 0.1, "TRUE": 0.0},
                            1: {"B": 0.2, "D": -2.0, "TRUE": 0.0},
                            2: {"A": 0.0, "C": 0.4, "TRUE": 0.0},
                            3: {"D": 2.0, "TRUE": 0.0}})


def _jair_coffee() -> Any:
    """The JAIR office coffee task (t1), read with their "falls-off" semantics: touching a
    decoration falls off the machine into the same terminal as the delivery, unpaid."""
    from importlib import resources

    from crm.automaton import RewardMachine
    from gridworlds.office import OfficeEvent

    text = (resources.files("gridworlds") / "data" / "jair" / "office" / "t1.txt").read_text()
    return RewardMachine.from_jair(text, OfficeEvent, semantics="falls-off")


def _machine_cases() -> dict[str, Any]:
    from gridworlds.office import TASKS

    cases = {f"office {task}": cls() for task, cls in TASKS.items()}
    cases["a machine with a back edge"] = _back_edge_machine()
    cases["a four-stage machine"] = _chain_machine()
    cases["the JAIR coffee machine (falls off)"] = _jair_coffee()
    return cases


def check_label_values(fn: Callable | None) -> None:
    """Exercise 09.1: ``fn(machine, labels, gamma) -> {u: V(u)}`` over the allowed labels."""
    if fn is None:
        _not_attempted(1)
        return
    from gridworlds.office import TASKS

    cases: list[tuple[str, Any, list[set[str]], float]] = []
    for name, machine in _machine_cases().items():
        for gamma in (0.8, 0.95):
            cases.append((f"{name}, every label, gamma {gamma}", machine,
                          _all_labels(machine), gamma))
    singles = [set()] + [{e} for e in TASKS["CoffeeMail"]().events]
    cases.append(("office CoffeeMail, no event or one object at a time, gamma 0.9",
                  TASKS["CoffeeMail"](), singles, 0.9))
    loop = _back_edge_machine()
    cases.append(("the machine with a back edge, labels {} and {A} only, gamma 0.9", loop,
                  [set(), {"A"}], 0.9))
    cases.append(("the machine with a back edge, labels {}, {B} and {C} only, gamma 0.9",
                  loop, [set(), {"B"}, {"C"}], 0.9))
    for what, machine, labels, gamma in cases:
        want = _reference_values(machine, labels, gamma)
        got = fn(machine, [set(label) for label in labels], gamma)
        expect(isinstance(got, dict) and set(got) == set(want),
               f"{what}: return {{u: value}} for the non-terminal states "
               f"{sorted(want)}, got {got!r}")
        for u in want:
            expect(isinstance(got[u], (int, float, np.floating)) and bool(
                       np.isclose(float(got[u]), want[u], atol=1e-6)),
                   f"{what}: your V({u}) = {got[u]!r} is not the value of state {u}. Does "
                   "your answer use each edge's reward, and sweep until no value changes "
                   "(an edge back to an earlier state needs more than one pass)?")
    print("✓ Exercise 1 passed")


def _shaping_cases(rng: np.random.Generator) -> Iterable[tuple[list[int], dict, float]]:
    for trial in range(200):
        table = dict(enumerate(rng.normal(size=5)))
        table[-1] = float(rng.normal())  # a terminal state's potential: not used after it
        states = rng.integers(0, 5, size=int(rng.integers(1, 30))).tolist()
        if trial % 2:
            states.append(-1)
        yield states, table, float(rng.uniform(0.5, 1.0))


def check_shaping_terms(fn: Callable | None) -> None:
    """Exercise 09.2: ``fn(states, potential, gamma, terminal)`` -> the list of shaping terms
    ``gamma * Phi(u_{t+1}) - Phi(u_t)``, with ``Phi = 0`` in a terminal state."""
    if fn is None:
        _not_attempted(2)
        return
    rng = np.random.default_rng(9)
    for states, table, gamma in _shaping_cases(rng):
        def phi(u: int, table: dict = table) -> float:
            return 0.0 if u == -1 else table[u]

        want = [gamma * phi(v) - phi(u) for u, v in zip(states, states[1:])]
        got = fn(list(states), table.__getitem__, gamma, {-1})
        expect(isinstance(got, (list, tuple, np.ndarray)),
               f"states {states}: return the list of the {len(want)} terms, one per step, "
               f"got {type(got).__name__} {got!r}")
        got = list(got)
        expect(len(got) == len(want),
               f"states {states}: {len(states)} states make {len(want)} steps, so "
               f"{len(want)} terms; you gave {len(got)}")
        for t, (g, w) in enumerate(zip(got, want)):
            expect(bool(np.isclose(float(g), w)),
                   f"states {states}, gamma {gamma:.3f}: term {t} (the step "
                   f"{states[t]} -> {states[t + 1]}) is {float(g):.6f}; it should be "
                   "gamma * Phi(next) - Phi(this), with Phi = 0 in a terminal state")
        discounted = sum(gamma**t * w for t, w in enumerate(want))
        closed = gamma ** (len(states) - 1) * phi(states[-1]) - phi(states[0])
        assert np.isclose(discounted, closed)  # the telescoping sum (a self-check)
    print("✓ Exercise 2 passed: for every episode tried, sum_t gamma^t * term_t = "
          "gamma^T Phi(u_T) - Phi(u_0)")


def _options_machines() -> dict[str, Any]:
    from crm.automaton import RewardMachine
    from gridworlds.office import TASKS

    machines = {task: cls() for task, cls in TASKS.items()}
    # two paths to the goal, a failure that pays 0 into the terminal -2, an edge back
    machines["loop"] = RewardMachine(
        state_transitions={0: {"A": 1, "B": 1, "C": -2, "NOT (A OR B OR C)": 0},
                           1: {"A": 0, "B": -1, "NOT (A OR B)": 1}},
        reward_transitions={0: {"A": 0, "B": 0, "C": 0, "NOT (A OR B OR C)": 0},
                            1: {"A": 0, "B": 1, "NOT (A OR B)": 0}})
    # a success into the terminal -2 and a failure that costs -1 into the terminal 7
    machines["costly failure"] = RewardMachine(
        state_transitions={0: {"A": 1, "B": 7, "TRUE": 0},
                           1: {"C": -2, "B": 7, "A": 0, "TRUE": 1}},
        reward_transitions={0: {"A": 0.0, "B": -1.0, "TRUE": 0.0},
                            1: {"C": 2.0, "B": -1.0, "A": 0.0, "TRUE": 0.0}})
    machines["the JAIR coffee machine (falls off)"] = _jair_coffee()
    machines["a machine with a back edge"] = _back_edge_machine()
    return machines


def check_n_options(fn: Callable | None) -> None:
    """Exercise 09.3: ``fn(machine)`` -> the number of HRM options (``HRMAgent``'s count)."""
    if fn is None:
        _not_attempted(3)
        return
    from crm.agents.hrm import HRMAgent
    from gridworlds.office import make_office_task

    env = make_office_task("Coffee")  # any cross-product will do: options are the machine's
    for name, machine in _options_machines().items():
        hrm = HRMAgent(env.__class__(env.ground_env, machine, env.lf))
        want = sum(len(hrm.options_at(u)) for u in machine.nonterminal_states)
        got = fn(machine)
        expect(got == want,
               f"{name}: you count {got!r} options, HRMAgent makes {want}. A failure edge "
               "is one into a terminal state (any id without edges) with a constant reward "
               "<= 0 -- whatever the terminal's id -- and edges to the same state count once")
    print("✓ Exercise 3 passed")


# ============================================================================ chapter 11

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3


def cliff_table(width: int) -> dict[int, dict[int, tuple[int, bool]]]:
    """The moves of a 4 x ``width`` CliffWalking: ``table[s][a] = (s', fell)``.

    Cells are ``row * width + column``; the start is the bottom-left cell ``3 * width``, the
    goal the bottom-right one, the cells between them the cliff. A move off the grid stays;
    a move into the cliff falls (back to the start). Cells the agent can stand on only (not
    the cliff, not the goal). For ``width=12`` this is Gymnasium's ``CliffWalking-v1``.
    """
    start, table = 3 * width, {}
    cliff = set(range(start + 1, start + width - 1))
    for s in range(4 * width):
        if s in cliff or s == 4 * width - 1:
            continue
        row, col = divmod(s, width)
        table[s] = {}
        for a, (dr, dc) in enumerate(((-1, 0), (0, 1), (1, 0), (0, -1))):
            r, c = min(max(row + dr, 0), 3), min(max(col + dc, 0), width - 1)
            s2 = r * width + c
            table[s][a] = (start, True) if s2 in cliff else (s2, False)
    return table


def check_fell(fn: Callable | None) -> None:
    """Exercise 11.1: ``fn(s, a, s_prime, width)`` -> ``{"FELL"}`` on a fall, else ``set()``."""
    if fn is None:
        _not_attempted(1)
        return
    for width in (12, 3, 5, 8, 20):
        for s, moves in cliff_table(width).items():
            for a, (s2, fell) in moves.items():
                got = fn(s, a, s2, width)
                expect(isinstance(got, (set, frozenset)), f"return a set, got {got!r}")
                want = {"FELL"} if fell else set()
                expect({getattr(e, "name", e) for e in got} == want,
                       f"a cliff {width} cells wide: s={s}, a={a}, s'={s2}: you say "
                       f"{set(got) or '{}'}, but this step is "
                       f"{'a fall' if fell else 'not a fall'}. Where is the cliff when the "
                       "grid is this wide?")
    print("✓ Exercise 1 passed")


_GAMEABLE = "91b421f1a8d2f1764f9a929b4151844056eb65b5ca4ca5e4e1b0ef7ac588f1d7"
_DETECTORS = ("goal_a", "goal_b", "goal_c", "goal_d")


def _digest(names: Iterable[str]) -> str:
    return hashlib.sha256(("gameable:" + ",".join(sorted(names))).encode()).hexdigest()


def check_gameable(answer: Any) -> None:
    """Exercise 11.2: the set of detector names that can fire away from the goal."""
    if answer is None:
        _not_attempted(2, "a set of names")
        return
    expect(isinstance(answer, (set, frozenset, list, tuple)),
           f"answer with a set of names, got {answer!r}")
    names = {str(name).strip() for name in answer}
    expect(names <= set(_DETECTORS),
           f"answer with names among {', '.join(_DETECTORS)}; got {sorted(names)}")
    expect(_digest(names) == _GAMEABLE,
           f"not the right set ({len(names)} name(s)). For each detector, imagine a step "
           "on which the agent does NOT move onto the goal cell: can the detector still "
           "return True?")
    print("✓ Exercise 2 passed")


# ============================================================================ chapter 10


def check_round_robin_rate(fn: Callable | None) -> None:
    """Exercise 10.2: ``fn(returns, lengths)`` -> the long-run reward per step of a
    round-robin over tasks with these expected episode returns and lengths."""
    if fn is None:
        _not_attempted(2)
        return
    rng = np.random.default_rng(10)
    for _ in range(20):
        n = int(rng.integers(1, 5))
        returns, lengths = rng.uniform(0, 1, n), rng.integers(5, 60, n)
        # simulate: rounds of one (deterministic) episode of each task, in turn
        reward = steps = 0.0
        for _round in range(50):
            for r, length in zip(returns, lengths):
                reward, steps = reward + r, steps + length
        got = fn(returns.tolist(), lengths.tolist())
        mean_rate = float(np.mean(returns / lengths))
        hint = (" -- that is the mean of the tasks' rates, which counts a short "
                "task's steps as much as a long one's"
                if np.isclose(got, mean_rate) else "")
        expect(bool(np.isclose(got, reward / steps)),
               f"returns {returns.round(2).tolist()}, lengths {lengths.tolist()}: "
               f"you gave {got:.5f}, a long round-robin earns {reward / steps:.5f} per "
               f"step{hint}")
    print("✓ Exercise 2 passed")


# ============================================================================ chapters 12, 13
#
# Chapter 12: a formula (a string) is compiled on OfficeWorld's labels and compared with a
# machine built here from dictionaries (the formula is not written down). Chapter 13: traces
# are checked against the task they claim to come from, then learnt from; a function
# ``consistent(machine, traces)`` is compared with a reference on cases built here.


def _office_world_labels() -> list[set[str]]:
    from gridworlds.office import OfficeEvent

    return [set()] + [{e.name} for e in OfficeEvent]


def _check_formula_task(answer: Any, exercise: int, reference: Any) -> None:
    from crm.automaton import Machine, find_counterexample
    from crm.errors import CRMError
    from gridworlds.office import OfficeEvent

    if answer is None:
        _not_attempted(exercise, "a formula (a string)")
        return
    expect(isinstance(answer, str), f"answer with a formula as a string, got {answer!r}")
    world = _office_world_labels()
    try:
        machine = Machine.from_ltlf(answer, OfficeEvent, labels=world)
    except CRMError as err:
        raise WrongAnswer(f"from_ltlf refuses the formula: {type(err).__name__}: {err}"
                          ) from None
    cex = find_counterexample(machine, reference, world)
    expect(cex is None, f"your formula is another task: {cex} (the first machine is your "
                        "formula's, the second the task's)")
    print(f"✓ Exercise {exercise} passed")


def _a_then_b_machine() -> Any:
    from crm.automaton import RewardMachine

    return RewardMachine(
        state_transitions={0: {"DECORATION": -2, "A": 1, "TRUE": 0},
                           1: {"DECORATION": -2, "B": -1, "TRUE": 1}},
        reward_transitions={0: {"DECORATION": 0, "A": 0, "TRUE": 0},
                            1: {"DECORATION": 0, "B": 1, "TRUE": 0}})


def _mail_spills_machine() -> Any:
    from crm.automaton import RewardMachine

    return RewardMachine(
        state_transitions={0: {"DECORATION": -2, "MAIL": 1, "TRUE": 0},
                           1: {"DECORATION OR COFFEE": -2, "OFFICE": -1, "TRUE": 1}},
        reward_transitions={0: {"DECORATION": 0, "MAIL": 0, "TRUE": 0},
                            1: {"DECORATION OR COFFEE": 0, "OFFICE": 1, "TRUE": 0}})


def check_a_then_b(answer: Any) -> None:
    """Exercise 12.1: a formula for "corner A, then corner B, never a decoration"."""
    _check_formula_task(answer, 1, _a_then_b_machine())


def check_mail_spills(answer: Any) -> None:
    """Exercise 12.2: a formula for "mail, then the office; coffee after the mail fails"."""
    _check_formula_task(answer, 2, _mail_spills_machine())


_CMO_EVENTS = ("COFFEE", "MAIL", "OFFICE")
_MAX_TRACES = 6


def _coffee_mail_office_machine() -> Any:
    from crm.automaton import RewardMachine

    goals = ("COFFEE", "MAIL", "OFFICE")
    return RewardMachine(
        state_transitions={u: {g: u + 1 if u < 2 else -1, "TRUE": u}
                           for u, g in enumerate(goals)},
        reward_transitions={u: {g: 1 if u == 2 else 0, "TRUE": 0}
                            for u, g in enumerate(goals)})


def _step_parts(step: Any, where: str) -> tuple[set[str], float, bool]:
    expect(isinstance(step, (tuple, list)) and len(step) in (2, 3),
           f"{where}: a step is (events, reward) or (events, reward, ended), got {step!r}")
    events = step[0]
    expect(isinstance(events, (set, frozenset, list, tuple)),
           f"{where}: the events are a set of names, got {events!r}")
    names = {getattr(e, "name", e) for e in events}
    expect(names <= set(_CMO_EVENTS), f"{where}: events come from {', '.join(_CMO_EVENTS)}, "
                                      f"got {sorted(map(str, names))}")
    expect(len(names) <= 1, f"{where}: the world shows one object at a time, got "
                            f"{sorted(names)}")
    return names, step[1], bool(step[2]) if len(step) == 3 else False


def check_forcing_traces(traces: Any) -> None:
    """Exercise 13.1: at most six honest traces of "coffee, then mail, then the office" from
    which ``learn_machine`` learns that task (on the labels {}, {COFFEE}, {MAIL}, {OFFICE})."""
    from crm.automaton import find_counterexample, learn_machine
    from crm.errors import CRMError

    if traces is None:
        _not_attempted(1, "a list of traces")
        return
    expect(isinstance(traces, (list, tuple)) and all(isinstance(t, (list, tuple))
                                                     for t in traces),
           "answer with a list of traces, each a list of (events, reward[, ended]) steps")
    expect(1 <= len(traces) <= _MAX_TRACES,
           f"use between 1 and {_MAX_TRACES} traces, got {len(traces)}")
    task = _coffee_mail_office_machine()
    for i, trace in enumerate(traces):
        u = task.u_0
        expect(len(trace) > 0, f"trace {i} is empty")
        for t, step in enumerate(trace):
            where = f"trace {i}, step {t}"
            expect(not task.is_terminal(u), f"{where}: the task had already ended; cut the "
                                            "trace after the step where it ends")
            names, reward, ended = _step_parts(step, where)
            u, _, reward_fn = task.transition(u, (), names)
            paid = float(reward_fn(None, None, None))
            expect(reward == paid, f"{where}: the task pays {paid:g} here, your trace says "
                                   f"{reward!r}; traces record what the task paid")
            expect(ended == task.is_terminal(u),
                   f"{where}: the task {'ends' if task.is_terminal(u) else 'goes on'} here, "
                   "your trace says otherwise (the third item, ended)")
    try:
        learnt = learn_machine(traces, max_states=4, events=list(_CMO_EVENTS))
    except CRMError as err:
        raise WrongAnswer(f"learn_machine refuses the traces: {type(err).__name__}: {err}"
                          ) from None
    world = [set()] + [{e} for e in _CMO_EVENTS]
    cex = find_counterexample(learnt, task, world)
    expect(cex is None, f"learn_machine learns a machine with {len(learnt.nonterminal_states)}"
                        f" state(s) that is not the task: {cex} (the first machine is the "
                        "learnt one, the second the task). Which trace would rule it out?")
    print("✓ Exercise 1 passed")


def _reference_consistent(machine: Any, traces: Any) -> bool:
    for trace in traces:
        u = machine.u_0
        for step in trace:
            if machine.is_terminal(u):
                return False  # the machine ended before the trace did
            u, _, reward_fn = machine.transition(u, (), set(step[0]))
            if float(reward_fn(None, None, None)) != float(step[1]):
                return False
            ended = bool(step[2]) if len(step) == 3 else False
            if machine.is_terminal(u) != ended:
                return False
    return True


def _consistency_cases() -> list[tuple[Any, list]]:
    from crm.automaton import RewardMachine

    every_second_a = RewardMachine(  # pays 2 on every second A, never ends
        state_transitions={0: {"A": 1, "TRUE": 0}, 1: {"A": 0, "TRUE": 1}},
        reward_transitions={0: {"A": 0, "TRUE": 0}, 1: {"A": 2, "TRUE": 0}})
    a_then_b = RewardMachine(  # A then B pays 1 and ends; C fails (ends, unpaid)
        state_transitions={0: {"C": -2, "A": 1, "TRUE": 0}, 1: {"C": -2, "B": -1, "TRUE": 1}},
        reward_transitions={0: {"C": 0, "A": 0, "TRUE": 0}, 1: {"C": 0, "B": 1, "TRUE": 0}})
    A, B, C, E = {"A"}, {"B"}, {"C"}, set()
    cases = [
        (every_second_a, [[(A, 0), (E, 0), (A, 2), (A, 0), (A, 2)]]),
        (every_second_a, [[(A, 0), (A, 2)], [(E, 0), (A, 0), (E, 0), (A, 2)]]),
        (every_second_a, [[(A, 0), (A, 0)]]),                 # a reward missed
        (every_second_a, [[(A, 0), (A, 2), (A, 0), (A, 0)]]),  # ... late in the trace
        (every_second_a, [[(A, 0), (A, 2, True)]]),            # ends, the machine does not
        (every_second_a, [[(A, 0), (A, 2)], [(A, 2)]]),        # the second trace is wrong
        (a_then_b, [[(A, 0), (E, 0), (B, 1, True)]]),
        (a_then_b, [[(A, 0), (B, 1)]]),                        # the machine ended there
        (a_then_b, [[(C, 0, True)], [(B, 0), (A, 0), (B, 1, True)]]),
        (a_then_b, [[(A, 0), (B, 1, True), (A, 0)]]),          # goes on after the end
        (a_then_b, [[(C, 0)]]),                                # a failure ends the task too
        (a_then_b, [[(E, 0)], [(A, 0)], [(A, 0), (C, 0, True)]]),
        (a_then_b, [[(B, 1, True)]]),
        (a_then_b, []),
    ]
    return cases


def check_consistent(fn: Callable | None) -> None:
    """Exercise 13.2: ``fn(machine, traces)`` -> whether the machine fits every trace."""
    if fn is None:
        _not_attempted(2)
        return
    for machine, traces in _consistency_cases():
        want = _reference_consistent(machine, traces)
        got = fn(machine, traces)
        expect(isinstance(got, (bool, np.bool_)), f"return True or False, got {got!r}")
        expect(bool(got) == want,
               f"{machine.events} machine, traces {traces}: you say {bool(got)}, but the "
               f"machine {'fits' if want else 'does not fit'} them. Replay each trace: the "
               "reward of every step, and whether the machine ends exactly where the trace "
               "says it ended (a step without a third item did not end the task)")
    print("✓ Exercise 2 passed")


# ============================================================================ chapter 07


def check_episode_return(fn: Callable | None) -> None:
    """07 ex.1: ``fn(k1, k2, k3, d)``, the return of an episode whose legs take ``k1, k2, k3``
    steps at distance ``d`` from the target sought, against episodes replayed through
    ``PuckSequenceRM`` itself."""
    if fn is None:
        _not_attempted(1)
        return
    from gridworlds.puck import OBS_TARGETS, PuckSequenceRM

    machine = PuckSequenceRM()
    rng = np.random.default_rng(0)
    for _ in range(20):
        k = rng.integers(1, 30, size=3)
        d = float(rng.uniform(0.2, 1.5))
        u, total = machine.u_0, 0.0
        for i, steps in enumerate(k):
            for t in range(steps):
                s_prime = np.zeros(20)
                s_prime[OBS_TARGETS[i]] = d  # the target sought, d away along x
                label = {f"T_{i + 1}"} if t == steps - 1 else set()
                u, _, reward = machine.transition(u, (), label)
                total += reward(None, None, s_prime)
        got = fn(int(k[0]), int(k[1]), int(k[2]), d)
        expect(isinstance(got, (int, float, np.floating)) and abs(got - total) <= 1e-6,
               f"legs of {[int(x) for x in k]} steps at distance {d:.3f}: you said {got!r}, "
               "which is not the return the machine pays (look at the step of each leg that "
               "tracks its target, and at each state's navigation reward)")
    print("✓ Exercise 1 passed")


def check_buffer_rows(fn_cf: Callable | None, fn_std: Callable | None) -> None:
    """07 ex.2: rows held by the replay buffers of C-DQN and DQN after ``steps`` env steps,
    counted on real agents."""
    if fn_cf is None or fn_std is None:
        _not_attempted(2, "your functions")
        return
    import gymnasium as gym
    from stable_baselines3 import DQN

    import gridworlds  # noqa: F401  (registers the ids)
    from crm.agents.sb3 import CounterfactualDQN

    for cls, fn in ((CounterfactualDQN, fn_cf), (DQN, fn_std)):
        for steps in (37, 150):
            env = gym.make("gridworlds/PuckWorld-Sequence-v1", variant="sparse")
            agent = cls("MlpPolicy", env, learning_starts=10_000, buffer_size=10_000,
                        train_freq=1, seed=0, device="cpu")
            agent.learn(steps)
            rows, got = agent.replay_buffer.size(), fn(steps)
            expect(got == rows, f"{cls.__name__}, {steps} steps: you said {got!r}; count "
                                "the rows one real step adds")
            env.close()
    print("✓ Exercise 2 passed")
