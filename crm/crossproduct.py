"""The cross-product of a ground environment and a machine, as a Gymnasium env.

>>> import gymnasium as gym
>>> from enum import Enum, auto
>>> from crm.automaton import RewardMachine
>>> from crm.label import LabellingFunction
>>> class Ev(Enum):
...     RIGHT_EDGE = auto()
>>> class EdgeLF(LabellingFunction):
...     @event
...     def at_edge(self, s, a, s_prime) -> Ev | None:
...         return Ev.RIGHT_EDGE if s_prime == 15 else None
>>> rm = RewardMachine(
...     state_transitions={0: {"RIGHT_EDGE": -1, "NOT RIGHT_EDGE": 0}},
...     reward_transitions={0: {"RIGHT_EDGE": 1.0, "NOT RIGHT_EDGE": 0.0}},
... )
>>> env = CrossProduct(gym.make("FrozenLake-v1"), rm, EdgeLF(), max_steps=100)
>>> obs, info = env.reset(seed=0)
>>> obs.shape, info["machine_state"]          # 16 one-hot cells + 2 machine states
((18,), 0)
>>> cf = env.generate_counterfactual_experience(0, 1, 4)
>>> len(cf[0])                                 # one row per non-terminal machine state
1
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Callable, Sequence
from inspect import getattr_static
from types import FunctionType, MethodType
from typing import Any, ClassVar, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crm._cache import ByteCache
from crm._spaces import Membership
from crm.automaton.checks import counter_tuple, is_int
from crm.automaton.machine import Machine
from crm.errors import (
    ArgumentTypeError,
    CounterError,
    CRMError,
    LabellingError,
    MachineDefinitionError,
    ObservationError,
)
from crm.label import LabellingFunction, check_vocabulary, vocabulary


class CounterfactualInfo(Sequence):
    """Per-row info of a counterfactual batch, made on demand from arrays.

    ``infos[i]`` is a dict with the keys below; the arrays themselves are attributes.

    Attributes:
        machine_state: the state id of each row's configuration.
        counters: the counters of each row's configuration, shape ``(N, n_counters)``.
        next_machine_state: the state id each row moves to.
        next_counters: the counters each row moves to.

    Example:
        The last element of :meth:`CrossProduct.generate_counterfactual_experience`:

        >>> import gymnasium as gym
        >>> from enum import Enum
        >>> from crm.automaton import RewardMachine
        >>> class Ev(Enum):
        ...     RIGHT = 1
        >>> def moved_right(s, a, s_prime):     # a plain callable as labelling function
        ...     return {Ev.RIGHT} if s_prime == s + 1 else set()
        >>> rm = RewardMachine(          # reward for the second step to the right
        ...     state_transitions={0: {"RIGHT": 1, "TRUE": 0}, 1: {"RIGHT": -1, "TRUE": 1}},
        ...     reward_transitions={0: {"RIGHT": 0, "TRUE": 0}, 1: {"RIGHT": 1, "TRUE": 0}},
        ... )
        >>> env = CrossProduct(gym.make("FrozenLake-v1", is_slippery=False), rm, moved_right)
        >>> *_, infos = env.generate_counterfactual_experience(0, 2, 1)   # cell 0 -> 1
        >>> len(infos), infos[1]
        (2, {'machine_state': 1, 'counters': (), 'next_machine_state': -1, 'next_counters': ()})
        >>> infos.next_machine_state         # the arrays, without building dicts
        array([ 1, -1])
    """

    def __init__(self, states, u, c, next_u, next_c):
        self._states = states
        self.machine_state = np.asarray(states)[u] if len(u) else np.zeros(0, dtype=np.int64)
        self.counters = c
        self.next_machine_state = (
            np.asarray(states)[next_u] if len(next_u) else np.zeros(0, dtype=np.int64)
        )
        self.next_counters = next_c

    def __len__(self) -> int:
        return len(self.machine_state)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return {
            "machine_state": int(self.machine_state[i]),
            "counters": tuple(int(v) for v in self.counters[i]),
            "next_machine_state": int(self.next_machine_state[i]),
            "next_counters": tuple(int(v) for v in self.next_counters[i]),
        }


class CounterfactualRows:
    """The counterfactual rows of one step, as put in ``info["counterfactual"]``.

    One row per configuration other than the real one; ``dones`` is machine termination or
    ground termination (a time limit is not a terminal). Actions are the step's own. The
    arrays are read-only (copy them to change them); ``rewards`` and ``dones`` may be shared
    with other steps' rows where they do not vary.

    A cross-product makes the rows from its cached batch and the step's two ground
    observations, and builds ``obs`` and ``next_obs`` only when they are first read: the
    counterfactual replay buffer writes the batch's machine columns and the ground
    observations straight into its storage. Until then the rows refer to the ground
    observations the ground env returned (as Gymnasium asks, an env returns new arrays
    each step).

    Attributes:
        obs: the observations, one row per configuration.
        next_obs: the next observations.
        rewards: the machine's rewards.
        dones: whether each row's transition is terminal.

    Example:
        >>> import gymnasium as gym
        >>> from enum import Enum
        >>> from crm.automaton import RewardMachine
        >>> class Ev(Enum):
        ...     RIGHT = 1
        >>> def moved_right(s, a, s_prime):     # a plain callable as labelling function
        ...     return {Ev.RIGHT} if s_prime == s + 1 else set()
        >>> rm = RewardMachine(          # reward for the second step to the right
        ...     state_transitions={0: {"RIGHT": 1, "TRUE": 0}, 1: {"RIGHT": -1, "TRUE": 1}},
        ...     reward_transitions={0: {"RIGHT": 0, "TRUE": 0}, 1: {"RIGHT": 1, "TRUE": 0}},
        ... )
        >>> env = CrossProduct(gym.make("FrozenLake-v1", is_slippery=False), rm, moved_right)
        >>> env.set_counterfactual_info()
        >>> _ = env.reset(seed=0)
        >>> *_, info = env.step(2)          # really in state 0; the row is for state 1
        >>> rows = info["counterfactual"]
        >>> rows.rewards, rows.dones
        (array([1.]), array([ True]))
        >>> env.decode_obs(rows.obs[0])[1], env.decode_obs(rows.next_obs[0])[1]
        (1, -1)
    """

    __slots__ = ("_obs", "_next_obs", "rewards", "dones", "ground", "machine_pair", "real_pair")

    def __init__(self, obs: np.ndarray, next_obs: np.ndarray, rewards: np.ndarray,
                 dones: np.ndarray) -> None:
        self._obs: np.ndarray | None = obs
        self._next_obs: np.ndarray | None = next_obs
        self.rewards, self.dones = rewards, dones
        #: ``(ground_obs, next_ground_obs)``, flat, and the batch's machine columns of
        #: ``obs`` and ``next_obs``, ``(2, N, machine width)``: the factored form of the rows
        #: (``None`` for rows given as full arrays)
        self.ground: tuple[np.ndarray, np.ndarray] | None = None
        self.machine_pair: np.ndarray | None = None
        #: ``(2, machine width)``: the machine columns of the step's own observation and next
        #: observation (the real configuration's), when known
        self.real_pair: np.ndarray | None = None

    @classmethod
    def of_batch(cls, ground: np.ndarray, next_ground: np.ndarray, machine_pair: np.ndarray,
                 rewards: np.ndarray, dones: np.ndarray,
                 real_pair: np.ndarray | None = None) -> CounterfactualRows:
        """Rows whose observations are the ground observation, then ``machine_pair[0]``
        (``next_obs``: the next ground observation, then ``machine_pair[1]``).
        """
        rows = cls.__new__(cls)
        rows._obs = rows._next_obs = None
        rows.rewards, rows.dones = rewards, dones
        rows.ground, rows.machine_pair = (ground, next_ground), machine_pair
        rows.real_pair = real_pair
        return rows

    def _pair(self) -> np.ndarray:
        """A new ``(2, N, width)`` array of ``obs`` and ``next_obs`` from the batch columns."""
        assert self.ground is not None and self.machine_pair is not None
        ground, next_ground = self.ground
        g = len(ground)
        _, n, m = self.machine_pair.shape
        pair = np.empty((2, n, g + m), dtype=np.float32)
        pair[:, :, g:] = self.machine_pair
        pair[0, :, :g] = ground
        pair[1, :, :g] = next_ground
        return pair

    def _own_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """New, writable ``(obs, next_obs, rewards, dones)`` for a caller to keep."""
        if self._obs is None:
            obs, next_obs = self._pair()
        else:
            assert self._next_obs is not None
            obs, next_obs = self._obs.copy(), self._next_obs.copy()
        return obs, next_obs, self.rewards.copy(), self.dones.copy()

    def _build(self) -> None:
        pair = self._pair()
        pair.flags.writeable = False  # and so are the two views taken from it
        self._obs, self._next_obs = pair  # ground and machine_pair stay: the factored form

    @property
    def obs(self) -> np.ndarray:
        """The observations, one row per configuration (built on first read)."""
        if self._obs is None:
            self._build()
        assert self._obs is not None
        return self._obs

    @property
    def next_obs(self) -> np.ndarray:
        """The next observations (built on first read)."""
        if self._next_obs is None:
            self._build()
        assert self._next_obs is not None
        return self._next_obs

    def __len__(self) -> int:
        """The number of rows."""
        return len(self.rewards)

    def __iter__(self):
        """``obs, next_obs, rewards, dones = rows``."""
        return iter((self.obs, self.next_obs, self.rewards, self.dones))

    def __repr__(self) -> str:
        return f"CounterfactualRows({len(self)} rows)"

    def _replace(self, **fields: np.ndarray) -> CounterfactualRows:
        """A copy with some of ``obs``, ``next_obs``, ``rewards``, ``dones`` replaced."""
        unknown = set(fields) - {"obs", "next_obs", "rewards", "dones"}
        if unknown:
            raise ArgumentTypeError(f"CounterfactualRows has no field(s) {sorted(unknown)}")
        if "obs" in fields or "next_obs" in fields or self.ground is None:
            return CounterfactualRows(fields.get("obs", self.obs),
                                      fields.get("next_obs", self.next_obs),
                                      fields.get("rewards", self.rewards),
                                      fields.get("dones", self.dones))
        assert self.machine_pair is not None
        return CounterfactualRows.of_batch(*self.ground, self.machine_pair,
                                           fields.get("rewards", self.rewards),
                                           fields.get("dones", self.dones), self.real_pair)

    def __getstate__(self):  # to another process (a SubprocVecEnv worker's step)
        if self.ground is not None:  # the factored form: smaller, and what the buffer stores
            return (None, None, self.rewards, self.dones, self.ground, self.machine_pair,
                    self.real_pair)
        return (self._obs, self._next_obs, self.rewards, self.dones, None, None, None)

    def __setstate__(self, state) -> None:
        (self._obs, self._next_obs, self.rewards, self.dones, self.ground,
         self.machine_pair, self.real_pair) = state

    def __deepcopy__(self, memo: dict) -> CounterfactualRows:
        # read-only arrays: SB3's DummyVecEnv deep-copies every info, and copying the rows
        # would cost as much as computing them
        return self


class _Batch(NamedTuple):
    """Everything of a counterfactual batch that depends only on the label (and, for the rows
    of ``info["counterfactual"]``, on the real configuration left out), cached by the env.

    Read by field name only; the arrays are read-only (they are shared by every later batch of
    the same label).
    """

    u_idx: np.ndarray  #: state index of each row's configuration
    c: np.ndarray  #: its counters, ``(N, n_counters)``
    next_u: np.ndarray  #: the state index each row moves to
    next_c: np.ndarray  #: and its counters
    #: ``(2, N, machine width)``: the machine columns (one-hot state, counters) of each row's
    #: observation, then of its next observation
    machine_pair: np.ndarray
    rewards: np.ndarray  #: constant rewards (0 where a callable pays)
    fns: list[tuple[int, np.ndarray]]  #: (edge with a reward callable, the rows it pays)
    dones: np.ndarray  #: machine termination
    all_done: np.ndarray  #: every row terminal (a ground termination), shared
    infos: CounterfactualInfo | None  #: the rows' configurations (``None`` for step rows)
    #: step rows: ``(2, machine width)``, the machine columns of the real configuration's
    #: observation and next observation (``None`` for counterfactual batches)
    real_pair: np.ndarray | None = None
    #: ``fns`` as (edge, the rows it pays, a list), and the ``struct`` format that packs a
    #: step's rewards as float64s (``None``: the rewards are made by indexing the array)
    fn_rows: tuple[tuple[int, list[int]], ...] = ()
    pack: str | None = None

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The per-row arrays (every field but ``fns`` and ``infos``)."""
        return (self.u_idx, self.c, self.next_u, self.next_c, self.machine_pair, self.rewards,
                self.dones, self.all_done)


