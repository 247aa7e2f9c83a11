"""Usage: python benchmarks/results/issue24/pool_pairs.py LOG [LOG...]

Per-pair CPU ratios (counterfactual side with the factored buffer over the plain side, minus
one) read from bench_sb3.py logs (their CPU times are rounded to 0.1 s), and pooled."""
import re, statistics, sys
def pairs(f):
    d = {}
    for line in open(f):
        m = re.match(r"\s+repeat (\d+)/\d+ (.*?)\s+(C-)?(DQN|SAC)\s+wall\s+([\d.]+) s\s+cpu\s+([\d.]+) s", line)
        if m:
            lib = m.group(2).strip()
            if m.group(3) and "full" in lib: continue
            d.setdefault(bool(m.group(3)), []).append(float(m.group(6)))
    return [c / p - 1 for c, p in zip(d[True], d[False])]
allr = []
for f in sys.argv[1:]:
    r = pairs(f); allr += r
    print(f, len(r), " ".join(f"{100*x:+.1f}" for x in r))
q = statistics.quantiles(allr, n=4, method="inclusive")
print(f"pooled {len(allr)} pairs: median {100*statistics.median(allr):+.1f}% (IQR {100*q[0]:+.1f}% to {100*q[2]:+.1f}%)")
