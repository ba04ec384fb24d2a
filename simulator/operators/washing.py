"""The washing drill's operator: another operator's passes, with water instead of concrete.

The session's :class:`~simulator.concrete.washing.WashingTracker` marks what the water reaches.
"""

from __future__ import annotations

from simulator.controls.state import ControlState
from simulator.operators import Operator


class WaterOperator:
    """Washes with another operator's passes: its spray button becomes the water button.

    inner    : an operator that covers the region (reset with this one)
    careless : the beginner's way: skip the washing and spray concrete at once
    """

    def __init__(self, inner: Operator, *, careless: bool = False) -> None:
        self.inner = inner
        self.careless = careless

    def reset(self, session) -> None:
        self.inner.reset(session)

    def controls(self, session) -> ControlState | None:
        controls = self.inner.controls(session)
        if controls is None or self.careless or not controls.button("spray"):
            return controls
        return controls.replace(buttons={"spray": False, "water": True})
