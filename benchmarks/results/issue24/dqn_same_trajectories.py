"""Usage: python benchmarks/results/issue24/dqn_same_trajectories.py STEPS LEARNING_STARTS REPEATS

C-DQN vs DQN with identical trajectories: exploration fixed at 1 (every action from the
seeded action space, on both sides), gradient steps as usual; interleaved 1000-step chunks."""

import os
import statistics
import sys
import types
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
warnings.filterwarnings("ignore")

import bench_sb3 as b  # noqa: E402

steps, starts, repeats = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
case_config = b._case_config


def always_explore(case, algo, args):
    return case_config(case, algo, args).with_overrides(
        {"exploration_initial_eps": 1.0, "exploration_final_eps": 1.0})


b._case_config = always_explore
args = types.SimpleNamespace(dqn_learning_starts=starts, sac_learning_starts=1000,
                             rollout=False, dqn_steps=steps, sac_steps=steps,
                             settings="case-study", buffer="factored", vec="shallow")
sides = b._sides(1, args, False)
print([s.agent for s in sides], flush=True)
ratios, cpus = [], {0: [], 1: []}
for r in range(repeats):
    runs = b.run_interleaved(sides, steps, r, 1000)
    cpus[0].append(runs[0].cpu)
    cpus[1].append(runs[1].cpu)
    ratios.append(runs[1].cpu / runs[0].cpu - 1)
    print(f"repeat {r + 1}: DQN {runs[0].cpu:.2f} s, C-DQN {runs[1].cpu:.2f} s, "
          f"{100 * ratios[-1]:+.1f}%", flush=True)
q = (statistics.quantiles(ratios, n=4, method="inclusive") if len(ratios) > 1
     else [ratios[0]] * 3)
print(f"paired delta CPU: median {100 * statistics.median(ratios):+.1f}% "
      f"(IQR {100 * q[0]:+.1f}% to {100 * q[2]:+.1f}%), {repeats} pairs; "
      f"DQN {statistics.median(cpus[0]):.2f} s, C-DQN {statistics.median(cpus[1]):.2f} s")
