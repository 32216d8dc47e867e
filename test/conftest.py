"""Shared fixtures: paths to the shared reference data, DDS isolation, an rclpy context."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parent.parent
TEST_DATA = REPO / 'test' / 'data'
SHARED_DATA = REPO.parent / 'shared' / 'data'

# Tests talk over DDS on this machine only, on a domain no other graph uses.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
# Under pytest-xdist (scripts/test.sh) each worker has a domain of its own, spaced from the
# others' (a test runs a graph of its own on the next domain up).
_WORKER = os.environ.get('PYTEST_XDIST_WORKER', '')
if _WORKER.startswith('gw'):
    _SPACING = 100 // max(1, int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')))
    os.environ['ROS_DOMAIN_ID'] = str(
        (int(os.environ['ROS_DOMAIN_ID']) + _SPACING * int(_WORKER[2:])) % 233)
# The nodes' own transport profile, for the publishers and probes living in test processes.
from mocap_ros.ros.dds_profile import apply_default_profile  # noqa: E402

apply_default_profile()


@pytest.fixture()
def context() -> Iterator[Any]:
    """An rclpy context of the test's own, shut down after it."""
    rclpy = pytest.importorskip('rclpy')
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='session')
def shared_mocap_dir() -> Path:
    """``../shared/data/mocap`` (CMU clips that may not be copied into the project)."""
    path = SHARED_DATA / 'mocap'
    if not path.is_dir():
        pytest.skip(f'CMU mocap clips not found at {path}: they live only in ../shared')
    return path
