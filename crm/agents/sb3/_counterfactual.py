"""The one mechanism behind every counterfactual SB3 agent: a replay buffer that stores, with
each real transition, the counterfactual rows its env computed in ``info["counterfactual"]``.

The cross-product env computes the rows in its own process (a ``SubprocVecEnv`` worker, or
the main process for a ``DummyVecEnv``), for every machine configuration except the real one,
on the action as the env received it (un-scaled). The buffer writes the real transitions and
all counterfactual rows of a step as one block; the rows take the step's *buffer* action
(scaled, as SB3 stores it), so what is learnt matches what is acted.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from crm.agents.sb3._factored import FactoredRows
from crm.errors import ArgumentTypeError, CRMError
from crm.wrappers import counterfactual_wrapper_problem

if TYPE_CHECKING:
    # the mixin is only ever combined with an off-policy algorithm (DQN, SAC, DDPG, TD3); the
    # type checker reads it as one, so that its super() calls and self.env are checked
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm as _MixinBase
else:
    _MixinBase = object


class _Column:
    """A field of a ``ReplayBuffer`` (``observations``, ``rewards``...): the array itself for
    full rows, built from the factored storage (read-only) otherwise.
    """

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.slot = name, "_full_" + name

    def __get__(self, buffer: Any, owner: type | None = None) -> Any:
        if buffer is None:
            return self
        if buffer._store is None and buffer.__dict__.get(self.slot) is not None:
            return buffer.__dict__[self.slot]
        return buffer._column(self.name)

    def __set__(self, buffer: Any, value: Any) -> None:
        buffer.__dict__[self.slot] = value


class CounterfactualReplayBuffer(ReplayBuffer):
    """A ``ReplayBuffer`` that also stores each step's counterfactual rows, in one batch.

    Rows are kept in the order of a flat buffer (one row per slot, whatever the number of
    envs): a step with ``n`` envs and ``k`` counterfactual rows each fills ``n * (k + 1)``
    consecutive slots; sampling is uniform over rows and ``buffer_size`` counts rows.

    By default the rows are stored **factored** (``factored=True``): each ground transition
    once (ground observation, next ground observation, action), and per row only its
    machine columns (as indices into the distinct one-hot-state-and-counters columns seen),
    reward and done flag; :meth:`sample` builds the full rows of the batch it draws. What
    is sampled is what full rows would give, row for row (SB3's random draws included). The
    fields SB3 keeps (``observations``, ``actions``, ``rewards``...) read as usual, built on
    demand and read-only. Rows whose observations are not the cross-product's default
    encoding (an overridden ``_get_obs``) are stored as full rows, as with
    ``factored=False``.

    The counterfactual agents (``CounterfactualDQN`` etc.) create it themselves; it is
    built by hand only to customise it (subclass it and pass ``replay_buffer_class=``, or
    pass ``replay_buffer_kwargs={"factored": False}``).

    Raises:
        CRMError: ``optimize_memory_usage=True`` (next observations are stored explicitly,
            since a counterfactual row's successor is not the next slot), or a non-``Box``
            observation space; in :meth:`add`, rows of the default encoding after rows of
            another one (or the other way round) in a factored buffer.

    Example:
        One real step with two counterfactual rows fills three slots; the rows get the
        step's action:

        >>> import numpy as np
        >>> from gymnasium import spaces
        >>> from crm.crossproduct import CounterfactualRows
        >>> buffer = CounterfactualReplayBuffer(
        ...     100, spaces.Box(0, 1, (3,)), spaces.Discrete(2), device="cpu"
        ... )
        >>> rows = CounterfactualRows(
        ...     obs=np.zeros((2, 3)), next_obs=np.ones((2, 3)),
        ...     rewards=np.array([0.0, 1.0]), dones=np.array([False, True]),
        ... )
        >>> buffer.add(
        ...     obs=np.zeros(3), next_obs=np.ones(3), action=np.array([1]),
        ...     reward=np.array([0.0]), done=np.array([False]), infos=[{"counterfactual": rows}],
        ... )
        >>> buffer.size(), buffer.counterfactual_rows_added
        (3, 2)
        >>> buffer.rewards[:3, 0], buffer.actions[:3, 0, 0]
        (array([0., 0., 1.], dtype=float32), array([1, 1, 1]))
    """

    observations = _Column()
    next_observations = _Column()
    actions = _Column()
    rewards = _Column()
    dones = _Column()
    timeouts = _Column()

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: Any = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        factored: bool = True,
    ):
        if optimize_memory_usage:
            raise CRMError(
                "optimize_memory_usage=True cannot be used with counterfactual agents: a "
                "counterfactual row's next observation is not the next slot of the buffer; "
                "leave optimize_memory_usage=False"
            )
        if not isinstance(observation_space, spaces.Box):
            raise CRMError(
                "counterfactual agents need a Box observation space (the cross-product's "
                f"default encoding), got {type(observation_space).__name__}"
            )
        self.env_count = n_envs
        self.factored = bool(factored)
        self._store: FactoredRows | None = None
        self._columns_cache: dict[str, np.ndarray] = {}
        # the arrays are made at the first add, once the layout is known (factored), or
        # now (SB3's own, full rows)
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space,
                            device=device, n_envs=1)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self._full_rows = False
        if not self.factored:
            self._allocate_full_rows()
        self.counterfactual_rows_added = 0

    def _allocate_full_rows(self) -> None:
        """Switch an empty factored buffer to full rows (SB3's own arrays)."""
        ReplayBuffer.__init__(
            self, self.buffer_size, self.observation_space, self.action_space,
            device=self.device, n_envs=1, optimize_memory_usage=False,
            handle_timeout_termination=self.handle_timeout_termination,
        )
        self._full_rows = True

    def _make_store(self, layout: Any) -> None:
        ground_width = len(layout.ground[0])
        machine_width = int(self.obs_shape[0]) - ground_width
        if machine_width < 0 or layout.machine_pair.shape[-1] != machine_width:
            raise CRMError(
                f"counterfactual rows of ground width {ground_width} and machine width "
                f"{layout.machine_pair.shape[-1]} do not make the buffer's observations of "
                f"shape {self.obs_shape}; is the agent's env the cross-product that made them?"
            )
        action_dtype = self._maybe_cast_dtype(self.action_space.dtype)
        self._store = FactoredRows(self.buffer_size, ground_width, machine_width,
                                   self.observation_space.dtype, self.action_dim, action_dtype)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one vectorised step: the real transitions, then each env's counterfactual rows.

        Args:
            obs: the observations, one per env.
            next_obs: the next observations.
            action: the actions, as SB3 stores them (scaled for ``Box`` actions).
            reward: the rewards.
            done: the terminations.
            infos: the step infos; each must hold ``"counterfactual"``, a
                :class:`~crm.crossproduct.CounterfactualRows`.

        Raises:
            CRMError: an info has no counterfactual rows (the env is not a cross-product with
                counterfactual info switched on, or a wrapper dropped the info), or, in a
                factored buffer, rows of another encoding than the earlier ones.
        """
        store = self._store
        if store is not None:  # the usual case: a factored buffer, rows that are factored
            every = [info.get("counterfactual") for info in infos]
            plan = store.step_plan(every)  # the same batches as an earlier step: no checks
            if plan is not None or all(r is not None and r.machine_pair is not None
                                       for r in every):
                self._add_factored(store, obs, next_obs, action, reward, done, infos, every,
                                   plan)
                return
        n = self.env_count
        action = np.asarray(action).reshape(n, self.action_dim)
        rows, counts, envs, timeouts, every = [], [], [], [], []
        factored, layout = True, None
        for i, info in enumerate(infos):
            r = info.get("counterfactual")
            every.append(r)
            if r is None:
                raise CRMError(
                    f"env {i} gave no counterfactual rows in its info; counterfactual agents "
                    "need crm.crossproduct.CrossProduct envs (switched on with "
                    "set_counterfactual_info), and wrappers that keep the info"
                )
            timeouts.append(info.get("TimeLimit.truncated", False))
            if r.machine_pair is None:
                factored = False
            elif layout is None:
                layout = r
            k = len(r.rewards)
            if k:
                rows.append(r)
                counts.append(k)
                envs.append(i)
        total = n + sum(counts)
        self.counterfactual_rows_added += total - n
        if self._columns_cache:
            self._columns_cache.clear()
        if not self._full_rows:
            if self._store is None:  # the first step: it decides the layout
                if factored and layout is not None and len(self.obs_shape) == 1:
                    self._make_store(layout)
                else:
                    self._allocate_full_rows()
            elif not factored:
                raise CRMError(
                    "this factored counterfactual replay buffer was given rows whose "
                    "observations are not the cross-product's default encoding (an "
                    "overridden _get_obs, or a wrapper that replaces observations) after "
                    "rows that were; pass replay_buffer_kwargs={'factored': False}"
                )
        if self._store is not None:  # the first step of a factored buffer
            self.counterfactual_rows_added -= total - n  # counted again there
            self._add_factored(self._store, obs, next_obs, action, reward, done, infos, every)
            return
        real = (np.asarray(obs).reshape(n, *self.obs_shape),
                np.asarray(next_obs).reshape(n, *self.obs_shape), action,
                np.asarray(reward).reshape(n), np.asarray(done).reshape(n), timeouts)
        if self.pos + total <= self.buffer_size:  # the usual case: one contiguous run of slots
            pos = self._put(self.pos, *real)
            if rows:
                self._put_rows(pos, self.pos + total, rows, counts, envs, action)
            if self.pos + total == self.buffer_size:
                self.full = True
            self.pos = (self.pos + total) % self.buffer_size
            return
        blocks = [real[:5] + (np.asarray(timeouts, dtype=np.float32),)] + [
            (r.obs.reshape(k, *self.obs_shape), r.next_obs.reshape(k, *self.obs_shape),
             np.repeat(action[i][None], k, axis=0), r.rewards, r.dones, np.zeros(k))
            for i, r, k in zip(envs, rows, counts)]
        self._write(*(np.concatenate(column) for column in zip(*blocks)))

    def _add_factored(self, store: FactoredRows, obs: np.ndarray, next_obs: np.ndarray,
                      action: np.ndarray, reward: np.ndarray, done: np.ndarray,
                      infos: list[dict[str, Any]], every: list,
                      plan: tuple | None = None) -> None:
        n = self.env_count
        dtype = store.obs_dtype
        action = np.asarray(action, dtype=store.ground_actions.dtype).reshape(n, -1)
        if self.handle_timeout_termination:
            flags = [info.get("TimeLimit.truncated", False) for info in infos]
            timeout = (np.array(flags, dtype=np.float32) if any(flags)
                       else store.no_timeouts(n))
        else:
            timeout = store.no_timeouts(n)
        start = self.pos
        self.pos, total = store.add(
            start, np.asarray(obs, dtype=dtype).reshape(n, -1),
            np.asarray(next_obs, dtype=dtype).reshape(n, -1), action,
            np.asarray(reward, dtype=np.float32).reshape(n),
            np.asarray(done, dtype=np.float32).reshape(n), timeout, every, plan)
        self.counterfactual_rows_added += total - n
        if self._columns_cache:
            self._columns_cache.clear()
        if start + total >= self.buffer_size:
            self.full = True

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> ReplayBufferSamples:
        if self._store is None:
            return super()._get_samples(batch_inds, env=env)
        # SB3 draws an env column here; with one column (n_envs is 1) that draw is all zeros
        # and consumes nothing from the random stream, so it is skipped (tests compare the
        # samples of both designs under the same random state)
        if self.n_envs != 1:
            np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs, next_obs, actions, rewards, dones = self._store.rows(batch_inds)
        data: tuple[np.ndarray, ...] = (
            self._normalize_obs(obs, env),  # type: ignore[assignment]  # an array in, one out
            actions,
            self._normalize_obs(next_obs, env),
            dones.reshape(-1, 1),  # with SB3's "* (1 - timeouts)" made when stored
            self._normalize_reward(rewards.reshape(-1, 1), env),
        )
        if self.device.type != "cpu":
            return ReplayBufferSamples(*(self.to_torch(x) for x in data))
        # the arrays are the batch's own (new, C-contiguous, writable; _normalize_* returns
        # them or new ones): wrapped without the copy to_torch makes, the same tensors
        return ReplayBufferSamples(*(
            th.from_numpy(x) if x.flags.writeable and x.flags.c_contiguous else self.to_torch(x)
            for x in data))

    def _column(self, name: str) -> np.ndarray:
        """SB3's array ``name``, ``(buffer_size, 1, ...)``, built from the factored rows
        (zeros in the slots not written yet), read-only.
        """
        built = self._columns_cache.get(name)
        if built is not None:
            return built
        size = self.buffer_size
        if self._store is None:
            shapes = {"observations": self.obs_shape, "next_observations": self.obs_shape,
                      "actions": (self.action_dim,)}
            dtype = (self.observation_space.dtype if name.endswith("observations")
                     else self._maybe_cast_dtype(self.action_space.dtype) if name == "actions"
                     else np.float32)
            built = np.zeros((size, 1, *shapes.get(name, ())), dtype=dtype)
        else:
            n = self.size()
            index = np.arange(n)
            fields = dict(zip(("observations", "next_observations", "actions", "rewards"),
                              self._store.rows(index)))
            fields["dones"], fields["timeouts"] = self._store.raw_flags(index)
            part = fields[name]
            built = np.zeros((size, 1, *part.shape[1:]), dtype=part.dtype)
            built[:n, 0] = part
        built.flags.writeable = False
        self._columns_cache[name] = built
        return built

    def reset(self) -> None:
        """Forget every row."""
        super().reset()
        self._store = None
        self._columns_cache.clear()
        if self.factored:
            self._full_rows = False

    def nbytes(self) -> int:
        """Bytes of the arrays that hold the rows (for comparing the two designs)."""
        if self._store is not None:
            return self._store.nbytes()
        if not self._full_rows:
            return 0
        return sum(int(self.__dict__["_full_" + name].nbytes) for name in (
            "observations", "next_observations", "actions", "rewards", "dones", "timeouts"))

    def _put_rows(self, pos: int, end: int, rows: list, counts: list[int], envs: list[int],
                  action: np.ndarray) -> None:
        """Write the counterfactual rows of every env (``envs``) into slots ``pos:end``, field
        by field: a handful of array operations per step, whatever the number of envs (each
        costs microseconds, which is what the counterfactual path costs).
        """
        k = counts[0]
        if counts.count(k) == len(rows):  # the usual case: as many rows from each env
            shape = (len(rows), k)
            # views (the slots are contiguous): one assignment broadcasts over an env's rows
            obs = self.observations[pos:end].reshape(*shape, -1)
            next_obs = self.next_observations[pos:end].reshape(*shape, -1)
            acts = action if len(envs) == self.env_count else action[envs]
            self.actions[pos:end].reshape(*shape, -1)[:] = acts[:, None]
        else:
            obs = self.observations[pos:end, 0]
            next_obs = self.next_observations[pos:end, 0]
            self.actions[pos:end, 0] = np.repeat(action[envs], counts, axis=0)
        if len(self.obs_shape) == 1 and all(r.machine_pair is not None for r in rows):
            # rows not built yet (a cross-product's, in this process): the batches' machine
            # columns, then each env's two ground observations over its rows
            pair = (rows[0].machine_pair if len(rows) == 1
                    else np.concatenate([r.machine_pair for r in rows], axis=1))
            ground = np.array([r.ground for r in rows])  # (envs, 2, ground width)
            g = ground.shape[-1]
            obs[..., g:] = pair[0].reshape(*obs.shape[:-1], -1)
            next_obs[..., g:] = pair[1].reshape(*obs.shape[:-1], -1)
            if obs.ndim == 3:
                obs[:, :, :g] = ground[:, None, 0]
                next_obs[:, :, :g] = ground[:, None, 1]
            else:
                ground = np.repeat(ground, counts, axis=0)
                obs[:, :g] = ground[:, 0]
                next_obs[:, :g] = ground[:, 1]
        else:
            obs[:] = np.concatenate([r.obs.reshape(n, *self.obs_shape)
                                     for r, n in zip(rows, counts)]).reshape(obs.shape)
            next_obs[:] = np.concatenate([r.next_obs.reshape(n, *self.obs_shape)
                                          for r, n in zip(rows, counts)]).reshape(obs.shape)
        self.rewards[pos:end, 0] = np.concatenate([r.rewards for r in rows])
        self.dones[pos:end, 0] = np.concatenate([r.dones for r in rows])
        if self.handle_timeout_termination:
            self.timeouts[pos:end, 0] = 0.0

    def _put(self, pos: int, obs, next_obs, action, reward, done, timeout) -> int:
        """Write rows into the slots from ``pos`` on (no wrap-around); returns the next slot."""
        end = pos + len(reward)
        self.observations[pos:end, 0] = obs
        self.next_observations[pos:end, 0] = next_obs
        self.actions[pos:end, 0] = action
        self.rewards[pos:end, 0] = reward
        self.dones[pos:end, 0] = done
        if self.handle_timeout_termination:
            self.timeouts[pos:end, 0] = timeout
        return end

    def _write(self, obs, next_obs, action, reward, done, timeout) -> None:
        count = len(reward)
        if count > self.buffer_size:  # keep the newest rows
            obs, next_obs, action = (
                obs[-self.buffer_size:], next_obs[-self.buffer_size:], action[-self.buffer_size:]
            )
            reward, done, timeout = (
                reward[-self.buffer_size:], done[-self.buffer_size:], timeout[-self.buffer_size:]
            )
            count = self.buffer_size
        slots = (self.pos + np.arange(count)) % self.buffer_size
        self.observations[slots, 0] = obs
        self.next_observations[slots, 0] = next_obs
        self.actions[slots, 0] = action
        self.rewards[slots, 0] = reward
        self.dones[slots, 0] = done
        if self.handle_timeout_termination:
            self.timeouts[slots, 0] = timeout
        end = self.pos + count
        if end >= self.buffer_size:
            self.full = True
        self.pos = end % self.buffer_size


# SB3 vec-env wrappers that change neither observations nor rewards
_PASSIVE_VEC = frozenset({
    "stable_baselines3.common.vec_env.vec_monitor.VecMonitor",
    "stable_baselines3.common.vec_env.vec_check_nan.VecCheckNan",
    "stable_baselines3.common.vec_env.vec_video_recorder.VecVideoRecorder",
})


def _refuse(owner: str, wrapper: str, where: str) -> CRMError:
    return CRMError(
        f"{owner} cannot learn through {wrapper}{where}: it changes the observations or rewards "
        "the agent sees, but the counterfactual rows are computed inside the CrossProduct, "
        "before it, so the replay buffer would mix transformed and untransformed rows. Apply "
        "the transformation inside the cross-product (override CrossProduct._get_obs for "
        "observations, change the machine's rewards), use a wrapper that also transforms "
        "info['counterfactual'] and declares transforms_counterfactual_rows = True (such as "
        "crm.wrappers.ScaleReward), or train a plain SB3 agent instead"
    )


class _RowsChangingWrapper:
    """``isinstance(env, _RowsChangingWrapper())`` asks, in the env's own process (SB3's
    ``env_is_wrapped`` runs in a ``SubprocVecEnv`` worker), whether a wrapper of ``env``
    would corrupt counterfactual rows; an instance pickles by reference to this class.
    """

    def __instancecheck__(self, env: Any) -> bool:
        return counterfactual_wrapper_problem(env) is not None


def _chain_names(text: str) -> list[str]:
    """Wrapper class names at the front of ``str(wrapped env)``: ``<A<B<CrossProduct(...)>>``."""
    names: list[str] = []
    while True:
        match = re.match(r"<(\w+)", text)
        if match is None:
            return names
        names.append(match.group(1))
        text = text[match.end():]


def check_vec_wrappers(env: VecEnv, owner: str) -> None:
    """Refuse vec-env wrappers, and wrappers of each env, that would corrupt counterfactual rows.

    Raises:
        CRMError: naming the first such wrapper and what to do instead.
    """
    inner = env
    while isinstance(inner, VecEnvWrapper):
        cls = type(inner)
        if not getattr(cls, "transforms_counterfactual_rows", False) and (
            f"{cls.__module__}.{cls.__qualname__}" not in _PASSIVE_VEC
        ):
            raise _refuse(owner, cls.__name__, " (a vec-env wrapper)")
        inner = inner.venv
    local = getattr(inner, "envs", None)  # DummyVecEnv: the envs live in this process
    if local is not None:
        for i, e in enumerate(local):
            problem = counterfactual_wrapper_problem(e)
            if problem is not None:
                raise _refuse(owner, problem, f" (around env {i})")
        return
    flagged = env.env_is_wrapped(_RowsChangingWrapper())  # type: ignore[arg-type]
    for i, bad in enumerate(flagged):
        if bad:
            chain = " -> ".join(_chain_names(env.env_method("__str__", indices=[i])[0]))
            raise _refuse(owner, "a wrapper", f" around env {i} (its wrappers: {chain})")


def enable_counterfactuals(env: VecEnv, owner: str) -> None:
    """Switch every env of ``env`` to put its counterfactual rows in the step info.

    First checks that the envs are cross-products and that no wrapper between the agent and
    them changes observations or rewards (see :mod:`crm.wrappers`).
    """
    # asked first, so that a worker process never dies on a missing attribute
    if not all(env.env_method("has_wrapper_attr", "set_counterfactual_info")):
        raise ArgumentTypeError(
            f"{owner} needs cross-product envs (crm.crossproduct.CrossProduct, possibly "
            "wrapped) that compute counterfactual experience; this env has no "
            "set_counterfactual_info"
        )
    check_vec_wrappers(env, owner)
    env.env_method("set_counterfactual_info", True)


class CounterfactualMixin(_MixinBase):
    """Turns an SB3 off-policy algorithm into its counterfactual version.

    The constructor is the algorithm's own; only ``replay_buffer_class`` is fixed to
    :class:`CounterfactualReplayBuffer` (a subclass of it is accepted), and the envs are
    switched to put their counterfactual rows into the step info.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        buffer_cls = kwargs.get("replay_buffer_class")
        if buffer_cls is None:
            kwargs["replay_buffer_class"] = CounterfactualReplayBuffer
        elif not (
            isinstance(buffer_cls, type) and issubclass(buffer_cls, CounterfactualReplayBuffer)
        ):
            raise CRMError(
                f"{type(self).__name__} stores counterfactual rows through its own replay "
                f"buffer; replay_buffer_class={getattr(buffer_cls, '__name__', buffer_cls)} "
                "must be CounterfactualReplayBuffer or a subclass of it"
            )
        if kwargs.get("optimize_memory_usage"):
            raise CRMError(
                f"{type(self).__name__} does not support optimize_memory_usage=True: a "
                "counterfactual row's next observation is not the next slot of the buffer"
            )
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.env is not None:
            enable_counterfactuals(self.env, type(self).__name__)

    def set_env(self, env: Any, force_reset: bool = True) -> None:
        super().set_env(env, force_reset=force_reset)
        if self.env is not None:  # SB3 types env as Optional; set_env has just set it
            enable_counterfactuals(self.env, type(self).__name__)
