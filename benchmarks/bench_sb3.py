"""Counterfactual SB3 agents: training-time overhead against plain SB3, and vec-env throughput.

Sections 1-3 run at the **case-study settings** (``crm.experiments.agents.HYPERPARAMS``: 4
training envs in a ``ShallowInfoVecEnv``, as ``make_training_envs`` makes them, with ``Monitor``
(and, in case 2, the reward scale), one
gradient step per round of env steps, the case's batch size and networks) on the
``published`` PuckWorld variant (the ``-v1`` ids) that the committed results use; only the
budget is shorter. ``--settings small`` gives the earlier one-env settings.

Run by hand (not a test)::

    pip install -e ".[bench]"
    python benchmarks/bench_sb3.py                 # all sections, ~30-40 min; --help
    python benchmarks/bench_sb3.py --only dqn      # one section: dqn, sac or vec
    python benchmarks/bench_sb3.py --profile dqn   # cProfile: where the counterfactual time goes
    python benchmarks/bench_sb3.py --components    # the same, timed per component, no profiler
    python benchmarks/bench_sb3.py --buffer-writes # the replay-buffer write alone, both designs

Sections (medians and interquartile ranges over ``--repeats``; the sides of a comparison
alternate within each repeat, the order reversing from one repeat to the next; every side of
a repeat uses the same seed; only ``learn`` is timed; wall time *and* CPU time, since on a
shared machine wall time measures the neighbours as much as the code):

1. Case study 1, ``gridworlds/PuckWorld-Sequence-v1`` (discrete PuckWorld x
   ``PuckSequenceRM``): ``crm.agents.sb3.dqn.CounterfactualDQN`` against
   ``stable_baselines3.DQN`` with the same hyper-parameters (the tuned DQN's), seeds and step
   budget, gradient updates included (``learning_starts`` well below the budget, one
   gradient step per round of env steps). Target: the counterfactual agent costs at most +2%
   CPU (issue 24; paper, Table D.1: +14.7%).
2. Case study 2, ``gridworlds/PuckWorldContinuous-Count-v1`` (continuous PuckWorld x
   ``PuckCountCRM``): ``CounterfactualSAC`` against ``SAC``. Target: at most +1% CPU (issue 24;
   paper +1.9%). ``--vec dummy`` runs each comparison in SB3's ``DummyVecEnv`` instead of
   :class:`crm.agents.sb3.vec.ShallowInfoVecEnv`, ``--vec both`` in each (four sides,
   interleaved); ``--buffer full``
   gives the counterfactual agents the full-row replay buffer instead of the factored one.
   With ``--rollout``, sections 1-2 make no gradient update: both sides take the same seeded
   random actions, so what differs is the counterfactual machinery alone.
3. In both tables, the same comparison for the published library (pyrewardmachines 1.1.1,
   import name ``pycrm``): its ``CounterfactualDQN`` / ``CounterfactualSAC`` against plain
   SB3 on its own cross-product. The published labelling function, machines and cross-product
   are written below against the ``pycrm`` API, equivalent to ours, over *our* PuckWorld ground
   env (one class for both sides); an equivalence check runs first and stops the script if
   the two libraries disagree on rewards, machine states or counterfactual rows.
4. Throughput (env steps/s) of ``CounterfactualSAC`` on ``DispatchSubprocVecEnv`` and on
   ``DummyVecEnv`` with 1, 2 and 4 envs, next to plain ``SAC`` on ``SubprocVecEnv`` /
   ``DummyVecEnv``; once with rollouts only (policy inference, env steps, replay-buffer
   writes: ``gradient_steps=0``) and once with one gradient update per vec step. CPU time
   here counts the worker processes too.

``OMP_NUM_THREADS=1`` and ``torch.set_num_threads(1)`` are forced: with more threads the
numbers depend on how many cores the neighbours leave free.
"""

from __future__ import annotations

import os

