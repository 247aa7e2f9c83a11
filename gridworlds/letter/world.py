"""LetterWorld: the small stochastic grid that introduces counting reward machines.

Description
-----------
A 3 x 7 grid (rows 0-2 from the top, columns 0-6 from the left). The agent starts at
``(1, 3)``. Two cells carry letters: ``(1, 1)`` shows **A** and ``(1, 5)`` shows **C**.
Each time the agent enters the A cell while it still shows A, the letter turns into **B**
with probability ``flip_probability`` (0.5 by default); once it shows B it stays B until
the next reset. The change happens on the step that enters the cell, so that step already
sees B. This is the introduction world of the published PyCRM project (pyrewardmachines)::

    +-------------+
    |. . . . . . .|
    |. A . x . C .|      x = agent, A turns into B on entry with probability 1/2
    |. . . . . . .|
    +-------------+

Actions
-------
``Discrete(4)``: ``0`` right (column + 1), ``1`` left (column - 1), ``2`` up (row - 1),
``3`` down (row + 1). A move into the outer wall leaves the agent where it is. Any other
action raises ``ValueError``; stepping before ``reset`` raises
``gymnasium.error.ResetNeeded``.

Observation
-----------
``Box(low=[0, 0, 0], high=[1, 2, 6], shape=(3,), dtype=int64)`` holding
``[b_revealed, row, col]``: whether A has turned into B (0/1), then the agent's cell. The
flag makes the world Markov: the observation is the whole state. ``reset(options=...)``
accepts ``{"state": s}`` with ``s`` a state index or an observation, to start anywhere.

The world is also exposed as a tabular model for exact solvers: ``n_states`` (42),
``obs_to_index``, ``index_to_obs``, ``transition_probabilities(i, a)`` and
``initial_state_distribution()``. Index ``i = b_revealed * 21 + row * 7 + col``.

Events
------
:class:`LetterEvent` ``A``, ``B``, ``C``; :class:`LetterLF` labels a step by the cell the
agent lands on: ``A`` on the letter cell while it shows A, ``B`` on it once it shows B,
``C`` on ``(1, 5)``. A label fires on every step that ends on the cell.

Tasks
-----
- :class:`LetterCountTask` (counting reward machine, the published one): count the A's
  seen, then see B, then see C one more time than A was seen. Counter ``+1`` per A in
  state 0; B moves to state 1; in state 1 each C with a non-zero counter decrements it and
  the C seen with the counter at zero ends the task. Reward ``-0.1`` per step, ``+1`` on
  completion. The count is unbounded, so counterfactual configurations stop at
  ``counter_bound`` (class attribute, 10 by default; set it when constructing).
- :class:`LetterSequenceTask` (reward machine, the published one): A, then B, then C.
  ``+0.1`` for each of A and B in turn, ``+1`` for the final C, ``-0.01`` otherwise. If
  the very first visit already shows B, A can never be seen again and the task cannot be
  completed: the best possible success probability is 1/2.
- :class:`LetterBCTask` (reward machine): B, then C; ``+1`` on completion, 0 otherwise.

Termination
-----------
The ground world never terminates on its own (``terminated`` is always False, its reward
always 0). ``gridworlds/Letter-v0`` is truncated after 100 steps by a ``TimeLimit``; the
task environments end when their machine reaches its terminal state and are truncated
after ``max_steps`` (100 by default) steps.

Registered ids
--------------
``gridworlds/Letter-v0`` (the bare world), ``gridworlds/Letter-Count-v0``,
``gridworlds/Letter-Sequence-v0`` and ``gridworlds/Letter-BC-v0`` (a
:class:`crm.crossproduct.CrossProduct` of the world, the task and :class:`LetterLF`).
All accept ``render_mode`` (``"ansi"`` or ``"rgb_array"``) and ``flip_probability``; the
task ids also accept ``max_steps``.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from enum import Enum, auto
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crm.automaton import CountingRewardMachine, RewardMachine
from crm.crossproduct import CrossProduct
from crm.label import LabellingFunction, event
from gridworlds.core import check_render_mode, glyph, warn_no_render_mode

__all__ = [
    "ENV_IDS",
    "TASKS",
    "LetterBCTask",
    "LetterCountTask",
    "LetterEvent",
    "LetterLF",
    "LetterSequenceTask",
    "LetterWorld",
    "make_letter_task",
    "register",
]

#: 5 x 7 bitmaps of the letters drawn by ``render_mode="rgb_array"`` (the shared font).
GLYPHS: dict[str, np.ndarray] = {k: glyph(k) for k in "ABC"}


class LetterWorld(gym.Env):
    """The LetterWorld grid; see the module docstring for the full description.

    Args:
        flip_probability: probability that entering the A cell turns it into B.
        render_mode: ``None``, ``"ansi"`` (a text picture) or ``"rgb_array"``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    RIGHT, LEFT, UP, DOWN = 0, 1, 2, 3
    ACTION_NAMES: ClassVar[tuple[str, ...]] = ("right", "left", "up", "down")
    N_ROWS: ClassVar[int] = 3
    N_COLS: ClassVar[int] = 7
    START: ClassVar[tuple[int, int]] = (1, 3)
    A_POSITION: ClassVar[tuple[int, int]] = (1, 1)
    C_POSITION: ClassVar[tuple[int, int]] = (1, 5)
    CELL_PIXELS: ClassVar[int] = 40

    # (row delta, column delta) per action
    _MOVES: ClassVar[tuple[tuple[int, int], ...]] = ((0, 1), (0, -1), (-1, 0), (1, 0))

    def __init__(self, flip_probability: float = 0.5, render_mode: str | None = None) -> None:
        super().__init__()
        p = float(flip_probability)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"flip_probability must lie in [0, 1], got {flip_probability!r}")
        self.flip_probability = p
        self.render_mode = check_render_mode(render_mode, self.metadata, "LetterWorld")
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(
            low=np.zeros(3, dtype=np.int64),
            high=np.array([1, self.N_ROWS - 1, self.N_COLS - 1], dtype=np.int64),
            shape=(3,),
            dtype=np.int64,
        )
        n_cells = self.N_ROWS * self.N_COLS
        # tables: the observation of every state, and the successor of every (state,
        # action) before any flip; a step is two lookups and, on the A cell, one draw
        self._obs_table = np.array([self._unpack(i) for i in range(2 * n_cells)], dtype=np.int64)
        self._obs_table.setflags(write=False)
        self._next: list[list[int]] = [
            [self._index(f, *self._move((r, c), a)) for a in range(4)]
            for f, r, c in (self._unpack(i) for i in range(2 * n_cells))
        ]
        self._flippable = self._index(0, *self.A_POSITION)
        self._state: int | None = None

    @property
    def agent_position(self) -> tuple[int, int] | None:
        """The agent's ``(row, col)``; ``None`` before the first reset."""
        return None if self._state is None else self._unpack(self._state)[1:]

    @property
    def b_revealed(self) -> bool:
        """Whether A has turned into B in this episode."""
        return self._state is not None and self._state >= self.N_ROWS * self.N_COLS

    # ------------------------------------------------------------------ gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = None if options is None else options.get("state")
        if start is None:
            self._state = self._index(0, *self.START)
        elif isinstance(start, (int, np.integer)):
            self._state = self._check_index(start)
        else:
            self._state = self.obs_to_index(start)
        return self._obs_table[self._state].copy(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move one cell (walls are no-ops); entering A may turn it into B."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        state = self._next[self._state][self._check_action(action)]
        if state == self._flippable and self.np_random.random() < self.flip_probability:
            state += self.N_ROWS * self.N_COLS
        self._state = state
        return self._obs_table[state].copy(), 0.0, False, False, {}

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode("LetterWorld", self.metadata)
            return None
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_rgb()

    # ------------------------------------------------------------------ tabular model

    @property
    def n_states(self) -> int:
        """Number of states: 2 (A shown / B shown) x 3 rows x 7 columns."""
        return 2 * self.N_ROWS * self.N_COLS

    @property
    def n_actions(self) -> int:
        """Number of actions (4)."""
        return 4

    def obs_to_index(self, obs: Sequence[int] | np.ndarray) -> int:
        """State index of an observation ``[b_revealed, row, col]``."""
        arr = np.asarray(obs)
        if arr.shape != (3,):
            raise ValueError(f"a LetterWorld observation has shape (3,), got {arr.shape}")
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValueError(f"a LetterWorld observation holds integers, got {obs!r}")
        flag, row, col = (int(v) for v in arr)
        if flag not in (0, 1) or not (0 <= row < self.N_ROWS and 0 <= col < self.N_COLS):
            raise ValueError(
                f"observation {obs!r} is outside the grid: expected [0..1, 0..{self.N_ROWS - 1},"
                f" 0..{self.N_COLS - 1}]"
            )
        return self._index(flag, row, col)

    def index_to_obs(self, i: int) -> np.ndarray:
        """Observation ``[b_revealed, row, col]`` of state index ``i``."""
        return self._obs_table[self._check_index(i)].copy()

    def transition_probabilities(self, i: int, a: int) -> list[tuple[float, int]]:
        """Successors of state ``i`` under action ``a`` as ``(probability, j)`` pairs.

        Pairs with probability 0 are left out; the probabilities sum to 1.
        """
        flag, row, col = self._unpack(self._check_index(i))
        nrow, ncol = self._move((row, col), self._check_action(a))
        stays = self._index(flag, nrow, ncol)
        if flag or (nrow, ncol) != self.A_POSITION:
            return [(1.0, stays)]
        flips = self._index(1, nrow, ncol)
        p = self.flip_probability
        return [(q, j) for q, j in ((1.0 - p, stays), (p, flips)) if q > 0.0]

    def initial_state_distribution(self) -> list[tuple[float, int]]:
        """``[(1.0, index of the start state)]``: A shown, agent on ``START``."""
        return [(1.0, self._index(0, *self.START))]

    # ------------------------------------------------------------------ helpers

    @classmethod
    def _index(cls, flag: int, row: int, col: int) -> int:
        return (flag * cls.N_ROWS + row) * cls.N_COLS + col

    def _move(self, position: tuple[int, int], a: int) -> tuple[int, int]:
        dr, dc = self._MOVES[a]
        row, col = position[0] + dr, position[1] + dc
        if 0 <= row < self.N_ROWS and 0 <= col < self.N_COLS:
            return row, col
        return position

    def _check_action(self, action: Any) -> int:
        if type(action) is int and 0 <= action < 4:  # the common case, fast
            return action
        try:
            a = operator.index(action)
        except TypeError:
            raise ValueError(
                f"invalid LetterWorld action {action!r}: expected an integer in 0..3 "
                f"({', '.join(self.ACTION_NAMES)})"
            ) from None
        if not 0 <= a < 4:
            raise ValueError(
                f"invalid LetterWorld action {action!r}: expected an integer in 0..3 "
                f"({', '.join(self.ACTION_NAMES)})"
            )
        return a

    def _check_index(self, i: Any) -> int:
        try:
            idx = operator.index(i)
        except TypeError:
            raise ValueError(f"a state index is an integer, got {i!r}") from None
        if not 0 <= idx < self.n_states:
            raise ValueError(f"state index {i!r} is outside 0..{self.n_states - 1}")
        return idx

    @classmethod
    def _unpack(cls, i: int) -> tuple[int, int, int]:
        flag, rest = divmod(i, cls.N_ROWS * cls.N_COLS)
        row, col = divmod(rest, cls.N_COLS)
        return flag, row, col

    def _letter_at(self, position: tuple[int, int]) -> str | None:
        if position == self.A_POSITION:
            return "B" if self.b_revealed else "A"
        if position == self.C_POSITION:
            return "C"
        return None

    def _render_text(self) -> str:
        """Text picture; the agent is ``x``, or the lower-case letter of the cell it is on."""
        border = "+" + "-" * (2 * self.N_COLS - 1) + "+"
        lines = [border]
        for r in range(self.N_ROWS):
            cells = []
            for c in range(self.N_COLS):
                letter = self._letter_at((r, c))
                if (r, c) == self.agent_position:
                    cells.append(letter.lower() if letter else "x")
                else:
                    cells.append(letter or ".")
            lines.append("|" + " ".join(cells) + "|")
        lines.append(border)
        return "\n".join(lines) + "\n"

    _BACKGROUND = np.array([245, 245, 245], dtype=np.uint8)
    _GRID = np.array([170, 170, 170], dtype=np.uint8)
    _CELL_COLOURS: ClassVar[dict[str, tuple[int, int, int]]] = {
        "A": (150, 190, 240),
        "B": (250, 190, 120),
        "C": (180, 225, 160),
    }
    _INK = np.array([20, 20, 20], dtype=np.uint8)
    _AGENT = np.array([210, 40, 40], dtype=np.uint8)
    _INK_ON_AGENT = np.array([255, 255, 255], dtype=np.uint8)

    def _render_rgb(self) -> np.ndarray:
        """``uint8`` image of shape ``(3 * 40, 7 * 40, 3)``: letters as 5x7 glyphs, agent a disc."""
        px = self.CELL_PIXELS
        img = np.empty((self.N_ROWS * px, self.N_COLS * px, 3), dtype=np.uint8)
        img[:] = self._BACKGROUND
        yy, xx = np.mgrid[0:px, 0:px]
        centre = (px - 1) / 2.0
        disc = (yy - centre) ** 2 + (xx - centre) ** 2 <= (0.4 * px) ** 2
        scale = px // 10  # glyph 5*scale x 7*scale pixels
        for r in range(self.N_ROWS):
            for c in range(self.N_COLS):
                cell = img[r * px : (r + 1) * px, c * px : (c + 1) * px]
                letter = self._letter_at((r, c))
                if letter is not None:
                    cell[:] = self._CELL_COLOURS[letter]
                on_agent = (r, c) == self.agent_position
                if on_agent:
                    cell[disc] = self._AGENT
                if letter is not None:
                    glyph = np.kron(GLYPHS[letter], np.ones((scale, scale), dtype=bool))
                    gh, gw = glyph.shape
                    top, left = (px - gh) // 2, (px - gw) // 2
                    sub = cell[top : top + gh, left : left + gw]
                    sub[glyph] = self._INK_ON_AGENT if on_agent else self._INK
                cell[0, :] = self._GRID
                cell[:, 0] = self._GRID
                cell[-1, :] = self._GRID
                cell[:, -1] = self._GRID
        return img


# ---------------------------------------------------------------------- events and labels


class LetterEvent(Enum):
    """What the agent can see in LetterWorld."""

    A = auto()
    B = auto()
    C = auto()


_A_ROW, _A_COL = LetterWorld.A_POSITION
_C_ROW, _C_COL = LetterWorld.C_POSITION


class LetterLF(LabellingFunction):
    """Labels a LetterWorld step by the cell the agent lands on (``s_prime``)."""

    event_enum = LetterEvent

    @event
    def on_a(self, s: np.ndarray, a: Any, s_prime: np.ndarray) -> LetterEvent | None:
        """``A`` when the agent lands on the letter cell while it still shows A."""
        if s_prime[2] == _A_COL and s_prime[1] == _A_ROW and s_prime[0] == 0:
            return LetterEvent.A
        return None

    @event
    def on_b(self, s: np.ndarray, a: Any, s_prime: np.ndarray) -> LetterEvent | None:
        """``B`` when the agent lands on the letter cell once it shows B."""
        if s_prime[2] == _A_COL and s_prime[1] == _A_ROW and s_prime[0] == 1:
            return LetterEvent.B
        return None

    @event
    def on_c(self, s: np.ndarray, a: Any, s_prime: np.ndarray) -> LetterEvent | None:
        """``C`` when the agent lands on the C cell, ``(1, 5)``."""
        if s_prime[2] == _C_COL and s_prime[1] == _C_ROW:
            return LetterEvent.C
        return None


# ---------------------------------------------------------------------- tasks


class LetterCountTask(CountingRewardMachine):
    """Count the A's, then see B, then see C one more time than A was seen.

    One counter. State 0 counts A's (``+1`` each) until B moves the machine to state 1;
    there each C with a non-zero counter decrements it, and the C seen with the counter at
    zero is the terminal transition (``+1``). Every other step costs ``-0.1``. With ``n``
    A's before B the accepted event sequence is ``A^n B C^(n+1)`` (other events may come
    in between). Counterfactual configurations: the states crossed with counter values
    ``0..counter_bound``.
    """

    c_0 = (0,)
    counter_bound = 10

    def _get_state_transitions(self) -> dict:
        return {
            0: {"A / (-)": 0, "B / (-)": 1, "C / (-)": 0, "/ (-)": 0},
            1: {"A / (-)": 1, "B / (-)": 1, "C / (NZ)": 1, "C / (Z)": -1, "/ (-)": 1},
        }

    def _get_counter_updates(self) -> dict:
        return {
            0: {"A / (-)": (1,), "B / (-)": (0,), "C / (-)": (0,), "/ (-)": (0,)},
            1: {
                "A / (-)": (0,),
                "B / (-)": (0,),
                "C / (NZ)": (-1,),
                "C / (Z)": (0,),
                "/ (-)": (0,),
            },
        }

    def _get_reward_transitions(self) -> dict:
        step = -0.1
        return {
            0: {"A / (-)": step, "B / (-)": step, "C / (-)": step, "/ (-)": step},
            1: {"A / (-)": step, "B / (-)": step, "C / (NZ)": step, "C / (Z)": 1.0, "/ (-)": step},
        }


class LetterSequenceTask(RewardMachine):
    """See A, then B, then C (the published LetterWorld reward machine).

    ``+0.1`` for A in state 0 and for B in state 1, ``+1`` for C in state 2 (terminal),
    ``-0.01`` for every other step. If B shows on the first visit the task is lost.
    """

    def _get_state_transitions(self) -> dict:
        return {0: {"A": 1, "TRUE": 0}, 1: {"B": 2, "TRUE": 1}, 2: {"C": -1, "TRUE": 2}}

    def _get_reward_transitions(self) -> dict:
        return {
            0: {"A": 0.1, "TRUE": -0.01},
            1: {"B": 0.1, "TRUE": -0.01},
            2: {"C": 1.0, "TRUE": -0.01},
        }


class LetterBCTask(RewardMachine):
    """See B, then C: ``+1`` on completion, 0 for every other step."""

    def _get_state_transitions(self) -> dict:
        return {0: {"B": 1, "TRUE": 0}, 1: {"C": -1, "TRUE": 1}}

    def _get_reward_transitions(self) -> dict:
        return {0: {"B": 0.0, "TRUE": 0.0}, 1: {"C": 1.0, "TRUE": 0.0}}


#: task name -> machine class, as accepted by :func:`make_letter_task`.
TASKS: dict[str, type[RewardMachine] | type[CountingRewardMachine]] = {
    "count": LetterCountTask,
    "sequence": LetterSequenceTask,
    "bc": LetterBCTask,
}


def make_letter_task(
    task: str = "count",
    max_steps: int = 100,
    flip_probability: float = 0.5,
    render_mode: str | None = None,
) -> CrossProduct:
    """Cross-product of LetterWorld, the named task (a key of :data:`TASKS`) and LetterLF."""
    try:
        machine_cls = TASKS[task]
    except KeyError:
        raise ValueError(f"unknown LetterWorld task {task!r}; known: {sorted(TASKS)}") from None
    ground = LetterWorld(flip_probability=flip_probability, render_mode=render_mode)
    return CrossProduct(ground, machine_cls(), LetterLF(), max_steps=max_steps)


BARE_ID = "gridworlds/Letter-v0"
_TASK_IDS = {
    "gridworlds/Letter-Count-v0": "count",
    "gridworlds/Letter-Sequence-v0": "sequence",
    "gridworlds/Letter-BC-v0": "bc",
}
#: every id :func:`register` registers.
ENV_IDS: tuple[str, ...] = (BARE_ID, *_TASK_IDS)


def register() -> None:
    """Register the LetterWorld ids with Gymnasium; calling it again does nothing."""
    if BARE_ID not in gym.registry:
        gym.register(id=BARE_ID, entry_point="gridworlds.letter:LetterWorld", max_episode_steps=100)
    for env_id, task in _TASK_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="gridworlds.letter:make_letter_task",
                kwargs={"task": task, "max_steps": 100},
            )
