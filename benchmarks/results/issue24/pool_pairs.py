"""Usage: python benchmarks/results/issue24/pool_pairs.py LOG [LOG...]

Per-pair CPU ratios (counterfactual side with the factored buffer over the plain side, minus
one) read from bench_sb3.py logs (their CPU times are rounded to 0.1 s), and pooled."""

import re
import statistics
import sys

LINE = re.compile(r"\s+repeat (\d+)/\d+ (.*?)\s+(C-)?(DQN|SAC)\s+wall\s+([\d.]+) s\s+"
                  r"cpu\s+([\d.]+) s")


def pairs(path):
    cpu = {}
    with open(path) as fh:
        for line in fh:
            m = LINE.match(line)
            if not m:
                continue
            counterfactual = bool(m.group(3))
            if counterfactual and "full" in m.group(2):
                continue
            cpu.setdefault(counterfactual, []).append(float(m.group(6)))
    return [c / p - 1 for c, p in zip(cpu[True], cpu[False])]


pooled = []
for path in sys.argv[1:]:
    ratios = pairs(path)
    pooled += ratios
    print(path, len(ratios), " ".join(f"{100 * x:+.1f}" for x in ratios))
q = statistics.quantiles(pooled, n=4, method="inclusive")
print(f"pooled {len(pooled)} pairs: median {100 * statistics.median(pooled):+.1f}% "
      f"(IQR {100 * q[0]:+.1f}% to {100 * q[2]:+.1f}%)")
