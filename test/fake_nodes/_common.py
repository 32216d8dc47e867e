"""The one stand-in node: behaviour chosen by the node's name."""

from __future__ import annotations

import os
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Float64
from stereo_msgs.msg import DisparityImage

from mocap_ros.ros.qos import IMAGE_PUB_QOS, IMAGE_QOS, LATCHED_QOS, RESULT_QOS
from mocap_ros.ros.runner import run_node

JOINTS = ['l_y_shoulder', 'l_p_shoulder', 'l_r_shoulder', 'l_elbow',
          'r_y_shoulder', 'r_p_shoulder', 'r_r_shoulder', 'r_elbow']


class FakeNode(Node):
    def __init__(self, default_name: str) -> None:
        super().__init__(default_name, automatically_declare_parameters_from_overrides=True)
        role = self.get_name()
        if self._param('fail_at_start', False):
            raise ValueError(f'{role}: fail_at_start is set')
        self.get_logger().info(
            f'fake {role} up (domain {os.environ.get("ROS_DOMAIN_ID", "0")}, discovery '
            f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "unset")})')
        print(f'fake {role} stdout line', flush=True)
        if role == 'stereo_driver':
            self._left = self.create_publisher(CameraInfo, 'stereo/left/camera_info',
                                               IMAGE_PUB_QOS)
            self._right = self.create_publisher(CameraInfo, 'stereo/right/camera_info',
                                                IMAGE_PUB_QOS)
            self._frames = 0
            self._max_frames = int(self._param('max_frames', 0))
            self.create_timer(1.0 / float(self._param('fps', 30.0)), self._tick)
        elif role == 'disparity':
            self._pub = self.create_publisher(DisparityImage, 'stereo/disparity', IMAGE_PUB_QOS)
            self.create_subscription(CameraInfo, 'stereo/left/camera_info', self._disparity,
                                     IMAGE_QOS)
        elif role == 'attention':
            self._points = [self.create_publisher(PointStamped, f'mocap/{n}', RESULT_QOS)
                            for n in ('head', 'left_hand', 'right_hand')]
            self.create_subscription(DisparityImage, 'stereo/disparity', self._attention,
                                     IMAGE_QOS)
        elif role == 'model_scaler':
            self._scale = self.create_publisher(Float64, 'mocap/model_scale', LATCHED_QOS)
            self.create_subscription(PointStamped, 'mocap/head', self._scaler, RESULT_QOS)
        elif role == 'pose_generator':
            self._joints = self.create_publisher(JointState, 'upper_body/joint_states',
                                                 RESULT_QOS)
            self.create_subscription(PointStamped, 'mocap/head', self._pose, RESULT_QOS)
            # The real node's other inputs, so that a point player waiting for its subscribers
            # finds them (the stand-in answers each head alone).
            for topic in ('mocap/left_hand', 'mocap/right_hand'):
                self.create_subscription(PointStamped, topic, lambda _msg: None, RESULT_QOS)

    def _param(self, name: str, default: object) -> object:
        if self.has_parameter(name):
            return self.get_parameter(name).value
        return default

    def _tick(self) -> None:
        if self._param('exit_at_end', False) and self._max_frames and \
                self._frames >= self._max_frames:
            self.get_logger().info('end of input')
            raise SystemExit(0)
        now = time.time_ns()
        msg = CameraInfo()
        msg.header.stamp = Time(sec=now // 10**9, nanosec=now % 10**9)
        msg.header.frame_id = 'left'
        self._left.publish(msg)
        self._right.publish(msg)
        self._frames += 1

    def _disparity(self, info: CameraInfo) -> None:
        out = DisparityImage()
        out.header = info.header
        self._pub.publish(out)

    def _attention(self, disparity: DisparityImage) -> None:
        for pub in self._points:
            point = PointStamped()
            point.header = disparity.header
            point.point.z = 1.5
            pub.publish(point)

    def _scaler(self, head: PointStamped) -> None:
        self._scale.publish(Float64(data=1.0))

    def _pose(self, head: PointStamped) -> None:
        msg = JointState()
        msg.header = head.header
        msg.name = JOINTS
        msg.position = [0.0] * 8
        self._joints.publish(msg)


def main(name: str) -> None:
    sys.exit(run_node(lambda: FakeNode(name)))
