"""The fast chapters (notebooks 01-05), re-run: their outputs are not stale, and their checkers
reject wrong answers even under ``PYTHONOPTIMIZE=1``; so do the checkers of chapters 06-10, 12
and 13.

Each notebook runs once, top to bottom, in a fresh ``python3`` kernel started with
``PYTHONOPTIMIZE=1`` (``assert`` statements vanish there, so a checker built on them would
accept anything). Then

* the text of every committed output (at the full budget: ``CRM_FAST=0``) (streams, ``text/plain`` results and error names) must
  equal the new one, up to timings and memory addresses: an API change that alters what a
  chapter prints fails here until the chapter is re-executed and committed;
* cells appended after the last one feed each checker the known wrong answers (and a right
  answer given as an instance, where the exercise asks for a class): each wrong answer must
  raise the notebook's ``WrongAnswer``.

Chapters 06-10 train agents (07 and 08 also load the committed results in
``notebooks/results/``): their committed outputs come from the full budget and hold timings,
so they run at ``CRM_FAST=1`` (well under a minute each; their checkers work on any budget)
and only their checkers are probed, the same way.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
FAST = sorted(NOTEBOOKS.glob("0[1-5]_*.ipynb"))
#: chapters whose checkers are probed but whose outputs are not compared (they train agents)
PROBED_ONLY = sorted(p for p in NOTEBOOKS.glob("*.ipynb")
                     if p.name[:2] in ("06", "07", "08", "09", "10", "12", "13"))

_PROBE = '''
try:
    {call}
except WrongAnswer as err:
    print("REJECTED:", err)
else:
    print("ACCEPTED")
'''

#: notebook number -> (set-up code, [(what, checker call, should it be accepted?)])
PROBES: dict[str, tuple[str, list[tuple[str, str, bool]]]] = {
    "01": ('''
class _Ev(Enum):
    FLIP = auto()


class _OnA(LabellingFunction):
    @event
    def flip(self, s, a, s_prime) -> _Ev | None:
        return _Ev.FLIP if list(s_prime[1:]) == [1, 1] else None
''', [
        ("FLIP on every entry of the A cell", "check_flip_lf(_OnA)", False),
        ("the solution, as an instance", "check_flip_lf(FlipLFSolution())", True),
        ("never a room change", "check_room_change(lambda s, a, s_prime: set())", False),
        ("a list instead of a set",
         "check_room_change(lambda s, a, s_prime: list(room_change_solution(s, a, s_prime)))",
         False),
    ]),
    "02": ("", [
        ("A OR B for exactly one", 'check_formula("A OR B", lambda label: len(label & {"A", "B"})'
         ' == 1, ("A", "B"), "Exercise 1")', False),
        ("unfixed formulas", 'check_fixes(["COFFEE", "MAIL OR COFFEE", "OFFICE"])', False),
        ("one formula only", 'check_fixes(["COFFEE AND NOT DECORATION"])', False),
    ]),
    "03": ("", [
        ("the coffee task (mail ignored)", 'check_coffee_then_mail(TASKS["Coffee"])', False),
        ("the solution, as an instance", "check_coffee_then_mail(CoffeeThenMailSolution())",
         True),
        ("a wrong prediction", "check_patrol_prediction((SUCCESS, 1.0))", False),
    ]),
    "04": ('''
class _FiniteTwice(CountingRewardMachine):
    """Counts A's with its states up to n = 6 and never uses its counter: wrong from n = 7."""

    def _get_state_transitions(self):
        rows = {}
        for i in range(7):  # i A's seen
            rows[i] = {"A / (-)": i + 1 if i < 6 else FAILURE,
                       "B / (-)": SUCCESS if i == 0 else 10 + 2 * i,
                       "C / (-)": FAILURE, "/ (-)": i}
        for k in range(1, 13):  # k C's still to come
            rows[10 + k] = {"C / (-)": SUCCESS if k == 1 else 10 + k - 1,
                            "A OR B / (-)": FAILURE, "/ (-)": 10 + k}
        return rows

    def _get_counter_updates(self):
        return {u: {f: (0,) for f in row} for u, row in self._get_state_transitions().items()}

    def _get_reward_transitions(self):
        return {u: {f: 1.0 if t == SUCCESS else 0.0 for f, t in row.items()}
                for u, row in self._get_state_transitions().items()}