os.environ["OMP_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import cProfile  # noqa: E402
import functools  # noqa: E402
import gc  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import pstats  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from importlib import metadata  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
from gymnasium import spaces  # noqa: E402
from gymnasium.utils import seeding  # noqa: E402
from stable_baselines3 import DQN, SAC  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv  # noqa: E402

import gridworlds  # noqa: E402, F401  (registers the ids)
from crm.agents.sb3.dqn import CounterfactualDQN  # noqa: E402
from crm.agents.sb3.sac import CounterfactualSAC  # noqa: E402
from crm.agents.sb3.vec import DispatchSubprocVecEnv, ShallowInfoVecEnv  # noqa: E402
from gridworlds.puck import OBS_ADVERSARY, OBS_TARGETS, PuckEvent, PuckWorld  # noqa: E402

try:
    import pycrm.automaton as pub_automaton
    import pycrm.crossproduct as pub_crossproduct
    import pycrm.label as pub_label
    from pycrm.agents.sb3.dqn import CounterfactualDQN as PubCounterfactualDQN
    from pycrm.agents.sb3.sac import CounterfactualSAC as PubCounterfactualSAC
except ImportError:  # pragma: no cover - depends on the environment
    pub_automaton = None

SEQUENCE_ID = "gridworlds/PuckWorld-Sequence-v1"
COUNT_ID = "gridworlds/PuckWorldContinuous-Count-v1"
VARIANT = "published"
SEQUENCE_MAX_STEPS = 1000  # as registered
COUNT_MAX_STEPS = 100
COUNT_N = 10

# ----------------------------------------------------------------- the published side
# Written against the pycrm 1.1.1 API, with the same detectors, formulas, counter updates and
# rewards as gridworlds.puck.PuckWorldLF / PuckSequenceRM / PuckCountCRM. Distances use the
# same arithmetic as gridworlds.puck (Python floats of the float32 observation), so the two
# sides agree bit for bit.


def _dist(obs, off: int) -> float:
    return math.hypot(float(obs[0]) - float(obs[off]), float(obs[1]) - float(obs[off + 1]))


if pub_automaton is not None:

    class PublishedPuckLF(pub_label.LabellingFunction):
        """PuckWorldLF against pycrm: T_i within 0.15 of target i, A within 0.1 of the adversary."""

        def __init__(self, tracking_distance: float = 0.15, adversary_distance: float = 0.1):
            self.tracking_distance = tracking_distance
            self.adversary_distance = adversary_distance

        @pub_label.LabellingFunction.event
        def on_track_t1(self, s, a, s_prime):
            return PuckEvent.T_1 if _dist(s_prime, OBS_TARGETS[0]) < self.tracking_distance else None

        @pub_label.LabellingFunction.event
        def on_track_t2(self, s, a, s_prime):
            return PuckEvent.T_2 if _dist(s_prime, OBS_TARGETS[1]) < self.tracking_distance else None

        @pub_label.LabellingFunction.event
        def on_track_t3(self, s, a, s_prime):
            return PuckEvent.T_3 if _dist(s_prime, OBS_TARGETS[2]) < self.tracking_distance else None

        @pub_label.LabellingFunction.event
        def on_adversary(self, s, a, s_prime):
            return PuckEvent.A if _dist(s_prime, OBS_ADVERSARY) < self.adversary_distance else None

    class PublishedSequenceRM(pub_automaton.RewardMachine):
        """Case study 1 (the paper's Listing 1) against pycrm."""

        def __init__(self) -> None:
            super().__init__(env_prop_enum=PuckEvent)

        @property
        def u_0(self) -> int:
            return 0

        def _get_state_transition_function(self) -> dict:
            return {
                0: {"T_1": 1, "NOT T_1": 0},
                1: {"T_2": 2, "NOT T_2": 1},
                2: {"T_3": -1, "NOT T_3": 2},
            }

        def _get_reward_transition_function(self) -> dict:
            return {
                0: {"T_1": 10, "NOT T_1": self._nav_to_t1_reward},
                1: {"T_2": 10, "NOT T_2": self._nav_to_t2_reward},
                2: {"T_3": 1000, "NOT T_3": self._nav_to_t3_reward},
            }

        def _nav_to_t1_reward(self, s, a, s_prime):
            return -_dist(s_prime, OBS_TARGETS[0]) - 10.0

        def _nav_to_t2_reward(self, s, a, s_prime):
            return -_dist(s_prime, OBS_TARGETS[1]) - 5.0

        def _nav_to_t3_reward(self, s, a, s_prime):
            return -_dist(s_prime, OBS_TARGETS[2])

    class PublishedCountCRM(pub_automaton.CountingRewardMachine):
        """Case study 2 (the paper's Listing 3) against pycrm.

        pycrm crosses every state with every ``sample_counter_configurations()`` tuple; these
        are the 2n + 1 counter values that the reachable configurations take (ours enumerates
        the 2n + 2 reachable (state, counters) pairs themselves), so the published side makes
        4n + 2 rows per step, some of them for unreachable configurations.
        """

        def __init__(self, n: int = COUNT_N) -> None:
            self.n = n
            self._samples = [(i, n) for i in range(n + 1)] + [(0, j) for j in range(n)]
            super().__init__(env_prop_enum=PuckEvent)

        @property
        def u_0(self) -> int:
            return 0

        @property
        def c_0(self) -> tuple[int, ...]:
            return (self.n, self.n)

        def _get_state_transition_function(self) -> dict:
            return {
                0: {"T_1 / (Z,-)": 1, "T_1 / (NZ,-)": 0, "NOT T_1 / (-,-)": 0},
                1: {"T_2 / (Z,Z)": -1, "T_2 / (Z,NZ)": 1, "NOT T_2 / (-,-)": 1},
            }

        def _get_counter_transition_function(self) -> dict:
            return {
                0: {"T_1 / (Z,-)": (0, 0), "T_1 / (NZ,-)": (-1, 0), "NOT T_1 / (-,-)": (0, 0)},
                1: {"T_2 / (Z,Z)": (0, 0), "T_2 / (Z,NZ)": (0, -1), "NOT T_2 / (-,-)": (0, 0)},
            }

        def _get_reward_transition_function(self) -> dict:
            return {
                0: {"T_1 / (Z,-)": 10, "T_1 / (NZ,-)": 10, "NOT T_1 / (-,-)": self._nav_to_t1_reward},
                1: {"T_2 / (Z,Z)": 10, "T_2 / (Z,NZ)": 10, "NOT T_2 / (-,-)": self._nav_to_t2_reward},
            }

        def sample_counter_configurations(self) -> list[tuple[int, ...]]:
            return self._samples

        def _nav_to_t1_reward(self, s, a, s_prime):
            return -_dist(s_prime, OBS_TARGETS[0]) - 10.0

        def _nav_to_t2_reward(self, s, a, s_prime):
            return -_dist(s_prime, OBS_TARGETS[1]) - 5.0

    class PublishedPuckCP(pub_crossproduct.CrossProduct):
        """pycrm's cross-product over our PuckWorld. pycrm leaves the spaces to the user: the
        observation is ground ⊕ one-hot(states + terminal) ⊕ raw counters (its ``_get_obs``).
        Everything else is pycrm's own (so, as published, the ground env's ``terminated`` —
        the adversary — is ignored, and ``reset`` does not forward the seed)."""

        def __init__(self, ground_env, machine, lf, max_steps: int) -> None:
            super().__init__(ground_env, machine, lf, max_steps)
            n_u = len(self.crm.U) + len(self.crm.F)
            n_c = len(self.crm.c_0)
            g = ground_env.observation_space
            low = np.concatenate([g.low, np.zeros(n_u + n_c)]).astype(np.float32)
            high = np.concatenate([g.high, np.ones(n_u), np.full(n_c, 1e6)]).astype(np.float32)
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
            self.action_space = ground_env.action_space


def _seed_ground(ground: gym.Env, seed: int | None) -> None:
    """Seed a ground env's generator without drawing from it (pycrm's reset drops the seed)."""
    if seed is not None:
        ground.np_random, _ = seeding.np_random(seed)


def make_published_sequence(seed: int | None = None):
    ground = PuckWorld(continuous=False, variant=VARIANT)
    _seed_ground(ground, seed)
    return PublishedPuckCP(ground, PublishedSequenceRM(), PublishedPuckLF(), SEQUENCE_MAX_STEPS)


def make_published_count(seed: int | None = None):
    ground = PuckWorld(continuous=True, variant=VARIANT)
    _seed_ground(ground, seed)
    return PublishedPuckCP(ground, PublishedCountCRM(COUNT_N), PublishedPuckLF(), COUNT_MAX_STEPS)


def make_ours(env_id: str, seed: int | None = None):
    del seed  # the agent seeds the env (our reset forwards the seed)
    return gym.make(env_id)


# ----------------------------------------------------------------- equivalence check


def _ours_key(cp, tail: np.ndarray):
    n_u = len(cp.machine.states)
    u = cp.machine.states[int(np.argmax(tail[:n_u]))]
    c = tuple(int(round(float(v))) for v in tail[n_u:])
    return ("T" if cp.machine.is_terminal(u) else u, c)


def _pub_key(pub, tail: np.ndarray, rm: bool):
    n_u = len(pub.crm.U) + len(pub.crm.F)
    i = int(np.argmax(tail[:n_u]))
    c = () if rm else tuple(int(round(float(v))) for v in tail[n_u:])
    return ("T" if i in pub.crm.F else i, c)


def _toward(obs: np.ndarray, target: int, continuous: bool, rng: np.random.Generator):
    """A noisy controller that heads for target ``target`` (so the events do occur)."""
    off = OBS_TARGETS[target]
    d = np.array([obs[off] - obs[0], obs[off + 1] - obs[1]], dtype=np.float64)
    if continuous:
        if rng.random() < 0.2:
            return rng.uniform(-1, 1, 2).astype(np.float32)
        return (d / max(np.linalg.norm(d), 1e-9)).astype(np.float32)
    if rng.random() < 0.2:
        return int(rng.integers(4))
    if abs(d[0]) > abs(d[1]):  # the published variant's 4 actions: +x, -x, +y, -y
        return 0 if d[0] > 0 else 1
    return 2 if d[1] > 0 else 3


def check_equivalent(env_id: str, make_pub, continuous: bool, steps: int, seed: int) -> str:
    """Step both libraries' cross-products side by side and compare everything comparable.

    Real step: ground observation, reward, machine state, machine termination, truncation.
    Counterfactuals: ours (the env's rows plus the real one) must be a subset of pycrm's
    ``generate_counterfactual_experience`` rows, with equal rewards, next configurations and
    machine dones. Returns a one-line summary; exits on the first disagreement.
    """
    rng = np.random.default_rng(seed)
    ours = gym.make(env_id).unwrapped
    ours.set_counterfactual_info(True)
    pub = make_pub()
    rm = not continuous
    episode = 0

    def reset_both():
        nonlocal episode
        s = seed * 1000 + episode
        episode += 1
        obs_o, _ = ours.reset(seed=s)
        _seed_ground(pub.ground_env, s)
        obs_p, _ = pub.reset()
        if not np.array_equal(obs_o[:20], obs_p[:20]):
            sys.exit(f"{env_id}: the two sides' resets differ (episode {episode})")
        return obs_o

    def fail(step, what, x, y):
        sys.exit(f"{env_id}: the two sides diverge at step {step}: {what}: ours {x}, pycrm {y}")

    obs_o = reset_both()
    completed = events = cf_compared = cf_extra = 0
    for t in range(steps):
        target = {0: 0, 1: 1, 2: 2}.get(ours.u, 0) if rm else {0: 0, 1: 1}.get(ours.u, 0)
        a = _toward(obs_o, target, continuous, rng)
        u_before, c_before = ours.u, ours.c
        prev_obs = obs_o
        obs_o, r_o, term_o, trunc_o, info = ours.step(a)
        obs_p, r_p, term_p, trunc_p, _ = pub.step(a)
        events += bool(info["events"] - {PuckEvent.A})
        if not np.array_equal(obs_o[:20], obs_p[:20]):
            fail(t, "ground observation", obs_o[:20], obs_p[:20])
        if not math.isclose(float(r_o), float(r_p), rel_tol=1e-6, abs_tol=1e-6):
            fail(t, "reward", r_o, r_p)
        key_o = _ours_key(ours, obs_o[20:])
        key_p = _pub_key(pub, obs_p[20:], rm)
        if key_o != key_p:
            fail(t, "machine configuration", key_o, key_p)
        machine_done = ours.machine.is_terminal(ours.u)
        ground_done = bool(term_o) and not machine_done
        if machine_done != bool(term_p):
            fail(t, "machine termination", machine_done, term_p)
        if bool(trunc_o) != bool(trunc_p):
            fail(t, "truncation", trunc_o, trunc_p)
        completed += machine_done

        # counterfactual rows: ours = the env's rows + the real transition
        rows = info["counterfactual"]
        mine = {_ours_key(ours, prev_obs[20:]): (float(r_o), key_o, machine_done)}
        if _ours_key(ours, prev_obs[20:]) != ("T" if ours.machine.is_terminal(u_before) else u_before, tuple(c_before)):
            fail(t, "real configuration decoding", _ours_key(ours, prev_obs[20:]), (u_before, c_before))
        for o, no, r, d in zip(rows.obs, rows.next_obs, rows.rewards, rows.dones):
            k = _ours_key(ours, o[20:])
            if k in mine:
                fail(t, "duplicate counterfactual row", k, None)
            mine[k] = (float(r), _ours_key(ours, no[20:]), bool(d))
        c_obs, _, c_next, c_rew, c_done, _ = pub.generate_counterfactual_experience(
            pub._ground_obs, a, pub._ground_obs_next
        )
        theirs = {}
        for o, no, r, d in zip(c_obs, c_next, c_rew, c_done):
            theirs[_pub_key(pub, o[20:], rm)] = (float(r), _pub_key(pub, no[20:], rm), bool(d))
        for k, (r, nk, d) in mine.items():
            if k not in theirs:
                fail(t, f"counterfactual configuration {k}", "present", "missing")
            r2, nk2, d2 = theirs[k]
            if not math.isclose(r, r2, rel_tol=1e-6, abs_tol=1e-6) or nk != nk2:
                fail(t, f"counterfactual row {k}", (r, nk), (r2, nk2))
            if not ground_done and d != d2:
                fail(t, f"counterfactual done {k}", d, d2)
        cf_compared += len(mine)
        cf_extra += len(theirs) - len(mine)
        if term_o or trunc_o:
            obs_o = reset_both()
    if events == 0:
        sys.exit(f"{env_id}: the equivalence rollout saw no target event; use another --seed")
    return (
        f"{env_id}: {steps} steps, {episode} episodes, {events} target-event steps, "
        f"{completed} tasks completed, {cf_compared} counterfactual rows equal "
        f"(pycrm made {cf_extra} more, for configurations ours never reaches)"
    )


# ----------------------------------------------------------------- timing helpers


def _proc_cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time of other processes (Linux /proc); 0 where unreadable."""
    total = 0
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                parts = f.read().rsplit(")", 1)[1].split()
            total += int(parts[11]) + int(parts[12])  # utime, stime
        except (OSError, IndexError, ValueError):
            pass
    return total / tick


def _worker_pids(venv) -> list[int]:
    return [p.pid for p in getattr(venv, "processes", [])]


@dataclass
class Run:
    wall: float
    cpu: float
    rows_per_step: float


@dataclass
class Side:
    """One agent on one env: what a table row measures."""

    library: str  # "crm" or "pyrewardmachines"
    agent: str  # label in the table
    counterfactual: bool
    make_model: Callable[[int], object]  # seed -> an untrained model on its training envs
    runs: list[Run] = field(default_factory=list)
    baseline: str | None = None  # the library whose plain side it is compared with (its own)


def run_learn(side: Side, steps: int, seed: int, profile: cProfile.Profile | None = None) -> Run:
    model = side.make_model(seed)
    gc.collect()
    gc.disable()  # a collection mid-run lands on one side at random
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        if profile is not None:
            profile.enable()
        model.learn(total_timesteps=steps)
        if profile is not None:
            profile.disable()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        gc.enable()
    rows = _rows_stored(model) / steps
    model.env.close()
    del model
    return Run(wall, cpu, rows)


def _rows_stored(model) -> int:
    """Rows in the model's replay buffer (ours is flat; SB3's has one column per env)."""
    rb = model.replay_buffer
    return (rb.buffer_size if rb.full else rb.pos) * (1 if getattr(rb, "env_count", None)
                                                      else rb.n_envs)


def run_interleaved(sides: list[Side], steps: int, seed: int, chunk: int) -> list[Run]:
    """Train every side's model ``chunk`` steps at a time, taking turns (the order reversing
    each chunk), and sum each side's time over its chunks. A change of machine load then
    lands on every side alike instead of on whichever run it happened to coincide with."""
    models = [s.make_model(seed) for s in sides]
    wall, cpu = [0.0] * len(sides), [0.0] * len(sides)
    gc.collect()
    gc.disable()
    try:
        for k, done in enumerate(range(0, steps, chunk)):
            n = min(chunk, steps - done)
            order = list(range(len(sides))) if k % 2 == 0 else list(range(len(sides)))[::-1]
            for i in order:
                c0, t0 = time.process_time(), time.perf_counter()
                models[i].learn(total_timesteps=n, reset_num_timesteps=k == 0)
                wall[i] += time.perf_counter() - t0
                cpu[i] += time.process_time() - c0
    finally:
        gc.enable()
    out = []
    for i, model in enumerate(models):
        out.append(Run(wall[i], cpu[i], _rows_stored(model) / steps))
        model.env.close()
    return out


def _quartiles(xs: list[float]) -> tuple[float, float, float]:
    med = statistics.median(xs)
    if len(xs) < 2:
        return xs[0], med, xs[0]
    q1, _, q3 = statistics.quantiles(xs, n=4, method="inclusive")
    return q1, med, q3


def _fmt(xs: list[float], digits: int = 1) -> str:
    q1, med, q3 = _quartiles(xs)
    return f"{med:.{digits}f} ({q1:.{digits}f}-{q3:.{digits}f})"


def _pct(x: float) -> str:
    return f"{100 * x:+.1f}%"


def compare(sides: list[Side], steps: int, repeats: int, seed: int, warm: int,
            chunk: int = 0) -> None:
    """Run every side ``repeats`` times, alternating, same seed for every side of a repeat
    (with ``chunk``: the sides' runs interleaved ``chunk`` steps at a time)."""
    for side in sides:  # warm-up (imports, torch kernels, allocator): not timed
        run_learn(side, warm, seed)
    for r in range(repeats):
        if chunk:
            for side, run in zip(sides, run_interleaved(sides, steps, seed + r, chunk)):
                side.runs.append(run)
                print(f"  repeat {r + 1}/{repeats} {side.library:>16} {side.agent:<6} "
                      f"wall {run.wall:6.1f} s  cpu {run.cpu:6.1f} s (interleaved)",
                      file=sys.stderr)
            continue
        order = sides if r % 2 == 0 else sides[::-1]
        for side in order:
            side.runs.append(run_learn(side, steps, seed + r))
            print(f"  repeat {r + 1}/{repeats} {side.library:>16} {side.agent:<6} "
                  f"wall {side.runs[-1].wall:6.1f} s  cpu {side.runs[-1].cpu:6.1f} s", file=sys.stderr)


def print_case(title: str, sides: list[Side], steps: int, target: float, paper: float) -> None:
    print(f"\n### {title}\n")
    print("| library | agent | wall s, median (IQR) | CPU s, median (IQR) | steps/s (wall) | steps/s (CPU) | rows stored/step |")
    print("|---|---|---|---|---|---|---|")
    for s in sides:
        walls = [x.wall for x in s.runs]
        cpus = [x.cpu for x in s.runs]
        print(f"| {s.library} | {s.agent} | {_fmt(walls)} | {_fmt(cpus)} | "
              f"{steps / statistics.median(walls):,.0f} | {steps / statistics.median(cpus):,.0f} | "
              f"{statistics.median([x.rows_per_step for x in s.runs]):.2f} |")
    print()
    print("| library | Δ wall (ratio of medians) | Δ CPU (ratio of medians) | Δ wall, paired: median (IQR) | Δ CPU, paired: median (IQR) | target | paper |")
    print("|---|---|---|---|---|---|---|")
    for cf in (s for s in sides if s.counterfactual):
        lib = cf.library
        plain = next(s for s in sides if s.library == (cf.baseline or lib)
                     and not s.counterfactual)
        d = {}
        for key in ("wall", "cpu"):
            p = [getattr(x, key) for x in plain.runs]
            c = [getattr(x, key) for x in cf.runs]
            d[key] = statistics.median(c) / statistics.median(p) - 1
            paired = [ci / pi - 1 for ci, pi in zip(c, p)]
            q1, med, q3 = _quartiles(paired)
            d[key + "_paired"] = f"{_pct(med)} ({_pct(q1)} to {_pct(q3)})"
        if lib.startswith("crm"):
            verdict = []
            for key in ("wall", "cpu"):
                if d[key] > target:
                    verdict.append(f"{key} MISSED")
            tgt = f"<= {_pct(target)}" + (" " + ", ".join(verdict) if verdict else " met")
        else:
            tgt = "(reference)"
        print(f"| {lib} | {_pct(d['wall'])} | {_pct(d['cpu'])} | {d['wall_paired']} | "
              f"{d['cpu_paired']} | {tgt} | {_pct(paper)} |")


# ----------------------------------------------------------------- sections 1-3


def dqn_hyper(args) -> dict:
    """The small one-env settings (``--settings small``)."""
    return dict(learning_rate=1e-4, buffer_size=100_000, learning_starts=args.dqn_learning_starts,
                batch_size=32, train_freq=4, gradient_steps=1, target_update_interval=1_000,
                exploration_fraction=0.1, device="cpu")


def sac_hyper(args) -> dict:
    """The small one-env settings (``--settings small``)."""
    return dict(learning_rate=3e-4, buffer_size=100_000, learning_starts=args.sac_learning_starts,
                batch_size=256, train_freq=1, gradient_steps=1, device="cpu")


def _case_config(case: int, algo: str, args):
    from crm.experiments.agents import agent_config

    starts = args.dqn_learning_starts if case == 1 else args.sac_learning_starts
    if args.rollout:  # no update ever: both sides take the same seeded random actions
        starts = 1 + (args.dqn_steps if case == 1 else args.sac_steps)
    return agent_config(case, algo, {"learning_starts": starts})


def _pub_venv(make_pub, n: int, seed: int):
    from stable_baselines3.common.monitor import Monitor

    venv = DummyVecEnv([lambda k=k: Monitor(make_pub(seed * 1000 + k)) for k in range(n)])
    return venv


def _sides(case: int, args, published: bool) -> list[Side]:
    """C-X and X at the chosen settings, ours and (optionally) the published library's."""

    base = "DQN" if case == 1 else "SAC"
    plain_cls, cf_cls = (DQN, CounterfactualDQN) if case == 1 else (SAC, CounterfactualSAC)
    env_id = SEQUENCE_ID if case == 1 else COUNT_ID
    make_pub = make_published_sequence if case == 1 else make_published_count
    pub_cf = None if pub_automaton is None else (PubCounterfactualDQN if case == 1
                                                 else PubCounterfactualSAC)
    sides = []
    if args.settings == "case-study":
        # both sides at the standard agent's settings: case 2's tuned settings differ between
        # SAC and C-SAC (networks, batch size), which would time different work, not overhead
        cfg = _case_config(case, base, args)
        designs = ("factored", "full") if args.buffer == "both" else (args.buffer,)
        vecs = ("dummy", "shallow") if args.vec == "both" else (args.vec,)
        for vec in vecs:
            library = "crm" if len(vecs) == 1 else f"crm ({_VEC_NAMES[vec]})"
            sides.append(Side(library, base, False, functools.partial(
                _build_case_model, case, base, cfg, vec)))
            for design in designs:
                cf_cfg = cfg.with_overrides({"replay_buffer_kwargs": {
                    "factored": design == "factored"}})
                name = library if len(designs) == 1 else f"{library}, {design} buffer"
                sides.append(Side(name, "C-" + base, True, functools.partial(
                    _build_case_model, case, "Counterfactual" + base, cf_cfg, vec),
                    baseline=library))
        if published:
            cfg = _case_config(case, base, args)
            kwargs = dict(cfg.sb3)
            for cls, cf in ((plain_cls, False), (pub_cf, True)):
                sides.append(Side(
                    "pyrewardmachines", ("C-" if cf else "") + base, cf,
                    lambda seed, cls=cls: cls("MlpPolicy", _pub_venv(make_pub, cfg.n_envs, seed),
                                              seed=seed, device="cpu", verbose=0, **kwargs)))
        return sides
    hyper = dqn_hyper(args) if case == 1 else sac_hyper(args)
    ours = functools.partial(make_ours, env_id)
    entries = [("crm", ours, plain_cls, False), ("crm", ours, cf_cls, True)]
    if published:
        entries += [("pyrewardmachines", make_pub, plain_cls, False),
                    ("pyrewardmachines", make_pub, pub_cf, True)]
    for lib, make_env, cls, cf in entries:
        sides.append(Side(lib, ("C-" if cf else "") + base, cf,
                          lambda seed, cls=cls, make_env=make_env: cls(
                              "MlpPolicy", make_env(seed), seed=seed, verbose=0, **hyper)))
    return sides


_VEC_NAMES = {"dummy": "DummyVecEnv", "shallow": "ShallowInfoVecEnv"}


def _build_case_model(case: int, algo: str, config, vec: str, seed: int):
    """``build_model`` on the case's training envs (``make_training_envs``: a ``Monitor``
    around each env, the reward scale, the seeds), in a
    :class:`crm.agents.sb3.vec.ShallowInfoVecEnv` (what ``make_training_envs`` makes) or in
    SB3's ``DummyVecEnv``."""
    from crm.experiments.agents import build_model, make_training_envs

    env = make_training_envs(case, config.n_envs, seed, config.reward_scale)
    wanted = ShallowInfoVecEnv if vec == "shallow" else DummyVecEnv
    if type(env) is not wanted:  # the same envs, seeded alike, in the other vec env
        fns = [lambda e=e: e for e in env.envs]
        env = wanted(fns)
        env.seed(seed * 1000)  # as make_training_envs seeds its own
    return build_model(case, algo, seed, config=config, env=env)


def _describe(case: int, args) -> str:
    steps = args.dqn_steps if case == 1 else args.sac_steps
    starts = args.dqn_learning_starts if case == 1 else args.sac_learning_starts
    if args.settings == "case-study":
        cfg = _case_config(case, "DQN" if case == 1 else "SAC", args)
        sb3 = cfg.sb3
        if args.rollout:
            return (f"case-study settings, rollouts only: {cfg.n_envs} envs, random actions "
                    "(the same on both sides), no gradient update")
        vec = {"both": "DummyVecEnv and ShallowInfoVecEnv"}.get(args.vec, _VEC_NAMES.get(args.vec))
        return (f"case-study settings ({vec}, {args.buffer} counterfactual buffer): "
                f"{cfg.n_envs} envs, train_freq {sb3['train_freq']}, "
                f"gradient_steps {sb3['gradient_steps']} (~{(steps - starts) // cfg.n_envs} "
                f"updates of batch {sb3['batch_size']}), net {sb3['policy_kwargs']['net_arch']}, "
                f"learning_starts {starts}")
    return f"small settings: 1 env, learning_starts {starts}"


def section_dqn(args, published: bool) -> None:
    sides = _sides(1, args, published)
    print(f"[dqn] {args.dqn_steps} steps x {args.repeats} repeats x {len(sides)} sides", file=sys.stderr)
    compare(sides, args.dqn_steps, args.repeats, args.seed, args.dqn_learning_starts + 512,
            args.chunk)
    print_case(
        f"1. Case study 1, {SEQUENCE_ID}: C-DQN vs DQN, {args.dqn_steps} steps, "
        f"{_describe(1, args)}; {args.repeats} repeats, seeds {args.seed}..{args.seed + args.repeats - 1}"
        + (f", the sides interleaved {args.chunk} steps at a time" if args.chunk else ""),
        sides, args.dqn_steps, 0.02, 0.147,
    )


def section_sac(args, published: bool) -> None:
    sides = _sides(2, args, published)
    print(f"[sac] {args.sac_steps} steps x {args.repeats} repeats x {len(sides)} sides", file=sys.stderr)
    compare(sides, args.sac_steps, args.repeats, args.seed, args.sac_learning_starts + 512,
            args.chunk)
    print_case(
        f"2. Case study 2, {COUNT_ID}: C-SAC vs SAC, {args.sac_steps} steps, "
        f"{_describe(2, args)}; {args.repeats} repeats, seeds {args.seed}..{args.seed + args.repeats - 1}"
        + (f", the sides interleaved {args.chunk} steps at a time" if args.chunk else ""),
        sides, args.sac_steps, 0.01, 0.019,
    )


# ----------------------------------------------------------------- section 4


def _make_count_env():
    # "gridworlds:" makes a worker process import the package that registers the id
    return gym.make("gridworlds:" + COUNT_ID)


VEC_KINDS = {
    # kind: (vec class for the counterfactual agent, vec class for plain SAC)
    "subproc": (DispatchSubprocVecEnv, SubprocVecEnv),
    "dummy": (DummyVecEnv, DummyVecEnv),
}


def section_vec(args) -> None:
    counts = args.vec_envs
    modes = [("rollout", args.vec_steps, dict(gradient_steps=0, learning_starts=0)),
             ("train", args.vec_train_steps, dict(gradient_steps=1, learning_starts=100))]
    results: dict[tuple, list[tuple[float, float]]] = {}
    for kind, (cf_vec, plain_vec) in VEC_KINDS.items():
        for n in counts:
            venvs = {"C-SAC": cf_vec([_make_count_env] * n), "SAC": plain_vec([_make_count_env] * n)}
            try:
                for mode, steps, extra in modes:
                    hyper = {**sac_hyper(args), **extra}
                    for agent_name, cls in (("C-SAC", CounterfactualSAC), ("SAC", SAC)):
                        _vec_learn(cls, venvs[agent_name], min(steps, 256 * n + hyper["learning_starts"]), args.seed, hyper)
                    for r in range(args.vec_repeats):
                        order = [("C-SAC", CounterfactualSAC), ("SAC", SAC)]
                        for agent_name, cls in order if r % 2 == 0 else order[::-1]:
                            res = _vec_learn(cls, venvs[agent_name], steps, args.seed + r, hyper)
                            results.setdefault((kind, n, mode, agent_name), []).append(res)
                            print(f"  [vec] {kind} n={n} {mode} {agent_name} repeat {r + 1}: "
                                  f"{steps / res[0]:,.0f} steps/s", file=sys.stderr)
            finally:
                for v in venvs.values():
                    v.close()
    print(f"\n### 4. Throughput, {COUNT_ID}, env steps/s (wall), median (IQR) of "
          f"{args.vec_repeats} repeats; CPU ms per 1000 env steps, all processes\n")
    print(f"rollout: {args.vec_steps} env steps, policy inference + env + buffer writes, no "
          f"gradient updates; train: {args.vec_train_steps} env steps, one SAC update (batch "
          "256) per vec step after 100 steps. Counterfactual agent on "
          "DispatchSubprocVecEnv / DummyVecEnv, plain SAC on SubprocVecEnv / DummyVecEnv.\n")
    print("| vec env | n_envs | mode | C-SAC steps/s | SAC steps/s | C-SAC/SAC | C-SAC CPU ms/1k | SAC CPU ms/1k |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in VEC_KINDS:
        for n in counts:
            for mode, steps, _ in modes:
                cf = results[(kind, n, mode, "C-SAC")]
                pl = results[(kind, n, mode, "SAC")]
                cf_rate = [steps / w for w, _ in cf]
                pl_rate = [steps / w for w, _ in pl]
                name = "DispatchSubprocVecEnv" if kind == "subproc" else "DummyVecEnv"
                print(f"| {name} | {n} | {mode} | {_fmt(cf_rate, 0)} | {_fmt(pl_rate, 0)} | "
                      f"{statistics.median(cf_rate) / statistics.median(pl_rate):.2f} | "
                      f"{statistics.median([1e6 * c / steps for _, c in cf]):,.0f} | "
                      f"{statistics.median([1e6 * c / steps for _, c in pl]):,.0f} |")


def _vec_learn(cls, venv, steps: int, seed: int, hyper: dict) -> tuple[float, float]:
    model = cls("MlpPolicy", venv, seed=seed, verbose=0, **hyper)
    pids = _worker_pids(venv)
    gc.collect()
    gc.disable()
    try:
        w0 = _proc_cpu_seconds(pids)
        c0, t0 = time.process_time(), time.perf_counter()
        model.learn(total_timesteps=steps)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0 + _proc_cpu_seconds(pids) - w0
    finally:
        gc.enable()
    del model
    return wall, cpu


# ----------------------------------------------------------------- profiling


def section_components(args) -> None:
    """Where a counterfactual step's extra time goes, without a profiler's inflation: the
    functions that differ between the two sides are wrapped with ``perf_counter`` and their
    time per env step is summed, in rollout-only runs (the same random actions for both).
    """
    import contextlib

    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.vec_env import dummy_vec_env

    from crm.agents.sb3._counterfactual import CounterfactualReplayBuffer
    from crm.crossproduct import CrossProduct

    spent: dict[str, float] = {}

    def timed(owner, name: str, key: str):
        original = getattr(owner, name)

        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return original(*a, **k)
            finally:
                spent[key] = spent.get(key, 0.0) + time.perf_counter() - t0

        setattr(owner, name, wrapper)
        return lambda: setattr(owner, name, original)

    for case in (1, 2):
        steps = args.dqn_steps if case == 1 else args.sac_steps
        print(f"\n### Case {case}: µs per env step, {steps} steps, {_describe(case, args)}; "
              f"medians of {args.repeats} alternating repeats\n")
        parts: dict[str, dict[str, list[float]]] = {}
        sides = _sides(case, args, published=False)
        for r in range(args.repeats):
            for side in (sides if r % 2 == 0 else sides[::-1]):
                with contextlib.ExitStack() as undo:
                    for owner, name, key in (
                            (CrossProduct, "step", "CrossProduct.step"),
                            (CrossProduct, "_counterfactual_rows", "  of which the rows"),
                            (ReplayBuffer, "add", "ReplayBuffer.add"),
                            (CounterfactualReplayBuffer, "add", "ReplayBuffer.add"),
                            # the module's name, which DummyVecEnv.step_wait looks up
                            (dummy_vec_env, "deepcopy", "DummyVecEnv: deepcopy of the infos")):
                        undo.callback(timed(owner, name, key))
                    spent.clear()
                    run = run_learn(side, steps, args.seed + r)
                mine = parts.setdefault(side.agent, {})
                for key, value in spent.items():
                    mine.setdefault(key, []).append(value / steps * 1e6)
                mine.setdefault("whole step (CPU)", []).append(run.cpu / steps * 1e6)
        plain, cf = (s.agent for s in sides)
        keys = ["whole step (CPU)", "CrossProduct.step", "  of which the rows",
                "ReplayBuffer.add", "DummyVecEnv: deepcopy of the infos"]
        print(f"| component | {plain} | {cf} | difference |")
        print("|---|---|---|---|")
        for key in keys:
            a = statistics.median(parts[plain].get(key, [0.0]))
            b = statistics.median(parts[cf].get(key, [0.0]))
            print(f"| {key} | {a:.1f} | {b:.1f} | {b - a:+.1f} |")


def section_buffer_writes(args) -> None:
    """``CounterfactualReplayBuffer.add`` alone, factored against full rows: the same recorded
    vec steps (case-study training envs, seeded random actions) written into a fresh buffer
    of each design, the designs alternating (the order reversing each repeat)."""
    from crm.agents.sb3._counterfactual import CounterfactualReplayBuffer, enable_counterfactuals
    from crm.experiments.agents import agent_config, make_training_envs

    for case in (1, 2):
        config = agent_config(case, "CounterfactualDQN" if case == 1 else "CounterfactualSAC")
        venv = make_training_envs(case, config.n_envs, args.seed, config.reward_scale)
        enable_counterfactuals(venv, "bench_sb3")
        venv.action_space.seed(args.seed)
        obs, steps = venv.reset(), []
        for _ in range(args.vec_steps // config.n_envs):
            action = np.array([venv.action_space.sample() for _ in range(venv.num_envs)])
            next_obs, reward, done, infos = venv.step(action)
            steps.append((obs, next_obs, action.reshape(venv.num_envs, -1), reward, done,
                          infos))
            obs = next_obs
        rows = np.mean([len(i["counterfactual"].rewards) for st in steps for i in st[5]])
        times: dict[str, list[float]] = {"factored": [], "full rows": []}
        for r in range(args.repeats):
            for name in (("factored", "full rows") if r % 2 == 0 else ("full rows", "factored")):
                buffer = CounterfactualReplayBuffer(
                    100_000, venv.observation_space, venv.action_space, device="cpu",
                    n_envs=venv.num_envs, factored=name == "factored")
                t0 = time.process_time()
                for st in steps:
                    buffer.add(*st)
                times[name].append((time.process_time() - t0) / len(steps) * 1e6)
        venv.close()
        ratio = [f / g for f, g in zip(times["factored"], times["full rows"], strict=True)]
        print(f"case {case}: {venv.num_envs} envs, {rows:.1f} counterfactual rows per env "
              f"step; CPU us per vec step: factored {_fmt(times['factored'])}, full rows "
              f"{_fmt(times['full rows'])}; factored / full, paired: {_fmt(ratio, 2)}")


def section_profile(args, published: bool) -> None:
    """cProfile one plain and one counterfactual run; list the functions whose own time grew
    the most (counterfactual minus plain), then the counterfactual run's top functions."""
    case = args.profile
    lib = "pyrewardmachines" if published else "crm"
    number = 1 if case == "dqn" else 2
    steps = args.dqn_steps if number == 1 else args.sac_steps
    starts = args.dqn_learning_starts if number == 1 else args.sac_learning_starts
    sides = [s for s in _sides(number, args, published) if s.library == lib]
    stats = {}
    for side in sides:
        run_learn(side, min(steps, starts + 256), args.seed)
        prof = cProfile.Profile(time.process_time)
        run = run_learn(side, steps, args.seed, profile=prof)
        stats[side.counterfactual] = (pstats.Stats(prof), run)
    print(f"\n### cProfile ({lib}, {case}, {steps} steps, {_describe(number, args)}; CPU s under "
          "the profiler, which inflates Python-heavy code)\n")
    for cf in (False, True):
        st, run = stats[cf]
        print(f"- {'counterfactual' if cf else 'plain'}: total {st.total_tt:.2f} s profiled, learn {run.cpu:.2f} s CPU")
    plain, _ = stats[False]
    cfst, _ = stats[True]

    def own(st):
        return {k: (v[2], v[3], v[1]) for k, v in st.stats.items()}  # tottime, cumtime, ncalls

    a, b = own(plain), own(cfst)
    diff = sorted(((b[k][0] - a.get(k, (0, 0, 0))[0], k) for k in b), reverse=True)
    print("\nfunctions whose own time grew most (counterfactual - plain):\n")
    print("| Δ own s | own s (cf) | cum s (cf) | calls (cf) | function |")
    print("|---|---|---|---|---|")
    for d, k in diff[: args.profile_top]:
        tt, ct, nc = b[k]
        print(f"| {d:+.3f} | {tt:.3f} | {ct:.3f} | {nc} | {_fname(k)} |")
    print("\ncounterfactual run, top functions by cumulative time inside the rollout:\n")
    rows = sorted(b.items(), key=lambda kv: kv[1][1], reverse=True)
    print("| cum s | own s | calls | function |")
    print("|---|---|---|---|")
    shown = 0
    for k, (tt, ct, nc) in rows:
        name = _fname(k)
        if any(x in name for x in ("crm/", "pycrm/", "buffers.py", "dummy_vec_env", "copy.py",
                                   "off_policy_algorithm", "puck.py", "base_vec_env", "monitor")):
            print(f"| {ct:.3f} | {tt:.3f} | {nc} | {name} |")
            shown += 1
            if shown >= args.profile_top:
                break


def _fname(k) -> str:
    path, line, fn = k
    for marker in ("site-packages/", "/work/main/", "lib/python3"):
        if marker in path:
            path = path.split(marker, 1)[1]
    return f"{path}:{line}({fn})"


# ----------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", choices=("dqn", "sac", "vec"), action="append",
                        help="run only these sections (repeatable); default: all")
    parser.add_argument("--repeats", type=int, default=5, help="runs per side, sections 1-3 (default 5)")
    parser.add_argument("--chunk", type=int, default=0,
                        help="sections 1-2: interleave the sides' runs this many steps at a "
                             "time (default 0: one whole run after another)")
    parser.add_argument("--seed", type=int, default=0, help="seed of repeat 1 (repeat r: seed + r - 1)")
    parser.add_argument("--settings", choices=("case-study", "small"), default="case-study",
                        help="the case studies' agent settings (default) or one-env small ones")
    parser.add_argument("--dqn-steps", type=int, default=20_000, help="env steps per DQN run (default 20000)")
    parser.add_argument("--dqn-learning-starts", type=int, default=2_000,
                        help="default 2000, the case study's")
    parser.add_argument("--sac-steps", type=int, default=15_000, help="env steps per SAC run (default 15000)")
    parser.add_argument("--sac-learning-starts", type=int, default=5_000,
                        help="default 5000, the case study's")
    parser.add_argument("--rollout", action="store_true",
                        help="sections 1-2 without gradient updates: both sides take the same "
                             "random actions, so the difference is the counterfactual "
                             "machinery alone (rows, buffer writes), not what was learnt")
    parser.add_argument("--vec", choices=("dummy", "shallow", "both"), default="shallow",
                        help="sections 1-2 (case-study settings): the training envs in crm's "
                             "ShallowInfoVecEnv (default: what crm.experiments trains in; no "
                             "deep copy of the infos), in SB3's DummyVecEnv, or both (four "
                             "sides)")
    parser.add_argument("--buffer", choices=("factored", "full", "both"), default="factored",
                        help="sections 1-2: the counterfactual replay buffer's design (both: "
                             "a counterfactual side with each, against the same plain side)")
    parser.add_argument("--vec-envs", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--vec-steps", type=int, default=4_000, help="env steps per rollout-only run")
    parser.add_argument("--vec-train-steps", type=int, default=600, help="env steps per training run")
    parser.add_argument("--vec-repeats", type=int, default=3)
    parser.add_argument("--no-published", action="store_true",
                        help="leave out the pyrewardmachines side (and its equivalence check)")
    parser.add_argument("--check-steps", type=int, default=3_000,
                        help="steps of the equivalence check per case study")
    parser.add_argument("--profile", choices=("dqn", "sac"),
                        help="instead of the tables: cProfile a plain and a counterfactual run")
    parser.add_argument("--components", action="store_true",
                        help="instead of the tables: the counterfactual step's extra time per "
                             "component (rows, buffer writes, info copies), rollout-only")
    parser.add_argument("--buffer-writes", action="store_true",
                        help="instead of the tables: CounterfactualReplayBuffer.add alone, "
                             "factored against full rows, on --vec-steps recorded env steps")
    parser.add_argument("--profile-published", action="store_true",
                        help="with --profile: profile pyrewardmachines' agents instead of ours")
    parser.add_argument("--profile-top", type=int, default=20)
    args = parser.parse_args(argv)
    if min(args.repeats, args.dqn_steps, args.sac_steps, args.vec_steps, args.vec_train_steps,
           args.vec_repeats, min(args.vec_envs)) < 1:
        parser.error("step counts, repeats and env counts must be positive")
    args.rollout = args.rollout or args.components  # components: rollout-only runs
    if args.rollout and args.settings != "case-study":
        parser.error("--rollout needs --settings case-study")
    if not args.rollout and (args.dqn_learning_starts >= args.dqn_steps
                             or args.sac_learning_starts >= args.sac_steps):
        parser.error("learning_starts must be below the step budget (the point is to include updates)")
    published = not args.no_published
    if published and pub_automaton is None:
        sys.exit(
            "bench_sb3.py compares against the published library: install it with\n"
            '    pip install -e ".[bench]"        (pyrewardmachines==1.1.1, import name pycrm)\n'
            "or pass --no-published"
        )
    warnings.filterwarnings("ignore", category=UserWarning)

    if args.profile:
        section_profile(args, args.profile_published)
        return 0
    if args.components:
        section_components(args)
        return 0
    if args.buffer_writes:
        section_buffer_writes(args)
        return 0

    sections = args.only or ["dqn", "sac", "vec"]
    header = (
        f"python {platform.python_version()}, torch {torch.__version__} "
        f"({torch.get_num_threads()} thread), stable-baselines3 {metadata.version('stable_baselines3')}, "
        f"numpy {np.__version__}, {platform.machine()}, {os.cpu_count()} cores, "
        f"load average at start {os.getloadavg()[0]:.1f}"
    )
    if published:
        header += f"; pyrewardmachines {metadata.version('pyrewardmachines')}"
    lines = [header]
    if published and {"dqn", "sac"} & set(sections):
        if "dqn" in sections:
            lines.append("equivalence: " + check_equivalent(
                SEQUENCE_ID, make_published_sequence, False, args.check_steps, args.seed))
        if "sac" in sections:
            lines.append("equivalence: " + check_equivalent(
                COUNT_ID, make_published_count, True, args.check_steps, args.seed))
    for line in lines:
        print(line)
    if "dqn" in sections:
        section_dqn(args, published)
    if "sac" in sections:
        section_sac(args, published)
    if "vec" in sections:
        section_vec(args)
    print(f"\nload average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
