"""crm.experiments: case studies as data, single runs, resumable sweeps (local and Ray), the
statistics against rliable's definitions, reports and Optuna tuning."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from crm.experiments import agents, cases, results, runs, stats, sweep
from crm.experiments.cases import CASES, Evaluation

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parent.parent
TINY = Evaluation(every=32, episodes=1, max_steps=8, last=2)
ALL_ENTRIES = [(case, algo) for case, c in CASES.items() for algo in c.algos]


class FixedPolicy:
    """A stand-in for an SB3 model: always the same action."""

    def __init__(self, action):
        self.action = np.asarray(action)

    def predict(self, obs, deterministic=True):
        return np.repeat(self.action[None], len(obs), axis=0), None


def tiny_spec(case, algo, seed=0, steps=64, **kw):
    return runs.RunSpec.make(case, algo, seed=seed, steps=steps, evaluation=TINY, **kw)


def same_run(a: runs.RunResult, b: runs.RunResult) -> bool:
    return (a.spec == b.spec and np.array_equal(a.steps, b.steps)
            and all(np.array_equal(a.metrics[m], b.metrics[m], equal_nan=True)
                    for m in runs.METRICS))  # train_return is NaN before an episode ends


# ------------------------------------------------------------------------------------- cases


def test_the_case_studies_follow_the_paper():
    assert CASES[1].algos == ("DQN", "CounterfactualDQN", "A2C", "PPO")
    assert set(CASES[2].algos) == {"DDPG", "TD3", "SAC", "CounterfactualDDPG",
                                   "CounterfactualTD3", "CounterfactualSAC", "A2C", "PPO"}
    assert (CASES[1].steps, CASES[1].episode_steps) == (250_000, 1000)
    assert (CASES[2].steps, CASES[2].episode_steps) == (50_000, 100)
    assert (CASES[1].variant, CASES[2].variant) == ("sparse", "published")
    assert CASES[1].evaluation.episodes >= 20 and CASES[2].evaluation.episodes >= 20
    dqn = agents.agent_config(1, "DQN").sb3
    assert dqn["exploration_initial_eps"] == 1.0 and dqn["exploration_final_eps"] == 0.1
    assert cases.get_case("puck-rm") is CASES[1] and cases.get_case("2") is CASES[2]
    with pytest.raises(ValueError, match="unknown case study"):
        cases.get_case(3)


def test_the_library_settings_are_the_committed_studies_best():
    """``crm run`` and the committed sweeps must run the same agents: every committed tuning
    record's best trial is already what ``HYPERPARAMS`` holds (case 1's settings are still
    those tuned on the published world, until its sparse world's studies are complete)."""
    records = sorted((ROOT / "notebooks" / "results" / "tuning").glob("*.json"))
    assert len(records) >= 8, [r.name for r in records]
    for path in records:
        record = json.loads(path.read_text(encoding="utf-8"))
        if record["attrs"]["variant"] != "published":
            continue  # a study in progress on case 1's sparse world
        case = cases.get_case(record["study"].split("-published-")[0])
        algo = record["attrs"]["algo"]
        config = agents.agent_config(case, algo)
        assert config.with_overrides(record["best"]["overrides"]) == config, path.name


def test_progress_fractions():
    assert CASES[1].progress(0, ()) == 0 and CASES[1].progress(2, ()) == pytest.approx(2 / 3)
    assert CASES[1].progress(-1, ()) == 1
    p = CASES[2].progress
    assert p(0, (10, 10)) == 0 and p(0, (0, 10)) == pytest.approx(10 / 22)
    assert p(1, (0, 10)) == pytest.approx(11 / 22) and p(1, (0, 0)) == pytest.approx(21 / 22)


@pytest.mark.parametrize("bad", [dict(every=0), dict(episodes=-1), dict(last=True),
                                 dict(max_steps=0)])
def test_evaluation_settings_are_checked(bad):
    with pytest.raises(ValueError, match="Evaluation"):
        Evaluation(**{**dict(every=10, episodes=1), **bad})


