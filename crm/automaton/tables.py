"""What a machine compiles to: its lookup tables, and the one encoder from events to labels.

A machine with events ``e_0 .. e_{k-1}`` (:attr:`Machine.events`, in order of first mention)
and ``m`` counters compiles to a table ``state index × label × counter zero-pattern -> edge``:
a *label* is an integer whose bit ``i`` says that ``e_i`` happened, a *zero-pattern* one
whose bit ``j`` says that counter ``j`` is non-zero. :class:`CompiledTables` holds that table
and one array per edge (target, counter update, reward, ...); :class:`LabelEncoder` turns a
set of events into a label. Both are built by the machine (``machine.tables``,
``machine.label_encoder``); a cross-product and the learners read them and nothing else.

>>> from crm.automaton import RewardMachine
>>> rm = RewardMachine(
...     state_transitions={0: {"A": -1, "NOT A": 0}},
...     reward_transitions={0: {"A": 1, "NOT A": 0}},
... )
>>> label = rm.label_encoder({"A"})
>>> edge = int(rm.tables.table[0, label, 0])
>>> label, edge, rm.tables.edge_reward[edge], bool(rm.tables.edge_terminal[edge])
(1, 0, np.float64(1.0), True)
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from crm.errors import LabellingError, closest

__all__ = ["CompiledTables", "LabelEncoder"]

#: tables up to this many cells keep a plain-list mirror for fast single steps; larger ones
#: are indexed as arrays (a list copy of a 2**24-cell table would cost over a gigabyte).
SMALL_TABLE_CELLS = 1 << 16


@dataclass(frozen=True, eq=False)
class CompiledTables:
    """The lookup tables of a compiled machine (``machine.tables``).

    Edges are numbered in definition order over the non-terminal states (the order of
    ``[e for u in machine.nonterminal_states for e in machine.edges[u]]``); states by their
    position in :attr:`Machine.states <crm.automaton.Machine.states>` (non-terminal first).
    The arrays are the ones batches index; the ``*_list`` mirrors hold the same values as
    Python objects, because indexing a list is much cheaper than indexing an array for one
    step.

    Attributes:
        table: ``table[state index, label, zero-pattern]`` is the edge taken, or ``-1``
            where no formula matches (int32, shape ``(non-terminal states, 2**events,
            2**counters)``).
        edge_target: the state index each edge enters.
        edge_update: each edge's counter update, shape ``(edges, counters)``.
        edge_terminal: whether each edge enters a terminal state.
        edge_reward: each edge's constant reward (0.0 where a callable pays).
        edge_fn: the position in :attr:`reward_fns` of each edge's reward callable, ``-1`` for
            a constant.
        reward_fns: the distinct reward callables, in order of first use.
        table_list: ``table.tolist()``, for tables of at most 65 536 cells (else ``None``).
        target_list: :attr:`edge_target` as a list of ints.
        terminal_list: :attr:`edge_terminal` as a list of bools.
        update_list: :attr:`edge_update` as a list of int tuples.
        reward_list: :attr:`edge_reward` as a list of floats.
        fn_list: each edge's reward callable, or ``None`` for a constant.

    Example:
        >>> from crm.automaton import CountingRewardMachine
        >>> crm = CountingRewardMachine(
        ...     state_transitions={0: {"A / (-)": 0, "B / (NZ)": -1, "/ (-)": 0}},
        ...     counter_updates={0: {"A / (-)": (1,), "B / (NZ)": (-1,), "/ (-)": (0,)}},
        ...     reward_transitions={0: {"A / (-)": 0, "B / (NZ)": 1, "/ (-)": 0}},
        ... )
        >>> t = crm.tables
        >>> t.table.shape                       # 1 state x 2**2 labels x 2**1 patterns
        (1, 4, 2)
        >>> t.table[0, crm.label_encoder({"B"})].tolist()   # B with counter zero / non-zero
        [2, 1]
        >>> t.update_list, t.terminal_list
        ([(1,), (-1,), (0,)], [False, True, False])
    """

    table: np.ndarray
    edge_target: np.ndarray
    edge_update: np.ndarray
    edge_terminal: np.ndarray
    edge_reward: np.ndarray
    edge_fn: np.ndarray
    reward_fns: tuple[Callable[[Any, Any, Any], float], ...]
    table_list: list | None
    target_list: list[int]
    terminal_list: list[bool]
    update_list: list[tuple[int, ...]]
    reward_list: list[float]
    fn_list: list[Callable[[Any, Any, Any], float] | None]

    @classmethod
    def build(
        cls,
        table: np.ndarray,
        edge_target: np.ndarray,
        edge_update: np.ndarray,
        rewards: list[float | Callable[[Any, Any, Any], float]],
        n_nonterminal: int,
    ) -> CompiledTables:
        """The tables of a machine from its edge table and per-edge values.

        Args:
            table: the edge table (see :attr:`table`).
            edge_target: the state index each edge enters.
            edge_update: the counter updates, shape ``(edges, counters)``.
            rewards: each edge's reward, a number or a callable.
            n_nonterminal: how many states are non-terminal (indices below it).

        Returns:
            the tables, with their list mirrors.

        Example:
            >>> t = CompiledTables.build(np.zeros((1, 1, 1), dtype=np.int32),
            ...                          np.array([1]), np.zeros((1, 0), dtype=np.int64),
            ...                          [2.5], n_nonterminal=1)
            >>> t.reward_list, t.terminal_list, t.fn_list
            ([2.5], [True], [None])
        """
        fns: list[Callable[[Any, Any, Any], float]] = []
        fn_id: list[int] = []
        for reward in rewards:
            if callable(reward):
                if reward not in fns:
                    fns.append(reward)
                fn_id.append(fns.index(reward))
            else:
                fn_id.append(-1)
        edge_terminal = edge_target >= n_nonterminal
        edge_reward = np.array([0.0 if callable(r) else r for r in rewards], dtype=np.float64)
        return cls(
            table=table,
            edge_target=edge_target,
            edge_update=edge_update,
            edge_terminal=edge_terminal,
            edge_reward=edge_reward,
            edge_fn=np.array(fn_id, dtype=np.int64),
            reward_fns=tuple(fns),
            table_list=table.tolist() if table.size <= SMALL_TABLE_CELLS else None,
            target_list=edge_target.tolist(),
            terminal_list=edge_terminal.tolist(),
            update_list=[tuple(row) for row in edge_update.tolist()],
            reward_list=edge_reward.tolist(),
            fn_list=[fns[k] if k >= 0 else None for k in fn_id],
        )


class LabelEncoder:
    """Turns a label (a collection of events) into a compiled label: an ``int`` of event bits.

    Bit ``i`` stands for ``events[i]``; events the machine's formulas do not mention add no
    bit. The machine's own encoder (``machine.label_encoder``, behind
    :meth:`Machine.label_bits <crm.automaton.Machine.label_bits>`) reads ``Enum`` members
    and their names; :meth:`for_labelling_function` makes the strict one a cross-product
    uses on what a labelling function returns: ``Enum`` members of one enum only. Members of
    a known enum are encoded through a table keyed by identity (with an ``IntEnum``, ``1``,
    ``True`` and members of another ``IntEnum`` compare equal to a member, but they are not
    events).

    Args:
        bit_of: ``bit_of[event name]`` is the event's bit.
        known_events: the machine's vocabulary (names), or ``None``: names outside it are
            refused.
        enum_cls: the ``Enum`` whose members are events, or ``None`` (any enum's members,
            by name).

    Raises:
        LabellingError: (when called) the label is a string or not a collection; it holds
            something that is neither a member nor a name, a member of another enum, or a
            name outside the vocabulary.

    Example:
        >>> from enum import Enum
        >>> class Ev(Enum):
        ...     A = 1
        ...     B = 2
        >>> encode = LabelEncoder({"A": 0, "B": 1}, enum_cls=Ev)
        >>> encode({Ev.B}), encode({"A", Ev.B}), encode(set())
        (2, 3, 0)
        >>> strict = encode.for_labelling_function(Ev)
        >>> strict({"A"})  # doctest: +NORMALIZE_WHITESPACE
        Traceback (most recent call last):
            ...
        crm.errors.LabellingError: the labelling function returned 'A' (str) among its events;
        events are Enum members of Ev, not their values
    """

    def __init__(
        self,
        bit_of: Mapping[str, int],
        known_events: Iterable[str] | None = None,
        enum_cls: type[enum.Enum] | None = None,
    ) -> None:
        self.bit_of = dict(bit_of)
        self.known_events = None if known_events is None else frozenset(known_events)
        self.enum_cls = enum_cls
        self._members_only = False
        self._on_new_enum: Callable[[type[enum.Enum]], None] | None = None
        self._member_bits: dict[int, int] = {}
        if enum_cls is not None:
            self._index(enum_cls)

    def _index(self, enum_cls: type[enum.Enum]) -> None:
        # keyed by identity: members live as long as their class, so ids are never reused
        self.enum_cls = enum_cls
        self._member_bits = {
            id(m): 1 << self.bit_of[m.name] if m.name in self.bit_of else 0 for m in enum_cls
        }

    def __getstate__(self) -> dict[str, Any]:
        # ids are only valid in this process: a copy in another one indexes its own members
        state = dict(self.__dict__)
        state["_member_bits"] = {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self.enum_cls is not None:
            self._index(self.enum_cls)

    def for_labelling_function(
        self,
        enum_cls: type[enum.Enum] | None,
        on_new_enum: Callable[[type[enum.Enum]], None] | None = None,
    ) -> LabelEncoder:
        """The strict encoder of a labelling function's output, over the same bits.

        Args:
            enum_cls: the labelling function's ``Enum`` of events, or ``None`` when it is
                only known from the first label.
            on_new_enum: called with the enum of the first label's members when
                ``enum_cls`` is ``None`` (to check it against the machine), before it is
                adopted.

        Returns:
            an encoder that refuses names, values and members of another enum, with
            messages that name the labelling function as their source.
        """
        strict = LabelEncoder(self.bit_of, self.known_events, None)
        strict._members_only = True
        strict._on_new_enum = on_new_enum
        if enum_cls is not None:
            strict._index(enum_cls)
        return strict

    def __call__(self, events: Any) -> int:
        """The compiled label of ``events`` (see the class docstring for what is refused)."""
        if not self._members_only and isinstance(events, (str, bytes)):
            return self._slow(events)
        bits = 0
        member_bits = self._member_bits
        try:
            for ev in events:
                bits |= member_bits[id(ev)]
        except KeyError:
            return self._slow(events)
        except TypeError as err:
            if not self._members_only:
                return self._slow(events)
            raise LabellingError(
                f"the labelling function returned {events!r}; it must return a set of Enum "
                "members"
            ) from err
        return bits

    def _slow(self, events: Any) -> int:
        if self._members_only:
            return self._slow_members(events)
        if isinstance(events, (str, bytes)) or not isinstance(events, Iterable):
            hint = f"; write {{{events!r}}} for one event" if isinstance(events, str) else ""
            raise LabellingError(
                f"a label is a collection of events, got "
                f"{'the string ' if isinstance(events, str) else ''}{events!r}{hint}"
            )
        bits = 0
        for ev in events:
            if isinstance(ev, enum.Enum):
                if self.enum_cls is not None and type(ev) is not self.enum_cls:
                    raise LabellingError(
                        f"{ev!r} is a member of {type(ev).__name__}, but the machine's events "
                        f"are {self.enum_cls.__name__}"
                    )
                name = ev.name
            elif isinstance(ev, str):
                name = ev
            else:
                raise LabellingError(
                    f"the label holds {ev!r} ({type(ev).__name__}); events are Enum members "
                    "or their names"
                )
            bit = self.bit_of.get(name)
            if bit is not None:
                bits |= 1 << bit
            elif self.known_events is not None and name not in self.known_events:
                close = closest(name, self.known_events)
                raise LabellingError(
                    f"unknown event {name!r} in the label"
                    + (f" (did you mean {close!r}?)" if close else "")
                    + f"; the machine's events are {', '.join(sorted(self.known_events))}"
                )
        return bits

    def _slow_members(self, events: Any) -> int:
        if isinstance(events, (str, bytes)):
            raise LabellingError(
                f"the labelling function returned the string {events!r}; it must return a set "
                "of Enum members"
            )
        events = list(events)
        for ev in events:
            if not isinstance(ev, enum.Enum):
                known = f" of {self.enum_cls.__name__}" if self.enum_cls else ""
                raise LabellingError(
                    f"the labelling function returned {ev!r} ({type(ev).__name__}) among its "
                    f"events; events are Enum members{known}, not their values"
                )
            if self.enum_cls is None:
                if self._on_new_enum is not None:
                    self._on_new_enum(type(ev))
                self._index(type(ev))
            elif type(ev) is not self.enum_cls:
                raise LabellingError(
                    f"the labelling function returned {ev!r}, a member of "
                    f"{type(ev).__name__}, but its events are {self.enum_cls.__name__}"
                )
        member_bits = self._member_bits
        bits = 0
        for ev in events:
            bits |= member_bits[id(ev)]
        return bits

    def __repr__(self) -> str:
        enum_name = self.enum_cls.__name__ if self.enum_cls is not None else None
        return (f"LabelEncoder(events={list(self.bit_of)}, enum={enum_name}, "
                f"strict={self._members_only})")
