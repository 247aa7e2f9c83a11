"""CPU per call of the counterfactual replay buffer's ``add`` and ``sample`` against SB3's
``ReplayBuffer``, on the case studies' training envs.

Run by hand (not a test)::

    python benchmarks/bench_buffer_calls.py               # --help for the knobs

For each case study (1: C-DQN's envs, batch 64; 2: C-SAC's envs, batch 128): ``--vec-steps``
vec steps of the case's 4 training envs (the case's reward scale, counterfactual info on,
seeded random actions) are recorded once, then written into a fresh buffer of each kind
(SB3's ``ReplayBuffer`` with one column per env; ``CounterfactualReplayBuffer``, factored,
which also stores every counterfactual row) and ``--samples`` batches are drawn from it
(``np.random`` seeded alike for both). The two kinds alternate, the order reversing each
repeat; process CPU time (``time.process_time``), medians over ``--repeats``.

To compare two versions of ``crm``, run the script once with each on ``PYTHONPATH``
(SB3's figures are the yardstick common to both runs).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
from stable_baselines3.common.buffers import ReplayBuffer  # noqa: E402

from crm.agents.sb3._counterfactual import (  # noqa: E402
    CounterfactualReplayBuffer,
    enable_counterfactuals,
)
from crm.experiments.agents import agent_config, make_training_envs  # noqa: E402


def _record(case: int, vec_steps: int, seed: int) -> tuple[object, list[tuple]]:
    config = agent_config(case, "CounterfactualDQN" if case == 1 else "CounterfactualSAC")
    venv = make_training_envs(case, config.n_envs, seed, config.reward_scale)
    enable_counterfactuals(venv, "bench_buffer_calls")
    venv.action_space.seed(seed)
    obs, steps = venv.reset(), []
    for _ in range(vec_steps):
        action = np.array([venv.action_space.sample() for _ in range(venv.num_envs)])
        next_obs, reward, done, infos = venv.step(action)
        steps.append((obs, next_obs, action.reshape(venv.num_envs, -1), reward, done, infos))
        obs = next_obs
    return venv, steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vec-steps", type=int, default=600, help="recorded vec steps (default 600)")
    parser.add_argument("--samples", type=int, default=500, help="batches drawn per repeat (default 500)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=UserWarning)
    print(f"CPU us per call, medians of {args.repeats} alternating repeats; add: per vec step "
          f"of 4 envs ({args.vec_steps} recorded), sample: per batch ({args.samples} drawn)")
    for case, batch in ((1, 64), (2, 128)):
        venv, steps = _record(case, args.vec_steps, args.seed)
        times: dict[str, list[float]] = {k: [] for k in ("sb3 add", "crm add", "sb3 sample",
                                                          "crm sample")}
        for r in range(args.repeats):
            for name in (("sb3", "crm") if r % 2 == 0 else ("crm", "sb3")):
                cls = ReplayBuffer if name == "sb3" else CounterfactualReplayBuffer
                buffer = cls(100_000, venv.observation_space, venv.action_space, device="cpu",
                             n_envs=venv.num_envs)
                t0 = time.process_time()
                for step in steps:
                    buffer.add(*step)
                times[name + " add"].append((time.process_time() - t0) / len(steps) * 1e6)
                np.random.seed(args.seed + r)
                t0 = time.process_time()
                for _ in range(args.samples):
                    buffer.sample(batch)
                times[name + " sample"].append((time.process_time() - t0) / args.samples * 1e6)
        venv.close()
        rows = np.mean([len(i["counterfactual"].rewards) for st in steps for i in st[5]])
        print(f"case {case} ({rows:.1f} counterfactual rows per env step, batch {batch}): "
              + ", ".join(f"{k} {statistics.median(v):.1f}" for k, v in times.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
