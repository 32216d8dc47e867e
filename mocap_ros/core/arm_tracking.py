"""Whether each arm of a published pose was measured in its frame, or is held from earlier.

The joint states carry all eight joints every frame. An arm whose hand was not found
(``no_target``) or had no valid pose (``held``) keeps its last valid pose, which looks the same
as an arm standing still; a robot that imitates needs to tell them apart, and to know how old
a held pose is. Before an arm's first valid pose it holds the model's rest pose, which was
never seen (``held_for_s`` is None then).
"""

from __future__ import annotations

from dataclasses import dataclass

from mocap_ros.core.body_model import SIDES, Side

#: Solver statuses of an arm posed from its frame's hand.
MEASURED_STATUSES = frozenset({'direct', 'lowered', 'alternative'})


@dataclass(frozen=True)
class ArmTrackingState:
    """One arm in one frame.

    Attributes:
        status: the solver's status (:data:`mocap_ros.core.pose_solver.STATUSES`).
        measured: whether the arm was posed from this frame's hand.
        held_for_s: seconds (by stamps) since the arm was last measured; 0 when measured,
            None when it never was (the rest pose).

    """

    status: str
    measured: bool
    held_for_s: float | None


class ArmTracking:
    """Follows, frame by frame, when each arm was last measured."""

    def __init__(self) -> None:
        self._last_measured_ns: dict[Side, int | None] = dict.fromkeys(SIDES, None)

    def update(self, stamp_ns: int, statuses: dict[Side, str]) -> dict[Side, ArmTrackingState]:
        """Record a posed frame's arm statuses; return each arm's state in it."""
        states: dict[Side, ArmTrackingState] = {}
        for side in SIDES:
            status = statuses[side]
            if status in MEASURED_STATUSES:
                self._last_measured_ns[side] = stamp_ns
                states[side] = ArmTrackingState(status, True, 0.0)
                continue
            last = self._last_measured_ns[side]
            # Stamps that jumped back (a replayed bag) count as no time held.
            held = None if last is None else max(stamp_ns - last, 0) / 1e9
            states[side] = ArmTrackingState(status, False, held)
        return states
