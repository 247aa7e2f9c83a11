"""Labelling functions: ground transitions ``(s, a, s')`` to sets of high-level events.

Subclass :class:`LabellingFunction` and decorate detector methods with ``@event`` (no import
needed inside the class body; ``LabellingFunction.event`` and ``crm.label.event`` are the same
decorator). Each detector returns a member of one ``Enum``, an iterable of members, or
``None``. Detectors are collected once, when the class is created, in definition order.

>>> from enum import Enum, auto
>>> class Ev(Enum):
...     HOT = auto()
...     COLD = auto()
>>> class Thermometer(LabellingFunction):
...     @event
...     def hot(self, s, a, s_prime) -> Ev | None:
...         return Ev.HOT if s_prime > 30 else None
...     @event
...     def cold(self, s, a, s_prime) -> Ev | None:
...         return Ev.COLD if s_prime < 5 else None
>>> Thermometer()(20, 0, 35)
{<Ev.HOT: 1>}
>>> Thermometer.event_enum.__name__, Thermometer.detector_names
('Ev', ('hot', 'cold'))
"""

from __future__ import annotations

import enum
import sys
import types
import typing
from collections.abc import Callable, Iterable
from typing import Any

from crm.automaton.formula import KEYWORDS
from crm.errors import LabellingError

#: the attribute ``@event`` sets on a detector; functions take attributes, so it is set by name
_DETECTOR_MARK = "_crm_event"


def event(fn: Callable) -> Callable:
    """Mark a method ``(self, s, a, s_prime) -> Enum member | iterable | None`` as a detector.

    Inside a :class:`LabellingFunction` body the decorator is available without an import.
    Undecorated methods are helpers, not detectors. A return annotation naming the ``Enum``
    lets the class infer its :attr:`~LabellingFunction.event_enum`.

    Args:
        fn: the detector method.

    Returns:
        ``fn`` itself, marked.

    Raises:
        LabellingError: ``fn`` is not callable.

    Example:
        >>> from enum import Enum
        >>> class Door(Enum):
        ...     OPENED = 1
        >>> class DoorLF(LabellingFunction):
        ...     @event
        ...     def opened(self, s, a, s_prime) -> Door | None:
        ...         return Door.OPENED if s_prime and not s else None
        ...     def helper(self):          # not decorated: not a detector
        ...         return None
        >>> DoorLF.detector_names, DoorLF.event_enum
        (('opened',), <enum 'Door'>)
        >>> DoorLF()(False, 0, True)
        {<Door.OPENED: 1>}
    """
    if not callable(fn):
        raise LabellingError(f"@event decorates a method, got {fn!r}")
    setattr(fn, _DETECTOR_MARK, True)
    return fn


def _enums_in(annotation: Any) -> set[type[enum.Enum]]:
    """Enum classes named by a return annotation (``E``, ``E | None``, ``set[E]``...)."""
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return {annotation}
    found: set[type[enum.Enum]] = set()
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is not None:
        for arg in typing.get_args(annotation):
            found |= _enums_in(arg)
    return found


def check_vocabulary(enum_cls: type[enum.Enum], owner: str) -> None:
    """Event names must not collide with formula keywords (they could not be written)."""
    for member in enum_cls:
        if member.name.upper() in KEYWORDS:
            raise LabellingError(
                f"{owner}: event {enum_cls.__name__}.{member.name} cannot be used in formulas "
                f"because {member.name.upper()} is a formula keyword; rename the member"
            )


class _LabellingMeta(type):
    """Makes ``@event`` usable bare in the class body and collects detectors once."""

    # set on every class __new__ creates (declared here so that the type checker knows them)
    event_enum: type[enum.Enum] | None
    detector_names: tuple[str, ...]
    _detectors: tuple[Callable, ...]

    @classmethod
    def __prepare__(mcls, name: str, bases: tuple[type, ...], /,
                    **kwargs: Any) -> dict[str, object]:
        return {"event": event}

    def __new__(mcls, name: str, bases: tuple, namespace: dict, **kwargs: Any):
        if namespace.get("event") is event:
            del namespace["event"]
        cls = super().__new__(mcls, name, bases, namespace, **kwargs)
        names: list[str] = []
        for klass in reversed(cls.__mro__):
            for attr, value in vars(klass).items():
                if getattr(value, _DETECTOR_MARK, False) and attr not in names:
                    names.append(attr)
        names = [n for n in names if getattr(getattr(cls, n), _DETECTOR_MARK, False)]
        cls.detector_names = tuple(names)
        cls._detectors = tuple(getattr(cls, n) for n in names)
        if namespace.get("event_enum") is None and cls._detectors:
            found: set[type[enum.Enum]] = set()
            # names visible where the class statement runs resolve string annotations
            scope = {**sys._getframe(1).f_locals, **namespace}
            for fn in cls._detectors:
                try:
                    hints = typing.get_type_hints(fn, localns=scope)
                except Exception:  # unresolvable string annotations: infer nothing
                    hints = {}
                found |= _enums_in(hints.get("return"))
            if len(found) > 1:
                raise LabellingError(
                    f"{name}: detectors return members of several enums "
                    f"({', '.join(sorted(e.__name__ for e in found))}); one labelling function "
                    "uses one Enum of events"
                )
            if found:
                cls.event_enum = found.pop()
        if cls.event_enum is not None:
            if not (isinstance(cls.event_enum, type) and issubclass(cls.event_enum, enum.Enum)):
                raise LabellingError(
                    f"{name}.event_enum must be an Enum class, got {cls.event_enum!r}"
                )
            check_vocabulary(cls.event_enum, name)
        return cls


