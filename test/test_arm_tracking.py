"""Per arm and frame: measured, or held from an earlier frame, and for how long."""

from __future__ import annotations

from mocap_ros.core.arm_tracking import ArmTracking

SECOND = 1_000_000_000


def test_an_arm_is_held_from_its_last_measured_frame_or_was_never_measured() -> None:
    tracking = ArmTracking()
    first = tracking.update(0, {'left': 'no_target', 'right': 'direct'})
    assert (first['left'].measured, first['left'].held_for_s) == (False, None)  # rest pose
    assert (first['right'].measured, first['right'].held_for_s) == (True, 0.0)
    tracking.update(SECOND // 2, {'left': 'lowered', 'right': 'held'})
    later = tracking.update(2 * SECOND, {'left': 'no_target', 'right': 'alternative'})
    assert later['left'].held_for_s == 1.5 and later['left'].status == 'no_target'
    assert later['right'].measured
    # Stamps that jumped back (a bag played again) do not make a negative age.
    again = tracking.update(SECOND // 4, {'left': 'held', 'right': 'held'})
    assert again['left'].held_for_s == 0.0 and again['right'].held_for_s == 0.0
