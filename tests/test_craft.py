"""CraftWorld: the 11 maps, moves and walls, labels, the ten task machines, the registered
ids and the exact solver on them."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import gridworlds
from crm.automaton import Machine, RewardMachine, equivalent
from crm.solve import solve
from gridworlds import craft
from gridworlds.craft import (
    TASKS,
    CraftAction,
    CraftEvent,
    CraftLF,
    CraftWorld,
    load_map,
    make_craft_task,
    task_machine,
)

DATA = Path(gridworlds.__file__).parent / "data" / "jair"
UP, RIGHT, DOWN, LEFT = CraftAction


@pytest.mark.parametrize("map_id", craft.MAP_IDS)
def test_every_map_is_walled_has_one_start_and_every_object(map_id):
    rows = load_map(map_id)
    assert len(rows) == 41 and {len(r) for r in rows} == {41}
    text = "".join(rows)
    assert text.count("A") == 1
    assert set(text) == set("XA abcdefgh")
    assert set(rows[0]) == set(rows[-1]) == {"X"}
    world = CraftWorld(map_id)
    obs, _ = world.reset(seed=0)
    assert rows[obs[0]][obs[1]] == "A"
    assert world.initial_state_distribution() == [(1.0, world.obs_to_index(obs))]


def test_maps_differ():
    assert len({load_map(m) for m in craft.MAP_IDS}) == 11


def test_moves_and_walls():
    world = CraftWorld(0)
    world.reset(seed=0, options={"start": (1, 1)})  # the top-left floor corner
    assert tuple(world.step(UP)[0]) == (1, 1)
    assert tuple(world.step(LEFT)[0]) == (1, 1)
    assert tuple(world.step(RIGHT)[0]) == (1, 2)
    assert tuple(world.step(DOWN)[0]) == (2, 2)
    world.reset(options={"start": (39, 39)})
    assert tuple(world.step(DOWN)[0]) == (39, 39) and tuple(world.step(RIGHT)[0]) == (39, 39)
    # the model agrees with step everywhere on the floor
    rng = np.random.default_rng(0)
    for _ in range(200):
        cell = tuple(int(v) for v in rng.integers(1, 40, size=2))
        a = int(rng.integers(4))
        world.reset(options={"start": cell})
        obs = world.step(a)[0]
        assert world.transition_probabilities(world.obs_to_index(cell), a) == [
            (1.0, world.obs_to_index(obs))]
        assert np.array_equal(world.index_to_obs(world.obs_to_index(obs)), obs)


def test_input_errors():
    with pytest.raises(ValueError, match="map_id must be an integer in 0..10"):
        CraftWorld(11)
    with pytest.raises(ValueError, match="map_id"):
        gymnasium.make("gridworlds/Craft-Gem-v0", map_id=-1)
    with pytest.raises(gymnasium.error.ResetNeeded):
        CraftWorld().step(0)
    world = CraftWorld()
    world.reset()
    with pytest.raises(ValueError, match="in 0..3"):
        world.step(4)
    with pytest.raises(TypeError, match="integer"):
        world.step(1.5)
    with pytest.raises(ValueError, match="is a wall"):
        world.reset(options={"start": (0, 3)})
    with pytest.raises(ValueError, match="unknown .*reset option"):
        world.reset(options={"state": 3})
    with pytest.raises(ValueError, match="render_mode"):
        CraftWorld(render_mode="human")
    with pytest.raises(ValueError, match="unknown CraftWorld task"):
        task_machine("Sword")


def test_label_is_the_object_after_the_move_and_none_at_reset():
    rows = load_map(2)
    env = make_craft_task("Plank", map_id=2)
    _, info = env.reset(seed=0)
    assert info["events"] == frozenset()
    r, c = next((r, row.index("a")) for r, row in enumerate(rows) if "a" in row)
    below = (r + 1, c) if rows[r + 1][c] == " " else (r - 1, c)
    env.reset(options={"start": below})
    _, _, _, _, info = env.step(UP if below[0] == r + 1 else DOWN)
    assert info["events"] == frozenset({CraftEvent.WOOD}) and info["machine_state"] == 1
    lf = CraftLF(2)
    assert lf(None, 0, np.array(below)) == set()
    assert lf(None, 0, np.array((r, c))) == {CraftEvent.WOOD}


def test_tasks_are_the_files_and_complete():
    for name, number in TASKS.items():
        rm = task_machine(name)
        theirs = Machine.from_jair(DATA / "craft" / f"t{number}.txt", CraftEvent)
        assert equivalent(rm, theirs, same_terminals=True), name
        assert rm.terminal_states == [-1], name  # nothing falls off
        assert isinstance(rm, craft.CraftTask)


def seq(*steps):
    """A reward machine for events in a fixed order (each state waits for the next)."""
    n = len(steps)
    return RewardMachine(
        state_transitions={u: {e: (u + 1 if u + 1 < n else -1), f"NOT {e}": u}
                           for u, e in enumerate(steps)},
        reward_transitions={u: {e: int(u == n - 1), f"NOT {e}": 0} for u, e in enumerate(steps)})


def either_then(x, y, *then):
    """x and y in either order (both at once counts), then the events of ``then`` in order."""
    rest = {}
    n = len(then)
    for k, e in enumerate(then):
        rest[3 + k] = ({e: (4 + k if k + 1 < n else -1), f"NOT {e}": 3 + k},
                       {e: int(k == n - 1), f"NOT {e}": 0})
    delta_u = {0: {f"{x} AND {y}": 3, x: 1, y: 2, "TRUE": 0}, 1: {y: 3, "TRUE": 1},
               2: {x: 3, "TRUE": 2}, **{u: t for u, (t, _) in rest.items()}}
    delta_r = {0: {f"{x} AND {y}": 0, x: 0, y: 0, "TRUE": 0}, 1: {y: 0, "TRUE": 0},
               2: {x: 0, "TRUE": 0}, **{u: r for u, (_, r) in rest.items()}}
    return RewardMachine(state_transitions=delta_u, reward_transitions=delta_r)


#: what OfficeWorld-like worlds emit here: one object or none
SINGLES = [set()] + [{e.name} for e in CraftEvent]


@pytest.mark.parametrize(("task", "reference"), [
    ("Plank", seq("WOOD", "TOOLSHED")),
    ("Stick", seq("WOOD", "WORKBENCH")),
    ("Cloth", seq("GRASS", "FACTORY")),
    ("Rope", seq("GRASS", "TOOLSHED")),
    ("Bridge", either_then("WOOD", "IRON", "FACTORY")),
    ("Shears", either_then("WOOD", "IRON", "WORKBENCH")),
    ("Gold", either_then("WOOD", "IRON", "FACTORY", "GOLD")),
])
def test_tasks_against_their_descriptions(task, reference):
    assert equivalent(task_machine(task), reference, SINGLES)


def run(rm, events):
    u, total = rm.u_0, 0.0
    for ev in events:
        u, _, r = rm.transition(u, (), {CraftEvent[ev]} if ev else set())
        total += r(None, None, None)
        if rm.is_terminal(u):
            return total
    return None


@pytest.mark.parametrize(("task", "good", "bad"), [
    ("Bed", [["WOOD", "TOOLSHED", "GRASS", "WORKBENCH"], ["GRASS", "WOOD", "TOOLSHED", "WORKBENCH"],
             ["WOOD", "GRASS", "TOOLSHED", "WORKBENCH"]],
     [["WOOD", "TOOLSHED", "WORKBENCH"], ["TOOLSHED", "WOOD", "GRASS", "WORKBENCH"]]),
    ("Axe", [["WOOD", "WORKBENCH", "IRON", "TOOLSHED"], ["IRON", "WOOD", "WORKBENCH", "TOOLSHED"]],
     [["WOOD", "IRON", "TOOLSHED"], ["WORKBENCH", "WOOD", "IRON", "TOOLSHED"]]),
    ("Gem", [["WOOD", "WORKBENCH", "IRON", "TOOLSHED", "GEM"],
             ["IRON", "WOOD", "WORKBENCH", "TOOLSHED", "GEM"]],
     [["WOOD", "WORKBENCH", "IRON", "GEM"], ["WOOD", "WORKBENCH", "TOOLSHED", "IRON", "GEM"]]),
])
def test_the_longer_tasks_on_sequences(task, good, bad):
    rm = task_machine(task)
    for events in good:
        assert run(rm, events) == 1.0, events
    for events in bad:
        assert run(rm, events + ["", "GEM"]) is None, events


def bfs_steps(task, map_id):
    """Shortest successful episode by breadth-first search over (cell, machine state), with
    the world's own step and the machine's own transition (independent of crm.solve)."""
    world, rm, lf = CraftWorld(map_id), task_machine(task), CraftLF(map_id)
    start = world.reset()[0]
    seen = {(tuple(start), rm.u_0)}
    queue = deque([(tuple(start), rm.u_0, 0)])
    while queue:
        cell, u, n = queue.popleft()
        for a in range(4):
            world.reset(options={"start": cell})
            nxt = world.step(a)[0]
            u2, _, r = rm.transition(u, (), lf(None, a, nxt))
            if rm.is_terminal(u2):
                return n + 1
            key = (tuple(int(v) for v in nxt), u2)
            if key not in seen:
                seen.add(key)
                queue.append((*key, n + 1))
    return None


@pytest.mark.parametrize(("task", "map_id"), [("Plank", 0), ("Bridge", 1), ("Gem", 4)])
def test_solver_finds_the_shortest_episode(task, map_id):
    solution = solve(make_craft_task(task, map_id=map_id))
    steps = bfs_steps(task, map_id)
    assert solution.expected_steps == steps
    assert solution.start_value == pytest.approx(0.9 ** (steps - 1))
    assert 0 < solution.reward_per_step(epsilon=0.1) < 1 / steps


def test_registered_ids_take_map_id_and_time_limit():
    env = gymnasium.make("gridworlds/Craft-Gem-v0", map_id=5)
    assert env.unwrapped.ground_env.map_id == 5 and env.unwrapped.max_steps == 1000
    assert env.unwrapped.lf.map_id == 5
    bare = gymnasium.make("gridworlds/Craft-v0", map_id=7)
    assert bare.unwrapped.map_id == 7 and bare.spec.max_episode_steps == 1000
    assert len([i for i in gridworlds.ENV_IDS if i.startswith("gridworlds/Craft")]) == 12
    multi = gymnasium.make("gridworlds/Craft-MultiTask-v0", map_id=4).unwrapped
    assert multi.machine.names == list(TASKS) and multi.ground_env.map_id == 4


def test_ansi_rendering_shows_the_agent():
    world = CraftWorld(0, render_mode="ansi")
    world.reset(options={"start": (31, 36)})
    text = world.render()
    assert text.splitlines()[31][36] == "@" and "on WOOD" in text
    assert "A" not in "".join(text.splitlines()[:41])
