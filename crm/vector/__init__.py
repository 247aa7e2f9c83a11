"""Batched cross-products: thousands of copies of a world and a machine stepped as arrays.

* :mod:`crm.vector.world` -- the interface a ground world implements to be batched
  (:class:`BatchedWorld`) and batched labelling functions (:class:`BatchedLabellingFunction`,
  :class:`TableLabelling`);
* :mod:`crm.vector.crossproduct` -- :class:`VectorCrossProduct`, a Gymnasium 1.x
  ``VectorEnv`` (and :class:`VectorMultiTaskCrossProduct`, :class:`SingleCopy`);
* :mod:`crm.vector.tabular` -- :class:`TabularWorld`, the batched form of any deterministic
  world with a tabular model, and :func:`tabular_labelling`;
* :mod:`crm.vector.configurations` -- dense ids of machine configurations and per-label
  transition tables;
* :mod:`crm.vector.streams` -- one seeded random stream per copy, drawn as arrays;
* :mod:`crm.vector.kernels` -- numpy or numba (compiled) per-step kernels.

The batched tabular learners are in :mod:`crm.agents.batched` and
:mod:`crm.agents.batched_hrm`; the batched example worlds in :mod:`gridworlds.batched`.
"""

from crm.vector.configurations import ConfigurationSpace, LabelTransitions
from crm.vector.crossproduct import (
    SingleCopy,
    VectorCounterfactuals,
    VectorCrossProduct,
    VectorMultiTaskCrossProduct,
    VectorTransition,
    batched_reward,
)
from crm.vector.kernels import KERNELS, select_kernels
from crm.vector.streams import CopyStreams
from crm.vector.tabular import TabularWorld, TransitionLabelling, tabular_labelling
from crm.vector.world import BatchedLabellingFunction, BatchedWorld, GroundStep, TableLabelling

__all__ = [
    "KERNELS",
    "BatchedLabellingFunction",
    "BatchedWorld",
    "ConfigurationSpace",
    "CopyStreams",
    "GroundStep",
    "LabelTransitions",
    "SingleCopy",
    "TableLabelling",
    "TabularWorld",
    "TransitionLabelling",
    "VectorCounterfactuals",
    "VectorCrossProduct",
    "VectorMultiTaskCrossProduct",
    "VectorTransition",
    "batched_reward",
    "select_kernels",
    "tabular_labelling",
]
