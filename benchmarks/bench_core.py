"""Core throughput of ``crm`` against the published library (pyrewardmachines / ``pycrm``).

Run by hand (not a test)::

    pip install -e ".[bench]"
    python benchmarks/bench_core.py            # --help for the knobs

Both sides run the *same* task in *one* process: the LetterWorld ground env
(:class:`gridworlds.letter.LetterWorld`, one instance class for both, so the dynamics and
their random stream are identical), the LetterWorld labelling function and the published
counting task "count the A's, see B, then see C one more time". Our side uses
:class:`gridworlds.letter.LetterLF` and :class:`gridworlds.letter.LetterCountTask`; the
published side's labelling function and machine are written below against the ``pycrm`` API
with the same detectors, formulas, counter updates and rewards. Before timing, the script
checks that the two sides agree: the same seeded rollout gives the same rewards, flags and
counters, and every counterfactual batch has the same rows (observations, next observations,
rewards, dones).

Measurements (medians over ``--repeats``; the two sides alternate within each repeat):

(a) cross-product ``step`` throughput, steps/s, seeded random actions, resets included;
(b) counterfactual rows/s of ``generate_counterfactual_experience`` over a pool of recorded
    ground transitions, on the CRM with 2 states x 6 counter values and 2 x 21. Published
    side: ``sample_counter_configurations`` returns 6 / 21 counter tuples (crossed with
    every state); our side: ``counter_bound`` 5 / 20 (reachable configurations), which is
    the same set;
(a') our step against its floor: the ground env and the labelling function alone, the same
    actions (a reset every 100 steps; the cross-product also resets when the task ends);
(c) the same step throughput as (a) on OfficeWorld's coffee-and-mail task
    (:class:`gridworlds.office.CoffeeMailTask`, its dictionaries given to a ``pycrm``
    machine), against the bare :class:`gridworlds.office.OfficeWorld` as well: the world
    whose labelling function validates every observation it reads.

Every ratio is the median of the per-repeat ratios (the sides of one repeat run back to
back), with their interquartile range.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from importlib import metadata  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

try:
    import crm  # noqa: F401
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crm.crossproduct import CrossProduct  # noqa: E402
from gridworlds import office  # noqa: E402
from gridworlds.letter import LetterCountTask, LetterEvent, LetterLF, LetterWorld  # noqa: E402

try:
    import pycrm.automaton as pub_automaton
    import pycrm.crossproduct as pub_crossproduct
    import pycrm.label as pub_label
except ImportError:  # pragma: no cover - depends on the environment
    sys.exit(
        "bench_core.py compares against the published library: install it with\n"
        '    pip install -e ".[bench]"        (pyrewardmachines==1.1.1, import name pycrm)'
    )


# ----------------------------------------------------------------- the published side


def machine_dicts(machine) -> tuple[dict, dict, dict]:
    """Our machine's edges as pycrm's three dictionaries (transitions, rewards, updates)."""
    states = machine.nonterminal_states
    return tuple(
        {u: {e.formula.text: getattr(e, field) for e in machine.edges[u]} for u in states}
        for field in ("target", "reward", "update")
    )


class PublishedLetterLF(pub_label.LabellingFunction):
    """LetterLF written against pycrm: same three detectors on ``s_prime``."""

    @pub_label.LabellingFunction.event
    def on_a(self, s, a, s_prime):
        if s_prime[2] == 1 and s_prime[1] == 1 and s_prime[0] == 0:
            return LetterEvent.A
        return None

    @pub_label.LabellingFunction.event
    def on_b(self, s, a, s_prime):
        if s_prime[2] == 1 and s_prime[1] == 1 and s_prime[0] == 1:
            return LetterEvent.B
        return None

    @pub_label.LabellingFunction.event
    def on_c(self, s, a, s_prime):
        if s_prime[2] == 5 and s_prime[1] == 1:
            return LetterEvent.C
        return None


class PublishedCountTask(pub_automaton.CountingRewardMachine):
    """LetterCountTask written against pycrm; ``n_samples`` counter values 0..n-1."""

    def __init__(self, n_samples: int) -> None:
        self._samples = [(i,) for i in range(n_samples)]
        self._dicts = machine_dicts(LetterCountTask())
        super().__init__(env_prop_enum=LetterEvent)

    @property
    def u_0(self) -> int:
        return 0

    @property
    def c_0(self) -> tuple[int, ...]:
        return (0,)

    # the same edges as ours (gridworlds.letter.LetterCountTask): only the library differs
    def _get_state_transition_function(self) -> dict:
        return self._dicts[0]

    def _get_counter_transition_function(self) -> dict:
        return self._dicts[2]

    def _get_reward_transition_function(self) -> dict:
        return self._dicts[1]

    def sample_counter_configurations(self) -> list[tuple[int, ...]]:
        return self._samples


class PublishedOfficeLF(pub_label.LabellingFunction):
    """OfficeLF written against pycrm: the object on the cell reached."""

    @pub_label.LabellingFunction.event
    def object_reached(self, s, a, s_prime):
        return office.OBJECTS.get((int(s_prime[0]), int(s_prime[1])))


class PublishedCoffeeMailTask(pub_automaton.RewardMachine):
    """CoffeeMailTask written against pycrm: our machine's edges as its two dictionaries."""

    def __init__(self) -> None:
        ours = office.CoffeeMailTask()
        self._u_0 = ours.u_0
        transitions, self._rewards, _ = machine_dicts(ours)
        # pycrm knows one terminal, -1: our FAILURE (-2) ends the episode there too
        self._transitions = {
            u: {f: -1 if v in ours.terminal_states else v for f, v in row.items()}
            for u, row in transitions.items()
        }
        super().__init__(env_prop_enum=office.OfficeEvent)

    @property
    def u_0(self) -> int:
        return self._u_0

    def _get_state_transition_function(self) -> dict:
        return self._transitions

    def _get_reward_transition_function(self) -> dict:
        return self._rewards


