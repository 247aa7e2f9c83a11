"""The case-study runner (crm/casestudies.py, scripts/run_case_studies.py): tiny smoke runs of
every algorithm of both case studies, the CSV schema, the plot, determinism, evaluation."""

from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from crm import casestudies as cs

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
TINY = dict(eval_every=32, eval_episodes=1, eval_max_steps=8)
ALL_ENTRIES = [(case, algo) for case, c in cs.CASES.items() for algo in c.algos]


class FixedPolicy:
    """A stand-in for an SB3 model: always the same action."""

    def __init__(self, action):
        self.action = np.asarray(action)

    def predict(self, obs, deterministic=True):
        return np.repeat(self.action[None], len(obs), axis=0), None


def same_curve(a, b):
    return all(np.array_equal(a[k], b[k]) for k in cs.CURVE_KEYS if k != "wall_time")


# ------------------------------------------------------------------------- registry


def test_registry_matches_the_paper():
    assert cs.CASES[1].algos == ("DQN", "CounterfactualDQN", "A2C", "PPO")
    assert set(cs.CASES[2].algos) == {
        "DDPG", "TD3", "SAC", "CounterfactualDDPG", "CounterfactualTD3", "CounterfactualSAC",
        "A2C", "PPO",
    }
    assert cs.CASES[1].published_steps == 250_000 and cs.CASES[1].episode_steps == 1000
    assert cs.CASES[2].published_steps == 50_000 and cs.CASES[2].episode_steps == 100
    dqn = cs.HYPERPARAMS[1]["DQN"]
    assert dqn["exploration_fraction"] == 0.2 and dqn["exploration_final_eps"] == 0.1
    assert cs._case("puck-rm") is cs.CASES[1] and cs._case("2") is cs.CASES[2]
    with pytest.raises(ValueError, match="unknown case study"):
        cs._case(3)


@pytest.mark.parametrize("case, algo", ALL_ENTRIES)
def test_counterfactual_agents_get_their_counterparts_settings(case, algo):
    params = cs.hyperparams_for(case, algo)
    assert params == cs.hyperparams_for(case, cs.ALGORITHMS[algo])
    params["learning_rate"] = -1.0  # a copy: the registry is untouched
    assert cs.hyperparams_for(case, algo)["learning_rate"] > 0


def test_unknown_algorithm_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="DQN, CounterfactualDQN, A2C, PPO"):
        cs.hyperparams_for(1, "SAC")
    with pytest.raises(ValueError, match="not an algorithm"):
        cs.run_case_study(2, ["DQN"], seeds=1, steps=8, out_dir=None, progress_bar=False)


def test_fast_mode_shrinks_budgets(monkeypatch):
    monkeypatch.setenv("CRM_FAST", "1")
    assert cs.fast_mode() and cs.default_steps(1) == cs.CASES[1].fast_steps
    monkeypatch.setenv("CRM_FAST", "0")
    assert not cs.fast_mode() and cs.default_steps(2) == cs.CASES[2].steps
    assert cs.algorithm_label("CounterfactualTD3") == "C-TD3" and cs.algorithm_label("PPO") == "PPO"


# ------------------------------------------------------------------------- smoke runs


@pytest.mark.parametrize("case, algo", ALL_ENTRIES, ids=[f"case{c}-{a}" for c, a in ALL_ENTRIES])
def test_every_algorithm_trains_and_records_a_curve(case, algo):
    curve = cs.train_one(case, algo, seed=0, steps=64, **TINY)
    assert sorted(curve) == sorted(cs.CURVE_KEYS)
    assert curve["steps"].tolist() == [0, 32, 64]
    for key in cs.CURVE_KEYS:
        assert curve[key].shape == (3,) and np.isfinite(curve[key]).all(), key
    assert ((0 <= curve["success_rate"]) & (curve["success_rate"] <= 1)).all()
    assert ((0 <= curve["progress"]) & (curve["progress"] <= 1)).all()
    assert (1 <= curve["episode_length"]).all() and (curve["episode_length"] <= 8).all()
    assert (np.diff(curve["wall_time"]) >= 0).all()


def test_counterfactual_run_really_stores_counterfactual_rows(monkeypatch):
    seen = {}
    real = cs.make_agent

    def spy(*args, **kwargs):
        seen["model"] = real(*args, **kwargs)
        return seen["model"]

    monkeypatch.setattr(cs, "make_agent", spy)
    cs.train_one(2, "CounterfactualSAC", seed=0, steps=16, **TINY)
    buffer = seen["model"].replay_buffer
    assert buffer.counterfactual_rows_added == 16 * 21  # 22 configurations, minus the real one
    assert buffer.pos == 16 * 22


# ------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("case, algo", [(1, "CounterfactualDQN"), (2, "CounterfactualTD3"),
                                        (1, "PPO")])
