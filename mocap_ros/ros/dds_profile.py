"""The Fast DDS transport profile a mocap_ros process uses (set before ``rclpy.init``)."""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

from mocap_ros.config_paths import config_path

PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
OWN_PROFILES = ('fastdds_localhost.xml', 'fastdds_network.xml')


def profile_for(environ: MutableMapping[str, str]) -> str | None:
    """Return the profile file this environment should use, or None to leave DDS alone.

    A profile the user chose (any file but this package's own two), or another RMW than Fast
    DDS, is left as it is. Otherwise the discovery range picks it: ``LOCALHOST`` keeps UDP on
    the loopback interface, anything else (ROS's default is ``SUBNET``) keeps the network
    reachable; both enlarge the shared memory segment so that bursts of stereo images are not
    dropped.
    """
    current = environ.get(PROFILE_VARIABLE, '')
    if current and Path(current).name not in OWN_PROFILES:
        return None
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    localhost = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() == 'LOCALHOST'
    name = 'fastdds_localhost.xml' if localhost else 'fastdds_network.xml'
    path = config_path(name)
    return str(path) if path.is_file() else None


def apply_default_profile(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Set :data:`PROFILE_VARIABLE` in ``environ`` (default ``os.environ``) if it should be.

    Returns:
        The profile file now in force, or None when DDS was left alone.
    """
    environ = os.environ if environ is None else environ
    profile = profile_for(environ)
    if profile is not None:
        environ[PROFILE_VARIABLE] = profile
    return profile
