"""model_scaler node: person height from the head point -> ``/mocap/model_scale`` (paper 3.4).

Subscribes ``/mocap/head`` (PointStamped, camera optical frame); publishes the ratio
height / 1.70 m on ``/mocap/model_scale`` (Float64, latched) when the estimate changes by more
than ``scale_change_threshold`` and otherwise, with a head point, once ``republish_period_s``
has passed since the last publication (none while no head point comes: the topic is latched),
and the estimate's state on ``/diagnostics``. The estimate itself is
:class:`mocap_ros.core.height_estimator.HeightEstimator`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped
from std_msgs.msg import Float64

from mocap_ros.core.arrival_watch import ArrivalWatch
from mocap_ros.core.body_model import load_body_model
from mocap_ros.core.height_estimator import HeightEstimator
from mocap_ros.ros import qos
from mocap_ros.ros.diagnostics import DiagnosticsReporter, key_values
from mocap_ros.ros.frame_failures import log_frame_failure
from mocap_ros.ros.input_publishers import head_silence_hint
from mocap_ros.ros.params import ParamSpec, ValidatedNode, load_defaults
from mocap_ros.ros.runner import run_node
from mocap_ros.ros.subscriber_gate import GATE_PARAMS, SubscriberGate, parse_wanted

NODE_NAME = 'model_scaler'

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('camera_height_m', 'camera optical centre height above the floor', 0.1, 5.0),
    ParamSpec('camera_pitch_rad', 'downward pitch of the camera optical axis (0 = level)',
              -1.2, 1.2),
    ParamSpec('posture', 'posture of the person', choices=('standing', 'seated')),
    ParamSpec('seat_height_m', 'seat height above the floor (seated posture)', 0.0, 1.5),
    ParamSpec('window', 'head samples in the robust estimate', 1, 10000),
    ParamSpec('min_samples', 'samples needed before the first estimate', 1, 10000),
    ParamSpec('outlier_mads', 'samples beyond this many scaled MADs from the median are '
              'ignored', 1.0, 20.0),
    ParamSpec('min_height_m', 'lower clamp of the height estimate', 0.5, 2.0),
    ParamSpec('max_height_m', 'upper clamp of the height estimate', 1.0, 3.0),
    ParamSpec('max_point_distance_m', 'head points farther than this from the camera are '
              'rejected', 0.5, 50.0),
    ParamSpec('scale_change_threshold', 'relative ratio change that triggers a publication', 0.0,
              0.5),
    ParamSpec('republish_period_s', 'republish the current ratio, with a head point, once this '
              'long has passed since the last publication (0 = only on change; nothing while no '
              'head point comes: the topic is latched)', 0.0, 3600.0),
    ParamSpec('diagnostics_period_s', 'period of /diagnostics, s', 0.1, 60.0),
    *GATE_PARAMS,
)

#: Parameters of the estimator: changing one at run time restarts the estimate from new
#: samples (the last published scale stays until then).
ESTIMATOR_PARAMS = (
    'camera_height_m', 'camera_pitch_rad', 'posture', 'seat_height_m', 'window', 'min_samples',
    'outlier_mads', 'min_height_m', 'max_height_m', 'max_point_distance_m',
)
_WARN_PERIOD_S = 2.0
#: Head points that stop this long (or two of their intervals) are said to have stopped.
_HEAD_SILENCE_S = 1.5
#: Why HeightEstimator rejects a head point.
_REJECTED_BECAUSE = 'not finite, behind the camera, too far or an implausible height'


def build_estimator(params: dict[str, Any]) -> HeightEstimator:
    """The estimator the parameters describe (ValueError naming them if inconsistent)."""
    try:
        return HeightEstimator(
            load_body_model().dimensions,
            camera_height_m=float(params['camera_height_m']),
            camera_pitch_rad=float(params['camera_pitch_rad']),
            posture=params['posture'],
            seat_height_m=float(params['seat_height_m']),
            window=int(params['window']),
            min_samples=int(params['min_samples']),
            outlier_mads=float(params['outlier_mads']),
            min_height_m=float(params['min_height_m']),
            max_height_m=float(params['max_height_m']),
            max_distance_m=float(params['max_point_distance_m']),
        )
    except ValueError as exc:
        raise ValueError(f'parameters window/min_samples/min_height_m/max_height_m: {exc}') \
            from exc


class ModelScalerNode(ValidatedNode):
    """Thin ROS wrapper around :class:`HeightEstimator`."""

    #: Never changes a message it published or received (mocap_ros.ros.intra_process).
    INTRA_PROCESS_SAFE: ClassVar[bool] = True
    #: Renamed on 2026-12-24 (one name, one meaning across the nodes).
    RENAMED_PARAMS: ClassVar[Mapping[str, str]] = {'change_threshold': 'scale_change_threshold'}

    def __init__(self, cli_args: Sequence[str] | None = None) -> None:
        super().__init__(NODE_NAME, cli_args=list(cli_args) if cli_args else None)
        params = self.declare_validated(PARAMS, load_defaults(NODE_NAME), self._apply_params)
        self._estimator = build_estimator(params)
        self._threshold = float(params['scale_change_threshold'])
        self._period = float(params['republish_period_s'])
        self._published: float | None = None
        self._published_at = -np.inf
        self._pub = self.create_publisher(Float64, 'mocap/model_scale', qos.LATCHED_QOS)
        self._head_points = 0
        # Usable head points that came and stopped (a graph with nobody in view yet is STALE
        # instead), and the points rejected since the last usable one.
        self._head_watch = ArrivalWatch(_HEAD_SILENCE_S, math.inf)
        self._rejected_since_usable = 0
        self._diagnostics = DiagnosticsReporter(self, float(params['diagnostics_period_s']),
                                                self._diagnostic_status)
        self._gate = SubscriberGate(self, {self._pub.topic_name: self._pub},
                                    parse_wanted(params['wait_for_subscribers']),
                                    float(params['wait_timeout_s']), self._subscribe_inputs)
        self.get_logger().info(
            f'model_scaler ready: camera {params["camera_height_m"]} m high, pitch '
            f'{params["camera_pitch_rad"]} rad, {params["posture"]}'
        )

    def _subscribe_inputs(self) -> None:
        self._head_sub = self.create_subscription(PointStamped, 'mocap/head', self._on_head,
                                                  qos.RESULT_QOS)
        self._head_watch.start()

    def _apply_params(self, params: dict[str, Any], changed: dict[str, Any]) -> None:
        """Make run-time parameter changes take effect (ValueError refuses them)."""
        if any(name in changed for name in ESTIMATOR_PARAMS):
            self._estimator = build_estimator(params)
        self._threshold = float(params['scale_change_threshold'])
        self._period = float(params['republish_period_s'])
        if 'diagnostics_period_s' in changed:
            self._diagnostics.period_s = float(params['diagnostics_period_s'])

    def _on_head(self, msg: PointStamped) -> None:
        try:
            self._take_head(msg)
        except Exception as exc:  # never let one point take the node (or its container) down
            log_frame_failure(self, 'a head point', exc)

    def _take_head(self, msg: PointStamped) -> None:
        self._head_points += 1
        point = np.array([msg.point.x, msg.point.y, msg.point.z], dtype=np.float64)
        rejected = self._estimator.rejected
        ratio = self._estimator.add(point)
        if self._estimator.rejected == rejected:
            self._head_watch.arrived()
            self._rejected_since_usable = 0
        else:
            self._rejected_since_usable += 1
            self.get_logger().warning(
                f'head point {point.tolist()} rejected ({_REJECTED_BECAUSE})',
                throttle_duration_sec=_WARN_PERIOD_S,
            )
        if ratio is None:
            return
        now = time.monotonic()
        changed = self._published is None or abs(ratio - self._published) > (
            self._threshold * self._published
        )
        due = self._period > 0.0 and now - self._published_at >= self._period
        if changed or due:
            if changed:
                self.get_logger().info(
                    f'height {self._estimator.height_m:.3f} m, model scale {ratio:.4f}'
                )
                self._warn_if_clamped()
            self._pub.publish(Float64(data=float(ratio)))
            self._published = ratio
            self._published_at = now

    def _clamp_note(self) -> str | None:
        measured = self._estimator.clamped_from_m
        if measured is None:
            return None
        p = {name: self.get_parameter(name).value for name in (
            'min_height_m', 'max_height_m', 'camera_height_m', 'camera_pitch_rad', 'posture')}
        return (
            f'the head says the person is {measured:.2f} m tall, outside min_height_m '
            f'{p["min_height_m"]} .. max_height_m {p["max_height_m"]}: clamped to '
            f'{self._estimator.height_m:.2f} m. Are camera_height_m ({p["camera_height_m"]} m), '
            f'camera_pitch_rad ({p["camera_pitch_rad"]}) and posture ({p["posture"]}) those of '
            'the rig? (config/model_scaler.yaml; the pose generator takes camera_pitch_rad too)')

    def _warn_if_clamped(self) -> None:
        note = self._clamp_note()
        if note is not None:
            self.get_logger().warning(note)

    def _diagnostic_status(self) -> DiagnosticStatus:
        estimator = self._estimator
        status = DiagnosticStatus(name=self.diagnostic_name('model scale'),
                                  hardware_id='person', level=DiagnosticStatus.OK)
        clamped = self._clamp_note()
        silent_s = self._head_watch.overdue_s(2.0 * self._diagnostics.period_s)
        if estimator.ratio is None and estimator.rejected and not estimator.samples:
            status.level = DiagnosticStatus.WARN
            status.message = (f'all {estimator.rejected} head points rejected '
                              f'({_REJECTED_BECAUSE}): are camera_height_m, camera_pitch_rad '
                              'and posture those of the rig?')
        elif estimator.ratio is None:
            status.level = DiagnosticStatus.STALE
            status.message = (f'no estimate yet: {estimator.samples} usable head points of the '
                              f'{self.get_parameter("min_samples").value} needed')
        elif clamped is not None:
            status.level = DiagnosticStatus.WARN
            status.message = clamped
        elif silent_s is not None and self._rejected_since_usable:
            status.level = DiagnosticStatus.WARN
            status.message = (f'no usable head point for {silent_s:.1f} s '
                              f'({self._rejected_since_usable} rejected since: '
                              f'{_REJECTED_BECAUSE}); the model scale {estimator.ratio:.4f} is '
                              'kept until the next one')
        elif silent_s is not None:
            status.level = DiagnosticStatus.WARN
            why = head_silence_hint(self, [self._head_sub])
            status.message = (f'no head point for {silent_s:.1f} s ({why}); the model scale '
                              f'{estimator.ratio:.4f} is kept until the next one')
        else:
            status.message = (f'height {estimator.height_m:.3f} m, model scale '
                              f'{estimator.ratio:.4f}')
        status.values = key_values({
            'model_scale': '' if estimator.ratio is None else f'{estimator.ratio:.4f}',
            'height_m': '' if estimator.height_m is None else f'{estimator.height_m:.3f}',
            'head_points': self._head_points,
            'samples_in_window': estimator.samples,
            'head_points_rejected': estimator.rejected,
        })
        return status


#: The node class, for :mod:`mocap_ros.ros.container`.
NODE_CLASS = ModelScalerNode


def main(args: Sequence[str] | None = None) -> int:
    """Run the model_scaler node."""
    return run_node(ModelScalerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
