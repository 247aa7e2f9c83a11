"""Agents that learn on cross-products.

* :mod:`crm.agents.tabular` -- :class:`~crm.agents.tabular.QLearningAgent` and
  :class:`~crm.agents.tabular.CounterfactualQLearningAgent` (numpy only);
* :mod:`crm.agents.hrm` -- :class:`~crm.agents.hrm.HRMAgent`, hierarchical RMs: options for
  the machine's edges and an SMDP controller over them (numpy only);
* :mod:`crm.agents.batched` and :mod:`crm.agents.batched_hrm` -- the same tabular agents for
  ``R`` independent runs at once on a :class:`~crm.vector.VectorCrossProduct` (each run equal,
  step for step, to the single agent with its seed);
* :mod:`crm.agents.sb3` -- counterfactual Stable-Baselines3 agents (imports torch; import it
  explicitly).

This package imports nothing heavy: ``import crm.agents`` does not load torch.
"""
