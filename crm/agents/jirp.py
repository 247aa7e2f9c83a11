"""Learning while acting: a reward machine inferred from rewards and labels (JIRP).

Joint inference of reward machines and policies (Xu et al., 2020, "Joint Inference of
Reward Machines and Policies for Reinforcement Learning", https://arxiv.org/abs/1909.05912):
the agent is given a task env that pays rewards and reports each step's label, but not the
machine behind the rewards. It keeps a *hypothesis* reward machine (at first one state that
pays 0), learns by counterfactual Q-learning over the cross-product of the world with the
hypothesis, and checks every episode against the hypothesis: did the hypothesis pay each
observed reward, and end exactly where the task ended? An episode where it did not is a
*counterexample*. After such an episode the hypothesis is re-learnt with
:func:`~crm.automaton.learn_machine` from all counterexamples so far (the smallest machine
consistent with them, as JIRP does), and the Q-values are carried over.

What the agent reads. The task env is used as a black box: from each step it reads the
reward, ``terminated``, ``truncated``, ``info["events"]`` (the label) and
``info["ground_terminated"]`` (whether the world itself, not the task, ended; default
``False``); from each observation, only the ground part (:meth:`CrossProduct.to_ground_obs
<crm.crossproduct.CrossProduct.to_ground_obs>` when the task env is a cross-product). A
:class:`~crm.crossproduct.CrossProduct` of the world with the hidden task is such an env:
its machine, ``info["machine_state"]`` and the machine part of its observation are never
read. The world's tabular model (``obs_to_index`` and ``n_states``, or a ``Discrete``
observation space) numbers the ground states, so that a Q-table row keeps its meaning from
one hypothesis to the next.

Carrying Q-values over (JIRP's transfer). When the hypothesis changes, each state ``v`` of
the new hypothesis gets the Q-values ``Q[:, u]`` of the first state ``u`` of the old one
that is *equivalent* to it on the labels seen so far (:func:`matching_states`: started in
``v`` and ``u``, the two machines pay the same rewards and end at the same steps on every
sequence of those labels); a state with no equivalent old state starts afresh at
``initial_q``.

Episodes. An episode ends when the task ends, when the hypothesis reaches a terminal state
(the episode is then a counterexample, unless the task ended there too), or at the task
env's time limit. The Q-updates use the hypothesis's rewards (the model the agent trusts),
for every hypothesis state at once (:class:`~crm.agents.tabular.CounterfactualQLearningAgent`
over the hypothesis product).

>>> from gridworlds.office import make_office_task
>>> agent = JIRPAgent(make_office_task("Coffee"), seed=0).learn(total_timesteps=20_000)
>>> len(agent.hypothesis.nonterminal_states), len(agent.relearns) > 0
(2, True)
>>> float(agent.evaluate(5, seed=0).returns.mean())
1.0
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crm.agents.tabular import CounterfactualQLearningAgent, History
from crm.automaton.checks import is_int, is_real, vocabulary_of
from crm.automaton.equivalence import equivalent
from crm.automaton.learn import learn_machine
from crm.automaton.machine import RewardMachine
from crm.crossproduct import CrossProduct
from crm.errors import (
    ArgumentError,
    ArgumentTypeError,
    FeedbackError,
    InconsistentTracesError,
    MachineDefinitionError,
    ObservationError,
)
from crm.label import vocabulary

__all__ = ["JIRPAgent", "Relearn", "matching_states"]


@dataclass(frozen=True)
class Relearn:
    """One change of :class:`JIRPAgent`'s hypothesis.

    Attributes:
        step: training steps taken (:attr:`JIRPAgent.num_timesteps`) when it happened.
        episode: training episodes finished by then.
        states: non-terminal states of the new hypothesis.
        counterexamples: the counterexample traces it was learnt from.
        carried: new hypothesis states whose Q-values were carried over from an old one.
        seconds: wall time of the :func:`~crm.automaton.learn_machine` call.

    Example:
        >>> Relearn(step=120, episode=3, states=2, counterexamples=3, carried=1, seconds=0.1)
        Relearn(step=120, episode=3, states=2, counterexamples=3, carried=1, seconds=0.1)
    """

    step: int
    episode: int
    states: int
    counterexamples: int
    carried: int
    seconds: float


def _rooted(rm: RewardMachine, u: int, events: list[str]) -> RewardMachine:
    """``rm`` started in state ``u``, over ``events``."""
    rows = [(e.source, e.formula.text, e.target, e.reward)
            for v in rm.nonterminal_states for e in rm.edges[v]]
    return RewardMachine(events, edges=rows, u_0=u)


def matching_states(new: RewardMachine, old: RewardMachine,
                    labels: Iterable[Iterable[Any]]) -> dict[int, int]:
    """Which state of ``old`` each state of ``new`` behaves like, on the given labels.

    State ``v`` of ``new`` matches state ``u`` of ``old`` when the two machines, started in
    ``v`` and ``u``, pay the same rewards and end at the same steps on every sequence of
    ``labels`` (:func:`~crm.automaton.equivalent`); ``v`` gets the first such ``u`` (in
    ``old.nonterminal_states`` order), and no entry when there is none. This is the rule by
    which :class:`JIRPAgent` carries Q-values from one hypothesis to the next.

    Args:
        new: the new hypothesis.
        old: the old hypothesis.
        labels: the alphabet, e.g. the labels seen so far (each a set of event names or
            ``Enum`` members).

    Returns:
        ``{new state: old state}`` for the new states that have a match.

    Example:
        The old hypothesis knew only that the office pays; the new one learnt that coffee
        must come first, so its state 1 (coffee held) is the old state 0:

        >>> old = RewardMachine(edges=[(0, "O", -1, 1), (0, "NOT O", 0, 0)])
        >>> new = RewardMachine(edges=[(0, "C", 1, 0), (0, "NOT C", 0, 0),
        ...                            (1, "O", -1, 1), (1, "NOT O", 1, 0)])
        >>> matching_states(new, old, [set(), {"C"}, {"O"}])
        {1: 0}
    """
    alphabet = [{e.name if isinstance(e, enum.Enum) else e for e in lab} for lab in labels]
    events = sorted(set(new.events) | set(old.events) | set().union(*alphabet))
    out: dict[int, int] = {}
    olds = [(u, _rooted(old, u, events)) for u in old.nonterminal_states]
    for v in new.nonterminal_states:
        mine = _rooted(new, v, events)
        for u, theirs in olds:
            if equivalent(mine, theirs, alphabet):
                out[v] = u
                break
    return out


# ----------------------------------------------------------------------------- the task env


class _TaskAsGround(gym.Env):
    """The task env seen as a ground env: ground observations, the task's reward as the
    ground reward, and ``terminated`` only where the *world* ended; the task's own ending
    and label go to the info (``task_terminated``) and to :attr:`events`.
    """

    def __init__(self, task: gym.Env, events: type[enum.Enum] | None, known: list[str]):
        self.task = task
        cp = task.unwrapped
        self._cp = cp if isinstance(cp, CrossProduct) else None
        world = self._cp.ground_env.unwrapped if self._cp is not None else cp
        self.observation_space = (self._cp.ground_env.observation_space if self._cp is not None
                                  else task.observation_space)
        self.action_space = task.action_space
        if hasattr(world, "obs_to_index") and hasattr(world, "n_states"):
            self.obs_to_index = world.obs_to_index
            self.n_states = int(world.n_states)
        elif not isinstance(self.observation_space, spaces.Discrete):
            raise ObservationError(
                f"JIRPAgent needs a world whose ground states are numbered once and for all "
                f"(obs_to_index and n_states, or a Discrete observation space), so that Q "
                f"rows keep their meaning from one hypothesis to the next; "
                f"{type(world).__name__} with {self.observation_space} has neither: add "
                "obs_to_index(obs) -> int and n_states to it")
        self._enum, self._known = events, set(known)
        self._checked: dict[frozenset, frozenset] = {}
        self.events: frozenset = frozenset()
        self.steps = 0
        self.first: Any = None  # the first reset's ground observation

    def ground(self, obs: Any) -> Any:
        return self._cp.to_ground_obs(obs) if self._cp is not None else obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, _ = self.task.reset(seed=seed, options=options)
        self.events = frozenset()
        self.steps = 0
        ground = self.ground(obs)
        if self.first is None:
            self.first = ground
        return ground, {}

    def _label(self, info: dict) -> frozenset:
        if "events" not in info:
            raise FeedbackError(
                f"step {self.steps} of the task env: its info has no 'events', so the agent "
                "cannot see the label; give the task env as a CrossProduct of the world with "
                "the task (its info carries the events), or add info['events'] yourself")
        raw = info["events"]
        try:
            key = frozenset(raw)
        except TypeError:
            raise FeedbackError(f"step {self.steps} of the task env: info['events'] must be a "
                                f"set of events, got {raw!r}") from None
        label = self._checked.get(key)
        if label is None:
            names = []
            for e in key:
                name = e.name if isinstance(e, enum.Enum) else e
                if not isinstance(name, str) or name not in self._known or (
                        self._enum is not None and isinstance(e, enum.Enum)
                        and not isinstance(e, self._enum)):
                    raise FeedbackError(
                        f"step {self.steps} of the task env: the label {set(key)!r} holds "
                        f"{e!r}, which is not one of the agent's events "
                        f"({', '.join(sorted(self._known))}); pass the task's event Enum "
                        "as events=")
                names.append(self._enum[name] if self._enum is not None else name)
            label = self._checked[key] = frozenset(names)
        return label

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.task.step(action)
        self.steps += 1
        if not is_real(reward) or not math.isfinite(float(reward)):
            raise FeedbackError(f"step {self.steps} of the task env paid {reward!r}; the "
                                "reward must be a finite number (a float)")
        self.events = self._label(info)
        world_ended = bool(info.get("ground_terminated", False))
        return (self.ground(obs), float(reward), world_ended, bool(truncated),
                {"task_terminated": bool(terminated)})


class _LastLabel:
    """The hypothesis product's labelling function: the label the task env reported."""

    def __init__(self, source: _TaskAsGround, events: type[enum.Enum] | None):
        self.source = source
        if events is not None:
            self.event_enum = events

    def __call__(self, s: Any, a: Any, s_prime: Any) -> frozenset:
        return self.source.events