''', [
        ("a finite machine right up to n = 6", "check_twice(_FiniteTwice)", False),
        ("the solution, as an instance", "check_twice(TwiceSolution())", True),
        ("one configuration too many", "check_n_configurations(lambda b: 2 * (b + 1) + 1)",
         False),
    ]),
    "05": ("", [
        ("a constant decoder", "check_decode(lambda obs: (0, 0, 0))", False),
        ("no rows", "check_rows_by_hand(lambda machine, label: [])", False),
    ]),
    "06": ('''
def _cf_update_loop(q, g, a, g2, k, k2, r, done, lr, gamma):
    """Right numbers, one row at a time: a Python loop."""
    for i in range(len(k)):
        target = r[i] + (0.0 if done[i] else gamma * q[g2, k2[i]].max())
        q[g, k[i], a] += lr * (target - q[g, k[i], a])


def _cf_update_copy(q, *args):
    """Right numbers, on a copy."""
    q = q.copy()
    cf_update_solution(q, *args)
    return q


def _cf_update_no_done(q, g, a, g2, k, k2, r, done, lr, gamma):
    """Bootstraps past terminal rows."""
    q[g, k, a] += lr * (r + gamma * q[g2].max(axis=-1)[k2] - q[g, k, a])
''', [
        ("the first reach (section 3), not the settling point", "check_settled_at(first_reach)",
         False),
        ("the solution", "check_settled_at(settled_at_solution)", True),
        ("a Python loop over the rows", "check_cf_update(_cf_update_loop)", False),
        ("a copy instead of an in-place update", "check_cf_update(_cf_update_copy)", False),
        ("no terminal mask", "check_cf_update(_cf_update_no_done)", False),
        ("the solution", "check_cf_update(cf_update_solution)", True),
        ("one step short", "check_shortest_steps(lambda v, gamma: "
         "round(np.log(v) / np.log(gamma)))", False),
        ("a float", "check_shortest_steps(lambda v, gamma: "
         "float(shortest_steps_solution(v, gamma)))", False),
        ("the solution", "check_shortest_steps(shortest_steps_solution)", True),
    ]),
    "07": ("", [
        ("no progress rewards", "check_episode_return(lambda k1, k2, k3, d: "
         "-(k1 + k2 + k3 - 3) * d)", False),
        ("the navigation reward on the last step of each leg too",
         "check_episode_return(lambda k1, k2, k3, d: "
         "k1 * -(d + 10) + 10 + k2 * -(d + 5) + 10 + k3 * -d + 1000)", False),
        ("the solution", "check_episode_return(episode_return_solution)", True),
        ("one row per step for C-DQN too",
         "check_buffer_rows(standard_rows_solution, standard_rows_solution)", False),
        ("a row for the terminal state too",
         "check_buffer_rows(lambda steps: 4 * steps, standard_rows_solution)", False),
        ("the solution",
         "check_buffer_rows(buffer_rows_solution, standard_rows_solution)", True),
    ]),
    "08": ("", [
        ("one counter's values only", "check_n_configurations(lambda n: n + 1)", False),
        ("every pair of counter values", "check_n_configurations(lambda n: (n + 1) ** 2)",
         False),
        ("the solution", "check_n_configurations(n_configurations_solution)", True),
        ("one step per target", "check_shortest(lambda n: 2, lambda n: 20.0)", False),
        ("the steps right, the return of the two targets only",
         "check_shortest(shortest_episode_solution, lambda n: 20.0)", False),
        ("the solution", "check_shortest(shortest_episode_solution, best_return_solution)",
         True),
    ]),
    "09": ("", [
        ("all zeros", "check_label_values(lambda machine, labels, gamma: "
         "dict.fromkeys(machine.nonterminal_states, 0.0))", False),
        ("machine_values, whatever the labels", "check_label_values(lambda machine, labels, "
         "gamma: {u: v for (u, _), v in machine_values(machine, gamma).items()})", False),
        ("the solution", "check_label_values(label_values_solution)", True),
        ("the closed form, not the terms", "check_shaping_terms(lambda states, potential, "
         "gamma, terminal: gamma ** (len(states) - 1) * potential(states[-1]) "
         "- potential(states[0]))", False),
        ("the terminal's own potential", "check_shaping_terms(lambda states, potential, "
         "gamma, terminal: [gamma * potential(v) - potential(u) "
         "for u, v in zip(states, states[1:])])", False),
        ("the solution", "check_shaping_terms(shaping_terms_solution)", True),
        ("every edge to another state, failures included",
         "check_n_options(lambda machine: sum(edge.target != u for u in "
         "machine.nonterminal_states for edge in machine.edges[u]))", False),
        ("the solution", "check_n_options(n_options_solution)", True),
    ]),
    "10": ('''
