"""Tests of PuckWorld (gridworlds/puck.py): the pymunk ground env, its labelling function, the two
case-study machines and the registered ids."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gridworlds  # noqa: F401  (registers the ids)
from crm.crossproduct import CrossProduct
from gridworlds import puck
from gridworlds.puck import (
    ENV_IDS,
    OBS_ADVERSARY,
    OBS_TARGETS,
    InvalidActionError,
    PuckCountCRM,
    PuckEvent,
    PuckSequenceRM,
    PuckWorld,
    PuckWorldLF,
    animate,
    unpack_obs,
)

T1, T2, T3, A = PuckEvent.T_1, PuckEvent.T_2, PuckEvent.T_3, PuckEvent.A


def still_targets(*positions):
    """Reset options: targets at ``positions`` (rest far away), not moving."""
    pos = [(-0.8, -0.8), (-0.8, 0.8), (0.8, 0.8)]
    for i, p in enumerate(positions):
        pos[i] = p
    return {"target_pos": pos, "target_vel": np.zeros((3, 2))}


def seek_action(obs, goal_off):
    """A crude discrete controller: thrust along the axis where (goal - agent - damping*v) is
    largest."""
    want = obs[goal_off:goal_off + 2] - obs[0:2] - 0.3 * obs[2:4]
    if abs(want[0]) > abs(want[1]):
        return 1 if want[0] > 0 else 2
    return 3 if want[1] > 0 else 4


# ---------------------------------------------------------------------------------------------
# Spaces and observations
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("continuous", [False, True])
def test_observations_stay_in_space_over_long_random_rollouts(continuous):
    env = PuckWorld(continuous=continuous, velocity_noise=0.05, respawn_targets=True)
    space = env.observation_space
    obs, _ = env.reset(seed=123)
    assert obs.dtype == np.float32 and space.contains(obs)
    rng = np.random.default_rng(0)
    resets = 0
    for t in range(6000):
        if continuous:  # include out-of-range actions: they are clipped, the state stays valid
            action = rng.uniform(-3, 3, 2).astype(np.float32)
        else:
            action = int(rng.integers(5))
        obs, reward, terminated, truncated, info = env.step(action)
        assert space.contains(obs), (t, obs)
        # the unclipped simulator state: the walls really keep every body inside the arena
        parts = unpack_obs(env.state)  # the observation is clipped, the state is not
        positions = np.vstack([parts.agent_pos, parts.target_pos, parts.adversary_pos])
        assert np.abs(positions).max() < 1.0 - puck.BODY_RADIUS / 4
        assert reward == 0.0 and truncated is False and isinstance(terminated, bool)
        if terminated:
            resets += 1
            obs, _ = env.reset()
            assert space.contains(obs)
    assert resets > 0  # the adversary caught the random agent at least once


def test_observation_bounds_follow_parameters():
    env = PuckWorld(max_speed=2.0, target_speed=0.2, adversary_speed=0.3)
    high = env.observation_space.high
    parts = unpack_obs(high)
    assert np.all(parts.agent_pos == 1.0) and np.all(parts.agent_vel == 2.0)
    assert np.allclose(parts.target_vel, 0.2) and np.allclose(parts.adversary_vel, 0.3)
    assert np.array_equal(env.observation_space.low, -high)


def test_fast_agent_hammering_a_wall_stays_inside():
    env = PuckWorld(continuous=True, max_speed=5.0, thrust=5.0)
    env.reset(seed=0)
    xs = []
    for _ in range(300):
        obs, *_ = env.step(np.array([1.0, 0.3], dtype=np.float32))
        assert env.observation_space.contains(obs)
        x, y = unpack_obs(env.state).agent_pos  # unclipped: the walls alone keep it inside
        assert max(abs(x), abs(y)) < 1.0 - puck.BODY_RADIUS / 4
        xs.append(x)
    assert max(xs) > 0.95  # it did hit the right wall, again and again
    assert env.physics_substeps > puck.PHYSICS_SUBSTEPS  # more physics steps for a fast agent


def test_targets_drift_and_bounce_at_constant_speed():
    env = PuckWorld(target_speed=0.5, adversary_speed=0.0)
    obs0, _ = env.reset(seed=4)
    speeds, flips = [], 0
    prev = unpack_obs(obs0).target_vel.copy()
    for _ in range(400):
        obs, *_ = env.step(0)
        tv = unpack_obs(obs).target_vel
        speeds.append(np.hypot(tv[:, 0], tv[:, 1]))
        flips += int(np.sum(np.sign(tv) != np.sign(prev)))
        prev = tv.copy()
    assert np.allclose(speeds, 0.5, atol=1e-5)
    assert flips >= 6  # 400 steps at 0.05 per step: every target bounced several times
    assert not np.allclose(unpack_obs(obs).target_pos, unpack_obs(obs0).target_pos)


def test_unpack_obs_layout():
    env = PuckWorld()
    obs, _ = env.reset(seed=0, options={"agent_pos": (0.1, 0.2), "adversary_pos": (-0.3, 0.4),
                                        **still_targets((0.5, 0.6))})
    p = unpack_obs(obs)
    assert np.allclose(p.agent_pos, (0.1, 0.2)) and np.allclose(p.agent_vel, 0)
    assert np.allclose(p.target_pos[0], (0.5, 0.6)) and np.allclose(p.adversary_pos, (-0.3, 0.4))
    assert np.allclose(obs[OBS_TARGETS[0]:OBS_TARGETS[0] + 2], (0.5, 0.6))
    assert np.allclose(obs[OBS_ADVERSARY:OBS_ADVERSARY + 2], (-0.3, 0.4))
    with pytest.raises(ValueError, match=r"shape \(20,\)"):
        unpack_obs(np.zeros(5))


@pytest.mark.parametrize("continuous", [False, True])
def test_gymnasium_env_checker(continuous):
    check_env(PuckWorld(continuous=continuous, render_mode="rgb_array"), skip_render_check=True)


# ---------------------------------------------------------------------------------------------
# Determinism
# ---------------------------------------------------------------------------------------------


def rollout(env, seed, actions):
    out = [env.reset(seed=seed)[0]]
    for a in actions:
        obs, _, terminated, _, _ = env.step(a)
        out.append(obs)
        if terminated:
            out.append(env.reset()[0])
    return np.array(out)


@pytest.mark.parametrize("continuous", [False, True])
def test_same_seed_same_trajectory(continuous):
    kwargs = dict(continuous=continuous, velocity_noise=0.03, respawn_targets=True)
    rng = np.random.default_rng(1)
    actions = (rng.uniform(-1, 1, (800, 2)).astype(np.float32) if continuous
               else rng.integers(5, size=800).tolist())
    a = rollout(PuckWorld(**kwargs), 7, actions)
    b = rollout(PuckWorld(**kwargs), 7, actions)
    assert np.array_equal(a, b)
    # a used env, re-seeded, repeats the trajectory: the pymunk space is rebuilt on reset
    env = PuckWorld(**kwargs)
    rollout(env, 99, actions[:300])
    assert np.array_equal(rollout(env, 7, actions), a)
    c = rollout(PuckWorld(**kwargs), 8, actions)
    assert not np.array_equal(a[0], c[0])


def test_batch_reads_match_property_reads():
    pytest.importorskip("pymunk.batch")
    rng = np.random.default_rng(2)
    actions = rng.integers(5, size=500).tolist()
    fast = PuckWorld(respawn_targets=True)
    slow = PuckWorld(respawn_targets=True, batch_reads=False)
    a, b = rollout(fast, 3, actions), rollout(slow, 3, actions)
    assert fast.batch_reads and not slow.batch_reads  # the two readers really were compared
    assert np.array_equal(a, b) and np.array_equal(fast.state, slow.state)
    with pytest.raises(TypeError, match="batch_reads"):
        PuckWorld(batch_reads=0)


# ---------------------------------------------------------------------------------------------
# Adversary and termination
# ---------------------------------------------------------------------------------------------


def test_adversary_chases_the_agent():
    env = PuckWorld(adversary_speed=0.2)
    obs, _ = env.reset(seed=0, options={"agent_pos": (-0.5, 0.0), "adversary_pos": (0.5, 0.0)})
    d0 = np.hypot(*(obs[0:2] - obs[16:18]))
    for _ in range(10):
        obs, _, terminated, _, _ = env.step(0)
        assert not terminated
    # 10 steps at 0.2 per time unit = 0.2 closer, straight along the line
    assert np.isclose(np.hypot(*(obs[0:2] - obs[16:18])), d0 - 0.2, atol=1e-5)
    assert np.isclose(obs[17], 0.0, atol=1e-6)


def test_entering_the_proximity_zone_terminates():
    lf = PuckWorldLF()
    env = PuckWorld()
    opts = {"agent_pos": (0.0, 0.0), "agent_vel": (0.5, 0.0), **still_targets()}
    s, _ = env.reset(seed=0, options={**opts, "adversary_pos": (0.3, 0.0)})
    s2, _, terminated, _, _ = env.step(0)
    assert not terminated and A not in lf(s, 0, s2)  # 0.3 - 0.0475 - 0.01 > 0.1
    s, _ = env.reset(seed=0, options={**opts, "adversary_pos": (0.12, 0.0)})
    s2, _, terminated, _, _ = env.step(0)
    assert terminated and A in lf(s, 0, s2)  # 0.12 - 0.0475 - 0.01 < 0.1


def test_termination_coincides_with_the_adversary_event():
    lf = PuckWorldLF()
    env = PuckWorld(adversary_speed=0.3, velocity_noise=0.05)
    s, _ = env.reset(seed=21)
    rng = np.random.default_rng(3)
    episodes = 0
    for _ in range(4000):
        s2, _, terminated, _, _ = env.step(int(rng.integers(5)))
        assert terminated == (A in lf(s, 0, s2))
        s = s2
        if terminated:
            episodes += 1
            s, _ = env.reset()
    assert episodes >= 10


def test_ground_termination_ends_the_cross_product_episode():
    cp = puck.make_sequence_env()
    cp.reset(seed=0, options={"agent_pos": (0, 0), "adversary_pos": (0.05, 0.05)})
    _, _, terminated, truncated, info = cp.step(0)
    assert terminated and not truncated and info["machine_state"] == 0


# ---------------------------------------------------------------------------------------------
# Tracking events and target relocation
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("respawn", [False, True])
@pytest.mark.parametrize("i", [0, 1, 2])
def test_tracking_event_fires_on_the_arrival_step(i, respawn):
    lf = PuckWorldLF()
    env = PuckWorld(respawn_targets=respawn, adversary_speed=0.0)
    target = (0.22, 0.0)
    opts = {"agent_pos": (0.0, 0.0), "agent_vel": (1.0, 0.0), "adversary_pos": (-0.9, -0.9)}
    opts.update(still_targets(*[(-0.6, 0.6 * k - 0.6) for k in range(i)], target))
    s, _ = env.reset(seed=5, options=opts)
    assert lf(s, 0, s) == set()  # 0.22 away: not yet tracking
    s2, _, _, _, _ = env.step(0)  # moves 0.095 along x: now 0.125 from the target
    assert lf(s, 0, s2) == {PuckEvent[f"T_{i + 1}"]}
    assert np.allclose(unpack_obs(s2).target_pos[i], target)  # reported where it was reached
    s3, *_ = env.step(0)
    moved = np.hypot(*(unpack_obs(s3).target_pos[i] - target))
    if respawn:  # relocated on the next step, away from the agent
        assert moved > 0.2 and np.hypot(*(unpack_obs(s3).target_pos[i] - s3[:2])) >= 0.3
    else:
        assert moved < 1e-6


def test_every_arrival_is_labelled_before_the_target_relocates():
    """A seeking agent with relocating targets: each T_i label is followed by T_i's relocation
    on the next step, and every relocation was preceded by a T_i label. (The published version
    relocated first, so most arrivals went unlabelled.)"""
    lf = PuckWorldLF()
    env = PuckWorld(respawn_targets=True, adversary_speed=0.02)
    s, _ = env.reset(seed=11)
    goal, arrivals, relocations, last_label = 0, 0, 0, set()
    for _ in range(3000):
        s2, _, terminated, _, _ = env.step(seek_action(s, OBS_TARGETS[goal]))
        label = lf(s, 0, s2)
        jumped = {
            PuckEvent[f"T_{k + 1}"]
            for k, o in enumerate(OBS_TARGETS) if np.hypot(*(s2[o:o + 2] - s[o:o + 2])) > 0.05
        }
        assert jumped == {e for e in last_label if e is not A}  # relocation <=> labelled arrival
        relocations += len(jumped)
        arrivals += len(label - {A})
        if PuckEvent[f"T_{goal + 1}"] in label:
            goal = (goal + 1) % 3
        last_label, s = label, s2
        if terminated:
            s, _ = env.reset()
            last_label = set()
    assert arrivals >= 30 and relocations >= arrivals - 3


def test_labelling_function_listing_1_interface():
    lf = PuckWorldLF()
    assert PuckWorldLF.event_enum is PuckEvent
    assert PuckWorldLF.detector_names == ("on_track_t1", "on_track_t2", "on_track_t3",
                                          "on_adversary")
    env = PuckWorld()
    s, _ = env.reset(seed=0)
    agent_pos, t1_pos, t2_pos, t3_pos = lf._unpack_obs(s)  # Listing 1's name: API, not internal
    assert np.array_equal(t2_pos, s[8:10]) and np.array_equal(agent_pos, s[:2])
    near = s.copy()
    near[0:2] = t3_pos + np.float32(0.1)  # 0.141 away: inside 0.15
    assert lf(s, 0, near) == {T3}
    assert PuckWorldLF(tracking_distance=0.1)(s, 0, near) == set()
    with pytest.raises(ValueError):
        PuckWorldLF(tracking_distance=-1)


# ---------------------------------------------------------------------------------------------
# Machines
# ---------------------------------------------------------------------------------------------


def walk(machine, labels):
    u, c = machine.u_0, tuple(machine.c_0)
    trace = []
    for label in labels:
        u, c, reward = machine.transition(u, c, label)
        trace.append((u, c, reward))
    return trace


def obs_with_agent_offsets(offsets):
    """An observation whose agent is ``offsets[i]`` (dx, dy) away from target i."""
    o = np.zeros(20, dtype=np.float32)
    for k, (dx, dy) in enumerate(offsets):
        o[OBS_TARGETS[k]:OBS_TARGETS[k] + 2] = (dx, dy)
    return o


def test_sequence_rm_needs_t1_t2_t3_in_order():
    rm = PuckSequenceRM()
    s = obs_with_agent_offsets([(0.3, 0.4), (0.6, 0.8), (0.0, 2.0)])  # distances 0.5, 1, 2
    trace = walk(rm, [set(), {T2}, {T3}, {T1}, {T1, T3}, {T2}, {T1, T2}, {T3}])
    states = [u for u, _, _ in trace]
    assert states == [0, 0, 0, 1, 1, 2, 2, -1]
    assert rm.is_terminal(-1) and not rm.is_terminal(2)
    rewards = [r(s, 0, s) for _, _, r in trace]
    assert rewards == pytest.approx([-10.5, -10.5, -10.5, 10, -6, 10, -2, 1000])


def test_count_crm_needs_n_plus_one_t1_then_n_plus_one_t2():
    n = 3
    crm = PuckCountCRM(n=n)
    assert crm.c_0 == (n, n)
    s = obs_with_agent_offsets([(0.3, 0.4), (0.6, 0.8), (0, 0)])
    labels = [{T1}] * n + [{T2}, set()] + [{T1}] + [{T2}] * n + [{T2}]
    trace = walk(crm, labels)
    assert [(u, c) for u, c, _ in trace] == (
        [(0, (2, 3)), (0, (1, 3)), (0, (0, 3))]  # n decrements, still in u0
        + [(0, (0, 3)), (0, (0, 3))]  # T_2 and nothing do not count in u0
        + [(1, (0, 3))]  # the (n+1)-th T_1 moves on
        + [(1, (0, 2)), (1, (0, 1)), (1, (0, 0))]
        + [(-1, (0, 0))]
    )
    rewards = [r(s, 0, s) for _, _, r in trace]
    assert rewards == pytest.approx([10, 10, 10, -10.5, -10.5, 10, 10, 10, 10, 10])
    # n T_1 then n T_2 (without the crossing steps) is not enough
    assert walk(crm, [{T1}] * n + [{T2}] * n)[-1][0] == 0
    assert walk(PuckCountCRM(n=0), [{T1}, {T2}])[-1][0] == -1


def test_count_crm_arguments_and_counterfactual_configurations():
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="n must be"):
            PuckCountCRM(n=bad)
    configs = PuckCountCRM(n=4).counterfactual_configurations()
    assert sorted(configs) == sorted([(0, (k, 4)) for k in range(5)] + [(1, (0, k)) for k in range(5)])


class ScriptedLF:
    """A labelling callable replaying a fixed list of labels (one per step)."""

    event_enum = PuckEvent

    def __init__(self, labels):
        self.labels = list(labels)

    def __call__(self, s, a, s_prime):
        return self.labels.pop(0)


def test_sequence_cross_product_on_scripted_labels():
    labels = [set(), {T1}, {T1}, {T2}, {T3}]
    cp = CrossProduct(PuckWorld(adversary_speed=0.0), PuckSequenceRM(), ScriptedLF(labels))
    cp.reset(seed=0)
    rewards, states = [], []
    for k in range(5):
        obs, r, terminated, truncated, info = cp.step(0)
        ground = cp.to_ground_obs(obs)
        rewards.append(r)
        states.append(info["machine_state"])
        if k == 0:
            assert r == pytest.approx(-np.hypot(*(ground[:2] - ground[4:6])) - 10, abs=1e-5)
        if k == 2:
            assert r == pytest.approx(-np.hypot(*(ground[:2] - ground[8:10])) - 5, abs=1e-5)
        assert terminated == (k == 4)
    assert states == [0, 1, 1, 2, -1] and rewards[1] == 10 and rewards[3:] == [10, 1000]


def test_count_cross_product_counterfactual_rows():
    n = 2
    cp = puck.make_count_env(n=n, adversary_speed=0.0)
    s, _ = cp.reset(seed=0)
    s2, *_ = cp.step(np.zeros(2, dtype=np.float32))
    g, g2 = cp.to_ground_obs(s), cp.to_ground_obs(s2)
    obs, act, next_obs, rew, done, infos = cp.generate_counterfactual_experience(
        g, np.zeros(2, dtype=np.float32), g2)
    assert len(obs) == 2 * (n + 1) and act.shape == (2 * (n + 1), 2)
    assert not done.any()  # no target tracked: nothing terminates, dense rewards everywhere
    in_u0 = infos.machine_state == 0
    assert np.allclose(rew[in_u0], -np.hypot(*(g2[:2] - g2[4:6])) - 10, atol=1e-5)
    assert np.allclose(rew[~in_u0], -np.hypot(*(g2[:2] - g2[8:10])) - 5, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# Actions, arguments, errors
# ---------------------------------------------------------------------------------------------


def test_invalid_discrete_actions():
    env = PuckWorld()
    env.reset(seed=0)
    for bad in (5, -1, 1.5, "1", True, None, np.array([1, 2])):
        with pytest.raises(InvalidActionError):
            env.step(bad)
    for ok in (0, np.int64(4), np.array(3), np.array([2])):
        env.step(ok)


def test_continuous_actions_are_validated_and_clipped():
    env = PuckWorld(continuous=True)
    for bad in (np.zeros(3), [0.1], np.array([np.nan, 0.0]), "ab", 0.5):
        env.reset(seed=0)
        with pytest.raises(InvalidActionError):
            env.step(bad)
    env.reset(seed=0)
    a, *_ = env.step(np.array([7.0, -0.5]))
    env.reset(seed=0)
    b, *_ = env.step([1.0, -0.5])
    assert np.array_equal(a, b)
    assert np.isclose(a[2], 0.3) and np.isclose(a[3], -0.15)  # velocity change = action * thrust


def test_constructor_and_reset_errors():
    with pytest.raises(ValueError, match="render_mode"):
        PuckWorld(render_mode="human")
    with pytest.raises(ValueError, match="max_speed"):
        PuckWorld(max_speed=0)
    with pytest.raises(TypeError, match="continuous"):
        PuckWorld(continuous="yes")
    with pytest.raises(ValueError, match="drag"):
        PuckWorld(drag=1.5)
    env = PuckWorld()
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(0)
    with pytest.raises(RuntimeError, match="before reset"):
        _ = env.state
    with pytest.raises(ValueError, match="unknown PuckWorld reset option"):
        env.reset(options={"agent_position": (0, 0)})
    with pytest.raises(ValueError, match="within"):
        env.reset(options={"agent_pos": (1.0, 0.0)})
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"target_pos": [(0, 0)]})
    with pytest.raises(ValueError, match="max_speed"):
        env.reset(options={"agent_vel": (2.0, 0.0)})


# ---------------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------------


def pixel(frame, xy):
    h, w = frame.shape[:2]
    col = int(round((xy[0] + 1) / 2 * (w - 1)))
    row = int(round((1 - xy[1]) / 2 * (h - 1)))
    return frame[row, col].astype(int)


def test_rgb_array_rendering():
    env = PuckWorld(render_mode="rgb_array", render_size=200)
    obs, _ = env.reset(seed=0, options={"agent_pos": (-0.3, 0.2), "adversary_pos": (0.5, -0.4)})
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    r, g, b = pixel(frame, obs[0:2])
    assert g > r + 50 and g > b + 50  # agent green
    r, g, b = pixel(frame, obs[16:18])
    assert r > g + 80 and r > b + 80  # adversary red
    r, g, b = pixel(frame, obs[16:18] + np.array([0.07, 0.0]))
    assert r > g + 20  # inside the shaded proximity zone, outside the puck
    r, g, b = pixel(frame, obs[4:6])
    assert b > r + 50  # targets blue
    env.step(1)
    assert not np.array_equal(env.render(), frame)
    env.close()
    quiet = PuckWorld()
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode; create the env with"):
        assert quiet.render() is None


def test_animate_returns_a_matplotlib_animation():
    from matplotlib.animation import Animation

    env = PuckWorld(render_mode="rgb_array", render_size=64)
    env.reset(seed=0)
    frames = [env.render()] + [env.step(1) and env.render() for _ in range(2)]
    anim = animate(frames, fps=5)
    assert isinstance(anim, Animation)
    assert "<script" in anim.to_jshtml()
    with pytest.raises(ValueError):
        animate([])
    with pytest.raises(ValueError):
        animate([frames[0], frames[0][:10]])


# ---------------------------------------------------------------------------------------------
# Pickling
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("clone", [lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy])
def test_pickled_env_continues_identically(clone):
    env = PuckWorld(velocity_noise=0.02, respawn_targets=True, render_mode="rgb_array")
    env.reset(seed=3)
    for _ in range(15):
        env.step(1)
    env.render()  # a live renderer must not block pickling
    twin = clone(env)
    for a in [3, 3, 2, 0, 4] * 10:
        assert np.array_equal(env.step(a)[0], twin.step(a)[0])
    assert twin.render().shape == (400, 400, 3)
    fresh = clone(PuckWorld())  # an env that was never reset pickles too
    with pytest.raises(RuntimeError):
        fresh.step(0)


def test_pickled_cross_product_continues_identically():
    cp = puck.make_count_env(n=2)
    cp.reset(seed=1)
    cp.step(np.array([0.5, 0.5], dtype=np.float32))
    twin = pickle.loads(pickle.dumps(cp))
    for _ in range(20):
        a = np.array([-0.7, -0.6], dtype=np.float32)
        x, y = cp.step(a), twin.step(a)
        assert np.array_equal(x[0], y[0]) and x[1:4] == y[1:4]


# ---------------------------------------------------------------------------------------------
# Registration
# ---------------------------------------------------------------------------------------------


def test_register_is_idempotent_and_ids_exist():
    names = ("PuckWorld", "PuckWorldContinuous", "PuckWorld-Sequence", "PuckWorldContinuous-Count")
    assert ENV_IDS == tuple(f"gridworlds/{n}-v{v}" for v in (1, 0) for n in names)
    for n in names:  # v1: the published variant, v0: the walled arena
        assert gym.spec(f"gridworlds/{n}-v1").kwargs["variant"] == "published"
        assert gym.spec(f"gridworlds/{n}-v0").kwargs["variant"] == "arena"
    assert set(ENV_IDS) <= set(gridworlds.ENV_IDS)
    specs = {i: gym.spec(i) for i in ENV_IDS}
    puck.register()
    puck.register()
    assert all(gym.spec(i) is specs[i] for i in ENV_IDS)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_ids_make_reset_and_step(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    assert env.observation_space.contains(obs)
    for _ in range(20):
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and math.isfinite(r)
        if terminated or truncated:  # e.g. caught by the adversary: a new episode
            obs, info = env.reset()
    base = env.unwrapped
    if "Sequence" in env_id or "Count" in env_id:
        assert isinstance(base, CrossProduct) and isinstance(base.lf, PuckWorldLF)
        assert base.ground_env.continuous == ("Continuous" in env_id)
        assert base.max_steps == (1000 if "Sequence" in env_id else 100)
    else:
        assert isinstance(base, PuckWorld) and base.continuous == ("Continuous" in env_id)
    check_env(base, skip_render_check=True)
    env.close()


def test_registered_kwargs_reach_the_world_and_the_machine():
    env = gym.make("gridworlds/PuckWorldContinuous-Count-v0", n=3, max_steps=5,
                   adversary_speed=1e-3, tracking_distance=0.2, render_mode="rgb_array")
    base = env.unwrapped
    assert base.machine.c_0 == (3, 3) and base.lf.TARGET_THRESHOLD == 0.2
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
    assert truncated and not terminated
    assert env.render().shape == (400, 400, 3)


# ---------------------------------------------------------------------------------------------
# Variants
# ---------------------------------------------------------------------------------------------


def published_step(pos, vel, adv, dv, axis_speed, adversary_step):
    """The published examples' step equations, per step units (one env step = one unit):
    velocity += action, clipped to 0.15 per axis, position += velocity, wrapped to the square;
    the adversary steps ``adversary_step`` along each axis towards the agent (from the
    positions at the start of the step, as documented for our variant)."""
    dx, dy = np.sign(pos - adv)
    adv = adv + adversary_step * np.array([dx, dy])
    vel = np.clip(vel + dv, -axis_speed, axis_speed)
    pos = pos + vel
    pos = np.where(np.abs(pos) > 1.0, (pos + 1.0) % 2.0 - 1.0, pos)
    return pos, vel, adv


@pytest.mark.parametrize("continuous", [False, True])
def test_published_variant_follows_the_published_step_equations(continuous):
    env = PuckWorld(continuous=continuous, variant="published", velocity_noise=0.0)
    obs, _ = env.reset(seed=0)
    parts = unpack_obs(obs)
    assert parts.agent_pos.tolist() == [0.0, 0.0] and np.allclose(parts.adversary_pos, 0.8)
    # start off the 0.05 grid, so that no position lands exactly on the seam x = +-1 (where
    # float rounding alone decides the side, and with it the adversary's direction)
    start = (0.0123, 0.0271)
    obs, _ = env.reset(seed=0, options={"agent_pos": start})
    pos, vel, adv = np.array(start), np.zeros(2), np.array([0.8, 0.8])
    rng = np.random.default_rng(3)
    moves = [(0.05, 0.0), (-0.05, 0.0), (0.0, 0.05), (0.0, -0.05)]
    for _ in range(300):
        if continuous:
            action = rng.uniform(-1, 1, 2).astype(np.float32)
            dv = 0.1 * action.astype(np.float64)
        else:
            action = int(rng.integers(4))
            dv = np.array(moves[action])
        pos, vel, adv = published_step(pos, vel, adv, dv, 0.15,
                                       0.005 if continuous else 0.0005)
        obs, reward, terminated, truncated, _ = env.step(action)
        parts = unpack_obs(obs)
        gap = (parts.agent_pos - pos + 1.0) % 2.0 - 1.0  # on the torus, -1 and 1 are one line
        assert np.allclose(gap, 0.0, atol=1e-5)
        assert np.allclose(parts.agent_vel * 0.1, vel, atol=1e-6)  # ours: per time unit
        assert np.allclose(parts.adversary_pos, adv, atol=1e-5)
        assert not terminated and not truncated and reward == 0.0  # never ends by itself


def test_published_discrete_targets_are_random_apart_and_relocate_after_the_label():
    env = PuckWorld(variant="published")
    starts = []
    for seed in range(30):
        obs, _ = env.reset(seed=seed)
        t = unpack_obs(obs).target_pos
        starts.append(t.copy())
        for i in range(3):
            for j in range(i):
                assert np.hypot(*(t[i] - t[j])) >= 0.45
    assert np.std(np.array(starts)[:, :, 0]) > 0.3  # spread over the square, not at corners
    continuous = PuckWorld(continuous=True, variant="published")
    obs, _ = continuous.reset(seed=0)
    assert np.allclose(unpack_obs(obs).target_pos, puck.TARGET_STARTS)
    lf = PuckWorldLF()
    near = {"agent_pos": (0.0, 0.0), "agent_vel": (0.5, 0.0),
            "target_pos": [(0.1, 0.0), (-0.8, 0.8), (0.8, -0.8)], "target_vel": np.zeros((3, 2))}
    s, _ = env.reset(seed=1, options=near)
    s2, *_ = env.step(0)
    assert lf(s, 0, s2) >= {T1}
    assert np.allclose(unpack_obs(s2).target_pos[0], (0.1, 0.0))  # labelled where reached
    s3, *_ = env.step(0)
    assert not np.allclose(unpack_obs(s3).target_pos[0], (0.1, 0.0))  # then relocated


def test_paper_variant_ends_the_episode_in_the_adversary_zone():
    opts = {"agent_pos": (0.75, 0.75), "agent_vel": (0.0, 0.0)}
    for variant, ends in (("published", False), ("paper", True)):
        env = PuckWorld(variant=variant, velocity_noise=0.0)
        env.reset(seed=0, options=opts)
        _, _, terminated, _, _ = env.step(0)
        assert terminated is ends
    assert PuckWorld(variant="paper").adversary_terminates


def test_wrap_around_keeps_the_overshoot_and_walls_bounce():
    env = PuckWorld(variant="published", velocity_noise=0.0)
    env.reset(seed=0, options={"agent_pos": (0.95, 0.0), "agent_vel": (1.0, 0.0)})
    obs, *_ = env.step(0)  # +0.05 -> 1.05 + ... wraps to -0.9 (with the thrust 0.05 -> -0.85)
    assert unpack_obs(obs).agent_pos[0] == pytest.approx(-2.0 + 0.95 + 0.15, abs=1e-6)
    walls = PuckWorld(variant="arena", start_jitter=0.0)
    walls.reset(seed=0, options={"agent_pos": (0.9, 0.0), "agent_vel": (1.0, 0.0)})
    for _ in range(5):
        obs, *_ = walls.step(0)
    assert unpack_obs(obs).agent_pos[0] < 0.96 and unpack_obs(obs).agent_vel[0] < 0


def test_every_config_field_is_an_attribute_of_the_env():
    env = PuckWorld(variant="published", drag=0.9)
    for f in dataclasses.fields(puck.PuckConfig):
        assert getattr(env, f.name) == getattr(env.config, f.name), f.name
    with pytest.raises(AttributeError):
        env.drag = 0.5  # read-only: the physics reads env.config, which is frozen


def test_variants_and_their_parameters_are_checked():
    assert PuckWorld(variant="published").action_space == gym.spaces.Discrete(4)
    assert PuckWorld().action_space == gym.spaces.Discrete(5)
    assert PuckWorld(variant="published", drag=0.9).drag == 0.9
    with pytest.raises(ValueError, match="did you mean 'published'"):
        PuckWorld(variant="pubished")
    with pytest.raises(TypeError, match="unknown PuckWorld parameter"):
        PuckWorld(variant="published", wraparound=True)
    with pytest.raises(ValueError, match="boundary must be one of"):
        puck.PuckConfig(boundary="torus")
    with pytest.raises(InvalidActionError, match="0..3"):
        env = PuckWorld(variant="published")
        env.reset(seed=0)
        env.step(4)
    cfg = puck.puck_config("published", continuous=True)
    assert PuckWorld(continuous=True, config=cfg).config == cfg


@pytest.mark.parametrize("variant", ["published", "paper"])
@pytest.mark.parametrize("continuous", [False, True])
def test_variant_observations_stay_in_space(variant, continuous):
    env = PuckWorld(continuous=continuous, variant=variant)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    for _ in range(2000):
        assert env.observation_space.contains(obs)
        obs, _, terminated, _, _ = env.step(env.action_space.sample())
        if terminated:
            obs, _ = env.reset()
