"""Factored storage of counterfactual rows: each ground transition once, each row as its
machine columns.

A step of a cross-product with ``K`` counterfactual configurations gives ``K + 1`` rows that
share the ground observation, the next ground observation and the action; they differ only
in the machine columns (one-hot state and counters) of the observation and of the next
observation, the reward and the done flag. :class:`FactoredRows` keeps

* per ground transition (a ring that grows as needed): the ground observation, the next
  ground observation and the action;
* per row (a ring of ``capacity`` rows, in the order a full-row buffer would hold them): the
  serial number of its ground transition (and whether it is the real row), the indices of
  its two machine columns in a table of the distinct machine columns seen, the reward and
  the done flag;

and builds full rows (:meth:`FactoredRows.rows`) only for the rows a batch samples.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class FactoredRows:
    """Rows of observations ``[ground | machine columns]`` stored factored (see the module).

    Args:
        capacity: rows held (the oldest leave first).
        ground_width: width of the ground part of an observation.
        machine_width: width of the machine columns.
        obs_dtype: dtype of the observations.
        action_dim: width of an action.
        action_dtype: dtype of the actions.

    Example:
        One ground transition with one counterfactual row:

        >>> from crm.crossproduct import CounterfactualRows
        >>> store = FactoredRows(8, 2, 2, np.float32, 1, np.int64)
        >>> obs = np.array([[5, 6, 1, 0]], np.float32)      # ground (5, 6), machine (1, 0)
        >>> nxt = np.array([[7, 8, 0, 1]], np.float32)
        >>> rows = CounterfactualRows.of_batch(              # its machine columns (0, 1)
        ...     obs[0, :2], nxt[0, :2], np.array([[[0, 1]], [[0, 0]]], np.float32),
        ...     np.array([2.0]), np.array([True]))
        >>> store.add(0, obs, nxt, np.array([[3]]), np.zeros(1), np.zeros(1), np.zeros(1),
        ...           [rows])                                # the next free slot, the rows
        (2, 2)
        >>> store.rows(np.array([1]))[0]                    # the counterfactual row
        array([[5., 6., 0., 1.]], dtype=float32)
    """

    def __init__(self, capacity: int, ground_width: int, machine_width: int, obs_dtype: Any,
                 action_dim: int, action_dtype: Any) -> None:
        self.capacity = int(capacity)
        self.ground_width, self.machine_width = int(ground_width), int(machine_width)
        self.obs_dtype = np.dtype(obs_dtype)
        r = self.capacity
        #: 2 * (serial number of the row's ground transition) + (1 for a real row)
        self.row_key = np.zeros(r, dtype=np.int64)
        self.row_conf = np.zeros((r, 2), dtype=np.int32)  #: machine columns of obs, next obs
        self.row_reward = np.zeros(r, dtype=np.float32)
        #: done, and for a real row not a time-out (``dones * (1 - timeouts)`` in SB3's terms)
        self.row_done = np.zeros(r, dtype=np.float32)
        #: ground transitions held: a ring indexed by serial number modulo its length
        self.ground_capacity = min(r, 256)
        t = self.ground_capacity
        self.ground_obs = np.zeros((t, self.ground_width), dtype=self.obs_dtype)
        self.ground_next_obs = np.zeros((t, self.ground_width), dtype=self.obs_dtype)
        self.ground_actions = np.zeros((t, int(action_dim)), dtype=action_dtype)
        self.ground_flags = np.zeros((t, 2), dtype=np.float32)  #: real done, time-out
        self.serial = 0  #: serial number of the next ground transition
        #: the distinct machine columns seen, and the index of each by its bytes
        self.columns = np.zeros((16, self.machine_width), dtype=self.obs_dtype)
        self.n_columns = 0
        self._column_index: dict[bytes, int] = {}
        #: column indices of a step's rows (see _indices), by bytes and by array identity
        self._by_bytes: dict[bytes, tuple] = {}
        self._by_id: dict[int, tuple] = {}
        self._offsets: dict[tuple, np.ndarray] = {}
        self._plans: dict[tuple, tuple] = {}
        #: plans (see _plan) by the identities of a step's batch arrays (see step_plan)
        self._step_plans: dict[tuple, tuple] = {}
        self._no_timeouts: dict[int, np.ndarray] = {}  #: see no_timeouts

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # keyed by object ids, which mean nothing once copied or loaded
        state["_plans"], state["_by_id"], state["_step_plans"] = {}, {}, {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("_step_plans", {})  # stored before they existed
        self.__dict__.setdefault("_no_timeouts", {})

    # ------------------------------------------------------------------ machine columns

    def _index_of(self, column: np.ndarray) -> int:
        key = column.tobytes()
        i = self._column_index.get(key)
        if i is None:
            i = self.n_columns
            if i == len(self.columns):
                self.columns = np.concatenate([self.columns, np.zeros_like(self.columns)])
            self.columns[i] = column
            self.n_columns += 1
            self._column_index[key] = i
        return i

    def _indices(self, rows: Any) -> tuple[np.ndarray | None, np.ndarray]:
        """Column indices of a step's rows: ``(real (1, 2) or None if unknown, rows (k, 2))``.

        Looked up by the identity of the batch arrays (a cross-product in this process hands
        out its cached ones), else by their bytes.
        """
        pair, real = rows.machine_pair, rows.real_pair
        entry = self._by_id.get(id(pair))
        if entry is not None and entry[0] is pair and entry[1] is real:
            return entry[2]  # the same tuple each time: plans are keyed by its id
        cast = pair if pair.dtype == self.obs_dtype else pair.astype(self.obs_dtype)
        real_cast = None if real is None else np.asarray(real, dtype=self.obs_dtype)
        key = cast.tobytes() + (b"" if real_cast is None else b"|" + real_cast.tobytes())
        found = self._by_bytes.get(key)
        if found is None:
            cf = np.array([[self._index_of(cast[0, j]), self._index_of(cast[1, j])]
                           for j in range(cast.shape[1])], dtype=np.int32).reshape(-1, 2)
            real_index = None if real_cast is None else np.array(
                [[self._index_of(real_cast[0]), self._index_of(real_cast[1])]], dtype=np.int32)
            if len(self._by_bytes) >= 4096:  # counters may be unbounded
                self._by_bytes.clear()
            found = self._by_bytes[key] = (real_index, cf)
        if len(self._by_id) >= 1024:  # rows from other processes are new arrays each step
            self._by_id.clear()
        self._by_id[id(pair)] = (pair, real, found)
        return found

    # ------------------------------------------------------------------ writing

    def no_timeouts(self, n: int) -> np.ndarray:
        """``n`` zeros (read-only) to pass as :meth:`add`'s ``timeout`` when no real
        transition timed out (its done flags are then stored as they are).
        """
        zeros = self._no_timeouts.get(n)
        if zeros is None:
            zeros = self._no_timeouts[n] = np.zeros(n, dtype=np.float32)
            zeros.flags.writeable = False
        return zeros

    def step_plan(self, every: list) -> tuple | None:
        """The plan (see :meth:`_plan`) of a step whose envs' rows are ``every``, if one is
        held for the very arrays of their batches, else ``None``.

        Keyed by the identities of each env's ``machine_pair`` and ``real_pair`` (a
        cross-product in this process hands out its cached ones); the entry keeps those
        arrays alive, so that their ids are not reused while it is held.
        """
        try:
            key = tuple([id(r.machine_pair) for r in every] + [id(r.real_pair) for r in every])
        except AttributeError:  # an env gave no rows: add() says what is wrong
            return None
        entry = self._step_plans.get(key)
        return None if entry is None else entry[0]

    def add(self, pos: int, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray,
            reward: np.ndarray, done: np.ndarray, timeout: np.ndarray,
            every: list, plan: tuple | None = None) -> tuple[int, int]:
        """Store one vectorised step from row slot ``pos`` on; returns the next slot and the
        number of rows the step had.

        ``obs``, ``next_obs``, ``action``, ``reward``, ``done``, ``timeout``: the ``n`` real
        transitions; ``every``: each env's :class:`~crm.crossproduct.CounterfactualRows`
        (factored); ``plan``: :meth:`step_plan`'s answer for ``every``, when already asked.
        The rows go in the order of a full-row buffer: the ``n`` real rows, then each env's
        counterfactual rows.
        """
        n = len(reward)
        if plan is None:
            plan = self.step_plan(every)
        if plan is not None:
            return self._add_planned(plan, pos, obs, next_obs, action, reward, done, timeout,
                                     every)
        found = [self._indices(r) for r in every]
        plan = self._plans.get(tuple([id(f) for f in found]))
        if plan is None:
            plan = self._plan(found, n)
        if plan is not None:
            if len(self._step_plans) >= 1024:  # rows from other processes: new arrays
                self._step_plans.clear()
            key = tuple([id(r.machine_pair) for r in every] + [id(r.real_pair) for r in every])
            self._step_plans[key] = (plan, [(r.machine_pair, r.real_pair) for r in every])
            return self._add_planned(plan, pos, obs, next_obs, action, reward, done, timeout,
                                     every)
        g = self.ground_width
        given = [f[0] for f in found]
        real: list[np.ndarray]
        if any(x is None for x in given):  # rows that do not say: read the observations
            m_obs = np.ascontiguousarray(obs[:, g:], dtype=self.obs_dtype)
            m_next = np.ascontiguousarray(next_obs[:, g:], dtype=self.obs_dtype)
            real = [np.array([[self._index_of(m_obs[i]), self._index_of(m_next[i])]],
                             dtype=np.int32) for i in range(n)]
        else:
            real = [x for x in given if x is not None]
        conf = real + [f[1] for f in found]
        counts = tuple(len(f[1]) for f in found)
        offsets = self._offsets.get(counts)
        if offsets is None:  # 2 * (serial - base) + is_real, row by row
            serials = np.concatenate([np.arange(n), np.repeat(np.arange(n), counts)])
            is_real = np.arange(len(serials)) < n
            offsets = self._offsets[counts] = (2 * serials + is_real).astype(np.int64)
        real_done = done * (1.0 - timeout)  # what sampling uses: a time-out is no terminal
        rewards = [reward, *(r.rewards for r in every)]
        dones = [real_done, *(r.dones for r in every)]
        base = self.serial
        total = len(offsets)
        r = self.capacity
        end = pos + total
        if end <= r:  # the usual case: written in place
            np.concatenate(conf, out=self.row_conf[pos:end])
            np.concatenate(rewards, out=self.row_reward[pos:end], casting="same_kind")
            np.concatenate(dones, out=self.row_done[pos:end], casting="same_kind")
            np.add(offsets, 2 * base, out=self.row_key[pos:end])
        else:
            end = self._write_wrapped(pos, (np.concatenate(conf), np.concatenate(rewards),
                                            np.concatenate(dones), offsets + 2 * base))
        self._write_ground(base, end % r, end >= r, obs[:, :g], next_obs[:, :g], action,
                           done, timeout)
        self.serial = base + n
        return end % r, len(offsets)

    def _plan(self, found: list, n: int) -> tuple | None:
        """What the rows of a step whose envs' rows have column indices ``found`` share:
        ``(column indices of every row, row keys less the step's base, rows, found)``,
        cached by the identities of ``found``'s entries (kept alive by the plan, so that
        their ids are not reused while it is held). ``None`` when a real row's columns are
        not given (they are read from the observations).
        """
        if any(f[0] is None for f in found):
            return None
        conf = np.concatenate([f[0] for f in found] + [f[1] for f in found])
        counts = [len(f[1]) for f in found]
        serials = np.concatenate([np.arange(n), np.repeat(np.arange(n), counts)])
        offsets = (2 * serials + (np.arange(len(serials)) < n)).astype(np.int64)
        for array in (conf, offsets):
            array.flags.writeable = False
        plan = (conf, offsets, len(offsets), found)
        if len(self._plans) >= 4096:  # counters may be unbounded
            self._plans.clear()
        self._plans[tuple([id(f) for f in found])] = plan
        return plan

    def _add_planned(self, plan: tuple, pos: int, obs: np.ndarray, next_obs: np.ndarray,
                     action: np.ndarray, reward: np.ndarray, done: np.ndarray,
                     timeout: np.ndarray, every: list) -> tuple[int, int]:
        """:meth:`add` with the rows' column indices and keys from a plan (see :meth:`_plan`)."""
        conf, offsets, total, _ = plan
        n = len(reward)
        base = self.serial
        r = self.capacity
        end = pos + total
        # done, and for a real row not a time-out: what sampling uses
        real_done = (done if timeout is self._no_timeouts.get(n)
                     else np.multiply(done, np.subtract(1.0, timeout, dtype=np.float32)))
        if end <= r:  # the usual case: written in place
            self.row_conf[pos:end] = conf
            np.add(offsets, 2 * base, out=self.row_key[pos:end])
            row_done = self.row_done[pos:end]
            row_done[:n] = real_done
            np.concatenate([r.dones for r in every], out=row_done[n:], casting="same_kind")
            np.concatenate([reward, *[r.rewards for r in every]],
                           out=self.row_reward[pos:end], casting="same_kind")
        else:
            end = self._write_wrapped(pos, (
                conf, np.concatenate([reward, *[r.rewards for r in every]]),
                np.concatenate([real_done, *[r.dones for r in every]]), offsets + 2 * base))
        g = self.ground_width
        self._write_ground(base, end % r, end >= r, obs[:, :g], next_obs[:, :g], action,
                           done, timeout)
        self.serial = base + n
        return end % r, len(offsets)

    def _write_wrapped(self, pos: int, columns: tuple[np.ndarray, ...]) -> int:
        """Write rows' ``(configuration, reward, done, key)`` columns that pass the end of the
        ring, from slot ``pos`` on, keeping the newest ``capacity`` rows when there are more
        (as SB3's arrays would); returns the unwrapped end slot.
        """
        r = self.capacity
        if len(columns[0]) > r:
            columns = tuple(x[-r:] for x in columns)
        end = pos + len(columns[0])
        slots = np.arange(pos, end) % r
        targets: tuple[np.ndarray, ...] = (self.row_conf, self.row_reward, self.row_done,
                                           self.row_key)
        for target, values in zip(targets, columns, strict=True):
            target[slots] = values
        return end

    def _write_ground(self, base: int, next_pos: int, full: bool, ground: np.ndarray,
                      next_ground: np.ndarray, action: np.ndarray, done: np.ndarray,
                      timeout: np.ndarray) -> None:
        n = len(ground)
        # the oldest row still held after this step; the rows of its step (and of the later
        # ones) refer to ground transitions from that step's first on, which is at most n - 1
        # before the row's own (a step's rows are its n real rows, then each env's rows)
        oldest = int(self.row_key[next_pos if full or self._wrapped else 0] >> 1)
        oldest = max(0, oldest - (n - 1))
        span = base + n - oldest
        if span > self.ground_capacity:
            self._grow(max(self.ground_capacity + self.ground_capacity // 4, span), oldest, base)
        t = self.ground_capacity
        start = base % t
        if start + n <= t:
            self.ground_obs[start:start + n] = ground
            self.ground_next_obs[start:start + n] = next_ground
            self.ground_actions[start:start + n] = action
            self.ground_flags[start:start + n, 0] = done
            self.ground_flags[start:start + n, 1] = timeout
        else:
            slots = (base + np.arange(n)) % t
            self.ground_obs[slots] = ground
            self.ground_next_obs[slots] = next_ground
            self.ground_actions[slots] = action
            self.ground_flags[slots, 0] = done
            self.ground_flags[slots, 1] = timeout
        if full:
            self._wrapped = True

    _wrapped = False  #: whether the row ring has been filled once

    def _grow(self, size: int, oldest: int, base: int) -> None:
        """Widen the ground ring to ``size`` keeping the transitions ``oldest..base-1``."""
        size = int(size)  # at most capacity + n - 1: every row held refers to one of them
        live = np.arange(oldest, base, dtype=np.int64)
        old_slots, new_slots = live % self.ground_capacity, live % size
        for name in ("ground_obs", "ground_next_obs", "ground_actions", "ground_flags"):
            old = getattr(self, name)
            new = np.zeros((size, *old.shape[1:]), dtype=old.dtype)
            new[new_slots] = old[old_slots]
            setattr(self, name, new)
        self.ground_capacity = size

    # ------------------------------------------------------------------ reading

    def rows(self, index: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(obs, next_obs, actions, rewards, dones)`` of the rows ``index``, ``dones`` as
        SB3 samples them (a real row's time-out is no terminal). Every array is new and
        C-contiguous (the caller may keep it, or wrap it in a tensor without a copy).
        """
        slots = self.row_key.take(index)
        slots >>= 1
        slots %= self.ground_capacity
        machine = self.columns.take(self.row_conf.take(index, axis=0), axis=0)  # (rows, 2, m)
        obs = np.concatenate((self.ground_obs.take(slots, axis=0), machine[:, 0]), axis=1)
        next_obs = np.concatenate((self.ground_next_obs.take(slots, axis=0), machine[:, 1]),
                                  axis=1)
        return (obs, next_obs, self.ground_actions.take(slots, axis=0),
                self.row_reward.take(index), self.row_done.take(index))

    def raw_flags(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(dones, timeouts)`` of the rows ``index`` as SB3 stores them."""
        key = self.row_key[index]
        slots = (key >> 1) % self.ground_capacity
        real = (key & 1).astype(bool)
        dones = np.where(real, self.ground_flags[slots, 0], self.row_done[index])
        timeouts = np.where(real, self.ground_flags[slots, 1], 0.0).astype(np.float32)
        return dones.astype(np.float32), timeouts

    def nbytes(self) -> int:
        """Bytes of the arrays held."""
        return sum(int(a.nbytes) for a in (
            self.row_key, self.row_conf, self.row_reward, self.row_done, self.ground_obs,
            self.ground_next_obs, self.ground_actions, self.ground_flags, self.columns))