_ring_iron_first = """0
[3]
(0,0,'!f',ConstantRewardFunction(0))
(0,1,'f',ConstantRewardFunction(0))
(1,1,'!g',ConstantRewardFunction(0))
(1,2,'g',ConstantRewardFunction(0))
(2,2,'!c',ConstantRewardFunction(0))
(2,3,'c',ConstantRewardFunction(1))
"""
''', [
        ("iron before gold", "check_ring(_ring_iron_first)", False),
        ("not a task file", 'check_ring("gold, then iron, then the workbench")', False),
        ("the solution", "check_ring(ring_solution)", True),
        ("the mean of the tasks' rates", "check_round_robin_rate(lambda returns, lengths: "
         "float(np.mean(np.array(returns) / np.array(lengths))))", False),
        ("the solution", "check_round_robin_rate(round_robin_rate_solution)", True),
        ("event names, not sets", 'check_telling(["WOOD", "IRON", "FACTORY"])', False),
        ("labels on which both machines agree", 'check_telling([{"WOOD"}, {"IRON"}])', False),
        ("one label too many", 'check_telling([set(), {"WOOD"}, {"IRON"}, {"FACTORY"}])',
         False),
        ("the solution", 'check_telling([{"WOOD"}, {"IRON"}, {"FACTORY"}])', True),
    ]),
    "12": ("", [
        ("the order forgotten", 'check_a_then_b("F A AND F B")', False),
        ("no decorations after A", 'check_a_then_b("NOT DECORATION U (A AND X F B)")', False),
        ("G, refused by from_ltlf", 'check_a_then_b("G NOT DECORATION")', False),
        ("the solution",
         'check_a_then_b("NOT DECORATION U (A AND X (NOT DECORATION U B))")', True),
        ("the mail task (coffee ignored)",
         'check_mail_spills("NOT DECORATION U (MAIL AND X (NOT DECORATION U OFFICE))")',
         False),
        ("a later mail saves a spill", 'check_mail_spills("NOT DECORATION U (MAIL AND X '
         '((NOT DECORATION AND NOT COFFEE) U OFFICE))")', False),
        ("the solution", 'check_mail_spills("(NOT DECORATION AND NOT MAIL) U (MAIL AND X '
         '((NOT DECORATION AND NOT COFFEE) U OFFICE))")', True),
    ]),
    "13": ('''
def _rewards_only(machine, traces):
    """Checks the rewards, ignores where the traces end."""
    for trace in traces:
        u = machine.u_0
        for step in trace:
            if machine.is_terminal(u):
                return False
            u, _, reward_fn = machine.transition(u, (), set(step[0]))
            if reward_fn(None, None, None) != step[1]:
                return False
    return True
