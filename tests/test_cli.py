"""The ``crm`` command line (budgets shrunk by CRM_FAST=1, set in conftest.py)."""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from crm import cli
from crm.solve import solve
from gridworlds.office import make_office_task

ROOT = Path(__file__).resolve().parents[1]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_fast_budgets_are_in_force():
    assert os.environ.get("CRM_FAST") == "1" and cli.fast()


def test_run_office_writes_curves_plot_and_summary(tmp_path, capsys):
    assert cli.main(["run", "office", "--out", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    steps, seeds, every = cli.OFFICE.fast
    rows = read_csv(tmp_path / "curves.csv")
    assert len(rows) == 4 * 2 * seeds * (steps // every)
    assert {r["task"] for r in rows} == {"Coffee", "Mail", "CoffeeMail", "Patrol"}
    assert {r["agent"] for r in rows} == {"QL", "CQL"} and {r["seed"] for r in rows} == {"0", "1"}
    optimum = solve(make_office_task("Coffee")).reward_per_step(0.1)
    for r in rows:
        if r["task"] == "Coffee":
            assert float(r["normalised"]) == pytest.approx(float(r["reward_per_step"]) / optimum,
                                                           rel=1e-4, abs=1e-6)
    assert (tmp_path / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for word in ("Coffee", "Patrol", "steps to 0.9", "final normalised", "wrote"):
        assert word in out
    assert out.count("| CQL   |") == 4


def test_run_letter_in_parallel_matches_one_process(tmp_path, capsys):
    one, two = tmp_path / "one", tmp_path / "two"
    args = ["run", "letter", "--no-progress", "--steps", "600", "--every", "200"]
    assert cli.main([*args, "--out", str(one), "--jobs", "1"]) == 0
    assert cli.main([*args, "--out", str(two), "--jobs", "2"]) == 0
    assert read_csv(one / "curves.csv") == read_csv(two / "curves.csv")  # seeded, whatever runs it
    assert len(read_csv(one / "curves.csv")) == 2 * 2 * 3
    assert "count" in capsys.readouterr().out


def test_usage_errors_and_help(capsys):
    assert cli.main([]) == 2
    assert cli.main(["run"]) == 2
    assert cli.main(["run", "nowhere"]) == 2
    assert cli.main(["run", "office", "--seeds", "0"]) == 2
    assert "positive integer" in capsys.readouterr().err
    assert cli.main(["run", "letter", "--steps", "100", "--every", "200"]) == 2
    assert "--every (200) must not exceed --steps (100)" in capsys.readouterr().err
    assert cli.main(["run", "--help"]) == 0
    help_text = capsys.readouterr().out
    assert "office" in help_text and "letter" in help_text


def test_experiments_are_a_dict_of_sub_commands(monkeypatch, capsys):
    seen = {}

    def add_arguments(parser):
        parser.add_argument("--level", type=int, default=1)

    def run(args):
        seen["level"] = args.level
        return 7

    monkeypatch.setitem(cli.EXPERIMENTS, "puck-rm", cli.Experiment("a later one", run,
                                                                   add_arguments))
    assert cli.main(["run", "puck-rm", "--level", "3"]) == 7 and seen == {"level": 3}


def test_console_script_and_module_entry_points():
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert re.search(r'\[project\.scripts\]\s+crm = "crm\.cli:main"', pyproject)
    done = subprocess.run([sys.executable, "-m", "crm.cli", "run", "letter", "--help"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0 and "--seeds" in done.stdout and "--jobs" in done.stdout


def test_run_puck_crm_trains_the_chosen_algorithms(tmp_path, capsys):
    from crm import casestudies

    out = tmp_path / "puck"
    assert cli.main(["run", "puck-crm", "--out", str(out), "--no-progress",
                     "--algos", "CounterfactualTD3,PPO", "--steps", "200"]) == 0
    rows = read_csv(out / "case2_curves.csv")
    assert {r["algo"] for r in rows} == {"CounterfactualTD3", "PPO"} and {r["seed"] for r in rows} == {"0"}
    assert {int(r["steps"]) for r in rows if r["algo"] == "CounterfactualTD3"} == {0, 200}
    summary = (out / "case2_summary.txt").read_text()
    assert summary.strip() == casestudies.summary_table(casestudies.read_csv(
        out / "case2_curves.csv")[2]).strip()
    assert "C-TD3" in capsys.readouterr().out
    assert (out / "case2_curves.png").read_bytes()[:4] == b"\x89PNG"


def test_run_puck_rm_refuses_an_unknown_algorithm(capsys):
    assert cli.main(["run", "puck-rm", "--algos", "CounterfactualDQM"]) == 2
    err = capsys.readouterr().err
    assert "'CounterfactualDQM' is not an algorithm of puck-rm" in err
    assert "did you mean 'CounterfactualDQN'" in err
