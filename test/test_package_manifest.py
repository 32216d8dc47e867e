"""package.xml and setup.py ask for the same run-time dependencies (rosdep keys and pip names)."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

#: pip distribution -> rosdep key of the same library.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'opencv-python-headless': 'python3-opencv',
    'python-fcl': 'python3-fcl',
    'rosbags': 'python3-rosbags',
    'PyYAML': 'python3-yaml',
    'Pillow': 'python3-pil',
    'setuptools': 'ament_python',  # the build tool brings it
}


def install_requires() -> list[str]:
    tree = ast.parse((REPO / 'setup.py').read_text(encoding='utf-8'))
    call = next(node for node in ast.walk(tree) if isinstance(node, ast.Call)
                and getattr(node.func, 'id', '') == 'setup')
    value = next(k.value for k in call.keywords if k.arg == 'install_requires')
    return [re.split(r'[<>=!~ ]', ast.literal_eval(item))[0] for item in value.elts]


def test_every_pip_requirement_has_its_rosdep_key_in_package_xml() -> None:
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    declared = {e.text for tag in ('exec_depend', 'depend', 'buildtool_depend')
                for e in root.iter(tag)}
    requirements = install_requires()
    assert requirements, 'no install_requires found in setup.py'
    unmapped = [name for name in requirements if name not in ROSDEP_KEYS]
    assert not unmapped, f'add the rosdep key of {unmapped} to ROSDEP_KEYS and package.xml'
    missing = [ROSDEP_KEYS[name] for name in requirements if ROSDEP_KEYS[name] not in declared]
    assert not missing, f'package.xml lacks {missing}'
    assert root.findtext('name') == 'mocap_ros'
    assert root.find('export/build_type').text == 'ament_python'  # type: ignore[union-attr]
