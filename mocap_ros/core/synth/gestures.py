"""Built-in gestures: canonical arm angles of both arms as smooth functions of time.

Each gesture returns ``(left, right)``, the canonical ``theta1..theta4`` of each arm (see
:mod:`mocap_ros.core.body_model`: theta1 < 0 raises the arm forward, theta2 > 0 raises it
sideways, theta3 > 0 turns the elbow's flexion towards the body's midline, theta4 flexes the
elbow). The set follows the paper's experiments: slow gestures with the hands far from the
body (Fig. 7: ``slow_wave``, ``reach``, ``both_arms_up``) and fast, large moves that bring
the hands near the body (Fig. 8: ``hands_near_body``, ``fast_large``), plus a still ``rest``.
Every gesture stays inside the configured joint limits and clear of the model's collision
meshes (the tests check both over whole periods).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import JointLimits, rest_angles

FloatArray = npt.NDArray[np.float64]
ArmAngles = tuple[FloatArray, FloatArray]


@dataclass(frozen=True)
class Gesture:
    """A named periodic motion of both arms.

    Attributes:
        name: identifier used on the command line.
        description: one line for ``--help``.
        period: seconds after which the motion repeats.
        angles: time in seconds -> canonical ``(left, right)`` angles.

    """

    name: str
    description: str
    period: float
    angles: Callable[[float], ArmAngles]

    def __call__(self, time_s: float) -> ArmAngles:
        """Return the canonical angles of both arms at ``time_s``."""
        left, right = self.angles(float(time_s))
        return np.asarray(left, dtype=np.float64), np.asarray(right, dtype=np.float64)


def _wave(t: float, period: float, phase: float = 0.0) -> float:
    return float(np.sin(2.0 * np.pi * t / period + phase))


def _ease(t: float, period: float, phase: float = 0.0) -> float:
    """Smooth 0 -> 1 -> 0 over one period."""
    return 0.5 - 0.5 * float(np.cos(2.0 * np.pi * t / period + phase))


def _rest(t: float) -> ArmAngles:
    return rest_angles(), rest_angles()


def _slow_wave(t: float) -> ArmAngles:
    # Right forearm up beside the head, waving about the upper arm; left hand drifting out.
    right = np.array(
        [-0.3, 1.25 + 0.05 * _wave(t, 8.0), -1.45 + 0.4 * _wave(t, 1.6), 1.3 + 0.2 * _wave(t, 3.2)]
    )
    left = np.array(
        [
            -0.5 + 0.3 * _wave(t, 8.0),
            0.7 + 0.2 * _wave(t, 8.0, 1.0),
            0.3,
            0.6 + 0.3 * _wave(t, 8.0, 2.0),
        ]
    )
    return left, right


def _reach_arm(s: float) -> FloatArray:
    return np.array([-0.2 - 1.2 * s, 0.25 + 0.1 * s, 0.0, 1.6 - 1.45 * s])


def _reach(t: float) -> ArmAngles:
    # Each hand in turn reaches straight out towards the camera and comes back.
    return _reach_arm(_ease(t, 5.0)), _reach_arm(_ease(t, 5.0, np.pi))


def _arms_up_arm(s: float) -> FloatArray:
    # Raised forwards and a little sideways: the hands stay within the camera's
    # disparity window, which a T-pose at 2 m would leave.
    return np.array([-0.15 - 2.6 * s, 0.35 + 0.25 * s, 0.0, 0.3 + 0.2 * s])


def _both_arms_up(t: float) -> ArmAngles:
    # Both arms raised over the head in a V and lowered again, slowly.
    s = _ease(t, 6.0)
    return _arms_up_arm(s), _arms_up_arm(s)


def _near_body_arm(t: float, phase: float) -> FloatArray:
    return np.array(
        [
            -0.2 + 0.1 * _wave(t, 3.0, phase),
            0.25 + 0.05 * _wave(t, 3.0, phase + 1.0),
            0.5 + 0.15 * _wave(t, 1.5, phase),
            2.15 + 0.25 * _wave(t, 1.5, phase + 2.0),
        ]
    )


def _hands_near_body(t: float) -> ArmAngles:
    # Hands circling in front of belly and chest, 10-20 cm in front of the torso.
    return _near_body_arm(t, 0.0), _near_body_arm(t, np.pi)


def _fast_large_arm(t: float, phase: float) -> FloatArray:
    return np.array(
        [
            -1.0 + 1.0 * _wave(t, 2.0, phase),
            0.7 + 0.6 * _wave(t, 2.0, phase + 1.3),
            0.2 + 0.3 * _wave(t, 1.0, phase),
            1.5 + 1.0 * _wave(t, 2.0, phase + 2.2),
        ]
    )


def _fast_large(t: float) -> ArmAngles:
    # Fast sweeps of both arms in antiphase, passing close to the torso (paper Fig. 8).
    return _fast_large_arm(t, 0.0), _fast_large_arm(t, np.pi)


GESTURES: dict[str, Gesture] = {
    g.name: g
    for g in (
        Gesture('rest', 'still: upper arms hanging, forearms forward', 1.0, _rest),
        Gesture(
            'slow_wave',
            'slow right-hand wave, left hand out to the side (Fig. 7)',
            16.0,
            _slow_wave,
        ),
        Gesture('reach', 'each hand in turn reaches towards the camera (Fig. 7)', 5.0, _reach),
        Gesture(
            'both_arms_up', 'both arms raised sideways over the head (Fig. 7)', 6.0, _both_arms_up
        ),
        Gesture(
            'hands_near_body',
            'hands circling close in front of the torso (Fig. 8)',
            3.0,
            _hands_near_body,
        ),
        Gesture(
            'fast_large', 'fast large antiphase sweeps near the body (Fig. 8)', 2.0, _fast_large
        ),
    )
}


def gesture_names() -> tuple[str, ...]:
    """Names of the built-in gestures."""
    return tuple(GESTURES)


def get_gesture(name: str) -> Gesture:
    """Return the built-in gesture called ``name``.

    Raises:
        ValueError: no such gesture (the message lists the known ones).

    """
    try:
        return GESTURES[name]
    except KeyError:
        raise ValueError(
            f'unknown gesture {name!r}; known gestures: {", ".join(GESTURES)}'
        ) from None


def sample(gesture: Gesture, times: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Angles ``(N, 4)`` of the left and the right arm at each of ``times``."""
    pairs = [gesture(float(t)) for t in times]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def within_limits(limits: JointLimits, left: FloatArray, right: FloatArray) -> bool:
    """Whether every row of both ``(N, 4)`` angle arrays lies within ``limits``."""
    return all(limits.contains(row) for row in np.concatenate([left, right]))
