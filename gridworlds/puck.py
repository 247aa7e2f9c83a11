"""PuckWorld: a continuous-state control world simulated with pymunk, and its two case studies.

Description
-----------
An agent puck moves in the walled arena ``[-1, 1]^2`` (walls, no wrap-around: bodies bounce
off the four sides). Three targets ``T1, T2, T3`` drift slowly in straight lines and bounce
elastically off the walls (they pass through each other and through the agent). An adversary
chases the agent at a constant, slower speed. Everything is simulated by pymunk with a fixed
number of physics sub-steps per environment step, so a trajectory is a deterministic function
of the reset seed and the actions (plus the seeded velocity noise, if enabled). The number of
physics steps per environment step is fixed per instance (``physics_substeps``: 4 with the
default speeds, more if you make the bodies faster, so that no puck can tunnel into a wall).

At reset (all randomness from ``self.np_random``): the agent starts near the centre, at rest;
the targets start near three corners, ``T1`` near ``(-0.75, -0.75)``, ``T2`` near
``(-0.75, 0.75)``, ``T3`` near ``(0.75, 0.75)``, each drifting in a uniformly random direction
at ``target_speed``; the adversary starts near ``(0.75, -0.75)``. Every start position is
jittered uniformly by up to ``start_jitter`` per axis. ``reset(options=...)`` can place the
bodies exactly: keys ``agent_pos``, ``agent_vel``, ``target_pos`` (3 x 2), ``target_vel``
(3 x 2) and ``adversary_pos``. A new pymunk space is built on every reset, so nothing of the
previous episode (contact caches, body order) leaks into the next.

With ``respawn_targets=True`` (the published discrete variant's behaviour), a target that the
agent tracks at the end of a step is moved to a fresh random place at the *start of the next
step*: the observation that reports the arrival (the ``s'`` the labelling function reads)
still shows the target where the agent reached it, so the ``T_i`` event fires on every
arrival. (The published implementation relocated first, losing ~98% of the events.)

Units: one environment step lasts ``STEP_DT = 0.1`` time units; speeds are in arena units
per time unit, so an agent at its top speed of 1.0 covers 0.1 per step.

Actions
-------
``PuckWorld(continuous=False)`` (default): ``Discrete(5)``: 0 = no thrust, 1 = thrust +x
(right), 2 = thrust -x (left), 3 = thrust +y (up), 4 = thrust -y (down). A thrust changes the
agent's velocity by ``thrust`` (default 0.3) along that axis.
``PuckWorld(continuous=True)``: ``Box(-1, 1, (2,), float32)``, a velocity change of
``action * thrust`` (values outside ``[-1, 1]`` are clipped; a wrong shape or a non-finite
value raises :class:`InvalidActionError`).
Each step the agent's velocity is first multiplied by ``drag`` (0.95), then the thrust (and,
if ``velocity_noise > 0``, seeded Gaussian noise of that standard deviation per axis) is
added, then the speed is clipped to ``max_speed`` (1.0).

Observation
-----------
``Box(float32, shape (20,))``: five rows of ``(x, y, vx, vy)``, flattened, for the agent,
``T1``, ``T2``, ``T3`` and the adversary, in that order (see ``OBS_*`` index constants and
:func:`unpack_obs`). Bounds: positions in ``[-1, 1]``; velocity components of the agent in
``[-max_speed, max_speed]``, of the targets in ``[-target_speed, target_speed]``, of the
adversary in ``[-adversary_speed, adversary_speed]``. Observations are clipped to the bounds,
so the space really contains every observation.

Events
------
:class:`PuckEvent` has ``T_1, T_2, T_3`` (the agent is within ``tracking_distance``, 0.15,
of that target in ``s'``) and ``A`` (the agent is within ``adversary_distance``, 0.1, of
the adversary in ``s'``: the step that ends the episode). :class:`PuckWorldLF` detects them.

Tasks
-----
Case study 1 (:class:`PuckSequenceRM`, a reward machine): track ``T1``, then ``T2``, then
``T3``; rewards +10, +10, +1000 on the three progress edges and dense navigation rewards on
the self-loops: ``-|agent - T1| - 10`` in u0, ``-|agent - T2| - 5`` in u1, ``-|agent - T3|``
in u2 (distances measured in ``s'``).
Case study 2 (:class:`PuckCountCRM`, a counting reward machine, the paper's Listing 3): two
counters start at ``(n, n)`` (default ``n = 10``). In u0 each ``T_1`` step while ``c0 > 0``
decrements ``c0`` (+10); the first ``T_1`` step with ``c0 = 0`` moves to u1 (+10). In u1 the
same with ``T_2`` and ``c1``; the ``T_2`` step with both counters zero ends the task (+10).
So the task takes ``n + 1`` steps tracking ``T1`` then ``n + 1`` steps tracking ``T2`` (not
necessarily consecutive). Other steps earn ``-|agent - T1| - 10`` in u0 and
``-|agent - T2| - 5`` in u1.

Termination
-----------
The ground episode terminates when the agent enters the adversary's proximity zone
(distance < ``adversary_distance``). The ground reward is always 0 (the task rewards come
from the machines). The ground env never truncates by itself; the registered ids add a time
limit. In a cross-product the episode also terminates when the machine reaches a terminal
state, and truncates after ``max_steps``.

Registered ids
--------------
- ``gridworlds/PuckWorld-v0``: the ground world, discrete actions, 1000-step time limit.
- ``gridworlds/PuckWorldContinuous-v0``: the ground world, continuous actions, 1000 steps.
- ``gridworlds/PuckWorld-Sequence-v0``: case study 1, ``CrossProduct(PuckWorld(),
  PuckSequenceRM(), PuckWorldLF(), max_steps=1000)``.
- ``gridworlds/PuckWorldContinuous-Count-v0``: case study 2,
  ``CrossProduct(PuckWorld(continuous=True), PuckCountCRM(), PuckWorldLF(), max_steps=100)``.

Keyword arguments of ``gymnasium.make`` go to :class:`PuckWorld` (plus ``max_steps`` for the
cross-product ids, ``n`` for the counting task).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from enum import Enum, auto
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

try:  # pymunk's batch API reads every body in one call (5x faster than property reads)
    import pymunk.batch as _batch

    _BATCH_FIELDS = _batch.BodyFields.POSITION | _batch.BodyFields.VELOCITY
    _BATCH_LAYOUT = _batch.get_body_layout(_BATCH_FIELDS)
except (ImportError, AttributeError):  # older pymunk: fall back to property reads
    _batch = None

from crm.automaton import CountingRewardMachine, RewardMachine
from crm.crossproduct import CrossProduct
from crm.label import LabellingFunction, event

__all__ = [
    "ENV_IDS",
    "InvalidActionError",
    "PuckCountCRM",
    "PuckEvent",
    "PuckObs",
    "PuckSequenceRM",
    "PuckWorld",
    "PuckWorldEvent",
    "PuckWorldLF",
    "animate",
    "make_count_env",
    "make_sequence_env",
    "register",
    "unpack_obs",
]

# ----------------------------------------------------------------------------------------------
# Constants
# ----------------------------------------------------------------------------------------------

ARENA: float = 1.0  #: half-width of the square arena [-ARENA, ARENA]^2
STEP_DT: float = 0.1  #: simulated time per environment step
PHYSICS_SUBSTEPS: int = 4  #: pymunk steps per environment step (more if bodies are fast)
TRACKING_DISTANCE: float = 0.15  #: the agent tracks a target closer than this
ADVERSARY_DISTANCE: float = 0.1  #: radius of the adversary's proximity zone
BODY_RADIUS: float = 0.04  #: radius of every puck (agent, targets, adversary)
N_TARGETS: int = 3

#: default start positions (before jitter)
AGENT_START = (0.0, 0.0)
TARGET_STARTS = ((-0.75, -0.75), (-0.75, 0.75), (0.75, 0.75))
ADVERSARY_START = (0.75, -0.75)

# Observation layout: rows of (x, y, vx, vy) for agent, T1, T2, T3, adversary.
OBS_ROW = 4
OBS_AGENT = 0  #: offset of the agent's row
OBS_TARGETS = (4, 8, 12)  #: offsets of the rows of T1, T2, T3
OBS_ADVERSARY = 16  #: offset of the adversary's row
OBS_DIM = 20

_WALL_THICKNESS = 0.25  # radius of the wall segments; their inner faces lie on |x|, |y| = ARENA
_CAT_WALL, _CAT_AGENT, _CAT_TARGET, _CAT_ADV = 0b0001, 0b0010, 0b0100, 0b1000
_RESET_OPTION_KEYS = ("agent_pos", "agent_vel", "target_pos", "target_vel", "adversary_pos")


class InvalidActionError(ValueError):
    """An action that the PuckWorld action space does not contain (wrong type, shape, value)."""


class PuckObs(NamedTuple):
    """A PuckWorld observation split into its parts (see :func:`unpack_obs`)."""

    agent_pos: np.ndarray  # (2,)
    agent_vel: np.ndarray  # (2,)
    target_pos: np.ndarray  # (3, 2)
    target_vel: np.ndarray  # (3, 2)
    adversary_pos: np.ndarray  # (2,)
    adversary_vel: np.ndarray  # (2,)


def unpack_obs(obs: np.ndarray) -> PuckObs:
    """Split a flat ``(20,)`` observation into named parts (views, not copies)."""
    o = np.asarray(obs)
    if o.shape != (OBS_DIM,):
        raise ValueError(f"a PuckWorld observation has shape ({OBS_DIM},), got {o.shape}")
    rows = o.reshape(5, OBS_ROW)
    return PuckObs(rows[0, :2], rows[0, 2:], rows[1:4, :2], rows[1:4, 2:], rows[4, :2], rows[4, 2:])


def _as_point_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reset option {name!r} must be numeric with shape {shape}") from exc
    if arr.shape != shape:
        raise ValueError(f"reset option {name!r} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"reset option {name!r} must be finite, got {arr.tolist()}")
    return arr


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value}")
    return value


# ----------------------------------------------------------------------------------------------
# The ground environment
# ----------------------------------------------------------------------------------------------


class PuckWorld(gym.Env):
    """The PuckWorld ground environment (see the module docstring for the full description).

    Parameters: ``continuous`` (action space variant), ``render_mode`` (``None`` or
    ``"rgb_array"``), ``max_speed``, ``thrust``, ``drag``, ``target_speed``,
    ``adversary_speed``, ``tracking_distance``, ``adversary_distance``, ``velocity_noise``,
    ``respawn_targets``, ``start_jitter``, ``render_size`` (pixels per side).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        continuous: bool = False,
        render_mode: str | None = None,
        *,
        max_speed: float = 1.0,
        thrust: float = 0.3,
        drag: float = 0.95,
        target_speed: float = 0.05,
        adversary_speed: float = 0.1,
        tracking_distance: float = TRACKING_DISTANCE,
        adversary_distance: float = ADVERSARY_DISTANCE,
        velocity_noise: float = 0.0,
        respawn_targets: bool = False,
        start_jitter: float = 0.1,
        render_size: int = 400,
    ) -> None:
        if not isinstance(continuous, bool):
            raise TypeError(f"continuous must be a bool, got {type(continuous).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        if not isinstance(respawn_targets, bool):
            raise TypeError("respawn_targets must be a bool")
        self.continuous = continuous
        self.render_mode = render_mode
        self.max_speed = _check_positive("max_speed", max_speed)
        self.thrust = _check_positive("thrust", thrust)
        self.drag = _check_positive("drag", drag, allow_zero=True)
        if self.drag > 1:
            raise ValueError(f"drag must be in [0, 1], got {drag}")
        self.target_speed = _check_positive("target_speed", target_speed, allow_zero=True)
        self.adversary_speed = _check_positive("adversary_speed", adversary_speed, allow_zero=True)
        self.tracking_distance = _check_positive("tracking_distance", tracking_distance)
        self.adversary_distance = _check_positive("adversary_distance", adversary_distance)
        self.velocity_noise = _check_positive("velocity_noise", velocity_noise, allow_zero=True)
        self.respawn_targets = respawn_targets
        self.start_jitter = _check_positive("start_jitter", start_jitter, allow_zero=True)
        if self.start_jitter > 0.2:
            raise ValueError(f"start_jitter must be <= 0.2, got {start_jitter}")
        if isinstance(render_size, bool) or not isinstance(render_size, int) or render_size < 32:
            raise ValueError(f"render_size must be an int >= 32, got {render_size!r}")
        self.render_size = render_size
        # Fixed number of physics steps per env step: at least PHYSICS_SUBSTEPS, and enough that
        # no body moves more than 3/4 of its radius per physics step (a puck's centre then never
        # crosses a wall's face, so the position bounds hold without clipping).
        fastest = max(self.max_speed, self.target_speed, self.adversary_speed)
        self.physics_substeps = max(
            PHYSICS_SUBSTEPS, math.ceil(fastest * STEP_DT / (0.75 * BODY_RADIUS))
        )

        if continuous:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(5)
        pos_bound = [ARENA, ARENA]
        high = np.array(
            pos_bound + [self.max_speed] * 2
            + (pos_bound + [self.target_speed] * 2) * N_TARGETS
            + pos_bound + [self.adversary_speed] * 2,
            dtype=np.float32,
        )
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._obs_low = self.observation_space.low.astype(np.float64)
        self._obs_high = self.observation_space.high.astype(np.float64)
        # Velocity change per discrete action (index 0 = no thrust).
        t = self.thrust
        self._discrete_dv = ((0.0, 0.0), (t, 0.0), (-t, 0.0), (0.0, t), (0.0, -t))

        self._space: pymunk.Space | None = None
        self._agent: pymunk.Body | None = None
        self._adversary: pymunk.Body | None = None
        self._targets: list[pymunk.Body] = []
        self._target_speeds = [0.0] * N_TARGETS
        self._gather: np.ndarray | None = None
        self._buf = None
        self._raw: list[float] = []
        self._use_batch = True  # tests switch this off to compare with the fallback
        self._pending_respawn: list[int] = []
        self._renderer: _Renderer | None = None
        self._last_obs: np.ndarray | None = None

    # -- physics world --------------------------------------------------------------------------

    def _build_space(self, state: dict[str, np.ndarray]) -> None:
        """Create a fresh pymunk space holding the bodies in ``state`` (see :meth:`_snapshot`)."""
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0  # no global damping: the agent's drag is applied per env step
        space.collision_slop = 1e-4
        a, w = ARENA + _WALL_THICKNESS, _WALL_THICKNESS
        wall_filter = pymunk.ShapeFilter(categories=_CAT_WALL)
        corners = ((-a, -a), (a, -a), (a, a), (-a, a))
        for p, q in zip(corners, corners[1:] + corners[:1]):
            seg = pymunk.Segment(space.static_body, p, q, w)
            seg.elasticity, seg.friction, seg.filter = 1.0, 0.0, wall_filter
            space.add(seg)

        def puck(pos, vel, category: int, elasticity: float) -> pymunk.Body:
            body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, BODY_RADIUS))
            body.position = (float(pos[0]), float(pos[1]))
            body.velocity = (float(vel[0]), float(vel[1]))
            shape = pymunk.Circle(body, BODY_RADIUS)
            shape.elasticity, shape.friction = elasticity, 0.0
            shape.filter = pymunk.ShapeFilter(categories=category, mask=_CAT_WALL)
            space.add(body, shape)
            return body

        self._agent = puck(state["agent_pos"], state["agent_vel"], _CAT_AGENT, 0.5)
        self._targets = [
            puck(state["target_pos"][i], state["target_vel"][i], _CAT_TARGET, 1.0)
            for i in range(N_TARGETS)
        ]
        self._adversary = puck(state["adversary_pos"], state["adversary_vel"], _CAT_ADV, 0.5)
        tv = state["target_vel"]
        self._target_speeds = np.hypot(tv[:, 0], tv[:, 1]).tolist()
        self._space = space
        self._gather = None
        if _batch is not None and self._use_batch:
            # Map the batch buffer (records in the space's native body order) to our layout.
            buf = _batch.Buffer()
            _batch.get_space_bodies(space, _batch.BodyFields.BODY_ID, buf)
            ids = list(memoryview(buf.int_buf()).cast("P"))
            stride = _BATCH_LAYOUT.float_stride
            p_off = _BATCH_LAYOUT[_batch.BodyFields.POSITION][0]
            v_off = _BATCH_LAYOUT[_batch.BodyFields.VELOCITY][0]
            gather = []
            for body in (self._agent, *self._targets, self._adversary):
                base = ids.index(body.id) * stride
                gather += [base + p_off, base + p_off + 1, base + v_off, base + v_off + 1]
            self._gather = np.array(gather, dtype=np.intp)
            self._buf = _batch.Buffer()

    def _snapshot(self) -> dict[str, np.ndarray]:
        """The simulator state as plain arrays (used for pickling)."""
        return {
            "agent_pos": np.array(self._agent.position),
            "agent_vel": np.array(self._agent.velocity),
            "target_pos": np.array([b.position for b in self._targets]),
            "target_vel": np.array([b.velocity for b in self._targets]),
            "adversary_pos": np.array(self._adversary.position),
            "adversary_vel": np.array(self._adversary.velocity),
        }

    def _initial_state(self, options: dict[str, Any] | None) -> dict[str, np.ndarray]:
        rng = self.np_random
        j = self.start_jitter
        state = {
            "agent_pos": np.array(AGENT_START) + rng.uniform(-j, j, 2),
            "agent_vel": np.zeros(2),
            "target_pos": np.array(TARGET_STARTS) + rng.uniform(-j, j, (N_TARGETS, 2)),
            "adversary_pos": np.array(ADVERSARY_START) + rng.uniform(-j, j, 2),
            "adversary_vel": np.zeros(2),
        }
        angles = rng.uniform(0.0, 2.0 * np.pi, N_TARGETS)
        state["target_vel"] = self.target_speed * np.stack([np.cos(angles), np.sin(angles)], 1)
        if options:
            if not isinstance(options, dict):
                raise TypeError(f"reset options must be a dict, got {type(options).__name__}")
            unknown = sorted(set(options) - set(_RESET_OPTION_KEYS))
            if unknown:
                raise ValueError(
                    f"unknown PuckWorld reset option(s) {unknown}; "
                    f"known: {list(_RESET_OPTION_KEYS)}"
                )
            shapes = {"target_pos": (N_TARGETS, 2), "target_vel": (N_TARGETS, 2)}
            for key in _RESET_OPTION_KEYS:
                if key in options:
                    state[key] = _as_point_array(key, options[key], shapes.get(key, (2,)))
            inner = ARENA - BODY_RADIUS
            for key in ("agent_pos", "target_pos", "adversary_pos"):
                if np.abs(state[key]).max() > inner:
                    raise ValueError(
                        f"reset option {key!r} must lie within [-{inner}, {inner}]^2 (the arena "
                        f"minus the puck radius), got {state[key].tolist()}"
                    )
            if np.hypot(*state["agent_vel"]) > self.max_speed:
                raise ValueError(f"reset option 'agent_vel' exceeds max_speed={self.max_speed}")
            tv = state["target_vel"]
            if np.hypot(tv[:, 0], tv[:, 1]).max() > self.target_speed + 1e-12:
                raise ValueError(
                    f"reset option 'target_vel': every target speed must be <= "
                    f"target_speed={self.target_speed}"
                )
        return state

    # -- gymnasium API --------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._build_space(self._initial_state(options))
        self._pending_respawn = []
        obs = self._observe()
        return obs, {}

    def step(self, action):
        """Apply the thrust, advance the physics, and check the adversary's zone."""
        if self._space is None:
            raise RuntimeError("PuckWorld.step() called before reset()")
        dvx, dvy = self._action_to_dv(action)
        if self._pending_respawn:
            self._respawn(self._pending_respawn)
            self._pending_respawn = []
        raw = self._raw  # the simulator state after the previous step, as Python floats

        # Agent: drag, thrust (+ noise), speed limit.
        vx = raw[2] * self.drag + dvx
        vy = raw[3] * self.drag + dvy
        if self.velocity_noise > 0.0:
            nx, ny = self.np_random.normal(0.0, self.velocity_noise, 2).tolist()
            vx += nx
            vy += ny
        speed = math.hypot(vx, vy)
        if speed > self.max_speed:
            k = self.max_speed / speed
            vx *= k
            vy *= k
        self._agent.velocity = (vx, vy)

        # Adversary: head straight for the agent at constant speed.
        dx, dy = raw[0] - raw[16], raw[1] - raw[17]
        dist = math.hypot(dx, dy)
        k = self.adversary_speed / dist if dist > 1e-12 else 0.0
        self._adversary.velocity = (dx * k, dy * k)

        space, n = self._space, self.physics_substeps
        h = STEP_DT / n
        for _ in range(n):
            space.step(h)

        obs = self._observe()
        raw = self._raw
        # Targets bounce elastically; undo the tiny numerical drift of their speed, if any.
        for i, o in enumerate(OBS_TARGETS):
            got = math.hypot(raw[o + 2], raw[o + 3])
            want = self._target_speeds[i]
            if abs(got - want) > 1e-9 and got > 0.0:
                k = want / got
                raw[o + 2] *= k
                raw[o + 3] *= k
                self._targets[i].velocity = (raw[o + 2], raw[o + 3])

        # Decide on the float32 observation, with the labelling function's arithmetic, so that
        # "terminated" <=> event A and "relocated next step" <=> event T_i hold exactly.
        ol = obs.tolist()
        x, y = ol[0], ol[1]
        terminated = math.hypot(x - ol[16], y - ol[17]) < self.adversary_distance
        if self.respawn_targets:
            r = self.tracking_distance
            self._pending_respawn = [
                i for i, o in enumerate(OBS_TARGETS) if math.hypot(x - ol[o], y - ol[o + 1]) < r
            ]
        return obs, 0.0, terminated, False, {}

    def _action_to_dv(self, action) -> tuple[float, float]:
        if self.continuous:
            if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
                x, y = action.tolist()
                if math.isfinite(x) and math.isfinite(y):  # fast path (what agents pass)
                    t = self.thrust
                    return min(max(x, -1.0), 1.0) * t, min(max(y, -1.0), 1.0) * t
            try:
                a = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidActionError(
                    f"continuous PuckWorld action must be a 2-vector of floats, got {action!r}"
                ) from exc
            if a.shape != (2,):
                raise InvalidActionError(
                    f"continuous PuckWorld action must have shape (2,), got shape {a.shape}"
                )
            x, y = float(a[0]), float(a[1])
            if not (math.isfinite(x) and math.isfinite(y)):
                raise InvalidActionError(
                    f"continuous PuckWorld action must be finite, got {action!r}"
                )
            t = self.thrust
            return min(max(x, -1.0), 1.0) * t, min(max(y, -1.0), 1.0) * t
        try:
            if isinstance(action, (bool, np.bool_)):
                raise TypeError
            if isinstance(action, np.ndarray) and action.shape == (1,):
                action = action[0]
            idx = operator.index(action)
        except TypeError:
            raise InvalidActionError(
                f"discrete PuckWorld action must be an int in 0..4, got {action!r}"
            ) from None
        if not 0 <= idx < 5:
            raise InvalidActionError(f"discrete PuckWorld action must be in 0..4, got {idx}")
        return self._discrete_dv[idx]

    def _observe(self) -> np.ndarray:
        """Read the simulator into ``self._raw`` (float64 list, unclipped) and return the
        clipped float32 observation."""
        if self._gather is not None:
            buf = self._buf
            buf.clear()
            _batch.get_space_bodies(self._space, _BATCH_FIELDS, buf)
            raw = np.frombuffer(buf.float_buf(), dtype=np.float64)[self._gather]
        else:  # pymunk without the batch API: one property read per vector
            a, t1, t2, t3, b = self._agent, *self._targets, self._adversary
            raw = np.array([
                *a.position, *a.velocity,
                *t1.position, *t1.velocity,
                *t2.position, *t2.velocity,
                *t3.position, *t3.velocity,
                *b.position, *b.velocity,
            ])
        self._raw = raw.tolist()
        np.minimum(raw, self._obs_high, out=raw)
        np.maximum(raw, self._obs_low, out=raw)
        obs = raw.astype(np.float32)
        self._last_obs = obs
        return obs

    def _respawn(self, indices: Sequence[int]) -> None:
        """Move the given targets to random places >= 0.45 from the other targets and >= 0.3
        from the agent (rejection sampling from ``np_random``; the last draw after 100 tries)."""
        rng = self.np_random
        agent = np.array(self._agent.position)
        lim = ARENA - 0.2
        for i in indices:
            others = np.array([b.position for j, b in enumerate(self._targets) if j != i])
            for _ in range(100):
                p = rng.uniform(-lim, lim, 2)
                if np.hypot(*(p - agent)) >= 0.3 and np.hypot(*(others - p).T).min() >= 0.45:
                    break
            self._targets[i].position = (float(p[0]), float(p[1]))

    # -- rendering ------------------------------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "PuckWorld.render() called with render_mode=None; pass render_mode='rgb_array'"
            )
            return None
        if self._last_obs is None:
            raise RuntimeError("PuckWorld.render() called before reset()")
        if self._renderer is None:
            self._renderer = _Renderer(
                self.render_size, self.tracking_distance, self.adversary_distance
            )
        return self._renderer.draw(self._last_obs)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # -- pickling -------------------------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for key in ("_space", "_agent", "_adversary", "_targets", "_renderer", "_buf", "_gather"):
            state.pop(key, None)
        state["_sim_snapshot"] = None if self._space is None else self._snapshot()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        snapshot = state.pop("_sim_snapshot", None)
        self.__dict__.update(state)
        self._space, self._agent, self._adversary, self._targets = None, None, None, []
        self._renderer, self._buf, self._gather = None, None, None
        if snapshot is not None:
            speeds = self._target_speeds
            self._build_space(snapshot)
            self._target_speeds = speeds


