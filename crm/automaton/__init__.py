"""Machines and their formula language: :class:`RewardMachine`, :class:`CountingRewardMachine`."""

from crm.automaton.equivalence import (
    Counterexample,
    equivalent,
    find_counterexample,
    minimise,
)
from crm.automaton.formula import Formula, normalise, parse_formula
from crm.automaton.machine import (
    ConstantReward,
    CountingRewardMachine,
    Edge,
    Machine,
    RewardMachine,
)
from crm.automaton.tables import CompiledTables, LabelEncoder

__all__ = [
    "CompiledTables",
    "ConstantReward",
    "Counterexample",
    "CountingRewardMachine",
    "Edge",
    "Formula",
    "LabelEncoder",
    "Machine",
    "RewardMachine",
    "equivalent",
    "find_counterexample",
    "minimise",
    "normalise",
    "parse_formula",
]
