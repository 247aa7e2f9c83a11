"""The error types of ``crm``.

Every error the library raises on bad user input is a :class:`CRMError`, and also a
``ValueError`` so that generic handlers keep working. Messages say what is wrong and how to
fix it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class CRMError(ValueError):
    """Base class of every error raised by ``crm`` on bad input."""


class FormulaSyntaxError(CRMError):
    """A transition formula does not follow the grammar.

    Attributes:
        formula: the formula text as written.
        position: 0-based character offset of the problem.
        state: the machine state the formula belongs to, if known.
    """

    def __init__(self, message: str, formula: str, position: int, state: object = None):
        self.reason = message
        self.formula = formula
        self.position = position
        self.state = state
        super().__init__(self._render())

    def _render(self) -> str:
        where = f" in state {self.state!r}" if self.state is not None else ""
        caret = " " * self.position + "^"
        return f"{self.reason}{where} at position {self.position}:\n    {self.formula}\n    {caret}"

    def with_state(self, state: object) -> FormulaSyntaxError:
        """Return the same error, now naming the machine state it occurred in."""
        return type(self)(self.reason, self.formula, self.position, state)


class UnknownEventError(FormulaSyntaxError):
    """A formula names an event that the labelling function cannot emit."""

    def __init__(
        self,
        name: str,
        known: Iterable[str],
        formula: str,
        position: int,
        state: object = None,
    ):
        self.name = name
        self.known = sorted(known)
        close = closest(name, self.known)
        hint = f"; did you mean {close!r}?" if close else ""
        message = f"unknown event {name!r} (known events: {', '.join(self.known)}){hint}"
        super().__init__(message, formula, position, state)

    def with_state(self, state: object) -> UnknownEventError:
        return type(self)(self.name, self.known, self.formula, self.position, state)


class MachineDefinitionError(CRMError):
    """A reward machine's dictionaries are inconsistent, incomplete or ill-typed."""


class CounterError(CRMError):
    """Counter arity is wrong, or a counter would become negative."""


class LabellingError(CRMError):
    """A labelling function is ill-formed or returned something that is not an event."""


class ObservationError(CRMError):
    """An observation is outside its space or cannot be decoded."""


def closest(name: str, known: Iterable[str]) -> str | None:
    """Return the known name closest to ``name`` (case folded first), or ``None`` if none.

    >>> closest("coffee", ["A", "C", "COFFEE", "OFFICE"])
    'COFFEE'
    """
    folded: dict[str, str] = {}
    for k in known:
        folded.setdefault(k.casefold(), k)
    if name.casefold() in folded:
        return folded[name.casefold()]
    match = difflib.get_close_matches(name.casefold(), list(folded), n=1, cutoff=0.0)
    return folded[match[0]] if match else None
