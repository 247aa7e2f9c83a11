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
  terminate on it). The ``-v1`` ids make this variant; case study 2 runs on it, case study 1
  on ``"sparse"`` (random play solves case 1's task here).
- ``"paper"`` — ``"published"`` plus what the paper's text adds (Fig. 3: "an episode
  terminates if the agent enters the adversary's proximity zone").
- ``"sparse"`` — ``"published"`` with a tracking distance of 0.03 instead of 0.15 (discrete
  and continuous alike): case study 1's world. With labels read correctly (as here), a
  uniform-random policy completes case 1's task on ``"published"`` in every episode; at 0.03
  it succeeds in 2 of 100 held-out episodes and the best constant action in 7 (0.05: 40-55%,
  0.04: 20-25%), so 0.03 is the least change of this kind that makes random play fail.
- ``"published-order"`` — ``"published"`` with the published examples' defect reproduced
  (``relocate_before_label=True``): a reached target relocates *within* the step, before
  the observation the label reads, so an arrival is labelled only when the target happens
  to land near the agent again (random play: 0 of 100 episodes, best constant action 2 of
  400). This is what made the published case-1 task sparse; it is a labelled variant, not
  our semantics (an event that happened is reported).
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
- ``gridworlds/PuckWorld-Sequence-v1``: case study 1's task, ``CrossProduct(PuckWorld(variant=
  "published"), PuckSequenceRM(), PuckWorldLF(), max_steps=1000)``; the study makes it with
  ``variant="sparse"``.
- ``gridworlds/PuckWorldContinuous-Count-v1``: case study 2, ``CrossProduct(PuckWorld(
  continuous=True, variant="published"), PuckCountCRM(), PuckWorldLF(), max_steps=100)``.
- ``gridworlds/PuckWorld-v0``, ``gridworlds/PuckWorldContinuous-v0`` (1000 steps each),
  ``gridworlds/PuckWorld-Sequence-v0``, ``gridworlds/PuckWorldContinuous-Count-v0``: the
  same on the ``"arena"`` variant.

Keyword arguments of ``gymnasium.make`` go to :class:`PuckWorld` (``variant`` and any
:class:`PuckConfig` field; plus ``max_steps`` for the cross-product ids, ``n`` for the
counting task).
"""

from gridworlds import core
from gridworlds.puck import tasks, world
from gridworlds.puck.tasks import *  # noqa: F403  (the package is its two modules)
from gridworlds.puck.world import *  # noqa: F403

#: every id of this world in :data:`gridworlds.core.REGISTRATIONS`.
ENV_IDS: tuple[str, ...] = core.ids_of("puck")
register = core.registrar("puck")


#: what the world and its tasks export (each module's ``__all__``), and the registration.
__all__ = ["ENV_IDS", "register", *world.__all__, *tasks.__all__]