def test_unknown_algorithm_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="DQN, CounterfactualDQN, A2C, PPO"):
        agents.agent_config(1, "SAC")
    with pytest.raises(ValueError, match="not an algorithm"):
        sweep.Sweep.make(2, ["DQN"], seeds=1, steps=8)


def test_agent_config_overrides_are_copies():
    before = agents.agent_config(2, "TD3").to_dict()
    cfg = agents.agent_config(2, "TD3", {"net_arch": [32, 32], "n_envs": 2, "tau": 0.02})
    assert cfg.sb3["policy_kwargs"]["net_arch"] == [32, 32] and cfg.n_envs == 2
    assert before["sb3"]["policy_kwargs"]["net_arch"] != [32, 32]
    assert agents.agent_config(2, "TD3").to_dict() == before  # the table is left as it was
    assert agents.AgentConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


# ------------------------------------------------------------------------------------- runs


@pytest.mark.parametrize("case, algo", ALL_ENTRIES, ids=[f"case{c}-{a}" for c, a in ALL_ENTRIES])
def test_every_algorithm_trains_and_records_a_curve(case, algo):
    result = runs.train_run(tiny_spec(case, algo))
    assert result.steps.tolist() == [0, 32, 64]
    for m in runs.METRICS:
        assert result.metrics[m].shape == (3,), m
        if m != "train_return":  # no training episode of 8+ steps ends in 64 steps of 4 envs
            assert np.isfinite(result.metrics[m]).all(), m
    assert np.isnan(result.metrics["train_return"][0])  # nothing has trained at step 0
    assert ((0 <= result.metrics["success_rate"]) & (result.metrics["success_rate"] <= 1)).all()
    assert (result.metrics["episode_length"] <= 8).all()
    assert (np.diff(result.train_seconds) >= 0).all() and result.cpu_seconds > 0


def test_counterfactual_run_really_stores_counterfactual_rows():
    _, model = runs.train_run(tiny_spec(2, "CounterfactualSAC", steps=16), return_model=True)
    assert model.replay_buffer.counterfactual_rows_added == 16 * 21  # 22 configs minus the real
    assert model.replay_buffer.pos == 16 * 22


@pytest.mark.parametrize("case, algo", [(1, "CounterfactualDQN"), (2, "CounterfactualTD3"),
                                        (1, "PPO")])
def test_a_spec_determines_the_run(case, algo):
    over = {"n_steps": 8, "batch_size": 16} if algo == "PPO" else {"learning_starts": 16}
    spec = runs.RunSpec.make(case, algo, seed=3, steps=96, config=agents.agent_config(
        case, algo, over), evaluation=Evaluation(every=48, episodes=2, max_steps=20))
    a, b = runs.train_run(spec), runs.train_run(spec)
    assert same_run(a, b)
    c = runs.train_run(dataclasses.replace(spec, seed=4))
    assert not np.array_equal(a.metrics["return_mean"], c.metrics["return_mean"])


def test_evaluation_detects_success_progress_and_return():
    # tracking distance 3 covers the whole square: T1, T2, T3 fire on steps 1, 2, 3
    easy = dataclasses.replace(CASES[1], env_kwargs={"tracking_distance": 3.0})
    out = runs.evaluate_greedy(FixedPolicy(0), easy, seed=0, episodes=3)
    assert out["success_rate"] == 1.0 and out["progress"] == 1.0
    assert out["episode_length"] == 3.0 and out["return_mean"] == 1020.0
    assert out["return_std"] == 0.0
    easy2 = dataclasses.replace(CASES[2], env_kwargs={"tracking_distance": 3.0})
    out = runs.evaluate_greedy(FixedPolicy(np.zeros(2, dtype=np.float32)), easy2, seed=0,
                               episodes=2)
    assert out["success_rate"] == 1.0 and out["episode_length"] == 22.0  # 11 + 11 steps
    assert out["return_mean"] == 220.0


