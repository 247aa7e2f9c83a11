"""``crm``: Reward Machines and Counting Reward Machines for reinforcement learning.

Write a labelling function (:mod:`crm.label`), a machine (:mod:`crm.automaton`) and pick a
Gymnasium env; :class:`crm.crossproduct.CrossProduct` compiles them into one env, with
counterfactual experience for off-policy agents (:mod:`crm.agents`).
"""

from crm.automaton import CountingRewardMachine, RewardMachine, parse_formula
from crm.errors import CRMError
from crm.label import LabellingFunction, event

__version__ = "0.1.0"


def __getattr__(name: str):
    # CrossProduct pulls in gymnasium; import it lazily so `import crm` stays light.
    if name == "CrossProduct":
        from crm.crossproduct import CrossProduct

        return CrossProduct
    raise AttributeError(f"module 'crm' has no attribute {name!r}")


__all__ = [
    "CRMError",
    "CountingRewardMachine",
    "CrossProduct",
    "LabellingFunction",
    "RewardMachine",
    "event",
    "parse_formula",
]