def test_a_seed_determines_the_run(case, algo):
    kw = dict(steps=96, eval_every=48, eval_episodes=2, eval_max_steps=20,
              hyperparams={"learning_starts": 16})
    if algo == "PPO":
        kw["hyperparams"] = {"n_steps": 8, "batch_size": 16}
    a = cs.train_one(case, algo, seed=3, **kw)
    b = cs.train_one(case, algo, seed=3, **kw)
    assert same_curve(a, b)
    c = cs.train_one(case, algo, seed=4, **kw)
    assert not np.array_equal(a["return_mean"], c["return_mean"])


# ------------------------------------------------------------------------- evaluation


def test_evaluation_detects_success_progress_and_return():
    # tracking distance 3 covers the whole arena: T1, T2, T3 fire on steps 1, 2, 3
    easy = dataclasses.replace(cs.CASES[1], env_kwargs={"tracking_distance": 3.0})
    out = cs.evaluate(FixedPolicy(0), easy, seed=0, episodes=3)
    assert out["success_rate"] == 1.0 and out["progress"] == 1.0
    assert out["episode_length"] == 3.0 and out["return_mean"] == 1020.0
    assert out["return_std"] == 0.0

    easy2 = dataclasses.replace(cs.CASES[2], env_kwargs={"tracking_distance": 3.0})
    out = cs.evaluate(FixedPolicy(np.zeros(2, dtype=np.float32)), easy2, seed=0, episodes=2)
    assert out["success_rate"] == 1.0 and out["episode_length"] == 22.0  # 11 + 11 steps
    assert out["return_mean"] == 220.0


def test_evaluation_of_a_failing_policy_and_the_step_cut():
    out = cs.evaluate(FixedPolicy(0), 1, seed=0, episodes=2, max_steps=50)
    assert out["success_rate"] == 0.0 and out["progress"] == 0.0
    assert out["episode_length"] == 50.0 and out["return_mean"] < -500


def test_progress_fractions():
    assert cs.CASES[1].progress(0, ()) == 0 and cs.CASES[1].progress(2, ()) == pytest.approx(2 / 3)
    assert cs.CASES[1].progress(-1, ()) == 1
    p = cs.CASES[2].progress
    assert p(0, (10, 10)) == 0 and p(0, (0, 10)) == pytest.approx(10 / 22)
    assert p(1, (0, 10)) == pytest.approx(11 / 22) and p(1, (0, 0)) == pytest.approx(21 / 22)
    assert p(-1, (0, 0)) == 1


def test_evaluation_episodes_are_the_same_for_every_algorithm_and_point():
    a = cs.evaluate(FixedPolicy(1), 1, seed=2, episodes=2, max_steps=30)
    b = cs.evaluate(FixedPolicy(1), 1, seed=2, episodes=2, max_steps=30)
    c = cs.evaluate(FixedPolicy(1), 1, seed=5, episodes=2, max_steps=30)
    assert a == b and a != c


# ------------------------------------------------------------------------- CSV and plot


def test_run_case_study_writes_csv_and_png(tmp_path):
    results = cs.run_case_study(1, ["CounterfactualDQN", "A2C"], seeds=[0, 1], steps=64,
                                out_dir=tmp_path, progress_bar=False, **TINY)
    path = tmp_path / "case1_curves.csv"
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == cs.CSV_COLUMNS
        rows = list(reader)
    assert len(rows) == 2 * 2 * 3
    assert {(r["algo"], r["seed"]) for r in rows} == {
        (a, s) for a in ("CounterfactualDQN", "A2C") for s in ("0", "1")}
    assert all(r["case"] == "1" for r in rows)
    png = tmp_path / "case1_curves.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000

    back = cs.read_csv(path)[1]
    assert set(back) == set(results)
    for algo, r in results.items():
        assert r["success_rate"].shape == (2, 3) and r["seeds"].tolist() == [0, 1]
        for k in cs.CURVE_KEYS:
            np.testing.assert_array_equal(back[algo][k], r[k])

    summary = cs.summarize(results)
    assert set(summary["A2C"]) >= {"success_mean", "success_std", "return_mean", "solved"}
    assert "C-DQN" in cs.summary_table(results)


def test_resume_keeps_finished_runs(tmp_path, monkeypatch):
    cs.run_case_study(2, ["PPO"], seeds=[0], steps=64, out_dir=tmp_path, progress_bar=False,
                      plot=False, **TINY)
    calls = []
    real = cs._train_job
    monkeypatch.setattr(cs, "_train_job", lambda job: calls.append(job[1:3]) or real(job))
    results = cs.run_case_study(2, ["PPO", "A2C"], seeds=[0], steps=64, out_dir=tmp_path,
                                progress_bar=False, resume=True, plot=False, **TINY)
    assert calls == [("A2C", 0)]
    assert set(results) == {"PPO", "A2C"}
    assert len(cs.read_csv(tmp_path / "case2_curves.csv")[2]["PPO"]["seeds"]) == 1