def test_evaluation_of_a_failing_policy_and_the_step_cut():
    unreachable = dataclasses.replace(CASES[1], env_kwargs={"tracking_distance": 1e-6})
    out = runs.evaluate_greedy(FixedPolicy(0), unreachable, seed=0, episodes=2, max_steps=50)
    assert out["success_rate"] == 0.0 and out["progress"] == 0.0
    assert out["episode_length"] == 50.0 and out["return_mean"] < -500


def test_evaluation_episodes_are_held_out_and_the_same_for_every_algorithm():
    a = runs.evaluate_greedy(FixedPolicy(1), 1, seed=2, episodes=2, max_steps=30)
    b = runs.evaluate_greedy(FixedPolicy(1), 1, seed=2, episodes=2, max_steps=30)
    c = runs.evaluate_greedy(FixedPolicy(1), 1, seed=5, episodes=2, max_steps=30)
    assert a == b and a != c
    train_seeds = {s * 1000 + i for s in range(100) for i in range(16)}
    assert not {runs.eval_seed(s, j) for s in range(100) for j in range(100)} & train_seeds


def test_reward_scale_scales_real_and_counterfactual_rewards_alike():
    plain = agents.make_training_envs(2, 1, seed=0)
    scaled = agents.make_training_envs(2, 1, seed=0, reward_scale=0.1)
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


# ------------------------------------------------------------------------------------- sweeps


def tiny_sweep(algos=("DQN", "CounterfactualDQN"), seeds=2, steps=32, **kw):
    return sweep.Sweep.make("puck-rm", algos, seeds=seeds, steps=steps, evaluation=TINY, **kw)


def test_a_sweep_writes_one_file_per_run_and_resumes_only_what_is_missing(tmp_path):
    first = sweep.run_sweep(tiny_sweep(seeds=1), tmp_path, progress=False)
    assert first.ok and first.ran == ("DQN/seed000", "CounterfactualDQN/seed000")
    stamp = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").rglob("*.json")}
    with pytest.raises(sweep.SweepError, match="--resume"):
        sweep.run_sweep(tiny_sweep(seeds=2), tmp_path, progress=False)
    second = sweep.run_sweep(tiny_sweep(seeds=2), tmp_path, progress=False, resume=True)
    assert second.ran == ("DQN/seed001", "CounterfactualDQN/seed001")
    assert len(second.done) == 4
    assert all(p.stat().st_mtime_ns == t for p, t in stamp.items())  # finished runs untouched
    record = json.loads((tmp_path / "sweep.json").read_text())
    assert [i["to_run"] for i in record["invocations"]] == [2, 2]


def test_runs_of_other_settings_are_never_mixed_in(tmp_path):
    sweep.run_sweep(tiny_sweep(seeds=1), tmp_path, progress=False)
    with pytest.raises(sweep.SweepError, match="steps: 32 here, 64 there"):
        sweep.run_sweep(tiny_sweep(seeds=1, steps=64), tmp_path, progress=False, resume=True)
    other = tiny_sweep(seeds=1, overrides={"DQN": {"learning_rate": 1e-3}})
    with pytest.raises(sweep.SweepError, match="learning_rate"):
        sweep.run_sweep(other, tmp_path, progress=False, resume=True)
    report = sweep.run_sweep(other, tmp_path, progress=False, overwrite=True)
    assert len(report.ran) == 2
    assert sweep.RunStore(tmp_path).load(other.specs()[0]).spec.config.sb3["learning_rate"] == 1e-3


def test_curves_are_aligned_by_step_and_mismatches_are_refused():
    a = runs.train_run(tiny_spec(1, "A2C", seed=0, steps=32))
    b = runs.train_run(tiny_spec(1, "A2C", seed=1, steps=64))
    with pytest.raises(ValueError, match="different settings"):
        results.stack_runs([a, b])
    c = dataclasses.replace(b, spec=dataclasses.replace(b.spec, steps=32),
                            steps=np.array([0, 16, 32]))
    with pytest.raises(ValueError, match="other steps"):
        results.stack_runs([a, c])
    curves = results.stack_runs([a, runs.train_run(tiny_spec(1, "A2C", seed=1, steps=32))])
    assert curves["A2C"].seeds == (0, 1) and curves["A2C"]["success_rate"].shape == (2, 2)


