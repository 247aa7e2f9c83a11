"""PuckWorld: a continuous-state control world simulated with pymunk, and its two case studies.

Description
-----------
An agent puck moves in the square ``[-1, 1]^2`` with three targets ``T1, T2, T3`` and an
adversary that chases it (the PuckWorld of the paper's case studies). Everything is
simulated by pymunk with a fixed number of physics sub-steps per environment step, so a
trajectory is a deterministic function of the reset seed and the actions (plus the seeded
velocity noise, if enabled). All randomness comes from ``self.np_random``.

The world comes in **variants** (``PuckWorld(variant=...)``, ``gymnasium.make(id,
variant=...)``), each a :class:`PuckConfig` per action type (:data:`VARIANTS`,
:func:`puck_config`); any field can be overridden by keyword (``PuckWorld(variant=
"published", velocity_noise=0.0)``):

- ``"published"`` — as close to the published PyCRM examples as the pymunk model allows:
  a wrap-around square (a puck leaving one side re-enters on the other), 4 thrust actions of
  0.05 per step, the speed limited to 0.15 per step on each axis, no drag; discrete
  actions add velocity noise (sd 0.01 per step) and the targets are placed uniformly at
  random (at least 0.45 apart) and relocate once reached; continuous actions change the
  velocity by up to 0.1 per step, without noise, and the targets stay at three corners; the
  adversary starts at ``(0.8, 0.8)`` and steps 0.0005 (discrete) or 0.005 (continuous) along
  each axis towards the agent, and never ends the episode (the published examples never
  terminate on it). The case studies run on this variant (the ``-v1`` ids).
- ``"paper"`` — ``"published"`` plus what the paper's text adds (Fig. 3: "an episode
  terminates if the agent enters the adversary's proximity zone").
- ``"arena"`` — this library's first world (the ``-v0`` ids and ``PuckWorld()``'s default):
  a walled arena (bodies bounce off the sides), 5 actions (one is "no thrust") of 0.03 per
  step, drag 0.95, the speed limited to 0.1 per step on its norm, targets drifting in
  straight lines from three jittered corners, a faster adversary (0.01 per step, from near
  ``(0.75, -0.75)``) that ends the episode; no noise, no relocation by default.

Deviations from the published examples, per variant (``disc.`` / ``cont.``: the discrete
and continuous worlds; "per step" values are the published ones, ours are per time unit,
ten times larger, since one step lasts :data:`STEP_DT` = 0.1):

.. list-table::
   :header-rows: 1
   :widths: 18 22 22 22 16

   * - parameter
     - published examples
     - ``published`` variant
     - ``arena`` variant
     - why
   * - boundary
     - wrap-around; a crossing coordinate is *set* to the opposite edge
     - wrap-around, the overshoot kept (a true torus)
     - walls (elastic bounce)
     - the published reset loses up to 0.15 of a move; walls keep distances Euclidean
   * - actions
     - disc.: 4 (+-0.05 on one axis); cont.: ``Box(-0.1, 0.1, (2,))``
     - disc.: the same 4 (``thrust`` 0.5); cont.: ``Box(-1, 1, (2,))`` times ``thrust`` 1.0
     - disc.: 5 (0 = no thrust), 0.03; cont.: ``Box(-1, 1)`` times 0.3
     - a normalised ``Box`` is what SB3's continuous agents expect; the same velocity changes
   * - speed limit
     - 0.15 per axis (clip each component)
     - the same (``max_speed`` 1.5, ``speed_limit="axis"``)
     - 0.1 on the norm
     -
   * - drag
     - none
     - none (1.0)
     - 0.95 per step
     -
   * - velocity noise
     - disc.: N(0, 0.01) per axis per step; cont.: none
     - the same (sd 0.1 per time unit)
     - none
     -
   * - targets
     - disc.: uniform in the square, > 0.45 apart, relocated when reached (before the
       label is computed, so ~98% of arrivals go unlabelled); cont.: fixed at the corners
     - disc.: the same, relocated at the start of the *next* step (every arrival is
       labelled); cont.: fixed at the corners
     - near the corners (jitter 0.1), drifting at 0.005 per step, bouncing off the walls
     - relocating before the label is read loses the event it should report
   * - adversary
     - from (0.8, 0.8); 0.0005 (disc.) / 0.005 (cont.) per axis per step, towards the
       agent's *new* position
     - the same, towards the agent's position at the start of the step
     - from near (0.75, -0.75), 0.01 per step straight at the agent
     - pymunk moves all bodies at once; the difference is below 0.0005 per step
   * - adversary zone (0.1)
     - labelled (event ``A``), never ends the episode
     - the same; ``"paper"``: ends the episode (the paper's Fig. 3)
     - ends the episode
     -
   * - observation
     - 12 numbers: agent position and velocity, the three target positions, the adversary
       position
     - 20 numbers: also each target's and the adversary's velocity (always 0 for the
       targets, ``+-0.005`` / ``+-0.05`` per axis for the adversary); velocities per time unit
     - the same 20 numbers
     - one layout for every variant, labelling function and reward; the extra numbers carry
       no information the 12 do not (the adversary's velocity is a function of positions)
   * - agent start
     - (0, 0), at rest
     - the same
     - (0, 0) jittered by up to 0.1 per axis
     -
   * - episode length
     - case study 1: 1000 steps; case study 2: 100 steps
     - the same
     - the same
     -

Units: one environment step lasts ``STEP_DT = 0.1`` time units; speeds are in arena units
per time unit, so an agent at a speed of 1.0 covers 0.1 per step. The number of physics
steps per environment step is fixed per instance (``physics_substeps``): with walls, enough
that no puck can tunnel into a wall; with wrap-around nothing collides (pucks pass through
each other), so one step integrates the constant velocities exactly.

``reset(options=...)`` can place the bodies exactly: keys ``agent_pos``, ``agent_vel``,
``target_pos`` (3 x 2), ``target_vel`` (3 x 2) and ``adversary_pos``. A new pymunk space is
built on every reset, so nothing of the previous episode leaks into the next.

With ``respawn_targets=True``, a target that the agent tracks at the end of a step is moved
to a fresh random place (at least ``target_separation`` from the other targets and
``respawn_clearance`` from the agent) at the *start of the next step*: the observation that
reports the arrival (the ``s'`` the labelling function reads) still shows the target where
the agent reached it, so the ``T_i`` event fires on every arrival. (The published
implementation relocated first, losing ~98% of the events.)

Actions
-------
Discrete (``continuous=False``, the default): ``Discrete(5)`` with ``noop_action=True``
(``"arena"``): 0 = no thrust, 1 = thrust +x (right), 2 = thrust -x (left), 3 = thrust +y
(up), 4 = thrust -y (down); ``Discrete(4)`` without it (``"published"``, ``"paper"``):
0 = +x, 1 = -x, 2 = +y, 3 = -y (the published order). A thrust changes the agent's
velocity by ``thrust`` along that axis.
Continuous (``continuous=True``): ``Box(-1, 1, (2,), float32)``, a velocity change of
``action * thrust`` (values outside ``[-1, 1]`` are clipped; a wrong shape or a non-finite
value raises :class:`InvalidActionError`).
Each step the agent's velocity is first multiplied by ``drag``, then the thrust (and, if
``velocity_noise > 0``, seeded Gaussian noise of that standard deviation per axis) is
added, then the speed is limited to ``max_speed`` (on the norm, or on each component with
``speed_limit="axis"``).

Observation
-----------
``Box(float32, shape (20,))``: five rows of ``(x, y, vx, vy)``, flattened, for the agent,
``T1``, ``T2``, ``T3`` and the adversary, in that order (see ``OBS_*`` index constants and
:func:`unpack_obs`). Bounds: positions in ``[-1, 1]``; velocity components of the agent in
``[-max_speed, max_speed]``, of the targets in ``[-target_speed, target_speed]``, of the
adversary in ``[-adversary_speed, adversary_speed]`` (a speed of 0 gets the bound 1).
Observations are clipped to the bounds, so the space really contains every observation.

Events
------
:class:`PuckEvent` has ``T_1, T_2, T_3`` (the agent is within ``tracking_distance``, 0.15,
of that target in ``s'``) and ``A`` (the agent is within ``adversary_distance``, 0.1, of
the adversary in ``s'``). :class:`PuckWorldLF` detects them.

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
With ``adversary_terminates=True`` (``"arena"``, ``"paper"``) the ground episode terminates
when the agent enters the adversary's proximity zone (distance < ``adversary_distance``);
the ``"published"`` variant never terminates by itself. The ground reward is always 0 (the
task rewards come from the machines). The ground env never truncates by itself; the
registered ids add a time limit. In a cross-product the episode also terminates when the
machine reaches a terminal state, and truncates after ``max_steps``.

Registered ids
--------------
- ``gridworlds/PuckWorld-v1``: the ground world, ``"published"`` variant, discrete actions,
  1000-step time limit; ``gridworlds/PuckWorldContinuous-v1``: continuous actions, 100 steps.
- ``gridworlds/PuckWorld-Sequence-v1``: case study 1, ``CrossProduct(PuckWorld(variant=
  "published"), PuckSequenceRM(), PuckWorldLF(), max_steps=1000)``.
- ``gridworlds/PuckWorldContinuous-Count-v1``: case study 2, ``CrossProduct(PuckWorld(
  continuous=True, variant="published"), PuckCountCRM(), PuckWorldLF(), max_steps=100)``.
- ``gridworlds/PuckWorld-v0``, ``gridworlds/PuckWorldContinuous-v0`` (1000 steps each),
  ``gridworlds/PuckWorld-Sequence-v0``, ``gridworlds/PuckWorldContinuous-Count-v0``: the
  same on the ``"arena"`` variant.

Keyword arguments of ``gymnasium.make`` go to :class:`PuckWorld` (``variant`` and any
:class:`PuckConfig` field; plus ``max_steps`` for the cross-product ids, ``n`` for the
counting task).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, auto
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

try:  # the light install (pip install crm-rl) has no pymunk: PuckWorld is in crm-rl[deep]
    import pymunk
except ModuleNotFoundError:
    pymunk = None

try:  # pymunk's batch API reads every body in one call (5x faster than property reads)
    import pymunk.batch as _batch

    _BATCH_FIELDS = _batch.BodyFields.POSITION | _batch.BodyFields.VELOCITY
    _BATCH_LAYOUT = _batch.get_body_layout(_BATCH_FIELDS)
except (ImportError, AttributeError):  # older pymunk: fall back to property reads
    _batch = None

from crm.automaton import CountingRewardMachine, RewardMachine
from crm.crossproduct import CrossProduct
from crm.errors import MissingExtraError
from crm.label import LabellingFunction, event
from gridworlds.core import check_render_mode, warn_no_render_mode

__all__ = [
    "ENV_IDS",
    "VARIANTS",
    "InvalidActionError",
    "PuckConfig",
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
    "puck_config",
    "register",
    "unpack_obs",
]

# ----------------------------------------------------------------------------------------------
# Constants
# ----------------------------------------------------------------------------------------------

ARENA: float = 1.0  #: half-width of the square arena [-ARENA, ARENA]^2
STEP_DT: float = 0.1  #: simulated time per environment step
PHYSICS_SUBSTEPS: int = 4  #: pymunk steps per environment step with walls (more if fast)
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


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


# ----------------------------------------------------------------------------------------------
# Configuration and variants
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PuckConfig:
    """The physical parameters of a PuckWorld (speeds per time unit; a step is 0.1 time units).

    Make one with :func:`puck_config` (a named variant) and change fields with
    :func:`dataclasses.replace`, or pass fields as keywords to :class:`PuckWorld`. The
    module docstring compares the variants with the published examples.

    Example:
        >>> import dataclasses
        >>> cfg = puck_config("published")
        >>> cfg.boundary, cfg.noop_action, cfg.thrust, cfg.adversary_terminates
        ('wrap', False, 0.5, False)
        >>> dataclasses.replace(cfg, adversary_terminates=True) == puck_config("paper")
        True
        >>> PuckConfig(boundary="torus")
        Traceback (most recent call last):
        ...
        ValueError: boundary must be one of 'walls', 'wrap', got 'torus'
    """

    boundary: str = "walls"  #: ``"walls"`` (elastic bounce) or ``"wrap"`` (a torus)
    noop_action: bool = True  #: discrete actions include 0 = "no thrust" (5 actions, else 4)
    thrust: float = 0.3  #: velocity change of one action (a unit continuous action)
    max_speed: float = 1.0  #: the agent's speed limit
    speed_limit: str = "norm"  #: ``"norm"`` (limit the speed) or ``"axis"`` (each component)
    drag: float = 0.95  #: the agent's velocity is multiplied by this every step, in [0, 1]
    velocity_noise: float = 0.0  #: sd of the Gaussian noise added to each velocity component
    target_placement: str = "corners"  #: ``"corners"`` (jittered) or ``"uniform"`` (random)
    target_speed: float = 0.05  #: targets drift at this speed in a random direction
    target_separation: float = 0.45  #: random placements keep targets this far apart
    respawn_targets: bool = False  #: move a tracked target to a random place next step
    respawn_clearance: float = 0.3  #: a relocated target lands at least this far from the agent
    adversary_start: tuple[float, float] = ADVERSARY_START  #: before jitter
    adversary_speed: float = 0.1  #: the adversary's speed (per axis with ``"axis"`` motion)
    adversary_motion: str = "direct"  #: ``"direct"`` (straight at the agent) or ``"axis"``
    adversary_terminates: bool = True  #: entering the adversary's zone ends the episode
    tracking_distance: float = TRACKING_DISTANCE  #: event ``T_i`` closer than this
    adversary_distance: float = ADVERSARY_DISTANCE  #: event ``A`` closer than this
    start_jitter: float = 0.1  #: uniform jitter (per axis, <= 0.2) of the start positions

    def __post_init__(self) -> None:
        _check_choice("boundary", self.boundary, ("walls", "wrap"))
        _check_choice("speed_limit", self.speed_limit, ("norm", "axis"))
        _check_choice("target_placement", self.target_placement, ("corners", "uniform"))
        _check_choice("adversary_motion", self.adversary_motion, ("direct", "axis"))
        for name in ("noop_action", "respawn_targets", "adversary_terminates"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("thrust", "max_speed", "tracking_distance", "adversary_distance"):
            _check_positive(name, getattr(self, name))
        for name in ("drag", "velocity_noise", "target_speed", "target_separation",
                     "respawn_clearance", "adversary_speed", "start_jitter"):
            _check_positive(name, getattr(self, name), allow_zero=True)
        if self.drag > 1:
            raise ValueError(f"drag must be in [0, 1], got {self.drag}")
        if self.start_jitter > 0.2:
            raise ValueError(f"start_jitter must be <= 0.2, got {self.start_jitter}")
        if self.target_separation > 0.9:
            raise ValueError(f"target_separation must be <= 0.9 (three targets must fit), "
                             f"got {self.target_separation}")
        start = _as_point_array("adversary_start", self.adversary_start, (2,))
        if np.abs(start).max() + self.start_jitter > ARENA - BODY_RADIUS:
            raise ValueError(f"adversary_start plus start_jitter must lie within the arena, "
                             f"got {self.adversary_start}")
        object.__setattr__(self, "adversary_start", (float(start[0]), float(start[1])))


_PUBLISHED_DISCRETE = PuckConfig(
    boundary="wrap", noop_action=False, thrust=0.5, max_speed=1.5, speed_limit="axis",
    drag=1.0, velocity_noise=0.1, target_placement="uniform", target_speed=0.0,
    target_separation=0.45, respawn_targets=True, respawn_clearance=0.0,
    adversary_start=(0.8, 0.8), adversary_speed=0.005, adversary_motion="axis",
    adversary_terminates=False, start_jitter=0.0,
)
_PUBLISHED_CONTINUOUS = dataclasses.replace(
    _PUBLISHED_DISCRETE, thrust=1.0, velocity_noise=0.0, target_placement="corners",
    respawn_targets=False, adversary_speed=0.05,
)

#: the named variants: ``{name: (discrete config, continuous config)}`` (see the module
#: docstring for what each matches and where it deviates from the published examples).
VARIANTS: dict[str, tuple[PuckConfig, PuckConfig]] = {
    "arena": (PuckConfig(), PuckConfig()),
    "published": (_PUBLISHED_DISCRETE, _PUBLISHED_CONTINUOUS),
    "paper": (dataclasses.replace(_PUBLISHED_DISCRETE, adversary_terminates=True),
              dataclasses.replace(_PUBLISHED_CONTINUOUS, adversary_terminates=True)),
}


def puck_config(variant: str = "arena", continuous: bool = False, **overrides: Any) -> PuckConfig:
    """The :class:`PuckConfig` of a named variant, with some fields replaced.

    Args:
        variant: a key of :data:`VARIANTS` (``"published"``, ``"paper"``, ``"arena"``).
        continuous: the configuration of the continuous-action world.
        **overrides: :class:`PuckConfig` fields to replace.

    Returns:
        The (frozen) configuration.

    Raises:
        ValueError: an unknown variant; TypeError: an unknown field.

    Example:
        >>> puck_config("published", continuous=True).target_placement
        'corners'
        >>> puck_config("published").target_placement
        'uniform'
        >>> puck_config("arena", velocity_noise=0.05).velocity_noise
        0.05
        >>> puck_config("pubished")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: unknown PuckWorld variant 'pubished' (did you mean 'published'?); known: ...
    """
    if variant not in VARIANTS:
        import difflib

        close = difflib.get_close_matches(str(variant), list(VARIANTS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown PuckWorld variant {variant!r}{hint}; "
                         f"known: {', '.join(VARIANTS)}")
    fields = {f.name for f in dataclasses.fields(PuckConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise TypeError(f"unknown PuckWorld parameter(s) {unknown}; the parameters are the "
                        f"PuckConfig fields: {', '.join(sorted(fields))}")
    config = VARIANTS[variant][1 if continuous else 0]
    return dataclasses.replace(config, **overrides) if overrides else config


# ----------------------------------------------------------------------------------------------
# The ground environment
# ----------------------------------------------------------------------------------------------


class PuckWorld(gym.Env):
    """The PuckWorld ground environment (see the module docstring for the full description).

    Args:
        continuous: continuous actions (a 2-D velocity change) instead of discrete thrusts.
        render_mode: ``None`` or ``"rgb_array"``.
        variant: the named :class:`PuckConfig` to start from (``"arena"``, ``"published"``,
            ``"paper"``; see :data:`VARIANTS`).
        config: a :class:`PuckConfig` to use instead of a named variant.
        render_size: pixels per side of a rendered frame.
        **overrides: :class:`PuckConfig` fields replacing the variant's (``max_speed``,
            ``thrust``, ``drag``, ``velocity_noise``, ``respawn_targets``, ...). Every field
            is also readable as an attribute of the env (``env.max_speed``).

    Example:
        >>> env = PuckWorld(variant="published")
        >>> env.action_space, env.observation_space.shape, env.boundary
        (Discrete(4), (20,), 'wrap')
        >>> obs, info = env.reset(seed=0)
        >>> unpack_obs(obs).agent_pos.tolist(), unpack_obs(obs).adversary_pos.tolist()
        ([0.0, 0.0], [0.800000011920929, 0.800000011920929])
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        continuous: bool = False,
        render_mode: str | None = None,
        *,
        variant: str = "arena",
        config: PuckConfig | None = None,
        render_size: int = 400,
        **overrides: Any,
    ) -> None:
        if pymunk is None:
            raise MissingExtraError("PuckWorld", "deep", ["pymunk"])
        if not isinstance(continuous, bool):
            raise TypeError(f"continuous must be a bool, got {type(continuous).__name__}")
        render_mode = check_render_mode(render_mode, self.metadata, "PuckWorld")
        #: the variant this world started from (``"custom"`` for an explicit ``config``)
        self.variant = variant if config is None else "custom"
        if config is None:
            config = puck_config(variant, continuous, **overrides)
        elif not isinstance(config, PuckConfig):
            raise TypeError(f"config must be a PuckConfig, got {type(config).__name__}")
        elif overrides:
            config = dataclasses.replace(config, **overrides)
        self.continuous = continuous
        self.render_mode = render_mode
        self.config = config
        for f in dataclasses.fields(PuckConfig):  # every field readable as an attribute
            setattr(self, f.name, getattr(config, f.name))
        if isinstance(render_size, bool) or not isinstance(render_size, int) or render_size < 32:
            raise ValueError(f"render_size must be an int >= 32, got {render_size!r}")
        self.render_size = render_size
        self._wrap = config.boundary == "wrap"
        self._axis_limit = config.speed_limit == "axis"
        self._axis_adversary = config.adversary_motion == "axis"
        # Fixed number of physics steps per env step. With walls: at least PHYSICS_SUBSTEPS,
        # and enough that no body moves more than 3/4 of its radius per physics step (a
        # puck's centre then never crosses a wall's face, so the position bounds hold without
        # clipping). With wrap-around nothing collides: one step integrates exactly.
        agent_top = config.max_speed * (math.sqrt(2.0) if self._axis_limit else 1.0)
        adversary_top = config.adversary_speed * (math.sqrt(2.0) if self._axis_adversary else 1.0)
        fastest = max(agent_top, config.target_speed, adversary_top)
        self.physics_substeps = 1 if self._wrap else max(
            PHYSICS_SUBSTEPS, math.ceil(fastest * STEP_DT / (0.75 * BODY_RADIUS))
        )

        if continuous:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(5 if config.noop_action else 4)
        pos_bound = [ARENA, ARENA]
        # a zero speed gets a unit bound: a Box whose low equals its high is degenerate (and
        # Gymnasium's checker warns about it); the observed value stays 0 either way
        target_bound = config.target_speed or 1.0
        adversary_bound = config.adversary_speed or 1.0
        high = np.array(
            pos_bound + [config.max_speed] * 2
            + (pos_bound + [target_bound] * 2) * N_TARGETS
            + pos_bound + [adversary_bound] * 2,
            dtype=np.float32,
        )
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._obs_low = self.observation_space.low.astype(np.float64)
        self._obs_high = self.observation_space.high.astype(np.float64)
        # Velocity change per discrete action (with the no-thrust action first, if any).
        t = config.thrust
        moves = ((t, 0.0), (-t, 0.0), (0.0, t), (0.0, -t))
        self._discrete_dv = (((0.0, 0.0),) + moves) if config.noop_action else moves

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

    def __repr__(self) -> str:
        kind = "continuous" if self.continuous else "discrete"
        return f"PuckWorld({kind}, variant={self.variant!r})"

    # -- physics world --------------------------------------------------------------------------

    def _build_space(self, state: dict[str, np.ndarray]) -> None:
        """Create a fresh pymunk space holding the bodies in ``state`` (see :meth:`_snapshot`)."""
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0  # no global damping: the agent's drag is applied per env step
        space.collision_slop = 1e-4
        if not self._wrap:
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

    def _placement_limit(self) -> float:
        """Random target positions lie in ``[-limit, limit]^2``."""
        return ARENA if self._wrap else ARENA - 0.2

    def _place_target(self, others: np.ndarray, agent: np.ndarray | None) -> np.ndarray:
        """A uniform random target position at least ``target_separation`` from ``others``
        (k x 2) and, if ``agent`` is given, ``respawn_clearance`` from it (rejection sampling
        from ``np_random``; the last draw after 100 tries)."""
        rng, lim = self.np_random, self._placement_limit()
        sep, clear = self.target_separation, self.respawn_clearance
        for _ in range(100):
            p = rng.uniform(-lim, lim, 2)
            far = len(others) == 0 or np.hypot(*(others - p).T).min() >= sep
            if far and (agent is None or np.hypot(*(p - agent)) >= clear):
                break
        return p

    def _initial_state(self, options: dict[str, Any] | None) -> dict[str, np.ndarray]:
        rng = self.np_random
        j = self.start_jitter
        state = {
            "agent_pos": np.array(AGENT_START) + rng.uniform(-j, j, 2),
            "agent_vel": np.zeros(2),
            "target_pos": np.array(TARGET_STARTS) + rng.uniform(-j, j, (N_TARGETS, 2)),
            "adversary_pos": np.array(self.adversary_start) + rng.uniform(-j, j, 2),
            "adversary_vel": np.zeros(2),
        }
        angles = rng.uniform(0.0, 2.0 * np.pi, N_TARGETS)
        state["target_vel"] = self.target_speed * np.stack([np.cos(angles), np.sin(angles)], 1)
        if self.target_placement == "uniform":
            placed = np.zeros((0, 2))
            for _ in range(N_TARGETS):
                placed = np.vstack([placed, self._place_target(placed, None)])
            state["target_pos"] = placed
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
            inner = ARENA if self._wrap else ARENA - BODY_RADIUS
            for key in ("agent_pos", "target_pos", "adversary_pos"):
                if np.abs(state[key]).max() > inner:
                    where = "the square" if self._wrap else "the arena minus the puck radius"
                    raise ValueError(
                        f"reset option {key!r} must lie within [-{inner}, {inner}]^2 ({where}), "
                        f"got {state[key].tolist()}"
                    )
            v = state["agent_vel"]
            top = np.abs(v).max() if self._axis_limit else np.hypot(*v)
            if top > self.max_speed:
                raise ValueError(f"reset option 'agent_vel' exceeds max_speed={self.max_speed}")
            tv = state["target_vel"]
            if np.hypot(tv[:, 0], tv[:, 1]).max() > self.target_speed + 1e-12:
                raise ValueError(
                    f"reset option 'target_vel': every target speed must be <= "
                    f"target_speed={self.target_speed}"
                )
        return state

    # -- gymnasium API --------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (see the module docstring for the start state and ``options``)."""
        super().reset(seed=seed)
        self._build_space(self._initial_state(options))
        self._pending_respawn = []
        obs = self._observe()
        return obs, {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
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
        top = self.max_speed
        if self._axis_limit:
            vx, vy = min(max(vx, -top), top), min(max(vy, -top), top)
        else:
            speed = math.hypot(vx, vy)
            if speed > top:
                k = top / speed
                vx *= k
                vy *= k
        self._agent.velocity = (vx, vy)

        # Adversary: towards the agent, straight or one fixed step along each axis.
        dx, dy = raw[0] - raw[16], raw[1] - raw[17]
        if self._axis_adversary:
            s = self.adversary_speed
            self._adversary.velocity = (math.copysign(s, dx) if dx else 0.0,
                                        math.copysign(s, dy) if dy else 0.0)
        else:
            dist = math.hypot(dx, dy)
            k = self.adversary_speed / dist if dist > 1e-12 else 0.0
            self._adversary.velocity = (dx * k, dy * k)

        space, n = self._space, self.physics_substeps
        h = STEP_DT / n
        for _ in range(n):
            space.step(h)
        if self._wrap:
            self._wrap_bodies()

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
        terminated = (self.adversary_terminates
                      and math.hypot(x - ol[16], y - ol[17]) < self.adversary_distance)
        if self.respawn_targets:
            r = self.tracking_distance
            self._pending_respawn = [
                i for i, o in enumerate(OBS_TARGETS) if math.hypot(x - ol[o], y - ol[o + 1]) < r
            ]
        return obs, 0.0, terminated, False, {}

    def _wrap_bodies(self) -> None:
        """Move every body that left the square to the opposite side (keeping the overshoot)."""
        for body in (self._agent, *self._targets, self._adversary):
            x, y = body.position
            if -ARENA <= x <= ARENA and -ARENA <= y <= ARENA:
                continue
            span = 2.0 * ARENA
            x = (x + ARENA) % span - ARENA if not -ARENA <= x <= ARENA else x
            y = (y + ARENA) % span - ARENA if not -ARENA <= y <= ARENA else y
            body.position = (x, y)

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
        n = len(self._discrete_dv)
        try:
            if isinstance(action, (bool, np.bool_)):
                raise TypeError
            if isinstance(action, np.ndarray) and action.shape == (1,):
                action = action[0]
            idx = operator.index(action)
        except TypeError:
            raise InvalidActionError(
                f"discrete PuckWorld action must be an int in 0..{n - 1}, got {action!r}"
            ) from None
        if not 0 <= idx < n:
            raise InvalidActionError(f"discrete PuckWorld action must be in 0..{n - 1}, got {idx}")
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
        """Move the given targets to random places (see :meth:`_place_target`)."""
        agent = np.array(self._agent.position)
        for i in indices:
            others = np.array([b.position for j, b in enumerate(self._targets) if j != i])
            p = self._place_target(others, agent)
            self._targets[i].position = (float(p[0]), float(p[1]))

    # -- rendering ------------------------------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            warn_no_render_mode("PuckWorld", self.metadata)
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


def make_sequence_env(max_steps: int | None = 1000, variant: str = "arena",
                      **world_kwargs: Any) -> CrossProduct:
    """Case study 1: discrete PuckWorld (``variant``, see :data:`VARIANTS`) x
    :class:`PuckSequenceRM`, ``max_steps`` steps per episode.

    Example:
        >>> env = make_sequence_env(variant="published")
        >>> env.action_space, env.observation_space.shape, env.ground_env.boundary
        (Discrete(4), (24,), 'wrap')
    """
    world_kwargs.setdefault("continuous", False)
    world = PuckWorld(variant=variant, **world_kwargs)
    return CrossProduct(world, PuckSequenceRM(), _lf_for(world), max_steps=max_steps)


def make_count_env(max_steps: int | None = 100, n: int = 10, variant: str = "arena",
                   **world_kwargs: Any) -> CrossProduct:
    """Case study 2: continuous PuckWorld (``variant``, see :data:`VARIANTS`) x
    :class:`PuckCountCRM` (``n``), ``max_steps`` steps per episode.

    Example:
        >>> env = make_count_env(variant="published")
        >>> env.action_space, env.observation_space.shape, env.ground_env.target_placement
        (Box(-1.0, 1.0, (2,), float32), (25,), 'corners')
    """
    world_kwargs.setdefault("continuous", True)
    world = PuckWorld(variant=variant, **world_kwargs)
    return CrossProduct(world, PuckCountCRM(n=n), _lf_for(world), max_steps=max_steps)


_WORLD = "gridworlds.puck:PuckWorld"
_REGISTRATIONS: tuple[tuple[str, str, dict[str, Any], int | None], ...] = (
    ("gridworlds/PuckWorld-v1", _WORLD, {"continuous": False, "variant": "published"}, 1000),
    ("gridworlds/PuckWorldContinuous-v1", _WORLD, {"continuous": True, "variant": "published"},
     100),
    ("gridworlds/PuckWorld-Sequence-v1", "gridworlds.puck:make_sequence_env",
     {"variant": "published"}, None),
    ("gridworlds/PuckWorldContinuous-Count-v1", "gridworlds.puck:make_count_env",
     {"variant": "published"}, None),
    ("gridworlds/PuckWorld-v0", _WORLD, {"continuous": False, "variant": "arena"}, 1000),
    ("gridworlds/PuckWorldContinuous-v0", _WORLD, {"continuous": True, "variant": "arena"}, 1000),
    ("gridworlds/PuckWorld-Sequence-v0", "gridworlds.puck:make_sequence_env",
     {"variant": "arena"}, None),
    ("gridworlds/PuckWorldContinuous-Count-v0", "gridworlds.puck:make_count_env",
     {"variant": "arena"}, None),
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
