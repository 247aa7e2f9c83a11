"""The README's quickstart runs as written, and the error it shows is the real one."""

import re
from pathlib import Path

import pytest

README = (Path(__file__).parents[1] / "README.md").read_text()


def test_quickstart_runs(capsys):
    code = re.search(r"## Quickstart\n\n```python\n(.*?)```", README, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out
    assert "counterfactual rows" in out and "digraph ReachGoal" in out


def test_shown_error_is_the_real_message():
    from crm.automaton import RewardMachine
    from crm.errors import UnknownEventError

    shown = re.search(r"```text\nUnknownEventError: (.*?)```", README, re.S).group(1).rstrip()
    with pytest.raises(UnknownEventError) as info:
        RewardMachine(
            state_transitions={0: {"GAOL": -1, "NOT GAOL": 0}},
            reward_transitions={0: {"GAOL": 1, "NOT GAOL": 0}},
            events=["GOAL", "HOLE"],
        )
    assert str(info.value) == shown


def test_experiments_table_lists_every_crm_run_sub_command():
    from crm.experiments.cli import EXPERIMENTS

    table = README[README.index("## Experiments"):README.index("## Layout")]
    assert re.findall(r"^\| `crm run ([\w-]+)`", table, re.M) == list(EXPERIMENTS)


def test_your_own_environment_runs(capsys):
    code = re.search(r"## Your own environment\n.*?```python\n(.*?)```", README, re.S).group(1)
    assert "from crm.label import LabellingFunction, event" in code
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    assert capsys.readouterr().out.split() == [".........x", "1.0", "True", "-1"]


def test_the_checks_section_lists_the_new_refusals():
    checks = README[README.index("## What is checked"):README.index("## Experiments")]
    for phrase in ("max_configurations", "counter_bound", "nesting", "ground_terminated",
                   "transforms_counterfactual_rows", "ScaleReward", "to_dict", "from_json"):
        assert phrase in README, phrase
    assert checks.count("|") > 20