_ndarray = np.ndarray
_NO_EVENTS: frozenset = frozenset()


def _same(x: Any, y: Any) -> bool:
    """Whether two observations or actions are equal (cheaply, for small arrays)."""
    if x is y:
        return True
    if isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
        if x.shape != y.shape:
            return False
        if x.dtype == y.dtype:
            return x.tobytes() == y.tobytes()
    try:
        return bool(np.array_equal(x, y))
    except Exception:
        return False


class CrossProduct(gym.Env):
    """Ground env × machine: observations carry the machine configuration, rewards come
    from the machine.

    The default observation is ``flatten(ground obs) ⊕ one-hot(machine state) ⊕ counters``
    as float32, in a ``Box`` built from the ground observation space. Override
    ``_get_obs(ground_obs, u, c)`` and ``_to_ground_obs(obs)`` (and ``observation_space``) to
    change the encoding.

    Args:
        ground_env: any Gymnasium env.
        machine: a :class:`~crm.automaton.RewardMachine` or
            :class:`~crm.automaton.CountingRewardMachine`.
        lf: a :class:`~crm.label.LabellingFunction`, or any callable ``(s, a, s') -> set``
            of enum members. It runs exactly once per step.
        max_steps: truncate episodes after this many steps (``None``: never).

    Raises:
        TypeError: an argument has the wrong type.
        UnknownEventError: a formula names an event the labelling function cannot emit.

    Example:
        On a 4x4 FrozenLake, the machine pays for the second move to the right; the ground
        env's own reward is kept in the info:

        >>> import gymnasium as gym
        >>> from enum import Enum
        >>> from crm.automaton import RewardMachine
        >>> class Ev(Enum):
        ...     RIGHT = 1
        >>> def moved_right(s, a, s_prime):     # a plain callable as labelling function
        ...     return {Ev.RIGHT} if s_prime == s + 1 else set()
        >>> rm = RewardMachine(          # reward for the second step to the right
        ...     state_transitions={0: {"RIGHT": 1, "TRUE": 0}, 1: {"RIGHT": -1, "TRUE": 1}},
        ...     reward_transitions={0: {"RIGHT": 0, "TRUE": 0}, 1: {"RIGHT": 1, "TRUE": 0}},
        ... )
        >>> env = CrossProduct(gym.make("FrozenLake-v1", is_slippery=False), rm, moved_right)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape                        # 16 one-hot cells + 3 one-hot machine states
        (19,)
        >>> obs, reward, terminated, truncated, info = env.step(2)    # move right
        >>> reward, terminated, info["machine_state"]
        (0.0, False, 1)
        >>> obs, reward, terminated, truncated, info = env.step(2)
        >>> reward, terminated, info["machine_state"], info["ground_reward"]
        (1.0, True, -1, 0)
        >>> env.decode_obs(obs)             # (ground obs, machine state, counters)
        (np.int64(2), -1, ())
    """

    def __init__(
        self,
        ground_env: gym.Env,
        machine: Machine,
        lf: Callable[[Any, Any, Any], set],
        max_steps: int | None = None,
    ) -> None:
        if not (hasattr(ground_env, "reset") and hasattr(ground_env, "step")
                and hasattr(ground_env, "observation_space")):
            raise ArgumentTypeError(
                f"ground_env must be a gymnasium.Env, got {type(ground_env).__name__}"
            )
        if not isinstance(machine, Machine):
            raise ArgumentTypeError(
                "machine must be a RewardMachine or CountingRewardMachine instance, got "
                f"{type(machine).__name__}" + (" (did you pass the class? call it)"
                                                if isinstance(machine, type) else "")
            )
        if isinstance(lf, type) or not callable(lf):
            raise ArgumentTypeError(
                f"lf must be a LabellingFunction instance or a callable (s, a, s') -> set, "
                f"got {lf.__name__ if isinstance(lf, type) else type(lf).__name__}"
                + (" (did you pass the class? call it)" if isinstance(lf, type) else "")
            )
        if (isinstance(lf, LabellingFunction) and not lf.detector_names
                and type(lf).__call__ is LabellingFunction.__call__):
            raise LabellingError(
                f"{type(lf).__name__} has no detectors, so it would never emit an event: "
                "decorate its detector methods with @event (from crm.label import event)"
            )
        if max_steps is not None and not (
            is_int(max_steps)
            and max_steps >= 1
        ):
            raise CRMError(f"max_steps must be a positive integer or None, got {max_steps!r}")

        self.ground_env = ground_env
        self.machine = machine
        self.lf = lf
        self.max_steps = None if max_steps is None else int(max_steps)  # sets _limit

        enum_cls = vocabulary(lf)
        if enum_cls is not None:
            self._check_vocabulary(enum_cls)
        #: compiles what the labelling function returns into the machine's label bits
        self._encode = machine.label_encoder.for_labelling_function(
            enum_cls, on_new_enum=self._check_vocabulary)

        ground_space = ground_env.observation_space
        self._ground_space = ground_space
        self._box_ground = isinstance(ground_space, spaces.Box)
        try:
            flat = spaces.flatten_space(ground_space)
        except NotImplementedError as err:
            raise ObservationError(
                f"cannot flatten a {type(ground_space).__name__} observation space; override "
                "_get_obs, _to_ground_obs and observation_space"
            ) from err
        self._n_ground = int(np.prod(flat.shape or ()))
        self._n_states = len(machine.states)
        self._n_counters = machine.n_counters
        self._eye = np.eye(self._n_states, dtype=np.float32)
        self._custom_obs = type(self)._get_obs is not CrossProduct._get_obs
        if "observation_space" not in vars(self) and not any(
            "observation_space" in vars(k) for k in type(self).__mro__[:-1]
            if k not in (CrossProduct, gym.Env)
        ):
            if self._custom_obs:
                self.observation_space = self._infer_custom_space()
            else:
                assert isinstance(flat, spaces.Box)  # flatten_space of a flattenable space
                low = np.concatenate(
                    [flat.low.astype(np.float32), np.zeros(self._n_states + self._n_counters)]
                )
                high = np.concatenate(
                    [flat.high.astype(np.float32), np.ones(self._n_states),
                     np.full(self._n_counters, np.finfo(np.float32).max)]
                )
                self.observation_space = spaces.Box(low.astype(np.float32),
                                                    high.astype(np.float32), dtype=np.float32)
        self.action_space = ground_env.action_space
        # membership tests of generate_counterfactual_experience's inputs, compiled once
        self._in_ground = Membership(ground_space)
        self._in_actions = Membership(self.action_space)
        self.metadata = dict(getattr(ground_env, "metadata", {}))
        self.render_mode = getattr(ground_env, "render_mode", None)

        self._cf: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

        self._ground_obs: Any = None
        #: the table of recorded steps of the current configuration (see _record)
        self._here: dict[bytes, tuple] | None = None
        self._last: tuple | None = None
        self.u = machine.u_0
        self.c = tuple(machine.c_0)
        self._n_live = len(machine.nonterminal_states)
        self.steps = 0
        self._shaping: Any = None
        self.counterfactual_info = False  # sets _plain
        self._state_ids = np.asarray(machine.states, dtype=np.int64)
        self._obs_tails: dict[tuple[int, tuple[int, ...]], np.ndarray] = {}
        # counterfactual batches by label, and by (label, real state index, counters)
        self._cf_cache = ByteCache(self.counterfactual_cache_bytes)
        #: machine steps by (state index, counters, label); see _move
        self._moves: dict[tuple, tuple] = {}
        #: whole steps of small array observations, one table per configuration (state
        #: index, counters) by the bytes of the observation reached; see _record
        self._tables: dict[tuple[int, tuple[int, ...]], dict[bytes, tuple]] = {}
        self._n_records = 0
        self._records_cleared = 0
        self._n_made = 0  #: steps recorded (misses of the tables)
        self._steps_done = 0  #: steps of the episodes before the current one
        #: reset observations by (state index, counters, ground observation bytes)
        self._starts: dict[tuple, np.ndarray] = {}
        self._cached_obs = (self._box_ground and not self._custom_obs
                            and self._n_ground <= self._SMALL_OBS)
        self._obs_dtype = ground_space.dtype
        self._ground_shape = ground_space.shape
        #: gymnasium's own (strict) test of the ground env's reset observation, compiled
        self._reset_check = Membership(ground_space, strict=True)

    _MAX_MOVES: ClassVar[int] = 1 << 16
    _MAX_RECORDS: ClassVar[int] = 1 << 14
    _SMALL_OBS: ClassVar[int] = 256
    #: after this many recorded steps, recording stops if they were most of the steps
    _CHECK_AFTER: ClassVar[int] = 4096

    @property
    def lf(self) -> Callable[[Any, Any, Any], set]:
        """The labelling function (a :class:`~crm.label.LabellingFunction` or a callable)."""
        return self._lf

    @lf.setter
    def lf(self, lf: Callable[[Any, Any, Any], set]) -> None:
        self._lf = lf
        # what step calls: an instance's own __call__, bound once (calling the instance
        # looks the method up on every call), or the callable itself
        call = getattr_static(type(lf), "__call__", None)
        self._label = MethodType(call, lf) if isinstance(call, FunctionType) else lf

    @property
    def max_steps(self) -> int | None:
        """The episode time limit (``None``: none)."""
        return self._max_steps

    @max_steps.setter
    def max_steps(self, value: int | None) -> None:
        self._max_steps = value
        self._limit = float("inf") if value is None else value

    @property
    def reward_shaping(self) -> Any:
        """The installed potential-based shaping (see :meth:`set_reward_shaping`), or None."""
        return self._shaping

    @reward_shaping.setter
    def reward_shaping(self, shaping: Any) -> None:
        self._shaping = shaping
        self._plain = shaping is None and not self._counterfactual_info

    @property
    def counterfactual_info(self) -> bool:
        """Whether each step puts its counterfactual rows in ``info["counterfactual"]``."""
        return self._counterfactual_info

    @counterfactual_info.setter
    def counterfactual_info(self, enabled: bool) -> None:
        self._counterfactual_info = enabled
        self._plain = self._shaping is None and not enabled

    #: bytes of counterfactual batches an env keeps cached (per label and real
    #: configuration); beyond it the oldest are dropped and recomputed when needed.
    counterfactual_cache_bytes: ClassVar[int] = 64 * 2**20

    @property
    def u(self) -> int:
        """The current machine state (an id of ``machine.states``).

        Setting it to an id the machine does not have raises
        :class:`~crm.errors.MachineDefinitionError`.
        """
        return self._u

    @u.setter
    def u(self, value: int) -> None:
        try:
            ui = self.machine.index.get(value)
        except TypeError:  # unhashable
            ui = None
        if ui is None or isinstance(value, bool):
            raise MachineDefinitionError(
                f"unknown machine state {value!r}; the states of {type(self.machine).__name__} "
                f"are {self.machine.states}"
            )
        self._ui = ui
        self._u = self.machine.states[ui]
        self._here = None  # the configuration's table of steps is looked up again

    @property
    def c(self) -> tuple[int, ...]:
        """The current counters (``()`` for a reward machine).

        Setting them checks their number and that they are non-negative integers
        (:class:`~crm.errors.CounterError` otherwise).
        """
        return self._c

    @c.setter
    def c(self, value: Sequence[int]) -> None:
        c = counter_tuple(value, "the counters")
        if len(c) != self.machine.n_counters:
            raise CounterError(
                f"{len(c)} counter value(s) given, the machine has {self.machine.n_counters} "
                "counter(s)"
            )
        self._c = c
        self._here = None

    # ------------------------------------------------------------------ vocabulary

    def _check_vocabulary(self, enum_cls: type[enum.Enum]) -> None:
        """The labelling function's events must be writable and cover the formulas' events."""
        check_vocabulary(enum_cls, type(self.lf).__name__)
        self.machine.check_events([m.name for m in enum_cls])

    # ------------------------------------------------------------------ observations

    def _flatten(self, ground_obs: Any) -> np.ndarray:
        """The ground observation as a 1-D array (any dtype; callers cast once)."""
        if self._box_ground:
            if not isinstance(ground_obs, np.ndarray):
                ground_obs = np.asarray(ground_obs)
            return ground_obs if ground_obs.ndim == 1 else ground_obs.reshape(-1)
        return np.asarray(spaces.flatten(self._ground_space, ground_obs))

    def _get_obs(self, ground_obs: Any, u: int, c: tuple[int, ...]) -> np.ndarray:
        """Encode a ground observation and a machine configuration as one observation."""
        tail = self._obs_tails.get((u, c))
        if tail is None:
            if len(self._obs_tails) > 4096:  # counters may be unbounded: keep the cache small
                self._obs_tails.clear()
            tail = np.concatenate([self._eye[self.machine.index[u]],
                                   np.asarray(c, dtype=np.float32)])
            self._obs_tails[(u, tuple(c))] = tail
        return np.concatenate((self._flatten(ground_obs), tail), dtype=np.float32)

    def _to_ground_obs(self, obs: np.ndarray) -> Any:
        """Invert the default encoding: the ground observation inside ``obs``."""
        obs = np.asarray(obs)
        expected = self._n_ground + self._n_states + self._n_counters
        if obs.shape != (expected,):
            raise ObservationError(
                f"expected a cross-product observation of shape ({expected},), got shape "
                f"{obs.shape}"
            )
        flat = obs[: self._n_ground]
        if self._box_ground:
            return flat.reshape(self._ground_space.shape).astype(self._ground_space.dtype)
        return spaces.unflatten(self._ground_space, flat)

    def to_ground_obs(self, obs: np.ndarray) -> Any:
        """Public name of :meth:`_to_ground_obs` (the published library's spelling)."""
        return self._to_ground_obs(obs)

    def decode_obs(self, obs: np.ndarray) -> tuple[Any, int, tuple[int, ...]]:
        """``(ground obs, machine state, counters)`` of a default-encoded observation."""
        ground = self._to_ground_obs(obs)
        part = np.asarray(obs)[self._n_ground:]
        u = self.machine.states[int(np.argmax(part[: self._n_states]))]
        c = tuple(int(round(float(v))) for v in part[self._n_states:])
        return ground, u, c

    def _infer_custom_space(self) -> spaces.Box:
        sample = self.ground_env.observation_space.sample()
        obs = np.asarray(self._get_obs(sample, self.machine.u_0, tuple(self.machine.c_0)))
        return spaces.Box(-np.inf, np.inf, shape=obs.shape, dtype=np.float32)

    # ------------------------------------------------------------------ Env API

    def __class_getitem__(cls, params: Any) -> type:
        # the published class was generic in four type parameters; accept and ignore them
        return cls

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(ground_env={self.ground_env}, "
                f"machine={type(self.machine).__name__}, lf={type(self.lf).__name__}, "
                f"max_steps={self.max_steps})")

    __str__ = __repr__  # gymnasium.Env's __str__ would hide it behind "<CrossProduct instance>"

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the ground env (``seed`` and ``options`` are passed on) and the machine.

        The initial observation's events are not fed to the machine.

        Returns:
            ``(obs, info)``: ``info`` is the ground info plus ``events`` (empty),
            ``machine_state`` (``u_0``) and ``counters`` (``c_0``).
        """
        super().reset(seed=seed)
        ground_obs, info = self.ground_env.reset(seed=seed, options=options)
        machine = self.machine  # u_0 and c_0 are read at every reset (they may be properties)
        u, c = machine.u_0, tuple(machine.c_0)
        ui = machine.index[u]
        obs: np.ndarray | None = None
        here: dict[bytes, tuple] | None = None
        if (self._cached_obs and type(ground_obs) is _ndarray
                and ground_obs.dtype is self._obs_dtype):
            key = (ui, c, ground_obs.tobytes())  # start observations repeat as well
            obs = self._starts.get(key)
            # one seen before (same type, dtype, shape and bytes) passed the check then
            if obs is None or ground_obs.shape != self._ground_shape:
                self._check_reset_obs(ground_obs)
                if len(self._starts) >= self._MAX_MOVES:
                    self._starts.clear()
                obs = self._starts[key] = self._get_obs(ground_obs, u, c)
            here = self._table(ui, c)
            obs = obs.copy()
        else:
            self._check_reset_obs(ground_obs)
        self._ground_obs = ground_obs
        self._last = None
        self._steps_done += self.steps
        self._u, self._c, self._ui, self._here = u, c, ui, here
        self.steps = 0
        if obs is None:
            obs = self._get_obs(ground_obs, u, c)
        return obs, {**info, "events": _NO_EVENTS, "machine_state": u, "counters": c}

    def _check_reset_obs(self, ground_obs: Any) -> None:
        if not self._reset_check.test(ground_obs):
            raise ObservationError(
                f"the ground env's reset returned {ground_obs!r}, which is outside its "
                f"observation_space {self._ground_space}; fix the ground env or its space"
            )

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the ground env, label the transition once, and step the machine.

        Returns:
            ``(obs, reward, terminated, truncated, info)``: the machine's reward;
            ``terminated`` when the machine reached a terminal state or the ground env
            terminated; ``truncated`` on ground truncation or ``max_steps``. ``info`` is the
            ground info plus ``events``, ``machine_state``, ``counters``, ``ground_reward``,
            ``ground_terminated`` (whether the *ground env* terminated: a learner that
            updates other machine configurations must not bootstrap any of them past it) and,
            when switched on, ``counterfactual`` rows (see :meth:`set_counterfactual_info`).

        Raises:
            gymnasium.error.ResetNeeded: the episode is over (or never started).
            MachineDefinitionError: :attr:`u` was set to a terminal state.
            LabellingError: the labelling function returned something that is not a set of
                the machine's events.
            RewardError: a reward callable returned something that is not a finite number.
        """
        s = self._ground_obs
        if s is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        ui = self._ui
        if ui >= self._n_live:
            raise MachineDefinitionError(
                f"machine state {self._u} is terminal: the episode is over, reset before stepping"
            )
        s_next, ground_reward, g_terminated, g_truncated, info = self.ground_env.step(action)
        events = self._label(s, action, s_next)
        here = self._here
        if (here is not None and self._plain and type(s_next) is _ndarray
                and s_next.dtype is self._obs_dtype):
            # the usual case, a small array observation and no shaping or counterfactual
            # rows: the whole step (machine move, label, observation) is looked up in the
            # configuration's table by the observation's bytes, and used when the events
            # are the recorded ones
            record = here.get(s_next.tobytes())
            if record is not None and type(events) is set and events == record[8]:
                edge, next_ui, u, next_c, machine_done, reward, label, obs, fs, self._here = \
                    record
                if reward is None:  # a reward callable pays on this edge
                    reward = self.machine.call_reward(edge, s, action, s_next)
                if g_terminated is not False and g_terminated is not True:
                    g_terminated = bool(g_terminated)
                self._ui, self._u, self._c = next_ui, u, next_c
                self._last = (s, action, s_next, label)
                self.steps = steps = self.steps + 1
                if machine_done or g_terminated:
                    terminated = True
                    self._ground_obs = None
                else:
                    terminated = False
                    self._ground_obs = s_next
                truncated = steps >= self._limit or (g_truncated is not False
                                                     and bool(g_truncated))
                if info:
                    info = {**info, "events": fs, "machine_state": u, "counters": next_c,
                            "ground_reward": ground_reward, "ground_terminated": g_terminated}
                else:
                    info = {"events": fs, "machine_state": u, "counters": next_c,
                            "ground_reward": ground_reward, "ground_terminated": g_terminated}
                return obs.copy(), reward, terminated, truncated, info
        return self._step_on(action, s, s_next, ground_reward, g_terminated, g_truncated, info,
                             events)

    def _step_on(self, action: Any, s: Any, s_next: Any, ground_reward: Any,
                 g_terminated: Any, g_truncated: Any, info: dict[str, Any],
                 events: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The rest of :meth:`step` after the ground step and the label, in general: a step
        not recorded yet (or of other events than the recorded ones), an observation that is
        not a small array, shaping, counterfactual rows.
        """
        ui, c = self._ui, self._c
        here = self._here
        if here is None and self._cached_obs:
            here = self._table(ui, c)
        if here is not None and type(s_next) is _ndarray and s_next.dtype is self._obs_dtype:
            record = here.get(s_next.tobytes())
            if record is None or type(events) is not set or events != record[8]:
                record = self._record(here, ui, c, events, s_next)
            edge, next_ui, u, next_c, machine_done, reward, label, obs, fs, self._here = record
            obs = obs.copy()
        else:
            fs = obs = None
            label = self._encode(events)
            move = self._moves.get((ui, c, label))
            if move is None:
                move = self._move(ui, c, label)
            edge, next_ui, u, next_c, machine_done, reward = move
        if reward is None:  # a reward callable pays on this edge
            reward = self.machine.call_reward(edge, s, action, s_next)
        g_terminated = bool(g_terminated)
        plain = self._plain
        if not plain:  # shaping, counterfactual rows
            unshaped = reward
            if self._shaping is not None:
                reward += self._shaping.term(self._u, c, u, next_c, g_terminated)
            rows = self._counterfactual_rows(s, action, s_next, label, ui, c, g_terminated) \
                if self._counterfactual_info else None
        self._ui, self._u, self._c = next_ui, u, next_c
        self._last = (s, action, s_next, label)
        self.steps = steps = self.steps + 1
        terminated = machine_done or g_terminated
        truncated = steps >= self._limit or bool(g_truncated)
        step_info = {"events": frozenset(events) if fs is None else fs, "machine_state": u,
                     "counters": next_c, "ground_reward": ground_reward,
                     "ground_terminated": g_terminated}
        if info:
            info = {**info, **step_info}
        else:
            info = step_info
        if not plain:
            if rows is not None:
                info["counterfactual"] = rows
            if self._shaping is not None:
                info["unshaped_reward"] = unshaped
        self._ground_obs = None if terminated else s_next
        if obs is None:
            obs = self._get_obs(s_next, u, next_c)
        return obs, reward, terminated, truncated, info

    def _table(self, ui: int, c: tuple[int, ...]) -> dict[bytes, tuple]:
        """The table of recorded steps from configuration ``(ui, c)`` (see :meth:`_record`)."""
        table = self._tables.get((ui, c))
        if table is None:
            table = self._tables[(ui, c)] = {}
        return table

    def _record(self, here: dict[bytes, tuple], ui: int, c: tuple[int, ...], events: Any,
                s_next: np.ndarray) -> tuple:
        """A step's machine move (see :meth:`_move`), label, observation, events (a
        frozenset) and the table of the configuration it moves to, for :meth:`step` to look
        up in ``here``, the table of ``(ui, c)``, by the bytes of ``s_next``. Kept only for
        events given as a set or other collection of members; errors are not cached.
        """
        try:
            fs: frozenset | None = frozenset(events)
        except TypeError:  # not a collection of members: the encoder says what is wrong
            fs = None
        label = self._encode(events if fs is None or isinstance(events, (str, bytes)) else fs)
        move = self._moves.get((ui, c, label))
        if move is None:
            move = self._move(ui, c, label)
        obs = self._get_obs(s_next, move[2], move[3])
        if fs is None or isinstance(events, (str, bytes)) or not self._cached_obs:
            return (*move, label, obs, frozenset(events), None)
        self._n_made += 1
        if self._n_made == self._CHECK_AFTER and 2 * self._n_made > self._steps_done + self.steps:
            # most steps reach an observation not seen from their configuration (a continuous
            # world): recording them costs more than it saves
            self._cached_obs = False
            return (*move, label, obs, fs, None)
        if self._n_records >= self._MAX_RECORDS:  # observations that do not repeat
            for table in self._tables.values():
                table.clear()
            here.clear()  # (it may be a table dropped from the registry since)
            self._tables.clear()
            self._n_records = 0
            self._records_cleared += 1
            if self._records_cleared >= 4:
                self._cached_obs = False  # caching does not pay: stop
                return (*move, label, obs, fs, None)
        record = (*move, label, obs, fs, self._table(move[1], move[3]))
        here[s_next.tobytes()] = record
        self._n_records += 1
        return record

    def _move(self, ui: int, c: tuple[int, ...], label: int) -> tuple:
        """``(edge, next state index, next state, next counters, terminal, constant reward or
        None)`` of one machine step, cached by ``(ui, c, label)`` (errors are not cached).
        """
        machine = self.machine
        edge, next_ui, next_c, done = machine.step_index(ui, c, label)
        tables = machine.tables
        reward = tables.reward_list[edge] if tables.fn_list[edge] is None else None
        move = (edge, next_ui, machine.states[next_ui], next_c, bool(done), reward)
        if len(self._moves) >= self._MAX_MOVES:  # counters may be unbounded
            self._moves.clear()
        self._moves[(ui, c, label)] = move
        return move

    def render(self) -> Any:
        """The ground env's rendering."""
        return self.ground_env.render()

    def close(self) -> None:
        """Close the ground env."""
        self.ground_env.close()
        super().close()

    # ------------------------------------------------------------------ counterfactuals

    def generate_counterfactual_experience(
        self, ground_obs: Any, action: Any, next_ground_obs: Any, *,
        ground_terminated: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, CounterfactualInfo]:
        """What this ground transition would have been in every counterfactual configuration.

        The configurations are the machine's
        :meth:`~crm.automaton.Machine.counterfactual_configurations` (every non-terminal state
        for a reward machine). The label of the last real step is reused when the transition
        is the same one; otherwise the observations and the action are checked against the
        ground env's spaces and the labelling function runs once. Configurations with no
        edge for this label are left out.

        Args:
            ground_obs: a *ground* observation (use :meth:`to_ground_obs` on a cross-product
                observation).
            action: the action, as the ground env received it.
            next_ground_obs: the ground observation after the step.
            ground_terminated: the ground env terminated on this transition (as
                ``info["ground_terminated"]`` of :meth:`step` says): every row is then
                terminal, and shaped (see :meth:`set_reward_shaping`) with potential 0 after
                it.

        Returns:
            ``(obs, actions, next_obs, rewards, dones, infos)``: arrays with one row per
            configuration; ``dones`` is machine termination (a time limit is not a terminal),
            or every row with ``ground_terminated``; ``infos`` a :class:`CounterfactualInfo`;
            rewards are shaped when a shaping is installed.

        Raises:
            ObservationError: an observation is outside the ground observation space (a
                cross-product observation passed by mistake, say), or the action is outside
                the action space; the message gives the expected space and shape.
        """
        last = self._last
        if (last is not None and _same(ground_obs, last[0]) and _same(next_ground_obs, last[2])
                and _same(action, last[1])):
            label = last[3]
        else:
            self._check_transition(ground_obs, action, next_ground_obs)
            label = self._encode(self.lf(ground_obs, action, next_ground_obs))
        batch: _Batch = self._cf_cache.get(label) or self._cf_batch(label)
        ground_terminated = bool(ground_terminated)
        rows = self._batch_rows(batch, ground_obs, action, next_ground_obs, ground_terminated)
        obs, next_obs, rewards, dones = rows._own_arrays()  # the caller's own arrays
        actions = np.repeat(np.asarray(action)[None], len(rewards), axis=0)
        assert batch.infos is not None  # counterfactual batches carry their configurations
        return obs, actions, next_obs, rewards, dones, batch.infos

    def _check_transition(self, s: Any, a: Any, s_next: Any) -> None:
        if self._in_actions.space is not self.action_space:  # reassigned since
            self._in_actions = Membership(self.action_space)
        in_ground, in_actions = self._in_ground.test, self._in_actions.test
        if in_ground(s) and in_ground(s_next) and in_actions(a):
            return
        space = self._ground_space
        for what, obs in (("ground_obs", s), ("next_ground_obs", s_next)):
            if not in_ground(obs):
                shape = np.shape(obs)
                hint = ""
                if shape == self.observation_space.shape and shape != space.shape:
                    hint = (" (it has the shape of a cross-product observation: pass "
                            "env.to_ground_obs(obs))")
                raise ObservationError(
                    f"{what} {_short(obs)} of shape {shape} is not in the ground observation "
                    f"space {space} (expected shape {space.shape}){hint}"
                )
        if not in_actions(a):
            raise ObservationError(
                f"action {_short(a)} of shape {np.shape(a)} is not in the action space "
                f"{self.action_space} (expected shape {self.action_space.shape})"
            )

    def _row_rewards(self, batch: _Batch, s: Any, a: Any, s_next: Any,
                     ground_terminated: bool = False) -> np.ndarray:
        """The (shaped) rewards of a cached batch on a transition, read-only: the batch's own
        array when no reward callable pays and nothing is shaped.
        """
        rewards = batch.rewards
        if not batch.fns and self._shaping is None:
            return rewards
        pack = batch.pack
        if pack is not None and self._shaping is None:  # the usual case: a few callables
            values = rewards.tolist()
            call = self.machine.call_reward
            for edge, paid in batch.fn_rows:  # each callable runs once: the same on its rows
                value = call(edge, s, a, s_next)
                for i in paid:
                    values[i] = value
            # bytes are immutable: a read-only array without setting its flags
            return np.frombuffer(struct.pack(pack, *values), dtype=np.float64)
        if batch.fns or self._shaping is not None:
            machine = self.machine
            rewards = rewards.copy()
            for edge, where in batch.fns:  # each callable runs once: the same on all its rows
                rewards[where] = machine.call_reward(edge, s, a, s_next)
            if self.reward_shaping is not None:
                ids = self._state_ids
                rewards += self.reward_shaping.terms(ids[batch.u_idx], batch.c,
                                                     ids[batch.next_u], batch.next_c,
                                                     ground_terminated)
            rewards.flags.writeable = False
        return rewards

    def _custom_row_obs(self, batch: _Batch, s: Any,
                        s_next: Any) -> tuple[np.ndarray, np.ndarray]:
        """Observations and next observations of a batch through an overridden ``_get_obs``."""
        n = len(batch.u_idx)
        states = self.machine.states
        obs = np.array([self._get_obs(s, states[i], tuple(ci))
                        for i, ci in zip(batch.u_idx, batch.c.tolist())], dtype=np.float32)
        next_obs = np.array([self._get_obs(s_next, states[i], tuple(ci))
                             for i, ci in zip(batch.next_u, batch.next_c.tolist())],
                            dtype=np.float32)
        obs, next_obs = obs.reshape(n, -1), next_obs.reshape(n, -1)
        obs.flags.writeable = next_obs.flags.writeable = False
        return obs, next_obs

    def _batch_rows(self, batch: _Batch, s: Any, a: Any, s_next: Any,
                    ground_terminated: bool = False) -> CounterfactualRows:
        """The rows of a cached batch on one transition."""
        rewards = self._row_rewards(batch, s, a, s_next, ground_terminated)
        dones = batch.all_done if ground_terminated else batch.dones
        if self._custom_obs:
            return CounterfactualRows(*self._custom_row_obs(batch, s, s_next), rewards, dones)
        if not (type(s) is np.ndarray and s.ndim == 1):
            s = self._flatten(s)
        if not (type(s_next) is np.ndarray and s_next.ndim == 1):
            s_next = self._flatten(s_next)
        return CounterfactualRows.of_batch(s, s_next, batch.machine_pair, rewards, dones,
                                           batch.real_pair)

    def set_reward_shaping(self, shaping: Any) -> None:
        """Install potential-based reward shaping (or remove it with ``None``).

        ``shaping`` is a :class:`crm.shaping.PotentialShaping` (:func:`crm.shaping.shape`
        builds and installs the JAIR one), or any object with its ``term`` and ``terms``
        methods. The env's reward, each counterfactual row's reward (with the row's own
        configuration) and what :func:`crm.solve.solve` solves become the shaped ones; the
        unshaped reward of a step is kept in ``info["unshaped_reward"]``.

        Raises:
            TypeError: ``shaping`` has no ``term``/``terms`` methods.

        Example:
            >>> from gridworlds.office import make_office_task
            >>> from crm.shaping import PotentialShaping
            >>> env = make_office_task("Coffee")
            >>> env.set_reward_shaping(PotentialShaping(env.machine, {(0, ()): 1.0}, 0.9))
            >>> _ = env.reset(seed=0)
            >>> round(env.step(0)[1], 6)              # 0.9 * Phi(0) - Phi(0)
            -0.1
        """
        if shaping is not None and not (callable(getattr(shaping, "term", None))
                                        and callable(getattr(shaping, "terms", None))):
            raise ArgumentTypeError(
                f"a reward shaping needs term() and terms() methods (see "
                f"crm.shaping.PotentialShaping), got {type(shaping).__name__}")
        self.reward_shaping = shaping

    def set_counterfactual_info(self, enabled: bool = True) -> None:
        """Put each step's counterfactual rows into ``info["counterfactual"]``.

        The rows are computed here, in the env's own process (a ``SubprocVecEnv`` worker),
        for every configuration except the real one, whose transition is the step itself.
        Counterfactual agents switch this on; see :class:`CounterfactualRows`.
        """
        self.counterfactual_info = bool(enabled)

    def _counterfactual_rows(self, s, a, s_next, label, ui, c, ground_terminated):
        sub = self._cf_cache.get((label, ui, c)) or self._cf_other_batch(label, ui, c)
        return self._batch_rows(sub, s, a, s_next, ground_terminated)

    def _cf_other_batch(self, label: int, ui: int, c: tuple) -> _Batch:
        """A label's batch without configuration ``(ui, c)`` (same layout), cached."""
        batch = self._cf_cache.get(label) or self._cf_batch(label)
        other = ~((batch.u_idx == ui) & (batch.c == c).all(axis=1))
        rows = np.flatnonzero(other)
        position = np.full(len(other), -1)
        position[rows] = np.arange(len(rows))
        fns = [(edge, position[where[other[where]]]) for edge, where in batch.fns]
        sub = _Batch(
            u_idx=batch.u_idx[rows], c=batch.c[rows], next_u=batch.next_u[rows],
            next_c=batch.next_c[rows], machine_pair=batch.machine_pair[:, rows],
            rewards=batch.rewards[rows],
            fns=[(edge, where) for edge, where in fns if len(where)], dones=batch.dones[rows],
            all_done=batch.all_done[rows], infos=None,
            real_pair=self._real_pair(label, ui, c),
        )
        sub = sub._replace(**_reward_plan(sub.rewards, sub.fns))
        for array in sub.arrays():
            array.flags.writeable = False
        self._cf_cache.put((label, ui, c), sub)
        return sub

    def _real_pair(self, label: int, ui: int, c: tuple) -> np.ndarray:
        """``(2, machine width)``: the machine columns of configuration ``(ui, c)`` and of the
        one it moves to on ``label`` (read-only).
        """
        _, next_ui, next_c, _ = self.machine.step_index(ui, c, label)
        pair = np.stack([np.concatenate([self._eye[ui], np.asarray(c, np.float32)]),
                         np.concatenate([self._eye[next_ui], np.asarray(next_c, np.float32)])])
        pair = pair.astype(np.float32, copy=False)
        pair.flags.writeable = False
        return pair

    def _cf_batch(self, label: int) -> _Batch:
        """Everything of a counterfactual batch that depends only on the label, cached."""
        machine = self.machine
        if self._cf is None:
            cf_u, cf_c = machine.configuration_arrays()
            self._cf = (cf_u, cf_c, np.concatenate([self._eye[cf_u], cf_c.astype(np.float32)], 1))
        cf_u, cf_c, cf_machine_obs = self._cf
        next_u, next_c, edges = machine.step_batch(cf_u, cf_c, label)
        keep = edges >= 0
        u_idx, c, machine_obs = cf_u[keep], cf_c[keep], cf_machine_obs[keep]
        next_u, next_c, edges = next_u[keep], next_c[keep], edges[keep]
        next_machine_obs = np.concatenate([self._eye[next_u], next_c.astype(np.float32)], 1)
        machine_pair = np.stack([machine_obs, next_machine_obs]).astype(np.float32, copy=False)
        rewards = machine.edge_reward[edges]
        fn_ids = machine.edge_fn[edges]
        fns = []
        for k in np.unique(fn_ids[fn_ids >= 0]):
            where = np.flatnonzero(fn_ids == k)
            fns.append((int(edges[where[0]]), where))
        infos = CounterfactualInfo(machine.states, u_idx, c, next_u, next_c)
        dones = machine.edge_terminal[edges]
        batch = _Batch(u_idx=u_idx, c=c, next_u=next_u, next_c=next_c, machine_pair=machine_pair,
                       rewards=rewards, fns=fns, dones=dones, all_done=np.ones_like(dones),
                       infos=infos, **_reward_plan(rewards, fns))
        # shared by every later batch of this label (infos is returned as is): read-only
        for array in (*batch.arrays(), *vars(infos).values()):
            if isinstance(array, np.ndarray):
                array.flags.writeable = False
        self._cf_cache.put(label, batch)
        return batch


def _reward_plan(rewards: np.ndarray, fns: list[tuple[int, np.ndarray]]) -> dict[str, Any]:
    """``_Batch.fn_rows`` and ``_Batch.pack`` of a batch's rewards and reward callables."""
    if not fns or rewards.dtype != np.float64:
        return {}
    return {"fn_rows": tuple((edge, where.tolist()) for edge, where in fns),
            "pack": f"={len(rewards)}d"}


def _short(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 60 else text[:57] + "..."


__all__ = ["CounterfactualInfo", "CounterfactualRows", "CrossProduct"]