def test_a_run_of_some_algorithms_keeps_the_other_runs_in_the_file(tmp_path, monkeypatch):
    """Rerunning one algorithm (say, with new settings) replaces its runs and nothing else."""
    kw = dict(steps=64, out_dir=tmp_path, progress_bar=False, plot=False, **TINY)
    cs.run_case_study(2, ["PPO", "A2C"], seeds=[0, 1], **kw)
    before = cs.read_csv(tmp_path / "case2_curves.csv")[2]
    calls = []
    real = cs._train_job
    monkeypatch.setattr(cs, "_train_job", lambda job: calls.append(job[1:3]) or real(job))
    cs.run_case_study(2, ["PPO"], seeds=[1], **kw)  # no resume: PPO seed 1 is run again
    assert calls == [("PPO", 1)]
    after = cs.read_csv(tmp_path / "case2_curves.csv")[2]
    assert set(after) == {"PPO", "A2C"}
    assert list(after["PPO"]["seeds"]) == [0, 1] and list(after["A2C"]["seeds"]) == [0, 1]
    for key in ("return_mean", "success_rate"):
        np.testing.assert_array_equal(after["A2C"][key], before["A2C"][key])
        np.testing.assert_array_equal(after["PPO"][key], before["PPO"][key])  # seeded: same


def test_read_csv_refuses_a_foreign_file(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="columns"):
        cs.read_csv(bad)


def test_process_pool_gives_the_same_curves_as_one_process(tmp_path):
    kw = dict(steps=64, out_dir=None, progress_bar=False, **TINY)
    pooled = cs.run_case_study(1, ["CounterfactualDQN"], seeds=[0, 1], workers=2, **kw)
    alone = cs.run_case_study(1, ["CounterfactualDQN"], seeds=[0, 1], workers=1, **kw)
    assert same_curve(pooled["CounterfactualDQN"], alone["CounterfactualDQN"])


def test_script_writes_results_and_provenance(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "run_case_studies.py"), "--case", "puck-crm",
         "--seeds", "1", "--algos", "CounterfactualDDPG", "--steps", "32", "--eval-every", "16",
         "--eval-episodes", "1", "--out", str(tmp_path), "--no-progress"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    for name in ("case2_curves.csv", "case2_curves.png", "case2_summary.txt", "case2_run.json"):
        assert (tmp_path / name).exists(), name
    import json

    meta = json.loads((tmp_path / "case2_run.json").read_text())
    assert meta["steps_per_run"] == 32 and meta["seeds"] == [0]
    assert meta["hyperparams"]["CounterfactualDDPG"] == cs.hyperparams_for(2, "DDPG")
    assert "C-DDPG" in (tmp_path / "case2_summary.txt").read_text()


def test_reward_scale_scales_real_and_counterfactual_rewards_alike():
    plain = cs.make_vec_env(2, 1, seed=0)
    scaled = cs.make_vec_env(2, 1, seed=0, reward_scale=0.1)
    for venv in (plain, scaled):
        venv.env_method("set_counterfactual_info", True)
        venv.reset()
    action = np.array([[0.3, -0.2]], dtype=np.float32)
    for _ in range(5):
        _, r_plain, _, info_plain = plain.step(action)
        _, r_scaled, _, info_scaled = scaled.step(action)
        np.testing.assert_allclose(r_scaled, 0.1 * r_plain, rtol=1e-6)
        np.testing.assert_allclose(info_scaled[0]["counterfactual"].rewards,
                                   0.1 * info_plain[0]["counterfactual"].rewards, rtol=1e-6)
    # the agent is built on the scaled envs; evaluation reports the task's own rewards
    curve = cs.train_one(2, "CounterfactualTD3", seed=0, steps=32,
                         hyperparams={"reward_scale": 0.1}, **TINY)
    unscaled = cs.train_one(2, "CounterfactualTD3", seed=0, steps=32, **TINY)
    assert curve["return_mean"][0] == unscaled["return_mean"][0]  # same untrained policy


def test_summarize_on_a_known_curve():
    curve = {k: np.zeros(3) for k in cs.CURVE_KEYS}
    curve["steps"] = np.array([0, 50, 100])
    curve["success_rate"] = np.array([0.0, 1.0, 0.8])
    other = dict(curve, success_rate=np.array([0.0, 0.0, 1.0]))
    s = cs.summarize({"CounterfactualSAC": cs.stack_curves({0: curve, 1: other})})["CounterfactualSAC"]
    assert s["success_mean"] == pytest.approx(0.9) and s["success_std"] == pytest.approx(0.1)
    # areas: (0.5 * 50 + 0.9 * 50) / 100 = 0.7 and (0.5 * 50) / 100 = 0.25
    assert s["auc_mean"] == pytest.approx(0.475) and s["best_mean"] == 1.0
    assert s["solved"] == 0.5 and s["ever_solved"] == 1.0 and s["steps_to_solve"] == 75.0