''', [
        ("one complete trace", 'check_forcing_traces([[({"COFFEE"}, 0), ({"MAIL"}, 0), '
         '({"OFFICE"}, 1, True)]])', False),
        ("a dishonest reward", 'check_forcing_traces([[({"COFFEE"}, 1), ({"MAIL"}, 0), '
         '({"OFFICE"}, 1, True)]])', False),
        ("where the traces end ignored", "check_consistent(_rewards_only)", False),
        ("the solution", "check_consistent(consistent_solution)", True),
    ]),
}

_VOLATILE = [
    (re.compile(r"0x[0-9a-fA-F]{6,}"), "0x…"),  # memory addresses
    (re.compile(r"\d+(\.\d+)?\s?(s|ms|µs|us|ns|min)\b"), "<time>"),  # timings
    (re.compile(r"\d+(\.\d+)?\s?(it|steps|episodes)/s\b"), "<rate>"),
]


def _normalise(text: str) -> str:
    for pattern, repl in _VOLATILE:
        text = pattern.sub(repl, text)
    return "\n".join(line.rstrip() for line in text.strip().splitlines())


def _text(outputs: list) -> list[str]:
    """The text of a cell's outputs: streams (merged), text/plain results, error names."""
    out, stream = [], {"stdout": "", "stderr": ""}
    for o in outputs:
        kind = o["output_type"]
        if kind == "stream":
            stream[o["name"]] += "".join(o["text"])
        elif kind in ("execute_result", "display_data"):
            data = o.get("data", {})
            if "application/vnd.jupyter.widget-view+json" not in data and "text/plain" in data:
                out.append(_normalise("".join(data["text/plain"])))
        elif kind == "error":
            out.append(f"{o['ename']}: {o['evalue']}")
    return [_normalise(stream["stdout"])] + out


def _execute(path: Path, monkeypatch, budget: str = "0") -> tuple[dict, dict]:
    committed = nbformat.read(path, as_version=4)
    nb = copy.deepcopy(committed)
    setup, probes = PROBES[path.name[:2]]
    extra = [setup, "import sys\nprint('optimize', sys.flags.optimize)"]
    extra += [_PROBE.format(call=call) for _, call, _ in probes]
    nb.cells += [nbformat.v4.new_code_cell(code) for code in extra if code]
    monkeypatch.setenv("PYTHONOPTIMIZE", "1")
    monkeypatch.setenv("CRM_FAST", budget)  # "0": the budget of the committed outputs
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    return committed, nb


@pytest.mark.parametrize("path", FAST, ids=lambda p: p.name[:2])
def test_fast_chapter_outputs_are_current_and_checkers_reject(path, monkeypatch):
    committed, run = _execute(path, monkeypatch)
    n = len(committed.cells)
    stale = []
    for i, (old, new) in enumerate(zip(committed.cells, run.cells[:n])):
        if old.cell_type != "code":
            continue
        before, after = _text(old.outputs), _text(new.outputs)
        if before != after:
            stale.append(f"cell {i} ({old.source.splitlines()[0][:60]!r}):\n"
                         f"  committed: {json.dumps(before)[:600]}\n"
                         f"  now:       {json.dumps(after)[:600]}")
    assert not stale, (
        f"{path.name}: outputs differ from the committed ones; re-execute it (jupyter nbconvert "
        "--to notebook --execute --inplace) and commit:\n" + "\n".join(stale))

    _check_probes(path, run.cells[n:])


@pytest.mark.parametrize("path", PROBED_ONLY, ids=lambda p: p.name[:2])
def test_training_chapter_checkers_reject(path, monkeypatch):
    committed, run = _execute(path, monkeypatch, budget="1")
    _check_probes(path, run.cells[len(committed.cells):])


def _check_probes(path: Path, extra: list) -> None:
    """The appended cells ran under ``-O``; each probe was accepted or rejected as it should."""
    flags = "".join(o.get("text", "") for c in extra for o in c.outputs)
    assert "optimize 1" in flags, "the kernel did not run with PYTHONOPTIMIZE=1"
    _, probes = PROBES[path.name[:2]]
    results = ["".join(o.get("text", "") for o in c.outputs).strip() for c in extra[-len(probes):]]
    for (what, call, accept), result in zip(probes, results):
        if accept:
            assert "✓" in result and "ACCEPTED" in result, f"{call} ({what}): {result}"
        else:
            assert result.startswith("REJECTED:"), f"{call} ({what}) was not rejected: {result}"
