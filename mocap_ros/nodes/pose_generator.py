"""pose_generator node: head and hand points -> upper-body joint states (paper section 3).

Subscribes ``/mocap/head``, ``/mocap/left_hand``, ``/mocap/right_hand`` (PointStamped, camera
optical frame) and ``/mocap/model_scale`` (Float64, latched); publishes
``/upper_body/joint_states``, ``/upper_body/root_pose``, ``/upper_body/robot_description``
(latched), ``/upper_body/markers`` (while subscribed), ``/upper_body/arm_status`` (while
subscribed: per frame, with its stamp, whether each arm was measured or is held, and for how
long; :mod:`mocap_ros.core.arm_tracking`) and ``/diagnostics``. The work is
:mod:`mocap_ros.core.pose_pipeline`'s: ``PointFramePairer`` pairs the points by stamp,
``PosePipeline`` solves each frame.
"""

from __future__ import annotations

import math
import re
import statistics
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, String
from visualization_msgs.msg import Marker, MarkerArray

from mocap_ros.core.arm_tracking import ArmTracking, ArmTrackingState
from mocap_ros.core.arrival_watch import ArrivalWatch
from mocap_ros.core.body_model import JOINT_NAMES, SIDES, Side, load_body_model
from mocap_ros.core.pose_pipeline import (
    PipelineResult,
    PointFrame,
    PointFramePairer,
    PosePipeline,
    Stream,
)
from mocap_ros.core.pose_solver import ArmResult
from mocap_ros.ros import qos
from mocap_ros.ros.diagnostics import DiagnosticsReporter, key_values
from mocap_ros.ros.frame_failures import log_frame_failure
from mocap_ros.ros.input_publishers import head_silence_hint
from mocap_ros.ros.params import ParamSpec, ValidatedNode, load_defaults
from mocap_ros.ros.queued import messages_queued
from mocap_ros.ros.runner import run_node
from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns
from mocap_ros.ros.subscriber_gate import GATE_PARAMS, SubscriberGate, parse_wanted
from mocap_ros.ros.throttled_publisher import ThrottledPublisher

