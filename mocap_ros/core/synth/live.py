"""A live synthetic stereo camera: renders the scene frame after frame, with ground truth.

The stereo driver's ``source:=synthetic`` pulls frames from :class:`SyntheticStereoSource` at
its own rate; the source does not sleep. Frame ``k`` shows the motion at scene time
``k / rate_hz`` and carries the stamp ``start_ns + k / rate_hz``, so the motion and the stamps
agree whatever the caller's pacing.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from mocap_ros.core.camera_info import StereoCalibration
from mocap_ros.core.synth.calibration import calibration_from_intrinsics
from mocap_ros.core.synth.gestures import ArmAngles, get_gesture
from mocap_ros.core.synth.renderer import (
    RenderOptions,
    StereoIntrinsics,
    StereoRender,
    StereoRenderer,
)
from mocap_ros.core.synth.scene import FrameTruth, Scene, ScenePlacement

ImageU8 = npt.NDArray[np.uint8]
Motion = Callable[[float], ArmAngles]


class SyntheticStereoSource:
    """Rendered stereo frames of the body model performing a gesture (or any motion)."""

    def __init__(
        self,
        width: int = 320,
        height: int = 240,
        gesture: str = 'slow_wave',
        seed: int = 0,
        rate_hz: float = 30.0,
        placement: ScenePlacement | None = None,
        options: RenderOptions | None = None,
        motion: Motion | None = None,
        start_ns: int | None = None,
    ) -> None:
        """Set up the scene and render its static layer.

        Args:
            width: image width, pixels (intrinsics scale with it).
            height: image height, pixels.
            gesture: built-in gesture name (see :mod:`mocap_ros.core.synth.gestures`).
            seed: seed of textures, noise and lighting.
            rate_hz: frame rate; frame ``k`` is at ``k / rate_hz`` seconds.
            placement: person and camera placement (defaults if None).
            options: rendering options (defaults if None).
            motion: time -> canonical ``(left, right)`` angles; overrides ``gesture``.
            start_ns: stamp of frame 0; None takes the wall clock now.

        Raises:
            ValueError: unknown gesture, non-positive size or rate, bad placement.

        """
        if not np.isfinite(rate_hz) or rate_hz <= 0.0:
            raise ValueError(f'rate_hz must be a positive number, got {rate_hz!r}')
        self.motion: Motion = motion if motion is not None else get_gesture(gesture)
        self.rate_hz = float(rate_hz)
        self.intrinsics = StereoIntrinsics.default(width, height)
        self.scene = Scene(placement)
        self.renderer = StereoRenderer(
            self.intrinsics, self.scene.dimensions, self.scene.camera_from_body, options, seed
        )
        self.start_ns = time.time_ns() if start_ns is None else int(start_ns)
        self.frame_index = 0
        self.ground_truth: FrameTruth | None = None
        #: The last frame with its depth buffers and part labels (true disparity, masks).
        self.last_render: StereoRender | None = None

    @property
    def calibration(self) -> StereoCalibration:
        """The rig as camera_info calibrations (what a driver publishes as camera_info)."""
        return calibration_from_intrinsics(self.intrinsics)

    def stamp_of(self, index: int) -> int:
        """Stamp in nanoseconds of frame ``index``."""
        return self.start_ns + round(index * 1e9 / self.rate_hz)

    def next_frame(self) -> tuple[ImageU8, ImageU8, int]:
        """Render the next frame.

        Returns:
            ``(left_bgr, right_bgr, stamp_ns)``; :attr:`ground_truth` and :attr:`last_render`
            then describe it.

        """
        index = self.frame_index
        time_s = index / self.rate_hz
        left_angles, right_angles = self.motion(time_s)
        stamp = self.stamp_of(index)
        frame = self.renderer.render(left_angles, right_angles, time_s)
        self.ground_truth = self.scene.truth(left_angles, right_angles, stamp)
        self.last_render = frame
        self.frame_index = index + 1
        return frame.left, frame.right, stamp
