"""Experiments over the library: the paper's case studies, tabular comparisons, sweeps on
local processes or Ray, hyper-parameter tuning with Optuna, statistics and reports, and the
``crm`` command line. The only part of ``crm`` that imports the example worlds
(``gridworlds``); the core (``automaton``, ``label``, ``crossproduct``, ``agents``, ``solve``,
``viz``) never does.

Modules: :mod:`~crm.experiments.cases` (the case studies as data),
:mod:`~crm.experiments.agents` (settings and model building), :mod:`~crm.experiments.runs`
(one run: train and evaluate), :mod:`~crm.experiments.sweep` (many runs, resumable, local or
Ray), :mod:`~crm.experiments.results` (curves per algorithm, CSV),
:mod:`~crm.experiments.stats` (IQM, bootstrap CIs, probability of improvement, profiles),
:mod:`~crm.experiments.plots`, :mod:`~crm.experiments.report`, :mod:`~crm.experiments.tune`
(Optuna), :mod:`~crm.experiments.tabular` (``crm run office`` / ``letter``),
:mod:`~crm.experiments.jair` (the JAIR protocol: ``crm run office-jair`` / ``craft-jair``) and
:mod:`~crm.experiments.cli`.
"""

from crm._extras import require

require("crm.experiments", "experiments", "torch", "stable_baselines3")