NODE_NAME = 'pose_generator'

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('alternatives', 'N (even): alternative elbow poses checked when a pose is invalid '
              '(paper equation 1)', 2, 200, step=2),
    ParamSpec('prefer_lower_elbow', 'in a valid pose, move to a nearest alternative with a '
              'lower elbow (the paper; only with elbow_prior none)'),
    ParamSpec('elbow_prior', 'where the elbow settles on its circle: none (the paper: '
              'continuity) or head (the swivel whose elbow flexion brings the hand to the head, '
              'Kim et al. 2012)', choices=('none', 'head')),
    ParamSpec('swivel_time_constant_s', 'time constant of the elbow settling on the prior\'s '
              'swivel (within max_elbow_swing_rate_rad_s)', 0.0, 10.0),
    ParamSpec('swivel_gravity_weight', 'weight of the elbow\'s height against the flexion '
              'towards the head in the elbow prior (0 = head only)', 0.0, 100.0),
    ParamSpec('max_elbow_swing_rate_rad_s', 'fastest swing of the elbow round its circle '
              'taken to avoid an invalid pose (1000 = the paper\'s full search)', 0.1, 1000.0),
    ParamSpec('max_hand_overreach_m', 'a hand farther than this beyond the arm\'s reach '
              '(scaled with the model) is ignored and the arm holds (status unreachable: a '
              'false depth, another person); nearer ones are pulled within reach', 0.0, 10.0),
    ParamSpec('move_hands_out_of_body', 'a hand on or in the body model that no valid pose '
              'reaches is moved out of it, to where the model\'s hand can touch the body '
              '(false: the arm holds its last valid pose, the paper)'),
    ParamSpec('reacquire_after_s', 'an arm held this long searches the whole elbow circle '
              'again', 0.0, 60.0),
    ParamSpec('camera_pitch_rad', 'downward pitch of the camera optical axis (0 = level)',
              -1.2, 1.2),
    ParamSpec('root_smoothing', 'weight of the previous head position in the root pose '
              'smoothing (0 = none)', 0.0, 0.99),
    ParamSpec('root_facing', 'the person sits square to the camera (optical_axis) or turned '
              'toward it (camera)', choices=('optical_axis', 'camera')),
    ParamSpec('root_reset_distance_m', 'a head jump larger than this restarts the root '
              'smoothing (another person)', 0.05, 5.0),
    ParamSpec('pairing_timeout_s', 'how long a head point waits for its hands before the '
              'missing arm is held', 0.0, 1.0, read_only=True),
    ParamSpec('markers_rate_hz', 'maximum rate of /upper_body/markers, published only while '
              'subscribed (0 = off)', 0.0, 60.0),
    ParamSpec('diagnostics_period_s', 'period of /diagnostics, s', 0.1, 60.0),
    ParamSpec('max_point_distance_m', 'points farther than this from the camera are rejected',
              0.5, 50.0),
    ParamSpec('scale_change_threshold', 'relative model-scale change below which a new scale '
              'is ignored (URDF republished above it)', 0.0, 0.2),
    ParamSpec('initial_scale', 'model scale (height / 1.70 m) used until /mocap/model_scale '
              'arrives', 0.5, 1.4, read_only=True),
    ParamSpec('max_scale_rate_per_s', 'a new model scale is reached at most this fraction of '
              'the scale per second, so that the angles change smoothly (the URDF is '
              'republished at each step)', 0.01, 100.0),
    *GATE_PARAMS,
)
#: Parameters of the pose pipeline: changing one at run time rebuilds it (the arms restart
#: from rest, the root smoothing from the next head).
PIPELINE_PARAMS = (
    'alternatives', 'prefer_lower_elbow', 'max_elbow_swing_rate_rad_s', 'reacquire_after_s',
    'max_hand_overreach_m', 'move_hands_out_of_body',
    'elbow_prior', 'swivel_time_constant_s', 'swivel_gravity_weight', 'camera_pitch_rad',
    'root_smoothing', 'root_facing', 'root_reset_distance_m',
    'max_point_distance_m',
    'scale_change_threshold', 'max_scale_rate_per_s',
)

#: In attention's publishing order, hands first: the executor takes ready messages in the order
#: the subscriptions were made, so a frame whose three points are all in is complete when its
#: head is taken, without arming the pairing timer.
_TOPICS: dict[Stream, str] = {
    'left': 'mocap/left_hand',
    'right': 'mocap/right_hand',
    'head': 'mocap/head',
}
_LINK_COLOURS = {
    'hips': (0.6, 0.6, 0.6),
    'torso': (0.7, 0.7, 0.7),
    'head': (0.9, 0.8, 0.6),
}
_ARM_COLOUR = (0.3, 0.5, 0.9)
_WARN_PERIOD_S = 2.0
#: An arm held at least this long (by stamps) turns /diagnostics WARN.
_HELD_WARN_S = 1.0
#: Frames posed that stop this long (or two of their intervals) are said to have stopped.
_POSED_SILENCE_S = 1.5
#: The numbers of a log line (stamps, distances), left out to tell its kind.
_NUMBERS = re.compile(r'-?\d+(\.\d+)?')
#: Shortest wait of the pairing timer (a deadline already passed fires this soon).
_MIN_POLL_S = 0.0005


