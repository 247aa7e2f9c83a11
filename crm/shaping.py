"""Automated reward shaping: potential-based shaping with a potential computed from the machine.

Potential-based shaping (`Ng, Harada & Russell, 1999
<https://people.eecs.berkeley.edu/~pabbeel/cs287-fa09/readings/NgHaradaRussell-shaping-ICML1999.pdf>`_)
adds ``F = gamma * Phi(next) - Phi(current)`` to every reward. For any potential ``Phi`` over
states, the optimal policies do not change: the shaped optimal action values are the unshaped
ones minus ``Phi`` of the state. Here the potential is a function of the machine
configuration ``(u, c)`` only, and is computed from the machine itself, as Toro Icarte et
al. do for reward machines (`JAIR 2022 <https://arxiv.org/abs/2010.03950>`_, section 5):

1. value iteration over the machine seen as an MDP in which the agent may choose *any*
   label at every step (:func:`machine_values`): ``V(u) = max_label [r + gamma_v V(u')]``,
   0 at terminal states, callable rewards counted as 0 (they depend on the ground
   transition);
2. ``Phi = scale * V``; the JAIR code uses ``scale = -1`` (the default here), Ng et al.'s
   ideal potential is the optimal value itself (``scale = +1``).

For a counting reward machine the value iteration runs over its reachable configurations
up to the counter bound -- the configurations of
:meth:`~crm.automaton.Machine.counterfactual_configurations` -- and a configuration outside
them (a counter above the bound) has potential 0. The potential of a terminal state is 0,
and so is the potential after the ground env terminated (the episode ends there): the
return of every episode then changes by ``-Phi(u_0, c_0)`` alone, which is what keeps the
optimal policies.

:class:`PotentialShaping` holds the potential; installed on a cross-product with
:func:`shape` (or :meth:`CrossProduct.set_reward_shaping
<crm.crossproduct.CrossProduct.set_reward_shaping>`) it shapes the env's reward, every
counterfactual row (each with its own configuration's potential), so the tabular agents and
the counterfactual SB3 agents learn from shaped rewards, and :func:`crm.solve.solve`, which
then solves the shaped task. The unshaped reward stays in ``info["unshaped_reward"]``.

>>> from gridworlds.office import make_office_task
>>> env = make_office_task("Coffee")
>>> shaping = shape(env)                     # gamma 0.9, Phi = -V as in the JAIR code
>>> round(shaping.potential(0), 4), round(shaping.potential(1), 4), shaping.potential(-1)
(-0.9, -1.0, 0.0)
>>> obs, info = env.reset(seed=0)
>>> obs, reward, *_, info = env.step(0)      # a step in state 0: 0.9 * -0.9 + 0.9
>>> round(reward, 4), info["unshaped_reward"]
(0.09, 0.0)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from crm.automaton.checks import is_real
from crm.automaton.machine import Machine
from crm.errors import CRMError

__all__ = ["PotentialShaping", "machine_values", "shape"]

Configuration = tuple[int, tuple[int, ...]]


def _check_discount(name: str, value: Any, allow_one: bool) -> float:
    high_ok = (lambda v: v <= 1.0) if allow_one else (lambda v: v < 1.0)
    if not is_real(value) or not (
            0.0 <= value and high_ok(value)):
        interval = "[0, 1]" if allow_one else "[0, 1)"
        raise ValueError(f"{name} must be a number in {interval}, got {value!r}")
    return float(value)


def _configurations(machine: Machine) -> list[Configuration]:
    configs = [(int(u), tuple(int(v) for v in c))
               for u, c in machine.counterfactual_configurations()]
    start = (int(machine.u_0), tuple(int(v) for v in machine.c_0))
    if start not in configs:
        configs.insert(0, start)
    return configs


def machine_values(
    machine: Machine,
    discount_factor: float = 0.9,
    *,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
) -> dict[Configuration, float]:
    """Optimal values of the machine as an MDP whose actions are the labels.

    From each configuration the agent may take any edge (choose any label); the value is the
    best discounted sum of edge rewards. Terminal states are worth 0; callable rewards count
    as 0; for a counting machine the configurations are
    :meth:`~crm.automaton.Machine.counterfactual_configurations` (bounded by
    ``counter_bound``), and a move out of them is worth 0.

    Args:
        machine: a reward machine or counting reward machine.
        discount_factor: the discount of the value iteration, in ``[0, 1)``.
        tol: the iteration stops when no value changes by more than this.
        max_iterations: the iteration fails beyond this many sweeps.

    Returns:
        ``{(u, c): value}`` for every configuration (``c = ()`` for a reward machine).

    Raises:
        ValueError: ``discount_factor`` outside ``[0, 1)``.
        CRMError: the iteration did not converge.

    Example:
        Coffee then office, 1 at the end: one step from the office, two from the coffee:

        >>> from gridworlds.office import CoffeeTask
        >>> values = machine_values(CoffeeTask())
        >>> {u: round(v, 4) for (u, _), v in values.items()}
        {0: 0.9, 1: 1.0}
    """
    gamma = _check_discount("discount_factor", discount_factor, allow_one=False)
    configs = _configurations(machine)
    index = {k: i for i, k in enumerate(configs)}
    n_u = len(machine.nonterminal_states)
    src, reward, dst = [], [], []
    for i, (u, c) in enumerate(configs):
        ui = machine.index[u]
        pattern = sum(1 << j for j, v in enumerate(c) if v)
        for edge in np.unique(machine.table[ui, :, pattern]).tolist():
            if edge < 0:
                continue
            r = 0.0 if machine.edge_fn[edge] >= 0 else float(machine.edge_reward[edge])
            target = int(machine.edge_target[edge])
            if target >= n_u:
                j = -1
            else:
                c2 = tuple(int(v) + int(d) for v, d in zip(c, machine.edge_update[edge]))
                j = index.get((machine.states[target], c2), -1)
            src.append(i)
            reward.append(r)
            dst.append(j)
    src_a, reward_a = np.array(src, dtype=np.int64), np.array(reward)
    dst_a = np.where(np.array(dst, dtype=np.int64) >= 0, dst, len(configs))
    values = np.zeros(len(configs) + 1)  # the last entry: terminal or out of bounds
    for _ in range(max_iterations):
        q = reward_a + gamma * values[dst_a]
        new = np.full(len(configs), -np.inf)
        np.maximum.at(new, src_a, q)
        delta = np.abs(new - values[:-1]).max() if len(configs) else 0.0
        values[:-1] = new
        if delta <= tol:
            break
    else:
        raise CRMError(f"value iteration over the machine did not converge in {max_iterations} "
                       "sweeps")
    return {k: float(values[i]) for i, k in enumerate(configs)}


class PotentialShaping:
    """Potential-based shaping over machine configurations: ``F = gamma Phi(u', c') - Phi(u, c)``.

    ``Phi`` is 0 at terminal states, after a ground termination, and at configurations it does
    not list. Build one from the machine with :meth:`from_machine`, or give the potentials
    yourself; install it with :func:`shape`.

    Args:
        machine: the machine whose configurations the potential is over.
        potentials: ``{(u, c): Phi}`` (``c = ()`` for a reward machine).
        discount_factor: the *agent's* discount (the shaping term must use it for the optimal
            policies to be kept), in ``[0, 1]``.

    Raises:
        TypeError: ``machine`` is not a machine.
        ValueError: ``discount_factor`` out of range, or a potential that is not finite.

    Example:
        A hand-made potential that pays 0.5 for reaching state 1 (and takes it back later):

        >>> from gridworlds.office import CoffeeTask
        >>> shaping = PotentialShaping(CoffeeTask(), {(0, ()): 0.0, (1, ()): 0.5},
        ...                            discount_factor=0.9)
        >>> shaping.term(0, (), 1, ())                 # 0.9 * 0.5 - 0
        0.45
        >>> shaping.term(1, (), -1, ())                # terminal: potential 0
        -0.5
        >>> shaping.terms([0, 1], [(), ()], [1, 1], [(), ()]).tolist()
        [0.45, -0.04999999999999999]
    """

    def __init__(self, machine: Machine, potentials: Mapping[Configuration, float],
                 discount_factor: float = 0.9) -> None:
        if not isinstance(machine, Machine):
            raise TypeError(f"machine must be a machine, got {type(machine).__name__}")
        self.machine = machine
        self.discount_factor = _check_discount("discount_factor", discount_factor,
                                               allow_one=True)
        table: dict[Configuration, float] = {}
        for (u, c), phi in dict(potentials).items():
            phi = float(phi)
            if not np.isfinite(phi):
                raise ValueError(f"the potential of ({u}, {c}) is {phi}; potentials are finite")
            if not machine.is_terminal(u):
                table[(int(u), tuple(int(v) for v in c))] = phi
        self.potentials = table
        self._cache: dict[bytes, np.ndarray] = {}

    @classmethod
    def from_machine(
        cls,
        machine: Machine,
        discount_factor: float = 0.9,
        *,
        value_discount: float | None = None,
        scale: float = -1.0,
    ) -> PotentialShaping:
        """The JAIR potential: ``Phi = scale * V`` with ``V`` from :func:`machine_values`.

        Args:
            machine: a reward machine or counting reward machine.
            discount_factor: the agent's discount.
            value_discount: the discount of the value iteration (default
                ``discount_factor``; the JAIR code uses 0.9 for both).
            scale: ``-1`` as in the JAIR code, ``+1`` for Ng et al.'s ``Phi = V``.

        Example:
            >>> from gridworlds.office import CoffeeTask
            >>> shaping = PotentialShaping.from_machine(CoffeeTask(), scale=1.0)
            >>> round(shaping.potential(0), 4), round(shaping.potential(1), 4)
            (0.9, 1.0)
        """
        values = machine_values(machine, discount_factor if value_discount is None
                                else value_discount)
        return cls(machine, {k: scale * v for k, v in values.items()}, discount_factor)

    def potential(self, u: int, c: Any = ()) -> float:
        """``Phi(u, c)``: 0 for a terminal state or an unlisted configuration."""
        return self.potentials.get((u, c if isinstance(c, tuple) else tuple(c)), 0.0)

    def term(self, u: int, c: Any, next_u: int, next_c: Any,
             ground_terminated: bool = False) -> float:
        """The shaping term of one transition, ``gamma Phi(next) - Phi(current)``.

        Args:
            u: the state before the transition (an id of ``machine.states``).
            c: its counters.
            next_u: the state after.
            next_c: the counters after.
            ground_terminated: the ground env terminated on this transition (the next
                potential is then 0).
        """
        after = 0.0 if ground_terminated else self.potential(next_u, next_c)
        return self.discount_factor * after - self.potential(u, c)

    def terms(self, u: Any, c: Any, next_u: Any, next_c: Any,
              ground_terminated: bool = False) -> np.ndarray:
        """:meth:`term` of many transitions at once (arrays of state ids and counter rows).

        Returns:
            a float array with one term per row (cached by the rows' content).
        """
        u, next_u = np.asarray(u, dtype=np.int64), np.asarray(next_u, dtype=np.int64)
        c = np.asarray(c, dtype=np.int64).reshape(len(u), -1)
        next_c = np.asarray(next_c, dtype=np.int64).reshape(len(u), -1)
        key = b"|".join((u.tobytes(), c.tobytes(), next_u.tobytes(), next_c.tobytes(),
                         bytes([bool(ground_terminated)])))
        out = self._cache.get(key)
        if out is None:
            out = np.array([self.term(int(a), tuple(ca.tolist()), int(b), tuple(cb.tolist()),
                                      ground_terminated)
                            for a, ca, b, cb in zip(u, c, next_u, next_c)], dtype=np.float64)
            out.flags.writeable = False
            if len(self._cache) < 1 << 14:
                self._cache[key] = out
        return out

    def __repr__(self) -> str:
        return (f"PotentialShaping({type(self.machine).__name__}, {len(self.potentials)} "
                f"configurations, discount {self.discount_factor})")

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state


def shape(
    env: gym.Env,
    discount_factor: float = 0.9,
    *,
    value_discount: float | None = None,
    scale: float = -1.0,
) -> PotentialShaping:
    """Shape a cross-product's rewards with the machine's potential (see the module docstring).

    Args:
        env: a :class:`~crm.crossproduct.CrossProduct`, possibly wrapped (the shaping is
            installed on the cross-product itself, so its counterfactual rows are shaped).
        discount_factor: the agent's discount.
        value_discount: the value iteration's discount (default ``discount_factor``).
        scale: ``Phi = scale * V`` (``-1``: the JAIR code).

    Returns:
        the installed :class:`PotentialShaping`.

    Raises:
        TypeError: ``env`` is not a cross-product.

    Example:
        Shaped rewards go into the counterfactual rows too, each with its own potential:

        >>> from gridworlds.office import make_office_task
        >>> env = make_office_task("Coffee")
        >>> _ = shape(env)
        >>> *_, rewards, dones, infos = env.generate_counterfactual_experience(
        ...     (2, 1), 0, (2, 2))                       # an empty cell, states 0 and 1
        >>> infos.machine_state.tolist(), rewards.round(4).tolist()
        ([0, 1], [0.09, 0.1])
    """
    from crm.crossproduct import CrossProduct

    cp = getattr(env, "unwrapped", None)
    if not isinstance(cp, CrossProduct):
        raise TypeError(f"shape() needs a crm CrossProduct (possibly wrapped), got "
                        f"{type(env).__name__}")
    shaping = PotentialShaping.from_machine(cp.machine, discount_factor,
                                            value_discount=value_discount, scale=scale)
    cp.set_reward_shaping(shaping)
    return shaping
