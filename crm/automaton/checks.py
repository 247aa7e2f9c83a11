"""The values a machine accepts: counters, reward callables and their returns, vocabularies.

Each check refuses, with a typed error saying what to write instead, what would otherwise be
coerced or fail later: counters that are negative, fractional or bools; reward callables that
cannot take ``(s, a, s_prime)``; reward values that are not finite numbers; an ``events=``
argument that is a plain string.

>>> counter_tuple([2, 0], "c_0")
(2, 0)
>>> reward_value(np.float32(0.5)), reward_value(float("nan")), reward_value(None)
(0.5, None, None)
"""

from __future__ import annotations

import enum
import inspect
import math
import numbers
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from crm.errors import CounterError, MachineDefinitionError, RewardError

__all__ = [
    "check_reward_signature",
    "counter_tuple",
    "is_int",
    "is_real",
    "reward_value",
    "vocabulary_of",
]


def is_int(value: Any) -> bool:
    """An integer that is not a bool (numpy integers included).

    Example:
        >>> is_int(3), is_int(np.int64(3)), is_int(True), is_int(3.0)
        (True, True, False, False)
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def is_real(value: Any) -> bool:
    """A real number that is not a bool (numpy numbers included; NaN and inf too).

    A function rather than ``isinstance(value, numbers.Real)`` at the call site: a type
    checker reads that test on a ``float`` argument as always false.

    Example:
        >>> is_real(0.5), is_real(np.float32(2)), is_real(3), is_real(True), is_real("1")
        (True, True, True, False, False)
    """
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def counter_tuple(values: Any, what: str) -> tuple[int, ...]:
    """Check counter values (non-negative integers) and return them as a tuple of ``int``.

    Args:
        values: a sequence of counter values.
        what: how to name them in the error message (e.g. ``"c_0"``).

    Raises:
        CounterError: ``values`` is not a sequence, or holds a value that is not a
            non-negative integer (floats, bools and negative numbers are refused, not
            converted).

    Example:
        >>> counter_tuple([2, 0], "c_0")
        (2, 0)
        >>> counter_tuple((1.5,), "c_0")  # doctest: +NORMALIZE_WHITESPACE
        Traceback (most recent call last):
            ...
        crm.errors.CounterError: c_0 must be a sequence of non-negative integers (counters
        are never negative), got (1.5,)
    """
    if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, Iterable):
        raise CounterError(
            f"{what} must be a sequence of non-negative integers (counters are never "
            f"negative), got {values!r}"
        )
    values = tuple(values)
    if not all(is_int(v) and v >= 0 for v in values):
        raise CounterError(
            f"{what} must be a sequence of non-negative integers (counters are never "
            f"negative), got {values!r}"
        )
    return tuple(int(v) for v in values)


def vocabulary_of(events: Any) -> tuple[list[str] | None, type[enum.Enum] | None]:
    """``(event names, Enum class)`` of an ``events=`` argument (``None`` where not known).

    Raises:
        MachineDefinitionError: ``events`` is a string, not a collection, or holds something
            that is neither an event name nor an ``Enum`` member.

    Example:
        >>> vocabulary_of(["A", "B"])
        (['A', 'B'], None)
    """
    if events is None:
        return None, None
    if isinstance(events, type) and issubclass(events, enum.Enum):
        return [m.name for m in events], events
    if isinstance(events, (str, bytes)) or not isinstance(events, Iterable):
        raise MachineDefinitionError(
            f"events must be an Enum class or a collection of event names, got {events!r}"
            + ("; write [name] for a single event" if isinstance(events, str) else "")
        )
    names, enums, all_members = [], set(), True
    for e in events:
        if isinstance(e, enum.Enum):
            names.append(e.name)
            enums.add(type(e))
        elif isinstance(e, str):
            names.append(e)
            all_members = False
        else:
            raise MachineDefinitionError(
                f"events: {e!r} is neither an event name nor an Enum member"
            )
    return names, (enums.pop() if len(enums) == 1 and all_members else None)


def check_reward_signature(fn: Callable, where: str) -> None:
    """A reward callable must accept ``(s, a, s_prime)``; refuse it if not.

    Callables without an inspectable signature (some builtins) pass; their value is still
    checked each time they run (:func:`reward_value`).

    Raises:
        RewardError: the signature cannot bind three positional arguments.

    Example:
        >>> check_reward_signature(lambda s, a, s_prime: 1.0, "state 0")
        >>> check_reward_signature(lambda s: 1.0, "state 0")  # doctest: +NORMALIZE_WHITESPACE
        Traceback (most recent call last):
            ...
        crm.errors.RewardError: state 0: reward callable <lambda>(s) cannot be called as
        <lambda>(s, a, s_prime) (too many positional arguments); a reward callable takes the
        ground transition (s, a, s_prime)
    """
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):  # a builtin without a signature: checked when it runs
        return
    try:
        signature.bind(None, None, None)
    except TypeError as err:
        name = getattr(fn, "__name__", type(fn).__name__)
        raise RewardError(
            f"{where}: reward callable {name}{signature} cannot be called as "
            f"{name}(s, a, s_prime) ({err}); a reward callable takes the ground transition "
            "(s, a, s_prime)"
        ) from None


def reward_value(value: Any) -> float | None:
    """A reward callable's return value as a finite float, or ``None`` if it is not one.

    Real numbers (numpy's included) and numeric arrays of one element count; ``None``,
    strings, bools and non-finite values do not.

    Example:
        >>> reward_value(2), reward_value(np.array([0.25])), reward_value(True)
        (2.0, 0.25, None)
    """
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in "iuf":
        value = value.reshape(())[()]
    if not is_real(value):
        return None
    value = float(value)
    return value if math.isfinite(value) else None