def test_local_workers_give_the_same_runs_as_one_process(tmp_path):
    one = sweep.run_sweep(tiny_sweep(["CounterfactualDQN"]), tmp_path / "one", progress=False)
    two = sweep.run_sweep(tiny_sweep(["CounterfactualDQN"]), tmp_path / "two", workers=2,
                          progress=False)
    assert all(same_run(a, b) for a, b in zip(one.done, two.done))


def test_an_interrupted_sweep_resumes_with_every_run_present_exactly_once(tmp_path):
    """Ctrl-C in the middle of a 2-worker sweep: finished runs stay written (each file whole),
    and ``--resume`` runs exactly the missing ones."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "crm.experiments.cli", "run", "puck-rm", "--algos",
           "A2C,PPO", "--seeds", "3", "--steps", "6000", "--workers", "2", "--out", str(out),
           "--no-progress"]
    env = {**os.environ, "CRM_FAST": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and len(list((out / "runs").rglob("seed*.json"))) < 1:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the driver and its workers
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "--resume" in err
    written = sorted(p.relative_to(out).as_posix() for p in (out / "runs").rglob("*.json"))
    assert 1 <= len(written) < 6 and not list((out / "runs").rglob("*.tmp"))
    for path in (out / "runs").rglob("*.json"):
        sweep.RunStore.read(path)  # complete JSON
    done = subprocess.run([*cmd, "--resume"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"{6 - len(written)} run(s) made, {len(written)} found" in done.stdout
    keys = sorted(p.relative_to(out / "runs").as_posix() for p in (out / "runs").rglob("*.json"))
    assert keys == sorted(f"{a}/seed{s:03d}.json" for a in ("A2C", "PPO") for s in range(3))
    assert (out / "summary.md").exists() and (out / "curves.png").exists()


@pytest.mark.xdist_group("ray")  # one local Ray runtime at a time on a small machine
def test_ray_backend_runs_a_sweep(tmp_path, capsys):
    pytest.importorskip("ray")
    from crm.experiments.cli import main

    out = tmp_path / "ray"
    assert main(["run", "puck-rm", "--backend", "ray", "--steps", "200", "--seeds", "2",
                 "--algos", "DQN,CounterfactualDQN", "--workers", "2", "--out", str(out),
                 "--no-progress"]) == 0
    keys = sorted(p.relative_to(out / "runs").as_posix() for p in (out / "runs").rglob("*.json"))
    assert keys == [f"{a}/seed{s:03d}.json" for a in ("CounterfactualDQN", "DQN")
                    for s in (0, 1)]
    local = sweep.run_sweep(sweep.Sweep.make("puck-rm", ["CounterfactualDQN"], seeds=[1],
                                             steps=200), tmp_path / "local", progress=False)
    from_ray = sweep.RunStore(out).load(local.done[0].spec)
    assert same_run(from_ray, local.done[0])  # the same run, whichever backend made it
    assert "C-DQN > DQN" in capsys.readouterr().out


def test_sweep_arguments_are_checked(tmp_path):
    s = tiny_sweep(seeds=1)
    with pytest.raises(sweep.SweepError, match="backend"):
        sweep.run_sweep(s, tmp_path, backend="slurm")
    with pytest.raises(sweep.SweepError, match="exclude"):
        sweep.run_sweep(s, tmp_path, resume=True, overwrite=True)
    with pytest.raises(sweep.SweepError, match="seeds"):
        sweep.Sweep.make("puck-rm", seeds=[1, 1])


# ------------------------------------------------------------------------------------- stats


def test_iqm_and_improvement_are_rliables_definitions():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(0)
    for n in (3, 4, 10, 11):
        x = rng.normal(size=(n, 1))
        assert stats.iqm(x, axis=0)[0] == pytest.approx(metrics.aggregate_iqm(x))
        y = rng.integers(0, 3, size=(n + 2, 1)).astype(float)
        z = rng.integers(0, 3, size=(n, 1)).astype(float)
        assert stats.improvement_statistic(z, y, axis=0)[0] == pytest.approx(
            metrics.probability_of_improvement(z, y))


def test_bootstrap_intervals_are_reproducible_and_cover_the_estimate():
    scores = np.random.default_rng(1).normal(size=10)
    a = stats.interval_estimate(scores, reps=5000)
    b = stats.interval_estimate(scores, reps=5000)
    assert a == b and a.low < a.value < a.high
    assert stats.interval_estimate(scores, reps=5000, seed=1) != a
    # a wider spread gives a wider interval
    wide = stats.interval_estimate(scores * 10, reps=5000)
    assert (wide.high - wide.low) == pytest.approx(10 * (a.high - a.low), rel=1e-9)


def test_bootstrap_columns_are_independent_and_missing_or_constant_columns_are_quiet():
    """A curve's column with a NaN (no training episode ended yet) or one value for every
    seed (no success anywhere) gets its interval without a warning; the other columns get
    the intervals they get alone."""
    import warnings

    rng = np.random.default_rng(3)
    scores = np.column_stack([rng.normal(size=8), np.full(8, np.nan), np.zeros(8),
                              rng.normal(size=8)])
    scores[0, 1] = 1.0  # NaN in most runs of column 1, not all
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        value, low, high = stats.bootstrap_ci([scores], stats.iqm, reps=2000)
    assert np.isnan(low[1]) and np.isnan(high[1])
    assert low[2] == high[2] == value[2] == 0.0
    alone = stats.bootstrap_ci([scores[:, [0, 3]]], stats.iqm, reps=2000)
    assert np.array_equal(low[[0, 3]], alone[1]) and np.array_equal(high[[0, 3]], alone[2])
    assert np.all(low[[0, 3]] < value[[0, 3]]) and np.all(value[[0, 3]] < high[[0, 3]])


def test_bootstrap_matches_rliable_when_its_global_rng_is_seeded():
    library = pytest.importorskip("rliable.library")
    metrics = pytest.importorskip("rliable.metrics")
    scores = np.random.default_rng(2).normal(size=(10, 1))
    ours = stats.interval_estimate(scores[:, 0], reps=20_000)
    np.random.seed(0)  # rliable's StratifiedBootstrap draws from the global RNG
    _, ci = library.get_interval_estimates({"x": scores}, lambda x: np.array(
        [metrics.aggregate_iqm(x)]), reps=2000)
    assert ours.low == pytest.approx(ci["x"][0, 0], abs=0.15)
    assert ours.high == pytest.approx(ci["x"][1, 0], abs=0.15)


def test_probability_of_improvement_and_profiles():
    better, worse = np.array([0.9, 0.8, 1.0, 0.95]), np.array([0.1, 0.2, 0.85, 0.0])
    p = stats.probability_of_improvement(better, worse, reps=2000)[0]
    assert p.value == pytest.approx(15 / 16) and p.high <= 1.0
    prof = stats.performance_profile({"a": better}, np.array([0.5, 0.92]), reps=500)["a"]
    assert prof[0].tolist() == [1.0, 0.5]



def test_steps_to_success_are_censored_not_dropped():
    """A seed that never reaches the level counts as beyond the budget: dropping it would
    make an algorithm that rarely learns look fast."""
    def run(seed, success):
        m = {k: np.zeros(4) for k in runs.METRICS}
        m["success_rate"] = np.array(success, dtype=float)
        spec = runs.RunSpec.make(2, "SAC", seed=seed, steps=300,
                                 evaluation=Evaluation(every=100, episodes=1, last=1))
        return runs.RunResult(spec, np.array([0, 100, 200, 300]), m, np.zeros(4), 1.0)

    curves = results.stack_runs([run(0, [0, 1, 1, 1]), run(1, [0, 0, 0, 0.5]),
                                 run(2, [0, 0, 0.9, 0])])["SAC"]
    assert curves.first_reach("success_rate", 0.9).tolist() == [100, np.inf, 200]
    table = stats.summary_table({"SAC": curves}, ["success_rate"], reps=200, solved_at=0.9)
    assert "| 1/3 | 200 (2/3) |" in table  # median of 100, 200, never
    curves = results.stack_runs([run(0, [0, 1, 1, 1]), run(1, [0] * 4), run(2, [0] * 4)])
    table = stats.summary_table(curves, ["success_rate"], reps=200, solved_at=0.9)
    assert "| 1/3 | never (1/3) |" in table

def test_steps_to_success_do_not_count_the_untrained_evaluation():
    """The evaluation at step 0 scores the untrained policy: on a task that policy already
    passes (PuckWorld's sequential task, 0.9 at step 0), counting it made every seed "reach
    0.9 at step 0" and the column read "0 (10/10)" for every algorithm."""
    def run(seed, success):
        m = {k: np.zeros(4) for k in runs.METRICS}
        m["success_rate"] = np.array(success, dtype=float)
        spec = runs.RunSpec.make(2, "SAC", seed=seed, steps=300,
                                 evaluation=Evaluation(every=100, episodes=1, last=1))
        return runs.RunResult(spec, np.array([0, 100, 200, 300]), m, np.zeros(4), 1.0)

    curves = results.stack_runs([run(0, [0.95, 0.5, 0.9, 1]), run(1, [1, 1, 1, 1]),
                                 run(2, [0.9, 0.2, 0.3, 0.4])])["SAC"]
    assert curves.first_reach("success_rate", 0.9).tolist() == [200, 100, np.inf]
    assert curves.untrained_reach("success_rate", 0.9).tolist() == [True, True, True]
    table = stats.summary_table({"SAC": curves}, ["success_rate"], reps=200, solved_at=0.9)
    assert "| 2/3 | 200 (2/3; 3/3 at step 0) |" in table
    assert "| 0 (" not in table


# ------------------------------------------------------------------------------------- report


def test_report_of_a_sweep(tmp_path):
    from crm.experiments.report import write_report

    sweep.run_sweep(tiny_sweep(seeds=3), tmp_path, progress=False)
    files = write_report(tmp_path, reps=500)
    summary = files["summary"].read_text()
    assert "| DQN | 3 |" in summary and "| C-DQN | 3 |" in summary
    assert "P(counterfactual run > standard run)" in summary
    rows = results.read_csv(files["csv"])
    assert sorted(rows) == ["CounterfactualDQN", "DQN"] and sorted(rows["DQN"]) == [0, 1, 2]
    for name in ("curves", "final", "profiles"):
        assert files[name].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------------- tune


def test_two_processes_share_one_sqlite_study(tmp_path):
    optuna = pytest.importorskip("optuna")
    from crm.experiments import tune

    url = f"sqlite:///{tmp_path / 'study.db'}"
    study = tune.tune("puck-crm", "CounterfactualTD3", trials=4, steps=32, evaluation=TINY,
                      storage=url, workers=2)
    finished = [t for t in study.trials if t.state.is_finished()]
    assert len(finished) >= 4 and len({t.number for t in finished}) == len(finished)
    assert len({t.user_attrs["pid"] for t in finished}) == 2  # both processes took trials
    first = study.trials[0].params
    current = tune.agent_config("puck-crm", "CounterfactualTD3")  # the current settings first
    assert first["learning_rate"] == current.sb3["learning_rate"]
    assert first["net_width"] == current.sb3["policy_kwargs"]["net_arch"][0]
    again = tune.tune("puck-crm", "CounterfactualTD3", trials=5, steps=32, evaluation=TINY,
                      storage=url)  # a later call continues the same study
    assert sum(t.state.is_finished() for t in again.trials) >= 5
    assert optuna.load_study(study_name=again.study_name, storage=url).user_attrs["steps"] == 32
    record = tune.describe(again)
    assert record["best"]["overrides"] == tune.best_overrides(again)
    # resuming after a kill: the killed trial is failed, a finished study runs nothing more
    before = len(again.trials)
    stale = again.ask()
    resumed = tune.tune("puck-crm", "CounterfactualTD3", trials=5, steps=32, evaluation=TINY,
                        storage=url, workers=2)
    assert len(resumed.trials) == before + 1
    assert resumed.trials[stale.number].state == optuna.trial.TrialState.FAIL


def test_a_study_resumes_from_its_committed_record_without_the_sqlite_cache(tmp_path,
                                                                          monkeypatch):
    """A session that ends mid-study keeps every finished trial in the JSON record (what is
    committed); a fresh checkout, without the SQLite study, restores them from it and runs
    only the missing trials."""
    pytest.importorskip("optuna")
    from crm.experiments import tune

    objective, ran = tune._objective, []

    def interrupted(*args, stop_at=2):
        inner = objective(*args)

        def run(trial):
            if trial.number == stop_at:
                raise KeyboardInterrupt  # the session ends during the third trial
            ran.append(trial.number)
            return inner(trial)
        return run

    record = tmp_path / "record.json"
    kw = dict(steps=32, evaluation=TINY, record=record)
    monkeypatch.setattr(tune, "_objective", interrupted)
    with pytest.raises(KeyboardInterrupt):
        tune.tune("puck-crm", "CounterfactualTD3", trials=4,
                  storage=f"sqlite:///{tmp_path / 'a.db'}", **kw)
    kept = json.loads(record.read_text())["trials"]
    assert [t["number"] for t in kept] == [0, 1]  # written after each finished trial
    monkeypatch.setattr(tune, "_objective", lambda *args: interrupted(*args, stop_at=-1))
    ran.clear()
    resumed = tune.tune("puck-crm", "CounterfactualTD3", trials=4,
                        storage=f"sqlite:///{tmp_path / 'fresh.db'}", **kw)
    monkeypatch.undo()
    assert len(resumed.trials) == 4 and ran == [2, 3]  # two restored, two run
    for old, new in zip(kept, resumed.trials[:2]):
        assert (new.params, new.value, new.state.name) == (old["params"], old["value"],
                                                            old["state"])
        assert {str(k): v for k, v in new.intermediate_values.items()} == old["intermediate"]
    assert len(json.loads(record.read_text())["trials"]) == 4
    with pytest.raises(ValueError, match="records another search .*steps"):
        tune.tune("puck-crm", "CounterfactualTD3", trials=4, steps=64, evaluation=TINY,
                  storage=f"sqlite:///{tmp_path / 'other.db'}", record=record)


def test_a_worker_whose_trial_another_process_finished_goes_on(tmp_path, monkeypatch):
    """Two processes can pop the same enqueued trial from a SQLite study; the one that
    finishes second must take the next trial, not die (which failed a whole tuning stage)."""
    pytest.importorskip("optuna")
    from crm.experiments import tune

    objective, url = tune._objective, f"sqlite:///{tmp_path / 'study.db'}"

    def raced(*args):
        inner = objective(*args)

        def run(trial):
            value = inner(trial)
            if trial.number == 0:  # "another process" finishes this trial first
                trial.study.tell(trial.number, value)
            return value
        return run

    monkeypatch.setattr(tune, "_objective", raced)
    study = tune.tune("puck-crm", "CounterfactualTD3", trials=3, steps=32, evaluation=TINY,
                      storage=url)
    states = [t.state.name for t in study.trials]
    assert states == ["COMPLETE"] * 3  # trial 0 once, then the missing two


def test_the_untrained_point_is_not_reported_to_the_pruner(tmp_path, monkeypatch):
    """Optuna's median pruner compares a trial's best report so far; a report of the
    untrained policy (a random return) would shield a bad trial from pruning for good, as it
    did in case 1's DQN study (none of 13 trials pruned)."""
    pytest.importorskip("optuna")
    from crm.experiments import tune

    reported = []

    def fake_train(spec, on_eval=None, **kw):
        for v in (1000.0, -5.0, -4.0):  # a lucky untrained point, then two trained ones
            on_eval({spec_metric: v})

    spec_metric = "return_mean"
    monkeypatch.setattr(tune, "train_run", fake_train)
    monkeypatch.setattr("optuna.trial.Trial.report",
                        lambda self, value, step: reported.append((step, value)))
    monkeypatch.setattr("optuna.trial.Trial.should_prune", lambda self: False)
    study = tune.tune("puck-rm", "DQN", trials=1, steps=32, evaluation=TINY,
                      metric=spec_metric, storage=f"sqlite:///{tmp_path / 's.db'}")
    assert reported == [(2, -5.0), (3, -4.5)]  # the trained points' running mean only
    assert study.trials[0].value == pytest.approx((1000 - 5 - 4) / 3)  # the value: every point


@pytest.mark.xdist_group("ray")  # one local Ray runtime at a time on a small machine
def test_ray_tune_works_on_the_same_sqlite_study(tmp_path):
    pytest.importorskip("ray")
    from crm.experiments import tune

    url = f"sqlite:///{tmp_path / 'study.db'}"
    study = tune.tune("puck-crm", "CounterfactualSAC", trials=2, steps=32, evaluation=TINY,
                      storage=url, backend="ray", workers=2)
    finished = [t for t in study.trials if t.state.is_finished()]
    assert len(finished) == 2 and finished[0].params["batch_size"] == 256  # the defaults first
    assert (tmp_path / "ray").is_dir()  # Ray Tune's own logs beside the study, not in ~


def test_counterfactual_and_standard_agents_share_a_search_space():
    import optuna

    from crm.experiments import tune

    params = {"learning_rate": 1e-3, "batch_size": 64, "tau": 0.005, "gamma": 0.99,
              "net_width": 128, "action_noise_sigma": 0.2}
    for cf, std in (("CounterfactualDDPG", "DDPG"), ("CounterfactualTD3", "TD3")):
        assert tune.suggest(optuna.trial.FixedTrial(params), cf) == tune.suggest(
            optuna.trial.FixedTrial(params), std)
    with pytest.raises(ValueError, match="no search space"):
        tune.suggest(optuna.trial.FixedTrial(params), "PPO")


@pytest.mark.parametrize("name", ["letter", "office"])
def test_the_tabular_figure_title_fits_the_figure(name):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from crm.experiments.tabular import LETTER, OFFICE

    experiment = {"letter": LETTER, "office": OFFICE}[name]
    results, optimum = experiment.train(seeds=1, steps=200, every=100, progress=False)
    fig = experiment.figure(results, optimum, seeds=1)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    title = [t for t in fig.texts if "Q-learning" in t.get_text()]
    assert len(title) == 1
    box, page = title[0].get_window_extent(renderer), fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and box.y1 <= page.y1, (box, page)
    plt.close(fig)


def test_the_tabular_summary_columns_agree():
    # a curve that touches 0.9 once and ends below it has not reached 0.9; one that ends
    # above it has, from the first point where it got there (a window of one point here)
    from crm.experiments.tabular import LETTER

    at = np.array([100, 200, 300, 400, 500])
    spike = np.array([0.2, 0.95, 0.6, 0.8, 0.85])
    settles = np.array([0.2, 0.95, 0.6, 0.92, 0.97])
    results = {("count", "QL", 0): (at, spike, 40.0, 0.5),
               ("count", "CQL", 0): (at, settles, 10.0, 1.0)}
    optimum = {"count": (1.0, 0.0, 10.0)}  # normalised = reward per step
    rows = {line.split("|")[2].strip(): [c.strip() for c in line.split("|")[1:-1]]
            for line in LETTER.summary(results, optimum, seeds=1, steps=500,
                                       every=100).splitlines() if line.startswith("| count")}
    assert rows["QL"][3:5] == ["> 500", "0/1"] and rows["QL"][-1] == "0.50"
    assert rows["CQL"][3:5] == ["200", "1/1"] and rows["CQL"][-1] == "1.00"
    assert rows["QL"][5].startswith("0.850") and rows["CQL"][5].startswith("0.970")
