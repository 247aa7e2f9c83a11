"""Machines as plain data: the row format of :meth:`Machine.to_dict` and its strict reader.

A machine exports to ``{"kind": "rm" | "crm", "u_0": int, "transitions": {state: [row,
...]}, ...}`` with one row per edge, in definition order: ``{"formula": str, "to": int,
"reward": number | {"callable": name}}`` (plus ``"update": [int, ...]`` for a CRM). CRMs
add ``"c_0"`` and, when set, ``"counter_bound"``; ``"state_names"`` is optional. JSON keys
are strings, so state ids are written as strings (``"0"``, ``"-1"``).

Reading is strict: data that is malformed, misspelt or ambiguous is refused with a
:class:`~crm.errors.MachineDefinitionError` that names the place, never coerced.

>>> from crm.automaton import RewardMachine
>>> rm = RewardMachine(
...     state_transitions={0: {"A": -1, "NOT A": 0}},
...     reward_transitions={0: {"A": 1, "NOT A": 0}},
... )
>>> data = machine_to_dict(rm)
>>> data["transitions"]["0"]
[{'formula': 'A', 'to': -1, 'reward': 1.0}, {'formula': 'NOT A', 'to': 0, 'reward': 0.0}]
>>> machine_from_dict(data)
RewardMachine(states=[0], terminal=[-1], u_0=0, events=['A'])
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from crm.automaton.formula import normalise
from crm.errors import MachineDefinitionError, closest

if TYPE_CHECKING:  # pragma: no cover
    from crm.automaton.machine import Machine

RewardFn = Callable[[Any, Any, Any], float]

_KEYS = {"kind", "u_0", "transitions", "state_names", "c_0", "counter_bound"}
_ROW_KEYS = {"rm": {"formula", "to", "reward"}, "crm": {"formula", "to", "reward", "update"}}


def _int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def machine_to_dict(machine: Machine) -> dict:
    """The machine as plain, JSON-compatible data (see the module docstring for the format).

    Callable rewards are exported by name (their ``__name__``), so that :func:`machine_from_dict`
    can be given them back as ``rewards={name: fn}``.

    Raises:
        MachineDefinitionError: a reward callable has no usable name (a ``lambda``), or two
            different callables share a name (they would be merged on reload).

    Example:
        Two closures both named ``bonus`` cannot be told apart by name:

        >>> from crm.automaton import RewardMachine
        >>> def make_bonus(value):
        ...     def bonus(s, a, s_prime):
        ...         return value
        ...     return bonus
        >>> rm = RewardMachine(
        ...     state_transitions={0: {"A": -1, "NOT A": 0}},
        ...     reward_transitions={0: {"A": make_bonus(1.0), "NOT A": make_bonus(0.1)}},
        ... )
        >>> machine_to_dict(rm)  # doctest: +NORMALIZE_WHITESPACE
        Traceback (most recent call last):
            ...
        crm.errors.MachineDefinitionError: state 0, formula 'A' and state 0, formula 'NOT A'
        have different reward callables that are both named 'bonus'; callables are exported by
        name, so give each its own name (def, or set fn.__name__)
    """
    from crm.automaton.machine import CountingRewardMachine

    counting = isinstance(machine, CountingRewardMachine)
    named: dict[str, tuple[RewardFn, int, str]] = {}
    states = {}
    for u in machine.nonterminal_states:
        rows = []
        for e in machine.edges[u]:
            row: dict[str, Any] = {"formula": e.formula.text, "to": int(e.target)}
            if callable(e.reward):
                fn_name = getattr(e.reward, "__name__", None)
                if not isinstance(fn_name, str) or not fn_name or fn_name == "<lambda>":
                    raise MachineDefinitionError(
                        f"state {u}, formula {e.formula.text!r}: reward {e.reward!r} has no "
                        "usable name; use a named function or method to export it"
                    )
                other = named.get(fn_name)
                if other is not None and not _same_callable(other[0], e.reward):
                    raise MachineDefinitionError(
                        f"state {other[1]}, formula {other[2]!r} and state {u}, formula "
                        f"{e.formula.text!r} have different reward callables that are both named "
                        f"{fn_name!r}; callables are exported by name, so give each its own "
                        "name (def, or set fn.__name__)"
                    )
                named.setdefault(fn_name, (e.reward, u, e.formula.text))
                row["reward"] = {"callable": fn_name}
            else:
                row["reward"] = float(e.reward)
            if counting:
                row["update"] = [int(d) for d in e.update]
            rows.append(row)
        states[str(u)] = rows
    data: dict[str, Any] = {
        "kind": "crm" if counting else "rm",
        "u_0": int(machine.u_0),
        "transitions": states,
    }
    if machine.state_names:
        data["state_names"] = {str(u): str(name) for u, name in machine.state_names.items()}
    if counting:
        data["c_0"] = [int(v) for v in machine.c_0]
        bound = getattr(machine, "counter_bound", None)
        if bound is not None:
            data["counter_bound"] = int(bound)
    return data


def _same_callable(f: Any, g: Any) -> bool:
    if f is g:
        return True
    try:
        return bool(f == g)  # bound methods of the same object and function compare equal
    except Exception:
        return False


def _state_id(key: Any, where: str) -> int:
    """A state id written as an int or as a JSON string of one (``"3"``, ``"-1"``)."""
    if _int(key):
        return int(key)
    if isinstance(key, str):
        text = key.strip()
        digits = text[1:] if text[:1] in "+-" else text
        if digits.isascii() and digits.isdigit():
            return int(text)
    raise MachineDefinitionError(
        f"{where}: state id {key!r} is not an integer (JSON writes them as strings, e.g. '0')"
    )


def machine_from_dict(
    data: Any,
    rewards: Mapping[str, RewardFn] | None = None,
    events: Any = None,
    cls: type | None = None,
) -> Machine:
    """Build a machine from :func:`machine_to_dict` data, checking every part of it.

    Args:
        data: the exported dictionary.
        rewards: the callables of rewards exported by name.
        events: optional vocabulary (an ``Enum`` or names) to check formulas against.
        cls: the class to build; by default ``RewardMachine`` or ``CountingRewardMachine``,
            as ``data["kind"]`` says. A class that does not fit the kind is refused.

    Returns:
        the machine.

    Raises:
        MachineDefinitionError: ``data`` is not a dict of the format, has unknown or missing
            keys, a state id or target that is not an integer, a formula that is not a
            string, the same formula (or state) twice, a reward callable missing from
            ``rewards``, or a kind that does not fit ``cls``; and everything the machine's own
            construction checks (a :class:`~crm.errors.CounterError` for bad counters).

    Example:
        A misspelt key is reported, not ignored:

        >>> data = {"kind": "rm", "u_0": 0,
        ...         "transitions": {"0": [{"formula": "TRUE", "to": -1, "rewrad": 1}]}}
        >>> machine_from_dict(data)  # doctest: +NORMALIZE_WHITESPACE
        Traceback (most recent call last):
            ...
        crm.errors.MachineDefinitionError: machine data: state 0, row 0 has unknown key(s)
        ['rewrad'] and lacks ['reward']; a row is {'formula': str, 'to': int, 'reward': number
        or {'callable': name}}
    """
    from crm.automaton.machine import CountingRewardMachine, Machine, RewardMachine

    if not isinstance(data, Mapping):
        raise MachineDefinitionError(
            f"machine data must be a dict (as made by to_dict), got {type(data).__name__}"
        )
    if rewards is not None and not isinstance(rewards, Mapping):
        raise MachineDefinitionError(
            f"rewards must be a dict {{name: function}}, got {type(rewards).__name__}"
        )
    rewards = dict(rewards or {})
    kind = data.get("kind")
    if kind not in ("rm", "crm"):
        raise MachineDefinitionError(f"machine data has kind {kind!r}; expected 'rm' or 'crm'")
    kind = str(kind)
    target_cls = RewardMachine if kind == "rm" else CountingRewardMachine
    if cls is not None and cls is not Machine:
        if not issubclass(cls, target_cls):
            raise MachineDefinitionError(
                f"data describes a {target_cls.__name__}, not a {cls.__name__}"
            )
        target_cls = cls
    allowed = _KEYS if kind == "crm" else _KEYS - {"c_0", "counter_bound"}
    unknown = sorted(map(str, set(data) - allowed))
    if unknown:
        raise MachineDefinitionError(
            f"machine data has unknown key(s) {unknown}; the keys of {kind!r} data are "
            f"{sorted(allowed)}"
        )
    transitions = data.get("transitions")
    if not isinstance(transitions, Mapping):
        raise MachineDefinitionError(
            "machine data needs 'transitions': {state: [rows]}, got "
            f"{type(transitions).__name__}"
        )
    delta_u: dict = {}
    delta_r: dict = {}
    delta_c: dict = {}
    row_keys = _ROW_KEYS[kind]
    for key, rows in transitions.items():
        u = _state_id(key, "machine data")
        if u in delta_u:
            raise MachineDefinitionError(f"machine data: state {u} is listed twice")
        if isinstance(rows, (str, bytes, Mapping)) or not isinstance(rows, Sequence):
            raise MachineDefinitionError(
                f"machine data: state {u} must have a list of rows, got {type(rows).__name__}"
            )
        delta_u[u], delta_r[u], delta_c[u] = {}, {}, {}
        formulas: dict[str, str] = {}
        for i, row in enumerate(rows):
            where = f"machine data: state {u}, row {i}"
            if not isinstance(row, Mapping):
                raise MachineDefinitionError(f"{where} must be a dict, got {type(row).__name__}")
            extra = sorted(map(str, set(row) - row_keys))
            missing = sorted(row_keys - set(row) - ({"update"} if kind == "crm" else set()))
            if extra or missing:
                problems = ([f"has unknown key(s) {extra}"] if extra else []) + (
                    [f"lacks {missing}"] if missing else [])
                raise MachineDefinitionError(
                    f"{where} {' and '.join(problems)}"
                    + "; a row is {'formula': str, 'to': int, 'reward': number or "
                    "{'callable': name}}"
                    + (" (and 'update': [int, ...])" if kind == "crm" else "")
                )
            f = row["formula"]
            if not isinstance(f, str):
                raise MachineDefinitionError(
                    f"{where}: the formula must be a string, got {f!r} ({type(f).__name__})"
                )
            if normalise(f) in formulas:
                raise MachineDefinitionError(
                    f"{where}: formula {f!r} repeats {formulas[normalise(f)]!r}; each formula "
                    "appears once per state"
                )
            formulas[normalise(f)] = f
            target = row["to"]
            if not _int(target):
                raise MachineDefinitionError(
                    f"{where}: 'to' must be an integer state id, got {target!r}"
                )
            delta_u[u][f] = int(target)
            reward = row["reward"]
            if isinstance(reward, Mapping):
                if set(reward) != {"callable"} or not isinstance(reward["callable"], str):
                    raise MachineDefinitionError(
                        f"{where}: a callable reward is written {{'callable': name}}, got "
                        f"{reward!r}"
                    )
                fn_name = reward["callable"]
                if fn_name not in rewards:
                    hint = closest(fn_name, rewards)
                    raise MachineDefinitionError(
                        f"state {u}, formula {f!r}: reward callable {fn_name!r} was not "
                        "given; pass rewards={name: function}"
                        + (f" (given: {sorted(rewards)}; closest {hint!r})" if hint else "")
                    )
                reward = rewards[fn_name]
            delta_r[u][f] = reward
            delta_c[u][f] = row.get("update", ())
    kwargs: dict[str, Any] = {
        "state_transitions": delta_u,
        "reward_transitions": delta_r,
        "u_0": data.get("u_0", 0),
    }
    if issubclass(target_cls, CountingRewardMachine):
        kwargs.update(counter_updates=delta_c, c_0=data.get("c_0"),
                      counter_bound=data.get("counter_bound"))
    machine = target_cls(events, **kwargs)
    names = data.get("state_names")
    if names is not None:
        if not isinstance(names, Mapping) or not all(isinstance(v, str) for v in names.values()):
            raise MachineDefinitionError(
                f"machine data: state_names must be a dict {{state: name}}, got {names!r}"
            )
        machine.state_names = {_state_id(k, "state_names"): v for k, v in names.items()}
    return machine


__all__ = ["machine_from_dict", "machine_to_dict"]