class LabellingFunction(metaclass=_LabellingMeta):
    """Base class of labelling functions ``L(s, a, s') -> set of events``.

    Calling an instance runs every detector once and returns the union of their events.

    Attributes:
        event_enum: the ``Enum`` of events; declared, or inferred from the detectors' return
            annotations. ``None`` if neither: it is then learnt from the first label.
        detector_names: the detector methods, in the order they run.

    Raises:
        LabellingError: at class creation, if detectors name several enums or an event is
            named like a formula keyword; at call time, if a detector returns something that
            is not an ``Enum`` member, an iterable of members, or ``None``.

    Example:
        The enum declared as a class attribute; one detector may return several events:

        >>> from enum import Enum, auto
        >>> class Office(Enum):
        ...     COFFEE = auto()
        ...     MAIL = auto()
        ...     OFFICE = auto()
        >>> class OfficeLF(LabellingFunction):
        ...     event_enum = Office
        ...     @event
        ...     def pick_up(self, s, a, s_prime):
        ...         return {"c": [Office.COFFEE], "cm": [Office.COFFEE, Office.MAIL]}.get(s_prime)
        ...     @event
        ...     def arrive(self, s, a, s_prime):
        ...         return Office.OFFICE if s_prime == "o" else None
        >>> lf = OfficeLF()
        >>> sorted(ev.name for ev in lf("x", 0, "cm"))
        ['COFFEE', 'MAIL']
        >>> lf("x", 0, "y")                # no detector fired
        set()
        >>> OfficeLF.detector_names
        ('pick_up', 'arrive')
    """

    event_enum: type[enum.Enum] | None = None
    detector_names: tuple[str, ...] = ()
    _detectors: tuple[Callable, ...] = ()
    event = staticmethod(event)

    def __class_getitem__(cls, params: Any) -> type:
        # the published class was generic in (ObsType, ActType); accept and ignore them
        return cls

    def __call__(self, s: Any, a: Any, s_prime: Any) -> set[enum.Enum]:
        """The set of events of one ground transition."""
        out: set[enum.Enum] = set()
        for fn in self._detectors:
            result = fn(self, s, a, s_prime)
            if result is None:
                continue
            if isinstance(result, enum.Enum):
                out.add(result)
            else:
                out.update(_members(result, fn))
        return out


def _members(result: Any, fn: Callable) -> Iterable[enum.Enum]:
    if isinstance(result, (str, bytes)) or not isinstance(result, Iterable):
        raise LabellingError(
            f"detector {fn.__qualname__} returned {result!r}; a detector returns an Enum "
            "member, an iterable of members, or None"
        )
    members = list(result)
    for m in members:
        if not isinstance(m, enum.Enum):
            raise LabellingError(
                f"detector {fn.__qualname__} returned {m!r} inside {result!r}; events are "
                "Enum members"
            )
    return members


def vocabulary(lf: Any) -> type[enum.Enum] | None:
    """The event ``Enum`` of a labelling function or plain callable, if it is known.

    Args:
        lf: a :class:`LabellingFunction` (class or instance) or any callable.

    Returns:
        its ``event_enum`` if that is an ``Enum`` class, else ``None`` (a plain function,
        or a labelling function whose enum is only learnt from its first label).

    Example:
        >>> from enum import Enum
        >>> class Ev(Enum):
        ...     HOT = 1
        >>> class Thermometer(LabellingFunction):
        ...     @event
        ...     def hot(self, s, a, s_prime) -> Ev | None:
        ...         return Ev.HOT if s_prime > 30 else None
        >>> vocabulary(Thermometer())
        <enum 'Ev'>
        >>> print(vocabulary(lambda s, a, s_prime: set()))
        None
    """
    enum_cls = getattr(lf, "event_enum", None)
    return enum_cls if isinstance(enum_cls, type) and issubclass(enum_cls, enum.Enum) else None


__all__ = ["LabellingFunction", "event", "vocabulary"]
