"""A published passive learner on the traces bench_learn.py uses: AALpy 2.0's RPNI (Mealy).

For each task of ``learn_results.json`` (``bench_learn.py``'s results), the same traces
(``random_traces(env, n, seed=0, explore="objects")`` with ``n`` the episode count from which
``learn_machine`` recovered the task) are given to AALpy's ``run_RPNI(data,
automaton_type="mealy")``: each step is one Mealy transition, input = the label (its event
names sorted and joined by ``+``; ``-`` for the empty label), output = the reward (with ``!``
appended where the task ended); RPNI needs prefix-closed data, so every prefix of every trace
is one example, labelled with its last output. The Mealy machine it returns is read back as a
reward machine (an output with ``!`` leads to the terminal; an input a state never saw stays
there and pays 0, as ``learn_machine``'s "don't care") and checked with ``equivalent``
against the task's machine on the world's labels (the empty label and each single event).

Reported beside ``learn_machine``'s states and seconds on the same traces (measured again
here, in the same process, unless ``--ours-from-json``, which takes the seconds recorded in
``learn_results.json``): AALpy's states (all of its Mealy states; a task's terminal is not a
state there, so compare with our non-terminal states), its seconds (``run_RPNI`` alone, the
prefix-closed data built before) and whether it is equivalent; then, doubling the episodes
(the same seed) up to 512 while the traces stay under 40,000 steps, the fewest from which
AALpy's machine is equivalent.

    PYTHONPATH=. OMP_NUM_THREADS=1 python benchmarks/bench_learn_aalpy.py [tasks...]

Needs ``pip install "aalpy>=2.0"`` (the extra ``bench``). Prints a markdown table; ``--append``
adds it, with the command, to ``learn_results.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_learn import CRAFT, JSON, OFFICE, task  # noqa: E402

from crm.automaton import RewardMachine, equivalent, learn_machine  # noqa: E402
from crm.automaton.learn import random_traces  # noqa: E402


def _names(events):
    return sorted(e.name if hasattr(e, "name") else e for e in events)


def mealy_data(traces):
    """Prefix-closed (input sequence, last output) examples, RPNI's Mealy format."""
    data = []
    for trace in traces:
        inputs = []
        for step in trace:
            events, reward = step[0], step[1]
            ended = len(step) > 2 and bool(step[2])
            inputs.append("+".join(_names(events)) or "-")
            data.append((tuple(inputs), f"{float(reward):g}" + ("!" if ended else "")))
    return data


def as_reward_machine(model, event_names):
    """AALpy's Mealy machine as a reward machine over ``event_names``."""
    ids = {s: i for i, s in enumerate(model.states)}
    order = [model.initial_state] + [s for s in model.states if s is not model.initial_state]
    ids = {s: i for i, s in enumerate(order)}
    rows = []
    for s in order:
        for inp, target in s.transitions.items():
            out = s.output_fun[inp]
            ended = out.endswith("!")
            label = set() if inp == "-" else set(inp.split("+"))
            formula = " AND ".join(e if e in label else f"NOT {e}" for e in event_names)
            rows.append((ids[s], formula, -1 if ended else ids[target],
                         float(out.rstrip("!"))))
        rows.append((ids[s], "TRUE", ids[s], 0.0))
    return RewardMachine(event_names, edges=rows)


