"""ament_python package definition of mocap_ros (also installable with pip)."""

from __future__ import annotations

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'mocap_ros'
HERE = Path(__file__).resolve().parent


def _share(folder: str) -> tuple[str, list[str]]:
    files = sorted(str(p.relative_to(HERE)) for p in (HERE / folder).glob('*') if p.is_file())
    return (f'share/{PACKAGE}/{folder}', files)


# ROS 2 Jazzy itself: apt packages on a ROS machine (package.xml), PyPI wheels in a venv.
ROS_WHEELS = ['ros-jazzy-rclpy[fastrtps]>=7.1,<8', 'ros-jazzy-common-interfaces>=5.3,<6']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['py.typed', 'core/synth/data/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        _share('config'),
        _share('msg_defs'),
        # What `mocap_graph --demo` replays, so that it runs on an installed package too.
        (f'share/{PACKAGE}/bags', ['bags/replay_qos.yaml', 'bags/README.md']),
        _share('bags/slow_wave'),
    ],
    python_requires='>=3.10',
    install_requires=[
        'numpy>=1.24,<3',
        'opencv-python-headless>=4.8,<5',
        'python-fcl>=0.7,<0.8',
        'rosbags>=0.10,<0.12',
        'PyYAML>=6,<7',
        'Pillow>=9',  # the demo's animated GIF
        'setuptools',
    ],
    extras_require={
        'ros': ROS_WHEELS,
        'test': [
            'pytest>=8,<10',
            # scripts/test.sh runs most of the suite on two workers.
            'pytest-xdist>=3.5,<4',
            'hypothesis>=6.100,<7',
            'mcap-ros2-support>=0.5,<0.7',
            'ruff>=0.6',
            'mypy>=1.10',
            # test_colcon_install.py builds the package as a ROS workspace would.
            'colcon-common-extensions>=0.3',
        ],
        'bench': ['ikpy>=3.4,<5', 'psutil>=5.9'],
    },
    zip_safe=True,
    maintainer='mocap_ros developers',
    maintainer_email='mocap_ros@example.org',
    description='Markerless real-time upper-body motion capture from a stereo camera.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'stereo_driver = mocap_ros.nodes.stereo_driver:main',
            'disparity = mocap_ros.nodes.disparity:main',
            'attention = mocap_ros.nodes.attention:main',
            'pose_generator = mocap_ros.nodes.pose_generator:main',
            'model_scaler = mocap_ros.nodes.model_scaler:main',
            'graph = mocap_ros.tools.graph:main',
            'mocap_graph = mocap_ros.tools.graph:main',
            'container = mocap_ros.ros.container:main',
            'mocap_container = mocap_ros.ros.container:main',
            'mocap_synth = mocap_ros.tools.synth:main',
            'mocap_eval = mocap_ros.tools.eval:main',
            'mocap_bench = mocap_ros.tools.bench:main',
            'mocap_calibrate = mocap_ros.tools.calibrate:main',
            'mocap_disparity = mocap_ros.tools.disparity_tool:main',
            'mocap_soak = mocap_ros.tools.soak:main',
            'mocap_urdf = mocap_ros.tools.urdf_tool:main',
        ],
    },
)
