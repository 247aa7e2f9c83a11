"""crm.label: labelling functions, their detectors and the errors they raise."""

from __future__ import annotations

from enum import Enum, auto

import pytest
from helpers import CorridorEvent

from crm.label import LabellingFunction


def test_labelling_function_errors():
    from crm.errors import LabellingError as LE

    class Ev(Enum):
        AND = auto()

    with pytest.raises(LE, match="AND is a formula keyword"):
        class Bad(LabellingFunction):
            event_enum = Ev

    class Wrong(LabellingFunction):
        @event
        def d(self, s, a, sp):
            return "A"

    with pytest.raises(LE, match="returned 'A'"):
        Wrong()(0, 0, 0)

    class E1(Enum):
        X = auto()

    class E2(Enum):
        Y = auto()

    with pytest.raises(LE, match="several enums"):
        class Mixed(LabellingFunction):
            @event
            def a(self, s, a, sp) -> E1 | None:
                return None

            @event
            def b(self, s, a, sp) -> E2 | None:
                return None


def test_detectors_are_collected_once_in_definition_order_with_inheritance():
    class Base(LabellingFunction):
        @event
        def second(self, s, a, sp) -> CorridorEvent | None:
            return CorridorEvent.MIDDLE

        @LabellingFunction.event
        def first(self, s, a, sp):
            return [CorridorEvent.LEFT_END, CorridorEvent.RIGHT_END]

    class Child(Base):
        @event
        def third(self, s, a, sp):
            return None

        def second(self, s, a, sp):  # overridden without @event: no longer a detector
            return CorridorEvent.MIDDLE

    assert Base.detector_names == ("second", "first")
    assert Child.detector_names == ("first", "third")
    assert Child()(0, 0, 0) == {CorridorEvent.LEFT_END, CorridorEvent.RIGHT_END}
    assert Child.event_enum is CorridorEvent
    assert not hasattr(Child, "event") or Child.event is LabellingFunction.event
