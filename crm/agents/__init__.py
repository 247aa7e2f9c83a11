"""Agents that learn on cross-products.

* :mod:`crm.agents.tabular` -- :class:`~crm.agents.tabular.QLearningAgent` and
  :class:`~crm.agents.tabular.CounterfactualQLearningAgent` (numpy only);
* :mod:`crm.agents.hrm` -- :class:`~crm.agents.hrm.HRMAgent`, hierarchical RMs: options for
  the machine's edges and an SMDP controller over them (numpy only);
* :mod:`crm.agents.sb3` -- counterfactual Stable-Baselines3 agents (imports torch; import it
  explicitly).

This package imports nothing heavy: ``import crm.agents`` does not load torch.
"""
