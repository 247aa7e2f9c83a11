"""Example worlds for ``crm``: LetterWorld, OfficeWorld and CraftWorld (tabular), PuckWorld
(continuous).

Importing the package registers every world, and every task's cross-product, with Gymnasium
under the ``gridworlds/`` namespace, e.g. ``gymnasium.make("gridworlds/Office-v0")``.
"""

from gridworlds import craft, letter, office, puck

for _module in (letter, office, craft, puck):
    _module.register()

#: every id this package registers, for registry-driven tests and docs.
ENV_IDS: tuple[str, ...] = letter.ENV_IDS + office.ENV_IDS + craft.ENV_IDS + puck.ENV_IDS

__all__ = ["ENV_IDS", "craft", "letter", "office", "puck"]
