"""Agents that learn on cross-products.

* :mod:`crm.agents.tabular` -- :class:`~crm.agents.tabular.QLearningAgent` and
  :class:`~crm.agents.tabular.CounterfactualQLearningAgent` (numpy only);
* :mod:`crm.agents.hrm` -- :class:`~crm.agents.hrm.HRMAgent`, hierarchical RMs: options for
  the machine's edges and an SMDP controller over them (numpy only);
* :mod:`crm.agents.jirp` -- :class:`~crm.agents.jirp.JIRPAgent`, learning while acting: a
  hypothesis reward machine inferred from the rewards and labels it sees (JIRP), with
  counterfactual Q-learning over its product (numpy and python-sat, the extra ``learn``);
* :mod:`crm.agents.batched` and :mod:`crm.agents.batched_hrm` -- the same tabular agents for
  ``R`` independent runs at once on a :class:`~crm.vector.VectorCrossProduct` (each run equal,
  step for step, to the single agent with its seed);
* :mod:`crm.agents.sb3` -- counterfactual Stable-Baselines3 agents (imports torch; import it
  explicitly).

This package imports nothing heavy: ``import crm.agents`` does not load torch.
"""

from typing import Any

__all__ = ["JIRPAgent"]


def __getattr__(name: str) -> Any:
    # lazily, so that `import crm.agents` stays light
    if name == "JIRPAgent":
        from crm.agents.jirp import JIRPAgent

        return JIRPAgent
    raise AttributeError(f"module 'crm.agents' has no attribute {name!r}")
