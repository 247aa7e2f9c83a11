"""Usage: python benchmarks/results/issue24/sac_gradient_step.py sac 8000 1000

Time the gradient step of SAC and C-SAC after training each (own buffers), denormal flush
off/on."""

import os
import statistics
import sys
import time
import types
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
warnings.filterwarnings("ignore")

import bench_sb3 as b  # noqa: E402
import torch as th  # noqa: E402

case, steps, starts = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
number = 1 if case == "dqn" else 2
args = types.SimpleNamespace(dqn_learning_starts=starts, sac_learning_starts=starts,
                             rollout=False, dqn_steps=steps, sac_steps=steps,
                             settings="case-study", buffer="factored", vec="shallow")
sides = b._sides(number, args, False)
models = []
for s in sides:
    t0 = time.process_time()
    m = s.make_model(0)
    m.learn(total_timesteps=steps)
    models.append(m)
    print(s.agent, "learn cpu", round(time.process_time() - t0, 1), flush=True)
batch = models[0].batch_size
for flush in (False, True, False):
    th.set_flush_denormal(flush)
    res = {0: [], 1: []}
    for r in range(8):
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            c0 = time.process_time()
            models[i].train(gradient_steps=50, batch_size=batch)
            res[i].append((time.process_time() - c0) / 50 * 1e6)
    ratio = [c / p for c, p in zip(res[1], res[0])]
    q = statistics.quantiles(ratio, n=4)
    print(f"flush_denormal={flush}: us per gradient step: {sides[0].agent} "
          f"{statistics.median(res[0]):.0f}, {sides[1].agent} {statistics.median(res[1]):.0f}; "
          f"ratio {statistics.median(ratio):.3f} ({q[0]:.3f}-{q[2]:.3f})", flush=True)
