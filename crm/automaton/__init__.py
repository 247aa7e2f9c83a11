"""Machines and their formula language: :class:`RewardMachine`, :class:`CountingRewardMachine`."""

from crm.automaton.formula import Formula, normalise, parse_formula
from crm.automaton.machine import (
    ConstantReward,
    CountingRewardMachine,
    Edge,
    Machine,
    RewardMachine,
)

__all__ = [
    "ConstantReward",
    "CountingRewardMachine",
    "Edge",
    "Formula",
    "Machine",
    "RewardMachine",
    "normalise",
    "parse_formula",
]