# ----------------------------------------------------------------- builders


def make_ours(n_counter_values: int, max_steps: int) -> CrossProduct:
    machine = LetterCountTask(counter_bound=n_counter_values - 1)
    return CrossProduct(LetterWorld(), machine, LetterLF(), max_steps=max_steps)


def make_published(n_counter_values: int, max_steps: int):
    return pub_crossproduct.CrossProduct(
        LetterWorld(), PublishedCountTask(n_counter_values), PublishedLetterLF(), max_steps
    )


def make_office_ours(max_steps: int) -> CrossProduct:
    return office.make_office_task("CoffeeMail", max_steps=max_steps)


def make_office_published(max_steps: int):
    env = pub_crossproduct.CrossProduct(
        office.OfficeWorld(), PublishedCoffeeMailTask(), PublishedOfficeLF(), max_steps
    )
    env.action_space = env.ground_env.action_space  # pycrm leaves the spaces to a subclass
    return env


def reset(env, seed: int | None, published: bool):
    if published:
        # pycrm's reset does not forward the seed to the ground env: seed it directly
        if seed is not None:
            env.ground_env.reset(seed=seed)
        return env.reset()
    return env.reset(seed=seed)


def run_steps(env, actions: np.ndarray, seed: int, published: bool, record: bool = False):
    """Step through ``actions`` (resetting on episode end); return the record or None."""
    reset(env, seed, published)
    out = [] if record else None
    step = env.step
    for a in actions:
        obs, reward, terminated, truncated, _ = step(a)
        if record:
            out.append((float(reward), bool(terminated), bool(truncated), float(obs[-1])))
        if terminated or truncated:
            reset(env, None, published)
    return out


def transition_pool(size: int, seed: int) -> list[tuple[np.ndarray, int, np.ndarray]]:
    """Ground transitions of a seeded random walk (restarting every 60 steps)."""
    env = LetterWorld()
    rng = np.random.default_rng(seed)
    s, _ = env.reset(seed=seed)
    pool = []
    while len(pool) < size:
        a = int(rng.integers(4))
        s_next, *_ = env.step(a)
        pool.append((s, a, s_next))
        s = s_next
        if len(pool) % 60 == 0:
            s, _ = env.reset()
    return pool


def run_counterfactuals(env, pool, calls: int) -> int:
    gen = env.generate_counterfactual_experience
    rows = 0
    n = len(pool)
    for k in range(calls):
        s, a, s_next = pool[k % n]
        rows += len(gen(s, a, s_next)[0])
    return rows


# ----------------------------------------------------------------- equivalence checks


