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

What each part needs: the command line, the tabular experiments (``crm run office`` /
``letter`` / ``office-jair`` / ``craft-jair``) and :mod:`~crm.experiments.cases` work on the
light install (``pip install crm-rl``); the PuckWorld case studies (``runs``, ``sweep``,
``report``, ``tune``, ``crm run puck-rm`` / ``puck-crm``, ``crm tune``) need the extra
``crm-rl[experiments]`` (PyTorch, Stable-Baselines3, SciPy, Optuna), and without it they raise
:class:`~crm.errors.MissingExtraError` naming it. So this package imports nothing at all: each
module imports what it needs.
"""