def measure(name, episodes, ours_seconds, largest=512, max_steps=40_000):
    from aalpy.learning_algs import run_RPNI

    world, env, true, events = task(name)
    names = [e.name for e in events]
    labels = [set()] + [{e} for e in events]
    traces = random_traces(env, episodes, seed=0, explore="objects")
    row = {"world": world, "task": name, "true_states": len(true.nonterminal_states),
           "episodes": episodes, "steps": sum(map(len, traces))}
    if ours_seconds is None:
        t0 = time.perf_counter()
        ours = learn_machine(traces, max_states=10, events=events)
        row["ours_seconds"] = round(time.perf_counter() - t0, 2)
        row["ours_states"] = len(ours.nonterminal_states)
        row["ours_equivalent"] = bool(equivalent(ours, true, labels))
        row["ours_measured"] = "here"
    else:
        row.update(ours_seconds, ours_measured="learn_results.json")
    data = mealy_data(traces)
    t0 = time.perf_counter()
    model = run_RPNI(data, automaton_type="mealy", print_info=False)
    row["aalpy_seconds"] = round(time.perf_counter() - t0, 2)
    if model is None:  # AALpy's answer to non-deterministic data
        row.update(aalpy_states=None, aalpy_equivalent=False)
    else:
        row["aalpy_states"] = len(model.states)
        row["aalpy_equivalent"] = bool(equivalent(as_reward_machine(model, names), true,
                                                  labels))
    row["examples"] = len(data)
    # how many episodes AALpy needs: doubling from the same count, while the traces stay
    # under max_steps (RPNI's prefix-closed data grows with the square of a trace's length)
    row["aalpy_recovered_at"] = episodes if row["aalpy_equivalent"] else None
    n = tried = episodes
    while row["aalpy_recovered_at"] is None and n < largest:
        n *= 2
        more = random_traces(env, n, seed=0, explore="objects")
        if sum(map(len, more)) > max_steps:
            break
        tried = n
        model = run_RPNI(mealy_data(more), automaton_type="mealy", print_info=False)
        if model is not None and equivalent(as_reward_machine(model, names), true, labels):
            row["aalpy_recovered_at"] = n
    row["aalpy_tried_up_to"] = tried
    print(row, flush=True)
    return row


def table(rows):
    lines = ["| world | task | true states | episodes | steps | ours: states | ours: s | "
             "ours: equivalent | AALpy RPNI: states | AALpy: s | AALpy: equivalent | "
             "AALpy: episodes to equivalent |",
             "|---|---|---:|---:|---:|---:|---:|---|---:|---:|---|---:|"]
    for r in rows:
        lines.append(
            f"| {r['world']} | {r['task']} | {r['true_states']} | {r['episodes']} | "
            f"{r['steps']} | {r['ours_states']} | {r['ours_seconds']} | "
            f"{'yes' if r['ours_equivalent'] else 'no'} | {r['aalpy_states']} | "
            f"{r['aalpy_seconds']} | {'yes' if r['aalpy_equivalent'] else 'no'} | "
            f"{r['aalpy_recovered_at'] or 'not within ' + str(r['aalpy_tried_up_to'])} |")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("tasks", nargs="*", default=OFFICE + CRAFT)
    parser.add_argument("--ours-from-json", nargs="*", default=[], metavar="TASK",
                        help="take learn_machine's states and seconds for these tasks from "
                             "learn_results.json instead of measuring them again")
    parser.add_argument("--append", action="store_true", help="append to learn_results.md")
    args = parser.parse_args()
    with open(JSON) as fh:
        recorded = {r["task"]: r for r in json.load(fh)}
    rows = []
    for name in args.tasks:
        r = recorded.get(name)
        if r is None or not r["tried"][-1]["recovered"]:
            print(f"{name}: not recovered in learn_results.json, skipped", flush=True)
            continue
        last = r["tried"][-1]
        ours = ({"ours_seconds": last["seconds"], "ours_states": last["states"],
                 "ours_equivalent": True} if name in args.ours_from_json else None)
        rows.append(measure(name, last["episodes"], ours))
    text = table(rows)
    print(text)
    if args.append:
        command = "PYTHONPATH=. OMP_NUM_THREADS=1 python benchmarks/bench_learn_aalpy.py " + \
            " ".join(args.tasks) + (" --ours-from-json " + " ".join(args.ours_from_json)
                                    if args.ours_from_json else "") + " --append"
        with open(os.path.join(HERE, "learn_results.md"), "a") as fh:
            fh.write("\n## AALpy 2.0 (RPNI, Mealy) on the same traces\n\n"
                     f"Command: `{command}`\n\n" + text)


if __name__ == "__main__":
    main()
