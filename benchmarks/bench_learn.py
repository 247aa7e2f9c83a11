"""How many random-play traces learn_machine needs to recover each office and craft task.

For each task: episodes of random play over objects (``random_traces(...,
explore="objects")``, seed 0; OfficeWorld, CraftWorld map 0, at most 1,000 steps each),
doubling from 8; the first count from which the learnt machine is ``equivalent`` to the
task's on the world's labels is reported, with the time ``learn_machine`` took on it (one
run, one core) and on the counts before. A task whose learning takes longer than
``--budget`` seconds at some count is reported as not recovered within the budget.

    PYTHONPATH=. OMP_NUM_THREADS=1 python benchmarks/bench_learn.py [--budget 300] [tasks...]

Results go to benchmarks/learn_results.json (resumable: finished tasks are skipped; --out
names another file) and a markdown table to the same name with .md.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from crm.automaton import equivalent, learn_machine
from crm.automaton.learn import random_traces

HERE = os.path.dirname(os.path.abspath(__file__))
JSON = os.path.join(HERE, "learn_results.json")
OFFICE = ["Coffee", "Mail", "CoffeeMail", "Patrol"]
CRAFT = ["Plank", "Stick", "Cloth", "Rope", "Bridge", "Bed", "Axe", "Shears", "Gold", "Gem"]


def task(name):
    if name in OFFICE:
        from gridworlds.office import OfficeEvent, make_office_task
        from gridworlds.office.tasks import TASKS

        return "office", make_office_task(name), TASKS[name](), OfficeEvent
    from gridworlds.craft import CraftEvent
    from gridworlds.craft.tasks import make_craft_task, task_machine

    return "craft", make_craft_task(name), task_machine(name), CraftEvent


def measure(name, budget, largest):
    world, env, true, events = task(name)
    labels = [set()] + [{e} for e in events]
    tried = []
    n = 8
    while n <= largest:
        traces = random_traces(env, n, seed=0, explore="objects")
        t0 = time.perf_counter()
        rm = learn_machine(traces, max_states=10, events=events)
        dt = time.perf_counter() - t0
        ok = equivalent(rm, true, labels)
        tried.append({"episodes": n, "steps": sum(map(len, traces)), "seconds": round(dt, 2),
                      "states": len(rm.nonterminal_states), "recovered": ok})
        print(name, tried[-1], flush=True)
        if ok or dt > budget:
            break
        n *= 2
    return {"world": world, "task": name, "true_states": len(true.nonterminal_states),
            "tried": tried}


def table(results):
    lines = ["| world | task | states | episodes | steps | seconds | seconds at fewer episodes |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        last = r["tried"][-1]
        before = ", ".join(f"{t['episodes']}: {t['seconds']}" for t in r["tried"][:-1]) or "-"
        if last["recovered"]:
            lines.append(f"| {r['world']} | {r['task']} | {r['true_states']} | "
                         f"{last['episodes']} | {last['steps']} | {last['seconds']} | {before} |")
        else:
            lines.append(f"| {r['world']} | {r['task']} | {r['true_states']} | not within "
                         f"{last['episodes']} (learnt {last['states']} states, "
                         f"{last['seconds']} s) | {last['steps']} | - | {before} |")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("tasks", nargs="*", default=OFFICE + CRAFT)
    parser.add_argument("--budget", type=float, default=300.0,
                        help="stop doubling once one learn_machine call takes longer")
    parser.add_argument("--largest", type=int, default=256, help="most episodes tried")
    parser.add_argument("--out", default=JSON, help="the results file (JSON)")
    args = parser.parse_args()
    json_path, md_path = args.out, os.path.splitext(args.out)[0] + ".md"
    done = {}
    if os.path.exists(json_path):
        with open(json_path) as fh:
            done = {r["task"]: r for r in json.load(fh)}
    for name in args.tasks:
        if name in done:
            continue
        done[name] = measure(name, args.budget, args.largest)
        tmp = json_path + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(list(done.values()), fh, indent=1)
        os.replace(tmp, json_path)
    order = [n for n in OFFICE + CRAFT if n in done]
    text = table([done[n] for n in order])
    if os.path.exists(md_path):  # keep the sections below the table (bench_learn_aalpy.py's)
        with open(md_path) as fh:
            old = fh.read()
        if "\n## " in old:
            text += old[old.index("\n## "):]
    with open(md_path + ".tmp", "w") as fh:
        fh.write(text)
    os.replace(md_path + ".tmp", md_path)
    print(text)


if __name__ == "__main__":
    main()
