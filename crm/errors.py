"""The error types of ``crm``.

Every error the library raises on bad user input is a :class:`CRMError`, and also a
``ValueError`` so that generic handlers keep working; where an argument's *type* is wrong it
is an :class:`ArgumentTypeError`, also a ``TypeError``, and a missing file is a
:class:`MissingFileError`, also a ``FileNotFoundError``. Messages say what is wrong and how
to fix it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class CRMError(ValueError):
    """Base class of every error raised by ``crm`` on bad input.

    Catch it to handle any of the library's input errors at once; it is also a
    ``ValueError``, so code written against ``ValueError`` keeps working.

    Example:
        A machine whose only formula misses the empty label is rejected at construction:

        >>> from crm.automaton import RewardMachine
        >>> try:
        ...     RewardMachine(state_transitions={0: {"A": -1}}, reward_transitions={0: {"A": 1}})
        ... except CRMError as err:
        ...     print(type(err).__name__, isinstance(err, ValueError))
        MachineDefinitionError True
    """


class FormulaSyntaxError(CRMError):
    """A transition formula does not follow the grammar.

    The message ends with the formula and a caret under the offending character, so the
    mistake can be found without counting characters.

    Attributes:
        reason: what is wrong, without the location.
        formula: the formula text as written.
        position: 0-based character offset of the problem.
        state: the machine state the formula belongs to, if known.

    Example:
        >>> from crm.automaton import parse_formula
        >>> try:
        ...     parse_formula("A && B")
        ... except FormulaSyntaxError as err:
        ...     print(err.position)
        ...     print(err)
        2
        unexpected character '&'; write the operators as AND, OR, NOT at position 2:
            A && B
              ^
    """

    def __init__(self, message: str, formula: str, position: int, state: object = None):
        self.reason = message
        self.formula = formula
        self.position = position
        self.state = state
        super().__init__(self._render())

    def _render(self) -> str:
        where = f" in state {self.state!r}" if self.state is not None else ""
        caret = " " * self.position + "^"
        return f"{self.reason}{where} at position {self.position}:\n    {self.formula}\n    {caret}"

    def with_state(self, state: object) -> FormulaSyntaxError:
        """Return the same error, now naming the machine state it occurred in.

        Args:
            state: the state id to name in the message.

        Returns:
            a new error of the same type; ``self`` is unchanged.
        """
        return type(self)(self.reason, self.formula, self.position, state)


class UnknownEventError(FormulaSyntaxError):
    """A formula names an event that the labelling function cannot emit.

    It is a :class:`FormulaSyntaxError`, pointing at the unknown name, and suggests the
    closest known event (typos are the usual cause).

    Attributes:
        name: the unknown event name.
        known: the known event names, sorted.

    Example:
        A machine checked against its vocabulary at construction:

        >>> from crm.automaton import RewardMachine
        >>> try:
        ...     RewardMachine(
        ...         ["COFFEE", "MAIL"],
        ...         state_transitions={0: {"COFEE": -1, "NOT COFEE": 0}},
        ...         reward_transitions={0: {"COFEE": 1, "NOT COFEE": 0}},
        ...     )
        ... except UnknownEventError as err:
        ...     print(err.reason)
        ...     print(err.state, err.position)
        unknown event 'COFEE' (did you mean 'COFFEE'? known events: COFFEE, MAIL)
        0 0
    """

    def __init__(
        self,
        name: str,
        known: Iterable[str],
        formula: str,
        position: int,
        state: object = None,
    ):
        self.name = name
        self.known = sorted(known)
        close = closest(name, self.known)
        hint = f"did you mean {close!r}? " if close else ""
        message = f"unknown event {name!r} ({hint}known events: {', '.join(self.known)})"
        super().__init__(message, formula, position, state)

    def with_state(self, state: object) -> UnknownEventError:
        """Return the same error, now naming the machine state it occurred in."""
        return type(self)(self.name, self.known, self.formula, self.position, state)


class MachineDefinitionError(CRMError):
    """A reward machine's dictionaries are inconsistent, incomplete or ill-typed.

    Raised at construction, so that a broken machine never reaches training.

    Example:
        The reward transitions must have the same formulas as the state transitions:

        >>> from crm.automaton import RewardMachine
        >>> try:
        ...     RewardMachine(
        ...         state_transitions={0: {"A": -1, "NOT A": 0}},
        ...         reward_transitions={0: {"A": 1, "B": 0}},
        ...     )
        ... except MachineDefinitionError as err:
        ...     print(err)  # doctest: +NORMALIZE_WHITESPACE
        RewardMachine: state 0 has different formulas in its reward transitions than in its
        state transitions; missing ['NOT A']; not in the state transitions ['B']
    """


class TaskFileError(MachineDefinitionError):
    """A task file (the JAIR reward-machine format) is malformed.

    The message names the file and the line, shows the line and puts a caret under the
    offending character.

    Attributes:
        reason: what is wrong, without the location.
        source: the file's path, or ``"<text>"`` for text given directly.
        line: the 1-based line number.
        column: the 0-based character offset in the line (``None``: the whole line).
        line_text: the line as written.

    Example:
        >>> from crm.automaton import Machine
        >>> try:
        ...     Machine.from_jair("0\\n[1]\\n(0,1,'a&&b',ConstantRewardFunction(1))\\n")
        ... except TaskFileError as err:
        ...     print(err.line, err.column)
        ...     print(err)
        3 8
        <text>, line 3: expected a proposition, True, False or '!' but found '&':
            (0,1,'a&&b',ConstantRewardFunction(1))
                    ^
    """

    def __init__(
        self,
        reason: str,
        source: str,
        line: int,
        line_text: str,
        column: int | None = None,
    ):
        self.reason = reason
        self.source = source
        self.line = line
        self.line_text = line_text
        self.column = column
        text = f"{source}, line {line}: {reason}:\n    {line_text}"
        if column is not None:
            text += "\n    " + " " * column + "^"
        super().__init__(text)


class RewardError(MachineDefinitionError):
    """A reward is not a finite number or a callable ``(s, a, s_prime) -> float``.

    Raised at construction for a reward that is neither, or a callable that cannot be called
    with three arguments (a class such as ``float`` included), and at run time, naming the
    state and edge, when a reward callable returns something that is not a finite number.

    Example:
        A callable that forgot the action argument is refused when the machine is built:

        >>> from crm.automaton import RewardMachine
        >>> def bonus(s, s_prime):
        ...     return 1.0
        >>> try:
        ...     RewardMachine(
        ...         state_transitions={0: {"A": -1, "NOT A": 0}},
        ...         reward_transitions={0: {"A": bonus, "NOT A": 0}},
        ...     )
        ... except RewardError as err:
        ...     print(err)  # doctest: +NORMALIZE_WHITESPACE
        RewardMachine: state 0, formula 'A': reward callable bonus(s, s_prime) cannot be
        called as bonus(s, a, s_prime) (too many positional arguments); a reward callable
        takes the ground transition (s, a, s_prime)
    """


class CounterError(CRMError):
    """Counter arity is wrong, or a counter would become negative.

    Example:
        A decrement must be guarded by ``NZ``, since counters are never negative:

        >>> from crm.automaton import CountingRewardMachine
        >>> try:
        ...     CountingRewardMachine(
        ...         state_transitions={0: {"A / (-)": 0, "NOT A / (-)": 0}},
        ...         counter_updates={0: {"A / (-)": (-1,), "NOT A / (-)": (0,)}},
        ...         reward_transitions={0: {"A / (-)": 0, "NOT A / (-)": 0}},
        ...     )
        ... except CounterError as err:
        ...     print(err)  # doctest: +NORMALIZE_WHITESPACE
        CountingRewardMachine: state 0, formula 'A / (-)' decrements counter 0 without
        requiring it to be non-zero; write NZ at position 0 of its counter conditions
    """


class LabellingError(CRMError):
    """A labelling function is ill-formed or returned something that is not an event.

    Example:
        A detector must return ``Enum`` members, not their names:

        >>> from enum import Enum
        >>> from crm.label import LabellingFunction
        >>> class Ev(Enum):
        ...     HOT = 1
        >>> class Thermometer(LabellingFunction):
        ...     event_enum = Ev
        ...     @event
        ...     def hot(self, s, a, s_prime):
        ...         return "HOT" if s_prime > 30 else None
        >>> try:
        ...     Thermometer()(20, 0, 35)
        ... except LabellingError as err:
        ...     print(err)  # doctest: +NORMALIZE_WHITESPACE
        detector Thermometer.hot returned 'HOT'; a detector returns an Enum member, an
        iterable of members, or None
    """


class ObservationError(CRMError):
    """An observation is outside its space or cannot be decoded.

    Example:
        Decoding a ground observation as if it were a cross-product observation:

        >>> import gymnasium as gym
        >>> import numpy as np
        >>> from crm.automaton import RewardMachine
        >>> from crm.crossproduct import CrossProduct
        >>> rm = RewardMachine(
        ...     state_transitions={0: {"TRUE": 0}}, reward_transitions={0: {"TRUE": 0}}
        ... )
        >>> env = CrossProduct(gym.make("FrozenLake-v1"), rm, lambda s, a, s_prime: set())
        >>> try:
        ...     env.decode_obs(np.zeros(16))    # 16 one-hot cells, without the machine state
        ... except ObservationError as err:
        ...     print(err)
        expected a cross-product observation of shape (17,), got shape (16,)
    """


class ArgumentError(CRMError):
    """An argument of a library call is out of range, of the wrong size, or unknown.

    Raised where the argument enters, before any work starts. The message names the
    argument, what was given and what is accepted.

    Example:
        >>> from crm.automaton import RewardMachine, equivalent
        >>> rm = RewardMachine(state_transitions={0: {"A": -1, "NOT A": 0}},
        ...                    reward_transitions={0: {"A": 1, "NOT A": 0}})
        >>> try:
        ...     equivalent(rm, rm, max_length=-1)
        ... except ArgumentError as err:
        ...     print(err)
        max_length must be a non-negative integer or None, got -1
    """


class ArgumentTypeError(ArgumentError, TypeError):
    """An argument has the wrong type. It is also a ``TypeError``.

    Example:
        >>> from crm.automaton import minimise
        >>> try:
        ...     minimise("not a machine")
        ... except TypeError as err:
        ...     print(type(err).__name__, isinstance(err, CRMError))
        ArgumentTypeError True
    """


class MissingFileError(ArgumentError, FileNotFoundError):
    """A file named by an argument does not exist. It is also a ``FileNotFoundError``.

    Example:
        >>> from crm.automaton.jair import read_jair
        >>> try:
        ...     read_jair("no/such/task.txt")
        ... except FileNotFoundError as err:
        ...     print(type(err).__name__)
        MissingFileError
    """


class MissingExtraError(ModuleNotFoundError):
    """A feature needs an optional part of the install that is not there.

    ``pip install crm-rl`` is the light install (formulas, machines, cross-product, tabular
    agents, solver, grid worlds); the deep track (Stable-Baselines3 agents, PyTorch, PuckWorld)
    is the extra ``crm-rl[deep]``. The message names the extra to install. It is a
    ``ModuleNotFoundError``, so ``except ImportError`` catches it.

    Attributes:
        extra: the extra that provides the feature, e.g. ``"deep"``.
        feature: what needs it, e.g. ``"crm.agents.sb3"``.
        missing: the modules that could not be imported.

    Example:
        >>> err = MissingExtraError("crm.agents.sb3", "deep", ["torch"])
        >>> print(err)  # doctest: +NORMALIZE_WHITESPACE
        crm.agents.sb3 needs torch, which is not installed: pip install "crm-rl[deep]"
        (or, in a checkout, pip install -e ".[deep]")
        >>> isinstance(err, ImportError), err.name
        (True, 'torch')
    """

    def __init__(self, feature: str, extra: str, missing: Iterable[str]) -> None:
        self.extra, self.feature, self.missing = extra, feature, list(missing)
        super().__init__(
            f"{feature} needs {', '.join(self.missing)}, which "
            f"{'is' if len(self.missing) == 1 else 'are'} not installed: "
            f'pip install "crm-rl[{extra}]" (or, in a checkout, pip install -e ".[{extra}]")',
            name=self.missing[0] if self.missing else None)


def closest(name: str, known: Iterable[str]) -> str | None:
    """Return the known name closest to ``name`` (case folded first), or ``None`` if none.

    Used for the "did you mean" hints of error messages.

    Args:
        name: the misspelt name.
        known: the valid names.

    Example:
        >>> closest("coffee", ["A", "C", "COFFEE", "OFFICE"])
        'COFFEE'
        >>> closest("Cofee", ["A", "C", "COFFEE", "OFFICE"])
        'COFFEE'
        >>> print(closest("XYZ", ["COFFEE", "MAIL"]))  # nothing is close: no hint
        None
    """
    folded: dict[str, str] = {}
    for k in known:
        folded.setdefault(k.casefold(), k)
    if name.casefold() in folded:
        return folded[name.casefold()]
    match = difflib.get_close_matches(name.casefold(), list(folded), n=1, cutoff=0.5)
    return folded[match[0]] if match else None


# ---------------------------------------------------------------------------- experiments
# The refusals of ``crm.experiments`` (sweeps, their run files and reports, tuning) and of the
# ``crm`` command line. One block, at the end of the module.

from argparse import ArgumentTypeError as _ArgumentTypeError  # noqa: E402


class UsageError(CRMError, _ArgumentTypeError):
    """A command-line argument (or the file it names) is wrong; the message names the option.

    It is also an ``argparse.ArgumentTypeError``, so that an ``argparse`` type function can
    raise it and the usage line shows its message; ``crm`` exits with status 2, as
    ``argparse`` does, before any work starts.

    Example:
        >>> from crm.experiments.cli import read_hyperparams
        >>> try:
        ...     read_hyperparams("no/such/file.json", "puck-rm", ["DQN"])
        ... except UsageError as err:
        ...     print(err)
        --hyperparams: no such file no/such/file.json
    """


class SweepError(CRMError):
    """A sweep that cannot run as asked: settings that clash with finished runs, bad input.

    Example:
        >>> from crm.experiments.sweep import Sweep
        >>> try:
        ...     Sweep.make("puck-rm", seeds=[3, 3])
        ... except SweepError as err:
        ...     print(err)
        seeds must be distinct non-negative ints, got (3, 3)
    """


class RunFileError(SweepError):
    """A run file (or a sweep's record, ``sweep.json``) is damaged: empty, truncated, not
    JSON, or not a run. Sweeps and reports set such a file aside (rename it, never delete it)
    and rerun the run; the message names the file.

    Attributes:
        path: the damaged file.
        reason: what is wrong with it.

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from crm.experiments.sweep import RunStore
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     _ = (Path(tmp) / "seed000.json").write_text('{"spec": ')
        ...     try:
        ...         RunStore.read(Path(tmp) / "seed000.json")
        ...     except RunFileError as err:
        ...         print(err.path.name, "-", err.reason)
        seed000.json - not JSON (truncated or damaged): Expecting value at line 1, column 10
    """

    def __init__(self, path: object, reason: str) -> None:
        from pathlib import Path

        self.path = Path(str(path))
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class ResultsError(CRMError):
    """Finished runs that cannot be summarised as asked: none at all, runs of one algorithm
    with different settings or evaluation steps, a CSV of other columns, scores of a wrong
    shape.

    Example:
        >>> import numpy as np
        >>> from crm.experiments.stats import interval_estimates
        >>> try:
        ...     interval_estimates(np.zeros((2, 3, 4)))
        ... except ResultsError as err:
        ...     print(err)
        scores must be one value per run (S,) or (S, K), got (2, 3, 4)
    """


class StudyError(CRMError):
    """A tuning study that cannot run as asked: an untunable algorithm, an unknown metric, a
    storage that is not an RDB URL or cannot be written, or an existing study (or record)
    of other settings, whose differences the message names.

    Example:
        >>> from crm.experiments.tune import tune
        >>> try:
        ...     tune("puck-rm", "A2C", trials=1)
        ... except StudyError as err:
        ...     print(err)
        no search space for 'A2C'; tunable: DQN, CounterfactualDQN
    """


# ----------------------------------------------------------------------------- machines from
# temporal logic and from traces (crm.automaton.ltlf, crm.automaton.learn)


class LTLfTaskError(CRMError):
    """An LTLf formula cannot be compiled to a reward machine that pays when it holds.

    A reward machine pays on the step that settles the task; a formula that no finite
    prefix settles (``G a``), an unsatisfiable one, or (by default) one that some trace
    satisfies without a settling prefix is refused. The message names such a trace and what
    to write instead. Syntax errors are :class:`FormulaSyntaxError`, as in machine formulas.

    Example:
        >>> from crm.automaton import Machine
        >>> try:
        ...     Machine.from_ltlf("G safe")
        ... except LTLfTaskError as err:
        ...     print(str(err)[:50])
        LTLf formula 'G safe' has no good prefix: no finit
    """



class TraceError(CRMError):
    """Traces given to :func:`~crm.automaton.learn_machine` are malformed.

    A trace is a sequence of steps ``(events, reward)`` or ``(events, reward, ended)``; the
    message names the trace and the step.

    Example:
        >>> from crm.automaton import learn_machine
        >>> try:
        ...     learn_machine([[({"a"}, "one")]])
        ... except TraceError as err:
        ...     print(err)
        trace 0, step 0: the reward must be a finite number, got 'one'
    """


class InconsistentTracesError(TraceError):
    """No reward machine of any size fits the traces: they disagree after the same labels.

    Two traces with the same labels up to a step got different rewards there, or one went
    on where the other ended. Machines see only labels: add an event that tells the two
    situations apart, or fix the rewards.

    Attributes:
        first: index of one of the two traces.
        second: index of the other.
        step: the 0-based step where they disagree.

    Example:
        >>> from crm.automaton import learn_machine
        >>> try:
        ...     learn_machine([[({"a"}, 1)], [({"a"}, 0)]])
        ... except InconsistentTracesError as err:
        ...     print(err.first, err.second, err.step)
        0 1 0
    """

    def __init__(self, message: str, first: int, second: int, step: int):
        self.first, self.second, self.step = first, second, step
        super().__init__(message)


class StateBoundError(CRMError):
    """No reward machine with at most ``max_states`` states is consistent with the traces.

    Attributes:
        max_states: the bound that was searched up to.

    Example:
        "Pay on every second ``a``" needs two states:

        >>> from crm.automaton import learn_machine
        >>> trace = [({"a"}, 0), ({"a"}, 1), ({"a"}, 0), ({"a"}, 1)]
        >>> try:
        ...     learn_machine([trace], max_states=1)
        ... except StateBoundError as err:
        ...     print(err.max_states)
        1
    """

    def __init__(self, message: str, max_states: int):
        self.max_states = max_states
        super().__init__(message)


# ----------------------------------------------------------------------------- JIRP agent


class FeedbackError(CRMError):
    """A task env gave a learning agent a step it cannot learn from.

    :class:`~crm.agents.jirp.JIRPAgent` reads each step's reward and label from the task
    env: the reward must be a finite number, and the label (``info["events"]``) a set of
    the agent's events. The message names the step and says what to change.

    Example:
        >>> import gymnasium as gym
        >>> from crm.agents.jirp import JIRPAgent
        >>> from gridworlds.office import make_office_task
        >>> env = gym.wrappers.TransformReward(make_office_task("Coffee"), lambda r: "one")
        >>> try:
        ...     JIRPAgent(env, seed=0).learn(total_timesteps=10)
        ... except FeedbackError as err:
        ...     print(err)
        step 1 of the task env paid 'one'; the reward must be a finite number (a float)
    """