# ----------------------------------------------------------------------------------------------
# Rendering helpers
# ----------------------------------------------------------------------------------------------

_AGENT_COLOUR, _ADV_COLOUR, _TARGET_COLOUR = "#2ca02c", "#d62728", "#1f77b4"


class _Renderer:
    """Draws PuckWorld frames with matplotlib's Agg canvas (no pyplot, no global state)."""

    def __init__(self, size: int, tracking_distance: float, adversary_distance: float) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle, Rectangle

        dpi = 100
        self.fig = Figure(figsize=(size / dpi, size / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(-ARENA, ARENA)
        ax.set_ylim(-ARENA, ARENA)
        ax.set_aspect("equal")
        ax.set_axis_off()
        ax.add_patch(Rectangle((-ARENA, -ARENA), 2 * ARENA, 2 * ARENA, fc="#f7f7f7", ec="k", lw=2))
        self.zone = Circle((0, 0), adversary_distance, fc=_ADV_COLOUR, alpha=0.25, ec="none")
        self.adv = Circle((0, 0), BODY_RADIUS, fc=_ADV_COLOUR, ec="k", lw=0.5)
        self.agent = Circle((0, 0), BODY_RADIUS, fc=_AGENT_COLOUR, ec="k", lw=0.5)
        self.rings, self.targets, self.labels = [], [], []
        for i in range(N_TARGETS):
            ring = Circle((0, 0), tracking_distance, fc="none", ec=_TARGET_COLOUR, ls="--", lw=0.8)
            dot = Circle((0, 0), BODY_RADIUS, fc=_TARGET_COLOUR, ec="k", lw=0.5)
            label = ax.text(0, 0, f"T{i + 1}", color=_TARGET_COLOUR, fontsize=10, weight="bold",
                            ha="center", va="bottom")
            ax.add_patch(ring)
            ax.add_patch(dot)
            self.rings.append(ring)
            self.targets.append(dot)
            self.labels.append(label)
        for patch in (self.zone, self.adv, self.agent):
            ax.add_patch(patch)

    def draw(self, obs: np.ndarray) -> np.ndarray:
        o = obs.astype(np.float64)
        self.agent.center = (o[0], o[1])
        for i, off in enumerate(OBS_TARGETS):
            c = (o[off], o[off + 1])
            self.rings[i].center = c
            self.targets[i].center = c
            self.labels[i].set_position((c[0], c[1] + 0.06))
        self.zone.center = self.adv.center = (o[16], o[17])
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.fig.clear()


def animate(frames: Sequence[np.ndarray], fps: float = 10):
    """A matplotlib ``FuncAnimation`` showing ``frames`` (H x W x 3 arrays) at ``fps``.

    In a notebook: ``HTML(animate(frames).to_jshtml())``. Uses a pyplot-free figure, so no
    stray static image is displayed.
    """
    from matplotlib.animation import FuncAnimation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    frames = list(frames)
    if not frames:
        raise ValueError("animate() needs at least one frame")
    first = np.asarray(frames[0])
    if first.ndim != 3 or first.shape[2] not in (3, 4):
        raise ValueError(f"frames must be H x W x 3 (or 4) arrays, got shape {first.shape}")
    for k, f in enumerate(frames):
        if np.shape(f) != first.shape:
            raise ValueError(f"frame {k} has shape {np.shape(f)}, frame 0 has {first.shape}")
    fps = _check_positive("fps", fps)
    h, w = first.shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    image = ax.imshow(first)

    def update(k: int):
        image.set_data(frames[k])
        return (image,)

    return FuncAnimation(fig, update, frames=len(frames), interval=1000.0 / fps, blit=True)


# ----------------------------------------------------------------------------------------------
# Events and labelling function
# ----------------------------------------------------------------------------------------------


class PuckEvent(Enum):
    """High-level PuckWorld events."""

    T_1 = auto()  #: the agent tracks target 1
    T_2 = auto()  #: the agent tracks target 2
    T_3 = auto()  #: the agent tracks target 3
    A = auto()  #: the agent is inside the adversary's proximity zone


PuckWorldEvent = PuckEvent  # the paper's name (Listing 1)


def _dist(obs: np.ndarray, off: int):
    """Distance between the agent and the body whose row starts at ``off``; works on one
    observation ``(20,)`` (returns a float) or a batch ``(N, 20)`` (returns an array)."""
    if obs.ndim == 1:
        return math.hypot(float(obs[0]) - float(obs[off]), float(obs[1]) - float(obs[off + 1]))
    return np.hypot(obs[..., 0] - obs[..., off], obs[..., 1] - obs[..., off + 1])


class PuckWorldLF(LabellingFunction):
    """Labels a PuckWorld transition from ``s'``: ``T_i`` while the agent is within
    ``tracking_distance`` of target i, ``A`` while it is within ``adversary_distance`` of the
    adversary. The thresholds default to the world's defaults; pass the world's values if you
    changed them (the registered ids do)."""

    event_enum = PuckEvent
    TARGET_THRESHOLD: float = TRACKING_DISTANCE
    ADVERSARY_THRESHOLD: float = ADVERSARY_DISTANCE

    def __init__(
        self,
        tracking_distance: float = TRACKING_DISTANCE,
        adversary_distance: float = ADVERSARY_DISTANCE,
    ) -> None:
        super().__init__()
        self.TARGET_THRESHOLD = _check_positive("tracking_distance", tracking_distance)
        self.ADVERSARY_THRESHOLD = _check_positive("adversary_distance", adversary_distance)

    @staticmethod
    def _unpack_obs(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(agent_pos, t1_pos, t2_pos, t3_pos)`` of an observation (Listing 1's helper)."""
        o = np.asarray(obs)
        return o[0:2], o[4:6], o[8:10], o[12:14]

    @event
    def on_track_t1(self, s, a, s_prime) -> PuckEvent | None:
        return PuckEvent.T_1 if _dist(s_prime, OBS_TARGETS[0]) < self.TARGET_THRESHOLD else None

    @event
    def on_track_t2(self, s, a, s_prime) -> PuckEvent | None:
        return PuckEvent.T_2 if _dist(s_prime, OBS_TARGETS[1]) < self.TARGET_THRESHOLD else None

    @event
    def on_track_t3(self, s, a, s_prime) -> PuckEvent | None:
        return PuckEvent.T_3 if _dist(s_prime, OBS_TARGETS[2]) < self.TARGET_THRESHOLD else None

    @event
    def on_adversary(self, s, a, s_prime) -> PuckEvent | None:
        return PuckEvent.A if _dist(s_prime, OBS_ADVERSARY) < self.ADVERSARY_THRESHOLD else None


# ----------------------------------------------------------------------------------------------
# Case-study machines
# ----------------------------------------------------------------------------------------------


class PuckSequenceRM(RewardMachine):
    """Case study 1: track T1, then T2, then T3 (the paper's Listing 1)."""

    def _get_state_transitions(self) -> dict:
        return {
            0: {"T_1": 1, "NOT T_1": 0},
            1: {"T_2": 2, "NOT T_2": 1},
            2: {"T_3": -1, "NOT T_3": 2},  # -1 is terminal
        }

    def _get_reward_transitions(self) -> dict:
        return {
            0: {"T_1": 10, "NOT T_1": self._nav_to_t1_reward},
            1: {"T_2": 10, "NOT T_2": self._nav_to_t2_reward},
            2: {"T_3": 1000, "NOT T_3": self._nav_to_t3_reward},
        }

    def _nav_to_t1_reward(self, s, a, s_prime):
        return -_dist(np.asarray(s_prime), OBS_TARGETS[0]) - 10.0

    def _nav_to_t2_reward(self, s, a, s_prime):
        return -_dist(np.asarray(s_prime), OBS_TARGETS[1]) - 5.0

    def _nav_to_t3_reward(self, s, a, s_prime):
        return -_dist(np.asarray(s_prime), OBS_TARGETS[2])


class PuckCountCRM(CountingRewardMachine):
    """Case study 2: track T1 n (+1) times, then T2 n (+1) times (the paper's Listing 3)."""

    def __init__(self, n: int = 10, **kwargs: Any) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be an int >= 0, got {n!r}")
        self.n = int(n)
        super().__init__(c_0=(self.n, self.n), **kwargs)

    def _get_state_transitions(self) -> dict:
        return {
            0: {"T_1 / (Z,-)": 1, "T_1 / (NZ,-)": 0, "NOT T_1 / (-,-)": 0},
            1: {"T_2 / (Z,Z)": -1, "T_2 / (Z,NZ)": 1, "NOT T_2 / (-,-)": 1},
        }

    def _get_counter_updates(self) -> dict:
        return {
            0: {"T_1 / (Z,-)": (0, 0), "T_1 / (NZ,-)": (-1, 0), "NOT T_1 / (-,-)": (0, 0)},
            1: {"T_2 / (Z,Z)": (0, 0), "T_2 / (Z,NZ)": (0, -1), "NOT T_2 / (-,-)": (0, 0)},
        }

    def _get_reward_transitions(self) -> dict:
        return {
            0: {"T_1 / (Z,-)": 10, "T_1 / (NZ,-)": 10, "NOT T_1 / (-,-)": self._nav_to_t1_reward},
            1: {"T_2 / (Z,Z)": 10, "T_2 / (Z,NZ)": 10, "NOT T_2 / (-,-)": self._nav_to_t2_reward},
        }

    def _nav_to_t1_reward(self, s, a, s_prime):
        return -_dist(np.asarray(s_prime), OBS_TARGETS[0]) - 10.0

    def _nav_to_t2_reward(self, s, a, s_prime):
        return -_dist(np.asarray(s_prime), OBS_TARGETS[1]) - 5.0


# ----------------------------------------------------------------------------------------------
# Registration
# ----------------------------------------------------------------------------------------------


def _lf_for(world: PuckWorld) -> PuckWorldLF:
    return PuckWorldLF(world.tracking_distance, world.adversary_distance)


def make_sequence_env(max_steps: int | None = 1000, **world_kwargs: Any) -> CrossProduct:
    """Case study 1: discrete PuckWorld x :class:`PuckSequenceRM`."""
    world_kwargs.setdefault("continuous", False)
    world = PuckWorld(**world_kwargs)
    return CrossProduct(world, PuckSequenceRM(), _lf_for(world), max_steps=max_steps)


def make_count_env(max_steps: int | None = 100, n: int = 10, **world_kwargs: Any) -> CrossProduct:
    """Case study 2: continuous PuckWorld x :class:`PuckCountCRM` (n)."""
    world_kwargs.setdefault("continuous", True)
    world = PuckWorld(**world_kwargs)
    return CrossProduct(world, PuckCountCRM(n=n), _lf_for(world), max_steps=max_steps)


_REGISTRATIONS: tuple[tuple[str, str, dict[str, Any], int | None], ...] = (
    ("gridworlds/PuckWorld-v0", "gridworlds.puck:PuckWorld", {"continuous": False}, 1000),
    ("gridworlds/PuckWorldContinuous-v0", "gridworlds.puck:PuckWorld", {"continuous": True}, 1000),
    ("gridworlds/PuckWorld-Sequence-v0", "gridworlds.puck:make_sequence_env", {}, None),
    ("gridworlds/PuckWorldContinuous-Count-v0", "gridworlds.puck:make_count_env", {}, None),
)

#: the ids :func:`register` adds to Gymnasium's registry.
ENV_IDS: tuple[str, ...] = tuple(r[0] for r in _REGISTRATIONS)


def register() -> None:
    """Register the PuckWorld ids with Gymnasium (idempotent: known ids are left alone)."""
    for env_id, entry_point, kwargs, max_episode_steps in _REGISTRATIONS:
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry_point,
            kwargs=dict(kwargs),
            max_episode_steps=max_episode_steps,
        )
