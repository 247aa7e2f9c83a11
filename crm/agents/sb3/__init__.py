"""Counterfactual versions of SB3's off-policy algorithms.

Import them from their modules (``crm.agents.sb3.dqn`` etc.), as in the paper, or from here.
"""

from crm.agents.sb3._counterfactual import CounterfactualReplayBuffer
from crm.agents.sb3.ddpg import CounterfactualDDPG
from crm.agents.sb3.dqn import CounterfactualDQN
from crm.agents.sb3.sac import CounterfactualSAC
from crm.agents.sb3.td3 import CounterfactualTD3
from crm.agents.sb3.vec import DispatchSubprocVecEnv

__all__ = [
    "CounterfactualDDPG",
    "CounterfactualDQN",
    "CounterfactualReplayBuffer",
    "CounterfactualSAC",
    "CounterfactualTD3",
    "DispatchSubprocVecEnv",
]
