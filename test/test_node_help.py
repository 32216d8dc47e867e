"""``<node> --help`` prints what the node does and its parameters instead of starting it."""

from __future__ import annotations

import importlib

import pytest

from mocap_ros.ros.node_help import asks_for_help
from mocap_ros.ros.params import load_defaults

NODES = ('stereo_driver', 'disparity', 'attention', 'model_scaler', 'pose_generator')


@pytest.mark.parametrize('node', NODES)
@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_help_lists_every_parameter_with_its_default_and_returns_0(
    node: str, flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    module = importlib.import_module(f'mocap_ros.nodes.{node}')
    assert module.main([flag]) == 0  # no rclpy.init: it would wait for Ctrl-C otherwise
    text = capsys.readouterr().out
    assert text.startswith(f'usage: {node} [-h] [--ros-args')
    defaults = load_defaults(node)
    for spec in module.PARAMS:
        assert f'{spec.name} = {defaults[spec.name]!r}' in text, spec.name
        assert spec.description in text


def test_help_is_asked_before_ros_args_only() -> None:
    assert asks_for_help(['--help'])
    assert asks_for_help(['prog', '-h', '--ros-args', '-p', 'a:=1'])
    assert not asks_for_help(['--ros-args', '-p', 'a:=1', '--help'])
    assert not asks_for_help([])


def test_help_after_ros_args_is_one_line_not_a_traceback(
    capsys: pytest.CaptureFixture[str]
) -> None:
    module = importlib.import_module('mocap_ros.nodes.model_scaler')
    assert module.main(['model_scaler', '--ros-args', '--help']) == 1
    err = capsys.readouterr().err
    assert err == "error: unknown ROS arguments ['--help'] (-h/--help goes before --ros-args)\n"
