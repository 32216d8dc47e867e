"""The package as colcon installs it: executables in lib/mocap_ros (where ``ros2 run`` looks),
configuration in share/mocap_ros, and an installed tool that runs from there."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_disparity import textured_pair

REPO = Path(__file__).resolve().parent.parent
COLCON = Path(sys.executable).parent / 'colcon'

pytestmark = pytest.mark.skipif(not COLCON.is_file(),
                                reason='colcon is not installed (the test extra installs it)')


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build`` of a copy of the package; returns the install prefix of mocap_ros."""
    workspace = tmp_path_factory.mktemp('ws')
    shutil.copytree(REPO, workspace / 'src' / 'mocap_ros', ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'out', '.*_cache', '__pycache__'))
    env = {**os.environ, 'PATH': f'{COLCON.parent}{os.pathsep}{os.environ["PATH"]}'}
    built = subprocess.run([str(COLCON), 'build', '--packages-select', 'mocap_ros'],
                           cwd=workspace, env=env, capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    return workspace / 'install' / 'mocap_ros'


def console_scripts() -> list[str]:
    text = (REPO / 'setup.py').read_text(encoding='utf-8')
    return re.findall(r"'(\w+) = mocap_ros\.[\w.]+:main'", text)


def test_every_executable_is_in_lib_and_the_configuration_in_share(install: Path) -> None:
    scripts = console_scripts()
    assert {'stereo_driver', 'disparity', 'attention', 'pose_generator', 'model_scaler',
            'graph'} <= set(scripts)
    for name in scripts:
        assert os.access(install / 'lib' / 'mocap_ros' / name, os.X_OK), name
    share = install / 'share' / 'mocap_ros'
    assert (share / 'package.xml').is_file()
    assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'mocap_ros').is_file()
    for path in (REPO / 'config').iterdir():
        assert (share / 'config' / path.name).is_file(), path.name
    # What mocap_graph --demo replays (it had stopped: replay_qos.yaml not found).
    for name in ('replay_qos.yaml', 'slow_wave/metadata.yaml', 'slow_wave/slow_wave.mcap'):
        assert (share / 'bags' / name).is_file(), name
    msg_defs = list((REPO / 'msg_defs').iterdir())
    assert msg_defs  # its README at least: the layout's folder, and why it holds no type
    for path in msg_defs:
        assert (share / 'msg_defs' / path.name).is_file(), path.name


def test_an_installed_tool_runs_on_the_installed_package_and_configuration(
        install: Path, tmp_path: Path) -> None:
    """mocap_disparity from lib/mocap_ros, with the environment colcon's setup script gives:
    it imports the installed package and reads config/disparity.yaml from share."""
    left, right, _ = textured_pair()
    cv2.imwrite(str(tmp_path / 'l.png'), left)
    cv2.imwrite(str(tmp_path / 'r.png'), right)
    site = next((install / 'lib').glob('python3*/site-packages'))
    env = {**os.environ, 'PYTHONPATH': f'{site}{os.pathsep}{os.environ.get("PYTHONPATH", "")}',
           'AMENT_PREFIX_PATH': f'{install}{os.pathsep}{os.environ.get("AMENT_PREFIX_PATH", "")}'}
    where = subprocess.run(
        [sys.executable, '-c', 'import mocap_ros, mocap_ros.config_paths as c; '
         'print(mocap_ros.__file__); print(c.config_path("disparity.yaml"))'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert where.returncode == 0, where.stderr
    package_file, config = where.stdout.split()
    assert Path(package_file).is_relative_to(install), package_file
    assert Path(config) == install / 'share' / 'mocap_ros' / 'config' / 'disparity.yaml'
    result = subprocess.run(
        [str(install / 'lib' / 'mocap_ros' / 'mocap_disparity'), 'l.png', 'r.png',
         '--out', 'maps/pair'], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    disparity = cv2.imread(str(tmp_path / 'maps' / 'pair_disparity.pfm'), cv2.IMREAD_UNCHANGED)
    box = disparity[90:150, 120:200]
    assert np.median(box[np.isfinite(box)]) == pytest.approx(30.0, abs=0.5)


def test_a_plain_pip_install_finds_its_share_folder_without_an_ament_index(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """pip puts config/ under <prefix>/share/mocap_ros, which no ament index names: every run
    had needed AMENT_PREFIX_PATH."""
    from mocap_ros import config_paths

    site = tmp_path / 'lib' / 'python3' / 'site-packages' / 'mocap_ros'
    site.mkdir(parents=True)
    (tmp_path / 'share' / 'mocap_ros' / 'config').mkdir(parents=True)
    monkeypatch.setattr(config_paths, '__file__', str(site / 'config_paths.py'))
    monkeypatch.setattr(config_paths.sys, 'prefix', str(tmp_path))
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert config_paths.share_dir() == tmp_path / 'share' / 'mocap_ros'
    monkeypatch.setattr(config_paths.sys, 'prefix', str(tmp_path / 'elsewhere'))
    with pytest.raises(FileNotFoundError, match='cannot find the mocap_ros share directory'):
        config_paths.share_dir()