# ----------------------------------------------------------------------------- the agent


class JIRPAgent:
    """Q-learning with a reward machine inferred from the rewards and labels it observes.

    See :mod:`crm.agents.jirp` for what the agent reads, when it re-learns its hypothesis
    and how it carries Q-values over (Xu et al., 2020, https://arxiv.org/abs/1909.05912).

    Args:
        env: the task env, used as a black box: a Gymnasium env whose reward is the task's,
            whose ``terminated`` ends the task and whose ``info["events"]`` is each step's
            label. A :class:`~crm.crossproduct.CrossProduct` of the world with the hidden
            task is one (its machine is never read). ``Discrete`` actions.
        epsilon, learning_rate, discount_factor, initial_q: as
            :class:`~crm.agents.tabular.QLearningAgent`'s (the same defaults).
        events: the event ``Enum`` (or names) labels come from and hypotheses are built
            over; default: the cross-product's labelling function's ``event_enum``.
        max_states: the most hypothesis states :func:`~crm.automaton.learn_machine` searches.
        infer: ``False``: never re-learn, so the hypothesis stays one state paying 0 and the
            agent is plain Q-learning on the ground observations (a baseline).
        whole_traces: keep each counterexample whole, to the episode's end (as JIRP
            does); the default keeps it up to and including the first step the hypothesis
            got wrong, which is enough to rule that hypothesis out and keeps the SAT
            problems smaller (what the rest of the episode shows is not used).
        seed: seed of the agent's ``numpy`` Generator (actions, hypothesis learners, the
            first reset): the same seed gives the same run.

    Raises:
        ArgumentTypeError: ``env`` is a vector env, or its actions are not ``Discrete``.
        ArgumentError: a hyper-parameter is out of range, or the events are unknown.
        ObservationError: the world's ground states are not numbered (no ``obs_to_index``).
        FeedbackError: (while learning) the task env paid a reward that is not a finite
            number, or reported a label outside the events.
        InconsistentTracesError, StateBoundError: (while learning) no reward machine over
            the events, or none with at most ``max_states`` states, explains the rewards.

    Attributes:
        hypothesis: the current hypothesis machine.
        relearns: a :class:`Relearn` for each change of hypothesis, in order.
        counterexamples: the counterexample traces, as :func:`~crm.automaton.learn_machine`
            reads them (steps ``(events, reward, ended)``, event names).
        labels: every label seen in training (frozensets of event names; the empty one
            included): the alphabet :func:`matching_states` compares hypotheses on.
        history: the :class:`~crm.agents.tabular.History` of the last :meth:`learn` call
            (rewards: the task's).
        num_timesteps: training steps so far, over all :meth:`learn` calls.
        learner: the :class:`~crm.agents.tabular.CounterfactualQLearningAgent` on the
            current hypothesis product (its ``q`` is the Q-table).

    Example:
        >>> from gridworlds.office import make_office_task
        >>> agent = JIRPAgent(make_office_task("Mail"), seed=1).learn(total_timesteps=5000)
        >>> [r.states for r in agent.relearns][:1], agent.num_timesteps
        ([1], 5000)
    """

    def __init__(
        self,
        env: gym.Env,
        epsilon: float = 0.1,
        learning_rate: float = 0.5,
        discount_factor: float = 0.9,
        *,
        initial_q: float = 1.0,
        events: Any = None,
        max_states: int = 10,
        infer: bool = True,
        whole_traces: bool = False,
        seed: int | None = None,
    ) -> None:
        if isinstance(env, gym.vector.VectorEnv):
            raise ArgumentTypeError(f"JIRPAgent learns on one env, got the vector env "
                                    f"{type(env).__name__}; pass a single task env")
        if not (hasattr(env, "reset") and hasattr(env, "step")):
            raise ArgumentTypeError(f"JIRPAgent learns on a Gymnasium task env, got "
                                    f"{type(env).__name__}")
        if not isinstance(env.action_space, spaces.Discrete):
            raise ArgumentTypeError(f"JIRPAgent needs a Discrete action space, got "
                                    f"{env.action_space}")
        if not is_int(max_states) or max_states < 1:
            raise ArgumentError(f"max_states must be a positive integer, got {max_states!r}")
        if not isinstance(infer, bool):
            raise ArgumentTypeError(f"infer must be True or False, got {infer!r}")
        if events is None:
            cp = env.unwrapped
            events = vocabulary(cp.lf) if isinstance(cp, CrossProduct) else None
            if events is None:
                raise ArgumentError(
                    "JIRPAgent cannot tell which events the labels come from: pass events= "
                    "(the task's event Enum, or a list of event names)")
        try:
            names, enum_cls = vocabulary_of(events)
        except MachineDefinitionError as err:
            raise ArgumentError(f"JIRPAgent: {err}") from None
        if not names:
            raise ArgumentError("JIRPAgent: events is empty; give the task's event Enum or "
                                "its event names")
        self.events = events
        self.hypothesis = RewardMachine(events, edges=[(0, "TRUE", 0, 0.0)])
        known = list(names)
        self.env = env
        self._action_start = int(env.action_space.start)
        self.max_states = int(max_states)
        self.infer = infer
        self.whole_traces = bool(whole_traces)
        self.rng = np.random.default_rng(seed)
        self._settings = {"epsilon": epsilon, "learning_rate": learning_rate,
                          "discount_factor": discount_factor, "initial_q": initial_q}
        self._task = _TaskAsGround(env, enum_cls, known)
        self._lf: Any = _LastLabel(self._task, enum_cls)  # a labelling function (s, a, s')
        self.learner = self._learner(self.hypothesis)  # checks the hyper-parameters
        self.relearns: list[Relearn] = []
        self.counterexamples: list[list[tuple[frozenset[str], float, bool]]] = []
        self.num_timesteps = 0
        self.history: History | None = None
        self._episodes = 0
        self.labels: set[frozenset[str]] = {frozenset()}
        self._reset_seed: int | None = None if seed is None else int(self.rng.integers(2**31))

    def _learner(self, hypothesis: RewardMachine) -> CounterfactualQLearningAgent:
        product = CrossProduct(self._task, hypothesis, self._lf)
        return CounterfactualQLearningAgent(product, seed=int(self.rng.integers(2**31)),
                                            **self._settings)

    def _obs(self, hypothesis: RewardMachine, ground: Any, u: int) -> np.ndarray:
        """The hypothesis product's observation of ``(ground, u)``: the default encoding of
        a :class:`~crm.crossproduct.CrossProduct` (flattened ground observation, one-hot
        machine state).
        """
        flat = np.asarray(spaces.flatten(self._task.observation_space, ground), np.float32)
        one_hot = np.zeros(len(hypothesis.states), dtype=np.float32)
        one_hot[hypothesis.index[u]] = 1.0
        return np.concatenate([flat, one_hot])

    # ------------------------------------------------------------------ episodes

    def _episode(self, learn: bool, budget: int | None, rewards: list[float]
                 ) -> tuple[float, int, bool]:
        """One episode (at most ``budget`` steps): ``(return, length, finished)``."""
        learner = self.learner
        product = learner.env
        obs, info = product.reset(seed=self._reset_seed)
        self._reset_seed = None
        trace: list[tuple[frozenset[str], float, bool]] = []
        wrong: int | None = None  # the first step the hypothesis got wrong
        ret, n = 0.0, 0
        while budget is None or n < budget:
            action = learner.act(obs, info, deterministic=not learn)
            obs2, r_hyp, hyp_done, truncated, info2 = product.step(action)
            r_task = float(info2["ground_reward"])
            task_done = bool(info2["task_terminated"])
            world_done = bool(info2["ground_terminated"])
            if learn:
                learner.learn_transition(obs, action, float(r_hyp), obs2, bool(hyp_done), info2,
                                         info)
                label = frozenset(e.name if isinstance(e, enum.Enum) else e
                                  for e in info2["events"])
                ended = task_done and not world_done
                trace.append((label, r_task, ended))
                self.labels.add(label)
                hyp_ended = bool(hyp_done) and not world_done
                if wrong is None and (abs(float(r_hyp) - r_task) > 1e-9 or hyp_ended != ended):
                    wrong = len(trace)
            rewards.append(r_task)
            ret += r_task
            n += 1
            if learn:
                self.num_timesteps += 1
            if hyp_done or task_done or truncated:
                break
            obs, info = obs2, info2
        else:
            return ret, n, False
        if learn:
            self._episodes += 1
            if wrong is not None and self.infer:
                self.counterexamples.append(trace if self.whole_traces else trace[:wrong])
                self._relearn()
        return ret, n, True

    def _relearn(self) -> None:
        """A new hypothesis from the counterexamples, with the Q-values carried over."""
        t0 = time.perf_counter()
        try:
            new = learn_machine(self.counterexamples, self.max_states, events=self.events)
        except InconsistentTracesError as err:
            raise InconsistentTracesError(
                f"the task env's rewards are not a function of the labels: episodes {err.first} "
                f"and {err.second} of agent.counterexamples saw the same "
                f"labels up to step {err.step} and disagree there (reward or ending), so no reward "
                "machine over the events explains them. Add an event that tells the two "
                "situations apart (to the labelling function and events=), or check that the "
                "task's reward depends only on the labels", err.first, err.second,
                err.step) from err
        seconds = time.perf_counter() - t0
        old, old_learner = self.hypothesis, self.learner
        learner = self._learner(new)
        matches = matching_states(new, old, self.labels)
        ground = self._task.first  # a ground observation to index the tables by
        for v, u in matches.items():
            _, k_new = learner.q_index(self._obs(new, ground, v),
                                       {"machine_state": v, "counters": ()})
            _, k_old = old_learner.q_index(self._obs(old, ground, u),
                                           {"machine_state": u, "counters": ()})
            n = min(learner.q.shape[0], old_learner.q.shape[0])
            learner.q[:n, k_new] = old_learner.q[:n, k_old]
        self.hypothesis, self.learner = new, learner
        self.relearns.append(Relearn(self.num_timesteps, self._episodes,
                                     len(new.nonterminal_states), len(self.counterexamples),
                                     len(matches), round(seconds, 4)))

    def _run(self, learn: bool, episodes: int | None, steps: int | None) -> History:
        for name, value in (("total_episodes", episodes), ("total_timesteps", steps)):
            if value is not None and (not is_int(value) or value < 1):
                raise ArgumentError(f"{name} must be a positive integer or None, got {value!r}")
        if episodes is None and steps is None:
            raise ArgumentError("give total_timesteps, total_episodes or both")
        returns: list[float] = []
        lengths: list[int] = []
        rewards: list[float] = []
        t = 0
        while (episodes is None or len(returns) < episodes) and (steps is None or t < steps):
            ret, n, finished = self._episode(learn, None if steps is None else steps - t,
                                             rewards)
            t += n
            if finished:
                returns.append(ret)
                lengths.append(n)
        length_array = np.array(lengths, dtype=np.int64)
        return History(np.array(returns, dtype=np.float64), length_array,
                       np.cumsum(length_array), np.array(rewards, dtype=np.float64))

    def learn(self, total_timesteps: int | None = None, *,
              total_episodes: int | None = None) -> JIRPAgent:
        """Train for ``total_timesteps`` steps and/or ``total_episodes`` episodes (first reached).

        As the tabular agents' ``learn`` (and SB3's): it returns the agent, the call's
        :class:`~crm.agents.tabular.History` is in :attr:`history`, and each call starts a
        new episode. The hypothesis is re-learnt after each finished episode that
        contradicts it (an episode cut off by the budget is not checked).

        Args:
            total_timesteps: the step budget.
            total_episodes: the episode budget.

        Returns:
            the agent itself.

        Raises:
            ArgumentError: neither budget is given, or one is not a positive integer.
            FeedbackError, InconsistentTracesError, StateBoundError: see the class.
        """
        self.history = self._run(True, total_episodes, total_timesteps)
        return self

    def evaluate(self, n_episodes: int = 10, seed: int | None = None,
                 max_steps: int | None = None) -> History:
        """Run the greedy policy (no exploration, learning or counterexamples) on the task env.

        Args:
            n_episodes: number of episodes.
            seed: seed of the first reset (default: the env's stream continues).
            max_steps: stop after this many steps in all.

        Returns:
            the episodes' :class:`~crm.agents.tabular.History` (the task's rewards).
        """
        if seed is not None:
            self._reset_seed = int(seed)
        return self._run(False, n_episodes, max_steps)

    def predict(self, observation: Any, state: int | None = None, episode_start: Any = None,
                deterministic: bool = False, *, info: dict | None = None
                ) -> tuple[int, int]:
        """The action for a task-env observation, as a recurrent SB3 policy's ``predict``.

        The agent's memory is the hypothesis state: pass back the ``state`` it returned and
        the step's ``info`` (its ``events`` advance the hypothesis); ``state=None`` or a
        true ``episode_start`` starts from the hypothesis's initial state.

        Args:
            observation: an observation of the task env.
            state: the hypothesis state :meth:`predict` returned at the previous step.
            episode_start: whether ``observation`` is a reset's.
            deterministic: the greedy action if true, else the epsilon-greedy one.
            info: the step's info (``info["events"]`` is read); needed after the first step.

        Returns:
            ``(action, hypothesis state)``; the state may be terminal when the hypothesis
            has ended (the action is then meaningless).

        Raises:
            FeedbackError: ``state`` is given without ``info``, or the label is unknown.

        Example:
            >>> from gridworlds.office import make_office_task
            >>> env = make_office_task("Coffee")
            >>> agent = JIRPAgent(env, seed=0).learn(total_timesteps=20_000)
            >>> obs, info = env.reset(seed=0)
            >>> state, done, total = None, False, 0.0
            >>> while not done:
            ...     action, state = agent.predict(obs, state, info=info, deterministic=True)
            ...     obs, reward, terminated, truncated, info = env.step(action)
            ...     total, done = total + reward, terminated or truncated
            >>> total
            1.0
        """
        hyp = self.hypothesis
        if state is None or (episode_start is not None and bool(np.any(episode_start))):
            u = hyp.u_0
        else:
            if info is None:
                raise FeedbackError("predict: give the step's info (its 'events' advance the "
                                    "hypothesis state) together with state=")
            label = self._task._label(info)
            u = int(state)
            if not hyp.is_terminal(u):
                u = hyp.transition(u, (), label)[0]
        if hyp.is_terminal(u):
            return self._action_start, u
        ground = self._task.ground(observation)
        action = self.learner.act(self._obs(hyp, ground, u), {"machine_state": u, "counters": ()},
                                  deterministic=deterministic)
        return int(action), u