def check_equivalent(args) -> None:
    rng = np.random.default_rng(args.seed)
    actions = rng.integers(0, 4, size=3000)
    ours = run_steps(make_ours(6, args.max_steps), actions, args.seed, False, record=True)
    pub = run_steps(make_published(6, args.max_steps), actions, args.seed, True, record=True)
    if ours != pub:
        first = next(i for i, (x, y) in enumerate(zip(ours, pub, strict=True)) if x != y)
        sys.exit(
            f"the two sides diverge at step {first}: ours {ours[first]}, published {pub[first]}"
        )
    if not any(t for _, t, _, _ in ours):
        sys.exit("the equivalence rollout never completed the task; use another --seed")
    office_actions = rng.integers(0, 4, size=3000)
    ours = run_steps(make_office_ours(args.max_steps), office_actions, args.seed, False, True)
    pub = run_steps(make_office_published(args.max_steps), office_actions, args.seed, True, True)
    if [r[:3] for r in ours] != [r[:3] for r in pub]:
        sys.exit("the two office sides give different rewards or flags")
    pool = transition_pool(400, args.seed)
    for n_values in (6, 21):
        cp_ours = make_ours(n_values, args.max_steps)
        cp_pub = make_published(n_values, args.max_steps)
        reset(cp_ours, args.seed, False)
        reset(cp_pub, args.seed, True)
        for s, a, s_next in pool:
            x = cp_ours.generate_counterfactual_experience(s, a, s_next)
            y = cp_pub.generate_counterfactual_experience(s, a, s_next)
            if len(x[0]) != len(y[0]) or len(x[0]) != 2 * n_values:
                sys.exit(f"row counts differ: ours {len(x[0])}, published {len(y[0])}")
            for name, i in (("obs", 0), ("next_obs", 2), ("reward", 3), ("done", 4)):
                if not np.allclose(np.asarray(x[i], float), np.asarray(y[i], float)):
                    sys.exit(f"counterfactual {name} differ for transition {(s, a, s_next)}")


# ----------------------------------------------------------------- timing


def timed(fn) -> tuple[float, int]:
    """CPU seconds of this process for ``fn()``, and what it returns (the work done):
    process time, not wall time, so that neighbours on a shared machine count less."""
    t0 = time.process_time()
    work = fn()
    return time.process_time() - t0, work


def quartiles(values: list[float]) -> tuple[float, float, float]:
    """(first quartile, median, third quartile) of ``values``."""
    if len(values) == 1:
        return values[0], values[0], values[0]
    q1, q2, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return q1, q2, q3


def bench_steps(args, world: str = "letter") -> dict[str, list[float]]:
    """Steps/s per repeat of the bare ground env, our cross-product and the published one."""
    rng = np.random.default_rng(args.seed)
    actions = [int(a) for a in rng.integers(0, 4, size=args.steps)]
    if world == "letter":
        ground = LetterWorld()
        ours, pub = make_ours(6, args.max_steps), make_published(6, args.max_steps)
    else:
        ground = office.OfficeWorld()
        ours, pub = make_office_ours(args.max_steps), make_office_published(args.max_steps)
    lf = ours.lf  # our labelling function of the same world
    # the floor resets where our cross-product's episodes end (the task done, or the time
    # limit), so that both sides make the same ground steps and the same resets
    record = run_steps(ours, actions, args.seed, False, record=True)
    ends = frozenset(i for i, (_, term, trunc, _) in enumerate(record) if term or trunc)

    def ground_only():
        ground.reset(seed=args.seed)
        for i, a in enumerate(actions):
            ground.step(a)
            if i in ends:
                ground.reset()
        return len(actions)

    def floor():  # the ground env and the labelling function, nothing else
        s, _ = ground.reset(seed=args.seed)
        for i, a in enumerate(actions):
            s_next = ground.step(a)[0]
            lf(s, a, s_next)
            s = s_next
            if i in ends:
                s, _ = ground.reset()
        return len(actions)

    sides = [
        ("ground", ground_only),
        ("floor", floor),
        ("ours", lambda: run_steps(ours, actions, args.seed, False) or len(actions)),
    ]
    if not args.no_published:
        sides.append(
            ("published", lambda: run_steps(pub, actions, args.seed, True) or len(actions)))
    rates: dict[str, list[float]] = {key: [] for key, _ in sides}
    for repeat in range(args.repeats):
        # the sides alternate, in the reverse order every other repeat
        for key, fn in (sides if repeat % 2 == 0 else sides[::-1]):
            dt, n = timed(fn)
            rates[key].append(n / dt)
    return rates