class PoseGeneratorNode(ValidatedNode):
    """Thin ROS wrapper around :class:`PosePipeline` and :class:`PointFramePairer`."""

    #: Never changes a message it published or received (mocap_ros.ros.intra_process).
    INTRA_PROCESS_SAFE: ClassVar[bool] = True
    #: Renamed on 2026-12-24 (one name, one meaning across the nodes).
    RENAMED_PARAMS: ClassVar[Mapping[str, str]] = {'diagnostics_rate_hz': 'diagnostics_period_s'}

    def __init__(self, cli_args: Sequence[str] | None = None) -> None:
        super().__init__(NODE_NAME, cli_args=list(cli_args) if cli_args else None)
        params = self.declare_validated(PARAMS, load_defaults(NODE_NAME), self._apply_params)
        self._pipeline = PosePipeline.from_params(load_body_model(), params)
        self._pipeline.set_scale(float(params['initial_scale']))
        timeout = float(params['pairing_timeout_s'])
        self._pairer = PointFramePairer(timeout)
        self._warned_at: dict[str, float] = {}  # kind of dropped-point reason -> last logged
        self._statuses: dict[str, Counter[str]] = {side: Counter() for side in SIDES}
        self._last_status = dict.fromkeys(SIDES, 'none')
        self._times_ms: list[float] = []
        self._frames = 0
        self._skipped = 0
        self._reported = (0, 0, 0)  # frames, dropped and headless points last reported

        self._joint_pub = self.create_publisher(
            JointState, 'upper_body/joint_states', qos.RESULT_QOS
        )
        self._root_pub = self.create_publisher(PoseStamped, 'upper_body/root_pose',
                                               qos.RESULT_QOS)
        self._urdf_pub = self.create_publisher(
            String, 'upper_body/robot_description', qos.LATCHED_QOS
        )
        self._marker_pub = self.create_publisher(MarkerArray, 'upper_body/markers',
                                                 qos.RESULT_QOS)
        self._markers = ThrottledPublisher(self._marker_pub, float(params['markers_rate_hz']))
        self._arm_status_pub = self.create_publisher(DiagnosticArray, 'upper_body/arm_status',
                                                     qos.RESULT_QOS)
        self._tracking = ArmTracking()
        self._scale_received = False
        self._last_tracking: dict[Side, ArmTrackingState] = {}
        # Frames posed: a slow source's next frame is not due between two reports.
        self._posed_watch = ArrivalWatch(_POSED_SILENCE_S, math.inf)
        self._posed_watch.start()
        self._announced_target = self._pipeline.scale
        outputs = (self._joint_pub, self._root_pub, self._urdf_pub, self._marker_pub,
                   self._arm_status_pub)
        self._point_subscriptions: list[Subscription] = []  # set when the gate opens
        self._gate = SubscriberGate(self, {pub.topic_name: pub for pub in outputs},
                                    parse_wanted(params['wait_for_subscribers']),
                                    float(params['wait_timeout_s']), self._subscribe_inputs)
        # Armed only while a frame's head waits for its hands, to fire at that frame's deadline:
        # an idle periodic timer costs a wake-up each, and so does every reset (it triggers the
        # timer's guard condition).
        self._poll_timer = self.create_timer(max(timeout, _MIN_POLL_S), self._on_timer,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._poll_timer.cancel()
        self._armed_deadline: float | None = None
        self._diagnostics = DiagnosticsReporter(self, float(params['diagnostics_period_s']),
                                                self._diagnostic_status)
        self._publish_urdf()
        self.get_logger().info(
            f'pose_generator ready: N={params["alternatives"]}, scale '
            f'{self._pipeline.scale:.3f}, pairing timeout {timeout} s'
        )

    def _subscribe_inputs(self) -> None:
        self._point_subscriptions = [
            self.create_subscription(
                PointStamped, topic, self._point_callback(stream), qos.RESULT_QOS
            )
            for stream, topic in _TOPICS.items()
        ]
        self._scale_sub = self.create_subscription(Float64, 'mocap/model_scale', self._on_scale,
                                                   qos.LATCHED_QOS)

    def _apply_params(self, params: dict[str, Any], changed: dict[str, Any]) -> None:
        """Make run-time parameter changes take effect (ValueError refuses them)."""
        if any(name in changed for name in PIPELINE_PARAMS):
            pipeline = PosePipeline.from_params(load_body_model(), params)
            pipeline.set_scale(self._pipeline.target_scale)
            rescaled = pipeline.scale != self._pipeline.scale
            self._pipeline = pipeline
            self._tracking = ArmTracking()  # the arms start again from the rest pose
            if rescaled:
                self._publish_urdf()
        if 'markers_rate_hz' in changed:
            self._markers.max_rate_hz = float(params['markers_rate_hz'])
        if 'diagnostics_period_s' in changed:
            self._diagnostics.period_s = float(params['diagnostics_period_s'])

    def _warn_per_kind(self, reason: str) -> None:
        """Log ``reason`` at most once a period per kind (its text less its numbers).

        One throttle for all of them let a burst of one kind hide every other.
        """
        kind = _NUMBERS.sub('#', reason)
        now = time.monotonic()
        if now - self._warned_at.get(kind, -math.inf) >= _WARN_PERIOD_S:
            self._warned_at[kind] = now
            self.get_logger().warning(reason)

    def _point_callback(self, stream: Stream):  # type: ignore[no-untyped-def]
        def callback(msg: PointStamped) -> None:
            try:
                take(msg)
            except Exception as exc:  # never let one point take the node down
                log_frame_failure(self, f'a {stream} point', exc)

        def take(msg: PointStamped) -> None:
            point = np.array([msg.point.x, msg.point.y, msg.point.z], dtype=np.float64)
            restarts = self._pairer.restarts
            frames, reason = self._pairer.add(
                stream, stamp_to_ns(msg.header.stamp), point, msg.header.frame_id,
                time.monotonic(),
            )
            if self._pairer.restarts != restarts:  # rare, and what the drops before it meant
                self.get_logger().warning(str(reason))
            elif reason is not None:
                self._warn_per_kind(reason)
            self._handle(frames)
            self._arm_poll_timer()

        return callback

    def _on_timer(self) -> None:
        if messages_queued(self._point_subscriptions, self.context):
            # Executors run timers before subscriptions: after this node was descheduled, the
            # hands a head waits for can be queued behind this overdue callback. One more round
            # takes them before a frame is declared without them.
            self._poll_timer.timer_period_ns = int(_MIN_POLL_S * 1e9)
            self._poll_timer.reset()
            return
        self._handle(self._pairer.poll(time.monotonic()))
        self._armed_deadline = None  # fired: a frame still waiting needs the timer set anew
        self._arm_poll_timer()

    def _arm_poll_timer(self) -> None:
        deadline = self._pairer.next_deadline()
        if deadline is None:
            # A timer left running would fire every period with nothing to emit.
            if not self._poll_timer.is_canceled():
                self._poll_timer.cancel()
            self._armed_deadline = None
            return
        if deadline == self._armed_deadline and not self._poll_timer.is_canceled():
            return
        delay = max(deadline - time.monotonic(), _MIN_POLL_S)
        self._poll_timer.timer_period_ns = int(delay * 1e9)
        self._poll_timer.reset()
        self._armed_deadline = deadline

    def _on_scale(self, msg: Float64) -> None:
        try:
            changed = self._pipeline.set_scale(float(msg.data))
        except ValueError as exc:
            self.get_logger().warning(f'{self._scale_sub.topic_name} ignored: {exc}',
                                      throttle_duration_sec=_WARN_PERIOD_S)
            return
        self._scale_received = True
        if changed:
            self.get_logger().info(f'model scale now {self._pipeline.scale:.3f}')
            self._publish_urdf()
        elif self._pipeline.target_scale != self._pipeline.scale and \
                self._pipeline.target_scale != self._announced_target:
            self.get_logger().info(f'model scale {self._pipeline.scale:.3f} moving to '
                                   f'{self._pipeline.target_scale:.3f}')
        self._announced_target = self._pipeline.target_scale

    def _publish_urdf(self) -> None:
        self._urdf_pub.publish(String(data=self._pipeline.urdf()))

    def _handle(self, frames: Sequence[PointFrame]) -> None:
        for frame in frames:
            started = time.perf_counter()
            try:
                result = self._pipeline.process(frame)
            except ValueError as exc:
                self._skipped += 1
                self.get_logger().warning(
                    f'frame {frame.stamp_ns} skipped: {exc}', throttle_duration_sec=_WARN_PERIOD_S
                )
                continue
            except Exception as exc:  # never let one frame take the node down
                self._skipped += 1
                log_frame_failure(self, f'frame {frame.stamp_ns}', exc)
                continue
            self._times_ms.append(1e3 * (time.perf_counter() - started))
            for warning in result.warnings:
                self.get_logger().warning(warning, throttle_duration_sec=_WARN_PERIOD_S)
            try:
                if result.rescaled:  # before the angles solved with it
                    self._publish_urdf()
                self._publish(result)
            except Exception as exc:
                log_frame_failure(self, f'publishing frame {frame.stamp_ns}', exc)

    def _publish(self, result: PipelineResult) -> None:
        stamp = ns_to_stamp(result.stamp_ns)
        joints = JointState()
        joints.header.stamp = stamp
        joints.header.frame_id = ''
        joints.name = list(JOINT_NAMES)
        joints.position = [float(v) for v in result.joint_positions]
        self._joint_pub.publish(joints)

        pose = PoseStamped()
        pose.header.stamp = stamp
        pose.header.frame_id = result.frame_id
        t = result.root.translation
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in t)
        q = result.root_quaternion_xyzw
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        self._root_pub.publish(pose)

        self._frames += 1
        self._posed_watch.arrived()
        arms = {'left': result.solution.left, 'right': result.solution.right}
        for side in SIDES:
            self._statuses[side][arms[side].status] += 1
            self._last_status[side] = arms[side].status
        tracking = self._tracking.update(result.stamp_ns,
                                         {side: arms[side].status for side in SIDES})
        self._last_tracking = tracking
        if self._arm_status_pub.get_subscription_count():
            self._publish_arm_status(stamp, tracking, arms, result.rejected_hands)

        if self._markers.due():  # building the meshes' message costs ~3 ms: only for a viewer
            self._publish_markers(result)

    def _publish_markers(self, result: PipelineResult) -> None:
        markers = MarkerArray()
        stamp = ns_to_stamp(result.stamp_ns)
        for k, (name, corners) in enumerate(sorted(self._pipeline.mesh_triangles(result).items())):
            marker = Marker()
            marker.header.stamp = stamp
            marker.header.frame_id = result.frame_id
            marker.ns = 'upper_body'
            marker.id = k
            marker.type = Marker.TRIANGLE_LIST
            marker.action = Marker.ADD
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = marker.scale.z = 1.0
            r, g, b = _LINK_COLOURS.get(name, _ARM_COLOUR)
            marker.color = ColorRGBA(r=r, g=g, b=b, a=0.8)
            marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in corners]
            markers.markers.append(marker)
        self._markers.publish(markers)

    def _publish_arm_status(self, stamp: Any, tracking: dict[Side, ArmTrackingState],
                            arms: dict[Side, ArmResult], rejected: Mapping[Side, str]) -> None:
        array = DiagnosticArray()
        array.header.stamp = stamp  # the frame's capture stamp, as its joint states'
        scale = KeyValue(key='model_scale', value=f'{self._pipeline.scale:.4f}')
        source = KeyValue(key='model_scale_source',
                          value='model_scaler' if self._scale_received else 'initial_scale')
        for side in SIDES:
            state = tracking[side]
            status = DiagnosticStatus()
            status.name = self.diagnostic_name(f'{side} arm')
            status.hardware_id = 'upper_body'
            held = ('never measured' if state.held_for_s is None
                    else f'{state.held_for_s:.6f}')
            if state.measured:
                status.level = DiagnosticStatus.OK
                status.message = f'measured ({state.status})'
            else:
                status.level = DiagnosticStatus.WARN
                reason = {'no_target': 'hand not found',
                          'unreachable': 'hand beyond the arm\'s reach (a false depth?)'}.get(
                              state.status, 'no valid pose for the hand')
                if side in rejected:
                    reason = f'hand point ignored ({rejected[side]})'
                status.message = (f'{reason}: rest pose, never measured'
                                  if state.held_for_s is None
                                  else f'{reason}: last pose held for '
                                       f'{state.held_for_s:.3f} s')
            status.values = [
                KeyValue(key='status', value=state.status),
                KeyValue(key='measured', value='true' if state.measured else 'false'),
                KeyValue(key='held_for_s', value=held),
                KeyValue(key='target_clamped',
                         value='true' if arms[side].target_clamped else 'false'),
                KeyValue(key='hand_on_body', value='true' if arms[side].hand_on_body else 'false'),
                scale, source,
            ]
            array.status.append(status)
        self._arm_status_pub.publish(array)

    def _diagnostic_status(self) -> DiagnosticStatus:
        # An arm held a moment (a hand missed in one frame) is arm_status's business; held this
        # long, or never measured, it is the node's health: WARN.
        held = any(not state.measured
                   and (state.held_for_s is None or state.held_for_s >= _HELD_WARN_S)
                   for state in self._last_tracking.values())
        status = DiagnosticStatus(name=self.diagnostic_name('pose'), hardware_id='upper_body',
                                  level=DiagnosticStatus.WARN if held else DiagnosticStatus.OK)
        # Counts since the last report: points arriving while no frame is posed is a fault
        # (stamps out of order, frames mismatched) that the last frame's status would hide.
        frames_now, dropped_now = self._frames, self._pairer.dropped
        headless_now = self._pairer.headless
        frames_before, dropped_before, headless_before = self._reported
        # Posed frames that came and stopped (a slow source's next frame not yet due is not;
        # the watch never calls frames that never came missing).
        silent_s = self._posed_watch.overdue_s(2.0 * self._diagnostics.period_s)
        self._reported = (frames_now, dropped_now, headless_now)
        if self._frames == 0:
            status.level = DiagnosticStatus.STALE
            status.message = 'no frames'
        else:
            status.message = (
                f'left {self._last_status["left"]}, right {self._last_status["right"]}'
            )
        if frames_now == frames_before and headless_now > headless_before:
            status.level = DiagnosticStatus.WARN
            status.message = (f'no frame posed since the last report: '
                              f'{headless_now - headless_before} hand points came without a '
                              'head point of their stamp (is /mocap/head published?)')
        elif frames_now == frames_before and dropped_now > dropped_before:
            status.level = DiagnosticStatus.WARN
            status.message = (f'no frame posed since the last report: '
                              f'{dropped_now - dropped_before} points dropped (see the log)')
        elif frames_now == frames_before and silent_s is not None:
            # No head point at all: nobody in view, or attention stopped.
            status.level = DiagnosticStatus.WARN
            head = self._point_subscriptions[list(_TOPICS).index('head'):][:1]
            why = head_silence_hint(self, head)
            status.message = (f'no frame posed for {silent_s:.1f} s: no head point came '
                              f'({why}); joint states resume with the next head')
        values: dict[str, object] = {
            'frames': self._frames,
            'skipped_frames': self._skipped,
            'dropped_points': self._pairer.dropped,
            'model_scale': f'{self._pipeline.scale:.4f}',
        }
        for side in SIDES:
            values[f'{side}_status'] = self._last_status[side]
            for name, count in sorted(self._statuses[side].items()):
                values[f'{side}_{name}_count'] = count
        if self._times_ms:
            values['processing_ms_median'] = f'{statistics.median(self._times_ms):.3f}'
            values['processing_ms_max'] = f'{max(self._times_ms):.3f}'
        self._times_ms.clear()
        status.values = key_values(values)
        return status


#: The node class, for :mod:`mocap_ros.ros.container`.
NODE_CLASS = PoseGeneratorNode


def main(args: Sequence[str] | None = None) -> int:
    """Run the pose_generator node."""
    return run_node(PoseGeneratorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
