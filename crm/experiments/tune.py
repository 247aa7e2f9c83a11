"""Fair hyper-parameter search with Optuna: the same search, with the same budget, for a
standard agent and its counterfactual version.

:func:`tune` runs an Optuna study (TPE sampler, a median pruner over the evaluation points,
as RL Zoo does) whose trials are short runs of the case study on seeds the final sweeps never
use. A trial's value is the mean of the tuning metric over the run's evaluation points (the
area under its learning curve, which rewards learning fast and ending high); the mean of
the points after the untrained one is reported after every evaluation point, so that a trial
whose best report is below the median of earlier trials at the same point is stopped early.
The study lives in an Optuna RDB storage (a SQLite file by default), so several processes
(``workers``) or machines can work on one study: each asks the storage for the next trial
until the study holds ``trials`` finished ones. The first trial of a new
study is the current settings of :data:`~crm.experiments.agents.HYPERPARAMS`, so tuning can
only find something at least as good on its own objective.

With ``backend="ray"`` the same search space runs through Ray Tune's ``OptunaSearch`` (TPE,
same storage and study) with its successive-halving scheduler (ASHA) as the pruner.

:data:`SEARCH_SPACES` is keyed by the *standard* algorithm: a counterfactual agent is tuned
over exactly its counterpart's space.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm.experiments.agents import AgentConfig, agent_config
from crm.experiments.cases import ALGORITHMS, CaseStudy, Evaluation, get_case
from crm.experiments.runs import RunSpec, train_run

__all__ = ["SEARCH_SPACES", "TUNING_SEEDS", "best_overrides", "describe", "study_name",
           "suggest", "tune", "write_record"]

#: the seeds tuning trials run on (the final sweeps use 0 .. 99)
TUNING_SEEDS: tuple[int, ...] = (1000, 1001, 1002)


def _net(trial, choices: Sequence[int]) -> list[int]:
    width = trial.suggest_categorical("net_width", list(choices))
    return [width, width]


def _dqn_space(trial) -> dict[str, Any]:
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
        "target_update_interval": trial.suggest_categorical("target_update_interval",
                                                            [500, 1000, 2000, 5000]),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.5),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995]),
        "net_arch": _net(trial, [64, 128, 256]),
    }


def _continuous_space(noise: bool) -> Callable:
    def space(trial) -> dict[str, Any]:
        params = {
            "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
            "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
            "tau": trial.suggest_categorical("tau", [0.001, 0.005, 0.02]),
            "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99]),
            "net_arch": _net(trial, [64, 128, 256]),
        }
        if noise:
            params["action_noise_sigma"] = trial.suggest_float("action_noise_sigma", 0.05, 0.5)
        return params

    return space


#: ``{standard algorithm: trial -> overrides}`` (Optuna define-by-run search spaces).
SEARCH_SPACES: dict[str, Callable] = {
    "DQN": _dqn_space,
    "DDPG": _continuous_space(noise=True),
    "TD3": _continuous_space(noise=True),
    "SAC": _continuous_space(noise=False),
}


def suggest(trial, algo: str) -> dict[str, Any]:
    """The overrides a trial proposes for ``algo`` (its standard counterpart's space).

    Raises:
        ValueError: no search space for ``algo``.

    Example:
        >>> import optuna
        >>> trial = optuna.trial.FixedTrial({"learning_rate": 1e-3, "batch_size": 64,
        ...     "target_update_interval": 1000, "exploration_fraction": 0.2, "gamma": 0.99,
        ...     "net_width": 128})
        >>> suggest(trial, "CounterfactualDQN")["net_arch"]
        [128, 128]
    """
    base = ALGORITHMS.get(algo)
    if base not in SEARCH_SPACES:
        known = ", ".join(a for a, b in ALGORITHMS.items() if b in SEARCH_SPACES)
        raise ValueError(f"no search space for {algo!r}; tunable algorithms: {known}")
    return SEARCH_SPACES[base](trial)


def _params_of(config: AgentConfig, algo: str) -> dict[str, Any]:
    """The search-space parameters that reproduce ``config`` (the first trial of a study)."""
    import optuna

    known = {**config.sb3, "net_width": config.sb3["policy_kwargs"]["net_arch"][0],
             "action_noise_sigma": config.action_noise_sigma}
    trial = optuna.trial.FixedTrial(known)
    suggest(trial, algo)
    return dict(trial.params)


def study_name(case: int | str | CaseStudy, algo: str, steps: int, variant: str) -> str:
    """The default study name: ``<case>-<variant>-<algo>-<steps>``.

    Example:
        >>> study_name("puck-rm", "DQN", 100_000, "published")
        'puck-rm-published-DQN-100000'
    """
    return f"{get_case(case).name}-{variant}-{algo}-{steps}"


def _objective(case: CaseStudy, algo: str, steps: int, seeds: Sequence[int],
               evaluation: Evaluation, metric: str, variant: str):
    import optuna

    def objective(trial: optuna.Trial) -> float:
        trial.set_user_attr("pid", os.getpid())  # which process ran it
        overrides = suggest(trial, algo)
        config = agent_config(case, algo, overrides)
        per_seed: list[float] = []  # the finished seeds' mean scores
        for k, seed in enumerate(seeds):
            values: list[float] = []

            def report(point: dict[str, float], k=k, values=values) -> None:
                values.append(point[metric])
                if len(values) == 1:
                    # the untrained policy's point (step 0) says nothing about the settings,
                    # and Optuna's median pruner compares a trial's *best* report so far: a
                    # lucky untrained return would shield a trial from pruning for good
                    return
                trial.report(float(np.mean(per_seed + [np.mean(values[1:])])),
                             step=k * 10_000 + len(values))
                if trial.should_prune():
                    raise optuna.TrialPruned()

            spec = RunSpec(case=case.name, variant=variant, algo=algo, seed=seed, steps=steps,
                           evaluation=evaluation, config=config)
            train_run(spec, on_eval=report)
            per_seed.append(float(np.mean(values)))
        return float(np.mean(per_seed))

    return objective


def _storage(url: str):
    import optuna

    if url.startswith("sqlite:///"):
        Path(url[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})
    return optuna.storages.RDBStorage(url)


def _tune_worker(args: dict[str, Any]) -> None:
    """One process of a local study: takes trials until the study has enough."""
    import optuna

    os.environ["OMP_NUM_THREADS"] = "1"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    case = dataclasses.replace(get_case(args["case"]), variant=args["variant"])
    study = optuna.load_study(study_name=args["name"], storage=_storage(args["storage"]),
                              sampler=optuna.samplers.TPESampler(seed=args["seed"],
                                                                 n_startup_trials=5),
                              pruner=optuna.pruners.MedianPruner(n_startup_trials=3,
                                                                 n_warmup_steps=3))
    stop = optuna.study.MaxTrialsCallback(
        args["trials"], states=(optuna.trial.TrialState.COMPLETE,
                                optuna.trial.TrialState.PRUNED))
    callbacks: list[Callable] = [stop]
    if args.get("record"):
        callbacks.append(lambda study, trial: write_record(study, args["record"]))
    objective = _objective(case, args["algo"], args["steps"], args["seeds"],
                           Evaluation(**args["evaluation"]), args["metric"], args["variant"])
    # a worker other than the first waits until the first has taken the enqueued trials:
    # SQLite has no row locks, so two processes asking at once can both pop the same one
    deadline = time.monotonic() + 120
    while (args.get("waits_for_queue") and time.monotonic() < deadline
           and study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,))):
        time.sleep(0.2)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    while len(study.get_trials(deepcopy=False, states=finished)) < args["trials"]:
        try:
            study.optimize(objective, n_trials=args["trials"], callbacks=callbacks, catch=())
            return
        except ValueError as exc:
            # the trial this process ran was finished by another one that popped it too:
            # its result is in the study, so take the next trial instead of dying
            if "Cannot tell a" not in str(exc):
                raise


def tune(case: int | str | CaseStudy, algo: str, trials: int, *, steps: int | None = None,
         seeds: Sequence[int] = TUNING_SEEDS[:1], evaluation: Evaluation | None = None,
         metric: str | None = None, variant: str | None = None,
         storage: str | None = None, name: str | None = None, backend: str = "local",
         workers: int = 1, seed: int = 0, record: str | Path | None = None):
    """Tune ``algo`` on ``case`` until the study holds ``trials`` finished (or pruned) trials.

    Args:
        case: a :class:`CaseStudy`, its number or its name.
        algo: a tunable algorithm (see :data:`SEARCH_SPACES`).
        trials: finished trials the study should hold (trials of earlier calls count: a
            study that holds them runs nothing more; trials an interrupted call left running
            are marked failed, so never run two calls on one study at once).
        steps: environment steps per trial (default: the case's budget).
        seeds: the seeds each trial runs on (its value is the mean over them).
        evaluation: default: the case's evaluation.
        metric: the tuning metric (default: the case's primary metric).
        variant: the PuckWorld variant (default: the case's).
        storage: an Optuna RDB URL (default: ``sqlite:///results/tune/<case>.db``).
        name: the study's name (default: :func:`study_name`).
        backend: ``"local"`` (``workers`` processes) or ``"ray"`` (Ray Tune).
        workers: parallel trials.
        seed: the sampler's seed.
        record: a JSON file that keeps the study as plain data (:func:`describe`), rewritten
            atomically after every finished trial. It is what a project commits: a storage
            without this study (a fresh checkout has no SQLite cache) is first filled with
            the record's finished trials, so a resumed study only runs what is missing.

    Returns:
        The ``optuna.Study`` (loaded from the storage after the last trial).

    Raises:
        ValueError: an unknown algorithm, backend, or a bad count.

    Example:
        >>> import tempfile
        >>> tiny = Evaluation(every=16, episodes=1, max_steps=8)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     study = tune("puck-crm", "CounterfactualSAC", trials=2, steps=32,
        ...                  evaluation=tiny, storage=f"sqlite:///{tmp}/t.db")
        ...     states = [t.state.name for t in study.trials]
        >>> len(states), study.trials[0].params["batch_size"]  # trial 0: the current settings
        (2, 256)
    """
    import optuna

    c = get_case(case)
    variant = variant or c.variant
    if algo not in c.algos:
        raise ValueError(f"{algo!r} is not an algorithm of {c.name}: {', '.join(c.algos)}")
    if ALGORITHMS[algo] not in SEARCH_SPACES:
        raise ValueError(f"no search space for {algo!r}; tunable: "
                         f"{', '.join(a for a in c.algos if ALGORITHMS[a] in SEARCH_SPACES)}")
    for label, value in (("trials", trials), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{label} must be an int >= 1, got {value!r}")
    steps = int(steps or c.budget())
    evaluation = evaluation or c.default_evaluation()
    metric = metric or c.primary_metric
    storage = storage or f"sqlite:///results/tune/{c.name}.db"
    name = name or study_name(c, algo, steps, variant)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=name, storage=_storage(storage), direction="maximize",
                                load_if_exists=True)
    attrs: dict[str, Any] = {"metric": metric, "steps": steps, "seeds": list(seeds),
             "evaluation": dataclasses.asdict(evaluation), "algo": algo, "variant": variant}
    if not study.trials:
        for key, attr in attrs.items():
            study.set_user_attr(key, attr)
        restored = _restore(study, Path(record), algo) if record is not None else 0
        if not restored:
            study.enqueue_trial(_params_of(agent_config(c, algo), algo))
    # a study resumed after an interruption: trials left RUNNING by a killed process never
    # finish (they would count as work in flight forever), and a finished study must not get
    # extra trials (every algorithm gets the same tuning budget)
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study._storage.set_trial_state_values(t._trial_id, optuna.trial.TrialState.FAIL)
    finished = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,
                                                             optuna.trial.TrialState.PRUNED)))
    if finished >= trials:
        if record is not None:
            write_record(study, record)
        return study
    workers = max(1, min(workers, trials - finished))
    args = dict(case=c.name, algo=algo, steps=steps, seeds=list(seeds), trials=trials,
                evaluation=dataclasses.asdict(evaluation), metric=metric, variant=variant,
                storage=storage, name=name, seed=seed,
                record=None if record is None else str(record))
    if backend == "ray":
        _tune_ray(args, workers)
    elif backend == "local":
        if workers == 1:
            _tune_worker(args)
        else:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            procs = [ctx.Process(target=_tune_worker,
                                 args=({**args, "seed": seed + i, "waits_for_queue": i > 0},))
                     for i in range(workers)]
            for p in procs:
                p.start()
            try:
                for p in procs:
                    p.join()
            except BaseException:
                for p in procs:
                    p.terminate()
                raise
            bad = [p.exitcode for p in procs if p.exitcode]
            if bad:
                raise RuntimeError(f"{len(bad)} tuning process(es) failed (exit codes {bad})")
    else:
        raise ValueError(f"unknown backend {backend!r}; choose from local, ray")
    study = optuna.load_study(study_name=name, storage=_storage(storage))
    if record is not None:
        write_record(study, record)
    return study


def write_record(study, path: str | Path) -> None:
    """Write :func:`describe` of ``study`` to ``path`` atomically (a unique temporary file,
    then a rename: a reader, or a second worker writing at the same time, never sees half a
    file). Nothing is written before the study has a finished trial.

    Example:
        >>> import json, tempfile, optuna
        >>> study = optuna.create_study(direction="maximize")
        >>> study.add_trial(optuna.trial.create_trial(
        ...     params={"learning_rate": 1e-3}, value=0.5, distributions={
        ...         "learning_rate": optuna.distributions.FloatDistribution(1e-4, 1e-2)}))
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     write_record(study, Path(tmp) / "study.json")
        ...     record = json.loads((Path(tmp) / "study.json").read_text())
        >>> record["best"]
        {'number': 0, 'value': 0.5, 'overrides': {'learning_rate': 0.001}}
    """
    import optuna

    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    if not study.get_trials(deepcopy=False, states=finished):
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(dict(describe(study)), indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)


def _restore(study, path: Path, algo: str) -> int:
    """Add the finished trials of the record at ``path`` to the empty ``study``; return how
    many. The record must be of the same search (algorithm and every setting)."""
    import optuna

    if not path.exists():
        return 0
    data = json.loads(path.read_text(encoding="utf-8"))
    theirs, ours = data.get("attrs", {}), dict(study.user_attrs)
    differ = sorted(k for k in ours if theirs.get(k) != ours[k])
    if differ:
        raise ValueError(f"{path} records another search ({', '.join(differ)} differ: "
                         f"{ {k: theirs.get(k) for k in differ} } there, "
                         f"{ {k: ours[k] for k in differ} } asked); move it away to start anew")
    n = 0
    for t in data["trials"]:
        if t["state"] not in ("COMPLETE", "PRUNED"):
            continue
        # the distributions are not in the record: asking the search space with the trial's
        # own values enqueued gives them back
        scratch = optuna.create_study(direction="maximize")
        scratch.enqueue_trial(t["params"])
        probe = scratch.ask()
        suggest(probe, algo)
        study.add_trial(optuna.trial.create_trial(
            params=t["params"], distributions=probe.distributions,
            value=t["value"] if t["state"] == "COMPLETE" else None,
            intermediate_values={int(k): v for k, v in t["intermediate"].items()},
            state=optuna.trial.TrialState[t["state"]]))
        n += 1
    return n


@dataclasses.dataclass(frozen=True)
class _DefineByRun:
    """Ray Tune's define-by-run space for ``algo`` (module level: Ray pickles its searcher)."""

    algo: str

    def __call__(self, trial) -> None:
        suggest(trial, self.algo)


def _tune_ray(args: dict[str, Any], workers: int) -> None:
    import optuna
    import ray
    from ray import tune as ray_tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    case = dataclasses.replace(get_case(args["case"]), variant=args["variant"])
    algo, evaluation = args["algo"], Evaluation(**args["evaluation"])
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})

    def trainable(params: dict[str, Any]) -> None:
        overrides = suggest(optuna.trial.FixedTrial(params), algo)
        config = agent_config(case, algo, overrides)
        values: list[float] = []
        for seed in args["seeds"]:
            spec = RunSpec(case=case.name, variant=case.variant, algo=algo, seed=seed,
                           steps=args["steps"], evaluation=evaluation, config=config)

            def report(point: dict[str, float]) -> None:
                values.append(point[args["metric"]])
                ray_tune.report({"score": float(np.mean(values))})

            train_run(spec, on_eval=report)

    study = optuna.load_study(study_name=args["name"], storage=_storage(args["storage"]))
    done = sum(t.state.is_finished() for t in study.trials)
    first = [t.params for t in study.trials if t.state == optuna.trial.TrialState.WAITING]
    search = OptunaSearch(space=_DefineByRun(algo), metric="score",
                          mode="max", points_to_evaluate=first or None,
                          sampler=optuna.samplers.TPESampler(seed=args["seed"]),
                          study_name=args["name"], storage=_storage(args["storage"]))
    points = max(1, math.ceil(args["steps"] / evaluation.every)) + 1
    url = args["storage"]
    logs = (Path(url[len("sqlite:///"):]).parent if url.startswith("sqlite:///")
            else Path("results") / "tune") / "ray"
    tuner = ray_tune.Tuner(
        ray_tune.with_resources(trainable, {"cpu": 1}),
        run_config=ray_tune.RunConfig(name=args["name"], storage_path=str(logs.resolve()),
                                      verbose=0),
        tune_config=ray_tune.TuneConfig(
            search_alg=search, num_samples=max(0, args["trials"] - done),
            scheduler=ASHAScheduler(metric="score", mode="max", max_t=points * len(args["seeds"]),
                                    grace_period=min(3, points)),
            max_concurrent_trials=workers),
    )
    tuner.fit()


def best_overrides(study) -> dict[str, Any]:
    """The overrides of the study's best trial (its params, ``net_width`` as ``net_arch``).

    Example:
        >>> import optuna
        >>> study = optuna.create_study(direction="maximize")
        >>> study.add_trial(optuna.trial.create_trial(
        ...     params={"net_width": 64, "learning_rate": 1e-3},
        ...     distributions={"net_width": optuna.distributions.CategoricalDistribution([64]),
        ...                    "learning_rate": optuna.distributions.FloatDistribution(1e-4, 1e-2)},
        ...     value=1.0))
        >>> best_overrides(study)
        {'learning_rate': 0.001, 'net_arch': [64, 64]}
    """
    params = dict(study.best_trial.params)
    width = params.pop("net_width", None)
    return {**params, **({"net_arch": [width, width]} if width is not None else {})}


def describe(study) -> Mapping[str, Any]:
    """The study as plain data (for the committed record): settings, trials, best.

    Example:
        >>> import optuna
        >>> study = optuna.create_study(direction="maximize")
        >>> study.set_user_attr("steps", 1000)
        >>> study.add_trial(optuna.trial.create_trial(
        ...     params={"net_width": 64}, value=1.5, intermediate_values={1: 1.0, 2: 2.0},
        ...     distributions={"net_width": optuna.distributions.CategoricalDistribution([64])}))
        >>> record = describe(study)
        >>> record["attrs"], record["trials"][0]["intermediate"], record["best"]["overrides"]
        ({'steps': 1000}, {1: 1.0, 2: 2.0}, {'net_arch': [64, 64]})
    """
    trials = [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
               "intermediate": dict(t.intermediate_values),
               "seconds": (round(t.duration.total_seconds(), 1) if t.duration is not None
                           else None)} for t in study.trials]
    return {"study": study.study_name, "attrs": dict(study.user_attrs), "trials": trials,
            "best": {"number": study.best_trial.number, "value": study.best_value,
                     "overrides": best_overrides(study)}}
