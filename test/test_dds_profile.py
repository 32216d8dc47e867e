"""The Fast DDS profile follows the discovery range and never overrides a user's profile."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from mocap_ros.ros.dds_profile import PROFILE_VARIABLE, apply_default_profile, profile_for

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_localhost_range_gets_the_loopback_profile() -> None:
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    profile = apply_default_profile(env)
    assert profile is not None and env[PROFILE_VARIABLE] == profile
    root = ET.parse(profile).getroot()
    addresses = [a.text for a in root.iterfind('.//f:interfaceWhiteList/f:address', NS)]
    assert addresses == ['127.0.0.1']
    segment = root.find(".//f:transport_descriptor[f:type='SHM']/f:segment_size", NS)
    assert segment is not None and int(segment.text or 0) >= 8 * 1024 * 1024


def test_network_range_keeps_udp_open_and_switches_from_a_localhost_profile() -> None:
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    apply_default_profile(env)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    profile = apply_default_profile(env)
    assert profile is not None and Path(profile).name == 'fastdds_network.xml'
    root = ET.parse(profile).getroot()
    assert root.find('.//f:interfaceWhiteList', NS) is None
    assert profile_for({}) == profile  # ROS's default range is SUBNET


def test_a_users_profile_or_another_rmw_is_left_alone() -> None:
    env = {PROFILE_VARIABLE: '/etc/my_fastdds.xml', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    assert apply_default_profile(env) is None
    assert env[PROFILE_VARIABLE] == '/etc/my_fastdds.xml'
    assert profile_for({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}) is None
