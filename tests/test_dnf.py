"""Truth tables to DNF: exact on the care set, short, and written in both syntaxes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from crm.automaton import parse_formula
from crm.automaton.dnf import Cube, dnf_text, minimal_dnf


def holds(cubes, label):
    return any(c.covers(label) for c in cubes)


@pytest.mark.parametrize("n_vars", [0, 1, 2, 3, 4, 5])
def test_random_tables_are_exact_on_the_care_set(n_vars):
    rng = np.random.default_rng(n_vars)
    for _ in range(60):
        kind = rng.integers(3, size=1 << n_vars)  # 0 off, 1 on, 2 don't care
        on = np.flatnonzero(kind == 1).tolist()
        dc = np.flatnonzero(kind == 2).tolist()
        cubes = minimal_dnf(on, n_vars, dc)
        for label in range(1 << n_vars):
            if kind[label] == 1:
                assert holds(cubes, label)
            elif kind[label] == 0:
                assert not holds(cubes, label)


@pytest.mark.parametrize("n_vars", [1, 2, 3])
def test_shortest_cover_on_small_tables(n_vars):
    """Against brute force: no set of fewer cubes is exact (small tables, every table)."""
    cubes_all = [Cube(mask, value) for mask in range(1 << n_vars)
                 for value in range(1 << n_vars) if value & ~mask == 0]
    labels = range(1 << n_vars)
    for table in range(1 << (1 << n_vars)):
        on = [t for t in labels if table >> t & 1]
        found = minimal_dnf(on, n_vars)
        best = None
        for size in range(len(found) + 1):
            for combo in itertools.combinations(cubes_all, size):
                if all(holds(combo, t) == (t in on) for t in labels):
                    best = size
                    break
            if best is not None:
                break
        assert best == len(found), (on, found)


def test_known_forms():
    assert minimal_dnf([], 3) == []
    assert minimal_dnf(range(8), 3) == [Cube(0, 0)]
    xor = minimal_dnf([1, 2], 2)
    assert len(xor) == 2 and all(c.literals == 2 for c in xor)
    majority = minimal_dnf([3, 5, 6, 7], 3)
    assert sorted(c.mask for c in majority) == [3, 5, 6]


def test_text_round_trips_through_the_formula_parser():
    rng = np.random.default_rng(0)
    names = ["A", "B", "C", "D"]
    bits = {n: i for i, n in enumerate(names)}
    labels = np.arange(16)
    for _ in range(50):
        on = np.flatnonzero(rng.random(16) < 0.4).tolist()
        text = dnf_text(minimal_dnf(on, 4), names)
        truth = parse_formula(text).condition.evaluate_bits(labels, bits)
        assert np.flatnonzero(truth).tolist() == on, text


def test_jair_style_and_errors():
    cubes = [Cube(0b11, 0b01), Cube(0b100, 0b100)]
    assert dnf_text(cubes, ["a", "b", "c"], style="jair") == "a&!b|c"
    with pytest.raises(ValueError, match="unknown style"):
        dnf_text(cubes, ["a", "b", "c"], style="latex")
    with pytest.raises(ValueError, match="beyond"):
        dnf_text(cubes, ["a"])
    with pytest.raises(ValueError, match="does not fit"):
        minimal_dnf([4], 2)
    with pytest.raises(ValueError, match="n_vars"):
        minimal_dnf([0], 17)