def bench_counterfactuals(args, n_values: int) -> dict[str, list[float]]:
    pool = transition_pool(500, args.seed)
    ours, pub = make_ours(n_values, args.max_steps), make_published(n_values, args.max_steps)
    reset(ours, args.seed, False)
    reset(pub, args.seed, True)
    rates: dict[str, list[float]] = {"ours": [], "published": []}
    for _ in range(args.repeats):
        for key, env in (("ours", ours), ("published", pub)):
            dt, rows = timed(lambda env=env: run_counterfactuals(env, pool, args.cf_calls))
            rates[key].append(rows / dt)
    return rates


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20_000, help="steps per step-throughput run")
    parser.add_argument(
        "--cf-calls",
        type=int,
        default=2_000,
        help="generate_counterfactual_experience calls per run",
    )
    parser.add_argument("--repeats", type=int, default=5, help="runs per measurement (median)")
    parser.add_argument("--max-steps", type=int, default=100, help="episode time limit")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--floor-only", action="store_true",
                        help="only (a'): our step against its floor on both worlds (no "
                             "published side, no counterfactual measurement)")
    args = parser.parse_args(argv)
    args.no_published = args.floor_only
    if min(args.steps, args.cf_calls, args.repeats, args.max_steps) < 1:
        parser.error("--steps, --cf-calls, --repeats and --max-steps must be positive")

    if not args.floor_only:
        check_equivalent(args)
    steps = bench_steps(args)
    if not args.floor_only:
        cf6 = bench_counterfactuals(args, 6)
        cf21 = bench_counterfactuals(args, 21)
    office_steps = bench_steps(args, "office")

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"pyrewardmachines {metadata.version('pyrewardmachines')}, {platform.machine()}; "
        f"medians (IQR) of {args.repeats} paired runs (CPU time of this process)"
        + ("" if args.floor_only else "; equivalence check passed")
    )

    def fmt(values: list[float], unit: str = "") -> str:
        q1, q2, q3 = quartiles(values)
        if unit == "x":
            return f"{q2:.2f}x ({q1:.2f}-{q3:.2f})"
        return f"{q2:,.0f} ({q1:,.0f}-{q3:,.0f})"

    def paired(r: dict[str, list[float]], a: str, b: str) -> list[float]:
        return [x / y for x, y in zip(r[a], r[b], strict=True)]

    for name, r in (("LetterWorld", steps), ("OfficeWorld", office_steps)):
        ratio = statistics.median(paired(r, "ours", "floor"))
        print(
            f"ground {name} alone: {fmt(r['ground'])} steps/s; with its labelling function "
            f"(the floor): {fmt(r['floor'])} steps/s; our cross-product step / floor: "
            f"{fmt(paired(r, 'ours', 'floor'), 'x')} (target >= 0.6"
            f"{'' if ratio >= 0.6 else ' MISSED'}), / ground alone: "
            f"{fmt(paired(r, 'ours', 'ground'), 'x')}"
        )
    if args.floor_only:
        return 0
    rows = [
        ("(a) cross-product step", "steps/s", steps, 3.0),
        ("(b) counterfactuals, 2 x 6 configs", "rows/s", cf6, 10.0),
        ("(b) counterfactuals, 2 x 21 configs", "rows/s", cf21, 10.0),
        ("(c) office cross-product step", "steps/s", office_steps, 1.0),
    ]
    header = (
        f"| {'measurement':<36} | {'unit':<7} | {'ours':>25} | {'published':>25} "
        f"| {'ratio (IQR)':<20} | target |"
    )
    print(header)
    print("|" + "|".join("-" * (len(c)) for c in header.split("|")[1:-1]) + "|")
    for name, unit, r, target in rows:
        ratios = paired(r, "ours", "published")
        ratio = statistics.median(ratios)
        print(
            f"| {name:<36} | {unit:<7} | {fmt(r['ours']):>25} | {fmt(r['published']):>25} "
            f"| {fmt(ratios, 'x'):<20} | >= {target:.0f}x{'' if ratio >= target else ' MISSED'} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
