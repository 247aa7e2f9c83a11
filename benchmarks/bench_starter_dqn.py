"""Do the starter hyper-parameters of the counterfactual agents' docstrings learn? (by hand)

Run by hand (not a test)::

    python benchmarks/bench_starter_dqn.py --task letter-bc     # --help for the knobs

Two small tasks with a sparse machine reward (1 on completion, 0 otherwise), episodes cut at
100 steps: ``letter-bc`` is LetterWorld's "see B, then C" (``gridworlds/Letter-BC-v0``, a
two-state reward machine, so counterfactual rows are stored); ``cliff`` is Gymnasium's
CliffWalking with a machine that pays for reaching the goal cell. ``CounterfactualDQN`` is
trained with SB3's DQN defaults and with the starter settings the README and the docstring
recommend (:data:`STARTER`; ``--starter '{...}'`` tries others), for each seed; the greedy
policy is then run for
``--episodes`` episodes, and a run succeeds when its greedy policy completes the task in most
of them. Each run is a separate process, ``--jobs`` at a time.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from enum import Enum  # noqa: E402
from pathlib import Path  # noqa: E402

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: the starter settings of CounterfactualDQN's docstring and the README
STARTER = {"learning_rate": 1e-3, "target_update_interval": 250, "exploration_fraction": 0.3,
           "train_freq": 1, "learning_starts": 1000, "batch_size": 64}
GOAL_CELL = 47


class Cliff(Enum):
    GOAL = 1


def reached_goal(s, a, s_prime):
    return {Cliff.GOAL} if int(s_prime) == GOAL_CELL else set()


def make_env(task: str = "cliff"):
    import gymnasium as gym

    if task == "letter-bc":
        import gridworlds  # noqa: F401

        return gym.make("gridworlds/Letter-BC-v0").unwrapped

    from crm.automaton import RewardMachine
    from crm.crossproduct import CrossProduct

    machine = RewardMachine(
        state_transitions={0: {"GOAL": -1, "NOT GOAL": 0}},
        reward_transitions={0: {"GOAL": 1.0, "NOT GOAL": 0.0}},
    )
    return CrossProduct(gym.make("CliffWalking-v1"), machine, reached_goal, max_steps=100)


def run(task: str, setting: str, seed: int, steps: int, episodes: int,
        starter: dict | None = None) -> dict:
    import torch

    from crm.agents.sb3.dqn import CounterfactualDQN

    torch.set_num_threads(1)
    kwargs = (starter or STARTER) if setting == "starter" else {}
    env = make_env(task)
    start = time.perf_counter()
    agent = CounterfactualDQN("MlpPolicy", env, seed=seed, device="cpu", **kwargs)
    agent.learn(total_timesteps=steps)
    seconds = time.perf_counter() - start
    successes, lengths = 0, []
    obs, info = env.reset(seed=1000 + seed)
    for _ in range(episodes):
        obs, info = env.reset()
        ret, length, done = 0.0, 0, False
        while not done:
            action, _ = agent.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(int(action))
            ret, length, done = ret + reward, length + 1, terminated or truncated
        successes += bool(terminated and ret > 0)
        lengths.append(length)
    return {"task": task, "setting": setting, "kwargs": kwargs, "seed": seed, "steps": steps,
            "greedy_success": successes / episodes, "mean_length": sum(lengths) / episodes,
            "seconds": round(seconds, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=["cliff", "letter-bc"], default="letter-bc")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--default-steps", type=int, default=30_000)
    parser.add_argument("--starter-steps", type=int, default=30_000)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--settings", default="default,starter",
                        help="which settings to run, comma-separated")
    parser.add_argument("--starter", type=json.loads, default=None,
                        help="other starter settings, as JSON (default: STARTER)")
    args = parser.parse_args()
    chosen = args.settings.split(",")
    runs = [(args.task, "default", seed, args.default_steps, args.episodes, None)
            for seed in range(args.seeds) if "default" in chosen]
    runs += [(args.task, "starter", seed, args.starter_steps, args.episodes, args.starter)
             for seed in range(args.seeds) if "starter" in chosen]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, *zip(*runs)))
    for r in results:
        print(json.dumps(r))
    for setting in chosen:
        mine = [r for r in results if r["setting"] == setting]
        solved = sum(r["greedy_success"] > 0.5 for r in mine)
        print(f"{args.task} {setting} ({mine[0]['steps']} steps): {solved}/{len(mine)} seeds "
              f"solve it (greedy success {[r['greedy_success'] for r in mine]})")


if __name__ == "__main__":
    main()
