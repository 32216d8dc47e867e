"""The bag player: ROS 1 messages converted to ROS 2, topics published under other names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocap_ros.ros.bag_player import ros1_to_ros2


def test_ros1_messages_become_ros2_ones_field_by_field() -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import CameraInfo, JointState

    ts = get_typestore(Stores.ROS1_NOETIC)
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    header = Header(seq=7, stamp=Time(sec=12, nanosec=345), frame_id='cam')
    point = ts.types['geometry_msgs/msg/PointStamped'](
        header=header, point=ts.types['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0))
    converted = ros1_to_ros2(point, PointStamped())
    assert (converted.header.stamp.sec, converted.header.stamp.nanosec) == (12, 345)
    assert converted.header.frame_id == 'cam' and converted.point.z == 3.0
    joints = ts.types['sensor_msgs/msg/JointState'](
        header=header, name=['a', 'b'], position=np.array([0.5, -1.0]),
        velocity=np.array([], dtype=np.float64), effort=np.array([], dtype=np.float64))
    state = ros1_to_ros2(joints, JointState())
    assert list(state.name) == ['a', 'b'] and list(state.position) == [0.5, -1.0]
    roi = ts.types['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0,
                                                        width=0, do_rectify=False)
    info = ts.types['sensor_msgs/msg/CameraInfo'](
        header=header, height=240, width=320, distortion_model='plumb_bob',
        D=np.zeros(5), K=np.arange(9, dtype=np.float64), R=np.eye(3).reshape(-1),
        P=np.arange(12, dtype=np.float64), binning_x=0, binning_y=0, roi=roi)
    camera = ros1_to_ros2(info, CameraInfo())
    assert list(camera.k) == list(range(9)) and camera.p[11] == 11.0 and camera.width == 320
    Status, KeyValue = (ts.types['diagnostic_msgs/msg/DiagnosticStatus'],
                        ts.types['diagnostic_msgs/msg/KeyValue'])
    array = ts.types['diagnostic_msgs/msg/DiagnosticArray'](header=header, status=[
        Status(level=b'\x01'[0], name='x', message='m', hardware_id='h',
               values=[KeyValue(key='k', value='v')])])
    diagnostics = ros1_to_ros2(array, DiagnosticArray())
    assert diagnostics.status[0].name == 'x' and diagnostics.status[0].values[0].value == 'v'


def test_player_plan_reads_the_bag_names_and_publishes_under_the_namespace(
        tmp_path: Path) -> None:
    from mocap_ros.tools.demo import bags_dir
    from mocap_ros.tools.graph import build_parser, plan_run

    plan = plan_run(build_parser().parse_args(
        ['--namespace', '/cam2', '--source', 'bag', '--bag', str(bags_dir() / 'slow_wave'),
         '--record', str(tmp_path / 'out')]))
    player = next(p for p in plan.processes if p.name == 'bag_player')
    assert '/ground_truth/head' in player.argv  # read under its own name
    assert '/ground_truth/head=/cam2/ground_truth/head' in player.argv  # published in /cam2
    recorder = next(p for p in plan.processes if p.name == 'recorder')
    assert '/cam2/ground_truth/*' in recorder.argv


def test_a_looped_pass_moves_only_the_stamp_and_rosbags_still_reads_it() -> None:
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    from mocap_ros.ros.bag_player import shift_header_stamp

    store = get_typestore(Stores.ROS2_JAZZY)
    JointStateType = store.types['sensor_msgs/msg/JointState']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    # As mocap_synth writes the ground truth: empty velocity and effort.
    msg = JointStateType(header=Header(stamp=Time(sec=100, nanosec=900_000_000), frame_id=''),
                         name=['l_y_shoulder', 'l_elbow'],
                         position=np.array([0.5, 1.0]), velocity=np.array([], np.float64),
                         effort=np.array([], np.float64))
    data = bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    shifted = shift_header_stamp(data, JointState, 2_500_000_000)  # a pass 2.5 s long
    assert len(shifted) == len(data) and shifted[12:] == data[12:]
    back = store.deserialize_cdr(shifted, 'sensor_msgs/msg/JointState')
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (103, 400_000_000)
    assert list(back.name) == ['l_y_shoulder', 'l_elbow']
    ros = deserialize_message(shifted, JointState)
    assert list(ros.position) == [0.5, 1.0]


@pytest.mark.parametrize('bag', ['slow_wave', 'fast_large'])  # 15 and 30 fps
def test_a_looped_ground_truth_keeps_the_stamps_of_the_driver_frames(bag: str) -> None:
    import rclpy

    from mocap_ros.core.bag_source import BagSource
    from mocap_ros.ros.bag_player import BagPlayer
    from mocap_ros.tools.demo import bags_dir

    path = bags_dir() / bag
    source = BagSource(path, '/stereo/left/image_raw', '/stereo/right/image_raw',
                       '/stereo/left/camera_info', '/stereo/right/camera_info', loop=True)
    rclpy.init()
    try:
        node = rclpy.create_node('loop_length_probe')
        player = BagPlayer(node, path, ['/ground_truth/*'])
        try:
            # Each pass shifts the stamps by as much as the driver shifts its frames'.
            assert player._loop_length_ns() == source._loop_ns
        finally:
            player.close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
        source.close()
