"""Example worlds for ``crm``: LetterWorld and OfficeWorld (tabular), PuckWorld (continuous).

Importing the package registers every world, and every task's cross-product, with Gymnasium
under the ``gridworlds/`` namespace, e.g. ``gymnasium.make("gridworlds/Office-v0")``.
"""

from gridworlds import letter, office, puck

for _module in (letter, office, puck):
    _module.register()

#: every id this package registers, for registry-driven tests and docs.
ENV_IDS: tuple[str, ...] = letter.ENV_IDS + office.ENV_IDS + puck.ENV_IDS

__all__ = ["ENV_IDS", "letter", "office", "puck"]
