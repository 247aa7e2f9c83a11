"""Compatibility shims: old spellings kept for one release, each with a DeprecationWarning.

Everything here exists only so that code written against an earlier ``crm`` keeps running
while it is updated; nothing new should call it. Remove an entry in the release after the one
named in its warning.
"""

from __future__ import annotations

import warnings
from typing import Any

#: the release in which the shims below are removed.
REMOVED_IN = "0.3"


def warn_deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` is deprecated in favour of ``new`` (pointing at the caller's line)."""
    warnings.warn(
        f"{old} is deprecated and will be removed in crm {REMOVED_IN}; use {new}",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def old_predict_info(owner: str, state: Any) -> dict | None:
    """The ``info`` of an old-style ``predict(obs, info)`` call, or ``None`` for a new one.

    Before 0.2 the tabular agents and :class:`crm.solve.Solution` had ``predict(obs, info)``
    returning an ``int``; now ``predict`` has SB3's signature and returns ``(action, state)``.
    A ``dict`` in SB3's ``state`` position is an old call: it warns, and the caller keeps the
    old return value.
    """
    if isinstance(state, dict):
        warn_deprecated(
            f"{owner}.predict(obs, info) returning an int",
            f"action, _ = {owner}.predict(obs, info=info) (SB3's signature, which returns "
            "(action, state))",
            stacklevel=4,
        )
        return state
    return None


def old_learn_budget(record: str, total_steps: int | None,
                     total_timesteps: int | None) -> int | None:
    """The step budget of an old-style ``learn(total_steps=...)`` call, or ``None`` for a new one.

    Before 0.2 the tabular agents' ``learn(total_steps=...)`` returned their ``record`` (a
    ``History`` or ``BatchedHistory``); now ``learn(total_timesteps=...)`` returns the agent,
    as SB3's does. An old call warns, and the caller keeps the old return value.

    Raises:
        ValueError: both spellings were given.
    """
    if total_steps is None:
        return None
    warn_deprecated(
        f"learn(total_steps=...) returning a {record}",
        f"learn(total_timesteps=...), which returns the agent (SB3's contract); the {record} "
        "is agent.history",
        stacklevel=4,
    )
    if total_timesteps is not None:
        raise ValueError("give total_timesteps or the deprecated total_steps, not both")
    return total_steps
