"""URDF of the upper-body model, generated from the same :class:`BodyModel` the solver uses.

Each arm is the chain ``p_shoulder -> r_shoulder -> y_shoulder -> elbow`` (the paper's
``wR = Rx(theta1) Ry(theta2) Rz(theta3)``, then the elbow about ``-x`` at ``l1`` along ``z``),
rooted at the shoulder frame ``w`` (``R_BODY_SHOULDER``) and ending in the fixed ``<s>_hand``
link at ``l2`` along the forearm: the hand centre the tracker measures. Two massless links carry
the intermediate shoulder rotations.

The right arm uses the same shoulder frame at the mirrored shoulder position with its roll and
yaw axes negated: reflecting the left arm through the sagittal plane is conjugation by a flip of
``x_w``, which keeps rotations about ``x`` and negates those about ``y`` and ``z``. So the right
joints take the same canonical angles, and the same limit intervals, as the left.

Geometry: boxes for hips, torso and head, cylinders for the arm segments (approximating the
collision meshes); no inertials (the model is kinematic only).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    R_BODY_SHOULDER,
    BodyDimensions,
    BodyModel,
    Box,
    JointLimits,
    Side,
)

FloatArray = npt.NDArray[np.float64]

#: Link names of the generated URDF that other code may rely on.
ROOT_LINK = 'body'
HAND_LINKS: dict[Side, str] = {'left': 'l_hand', 'right': 'r_hand'}

#: Joint axes per side, in the order p, r, y, elbow (see the module docstring).
_AXES: dict[Side, tuple[tuple[float, float, float], ...]] = {
    'left': ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (-1.0, 0.0, 0.0)),
    'right': ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0)),
}

#: Canonical angle index (theta1..theta4 -> 0..3) of each arm joint, in chain order.
_CHAIN: tuple[tuple[str, int], ...] = (
    ('p_shoulder', 0),
    ('r_shoulder', 1),
    ('y_shoulder', 2),
    ('elbow', 3),
)

# Nominal actuation figures a URDF revolute joint must carry; a person is not a robot.
_EFFORT = 100.0
_VELOCITY = 10.0


def rpy_from_matrix(rotation: FloatArray) -> tuple[float, float, float]:
    """URDF ``rpy`` (``R = Rz(yaw) Ry(pitch) Rx(roll)``) of a rotation matrix."""
    r = np.asarray(rotation, dtype=np.float64)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        roll = float(np.arctan2(r[2, 1], r[2, 2]))
        yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = float(np.arctan2(-r[0, 1], r[1, 1]))
    return roll, pitch, yaw


def _fmt(values: FloatArray | tuple[float, ...] | list[float]) -> str:
    return ' '.join(f'{float(v):.17g}' for v in values)


def _origin(xyz: FloatArray | tuple[float, ...], rpy: tuple[float, ...] = (0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'


def _box_geometry(box: Box, frame_origin: FloatArray, name: str) -> str:
    geometry = f'<geometry><box size="{_fmt(box.size)}"/></geometry>'
    origin = _origin(box.center - frame_origin)
    return (
        f'    <visual name={quoteattr(name)}>{origin}{geometry}</visual>\n'
        f'    <collision name={quoteattr(name)}>{origin}{geometry}</collision>\n'
    )


def _cylinder_geometry(start: float, end: float, radius: float, name: str) -> str:
    geometry = (
        f'<geometry><cylinder radius="{radius:.9g}" length="{max(end - start, 1e-6):.9g}"/>'
        '</geometry>'
    )
    origin = _origin((0.0, 0.0, 0.5 * (start + end)))
    return (
        f'    <visual name={quoteattr(name)}>{origin}{geometry}</visual>\n'
        f'    <collision name={quoteattr(name)}>{origin}{geometry}</collision>\n'
    )


def _link(name: str, body: str = '') -> str:
    if not body:
        return f'  <link name={quoteattr(name)}/>\n'
    return f'  <link name={quoteattr(name)}>\n{body}  </link>\n'


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    origin: str,
    axis: tuple[float, float, float] | None = None,
    limits: tuple[float, float] | None = None,
) -> str:
    lines = [
        f'  <joint name={quoteattr(name)} type="{kind}">',
        f'    <parent link={quoteattr(parent)}/>',
        f'    <child link={quoteattr(child)}/>',
        f'    {origin}',
    ]
    if axis is not None:
        lines.append(f'    <axis xyz="{_fmt(axis)}"/>')
    if limits is not None:
        lines.append(
            f'    <limit lower="{limits[0]:.9g}" upper="{limits[1]:.9g}" '
            f'effort="{_EFFORT:g}" velocity="{_VELOCITY:g}"/>'
        )
    lines.append('  </joint>\n')
    return '\n'.join(lines)


def _arm(dimensions: BodyDimensions, limits: JointLimits, side: Side) -> str:
    s = side[0]
    shoulder_rpy = rpy_from_matrix(R_BODY_SHOULDER)
    links = [
        f'{s}_shoulder_pitch_link',
        f'{s}_shoulder_roll_link',
        f'{s}_upper_arm',
        f'{s}_forearm',
    ]
    origins = [
        _origin(dimensions.shoulder_position(side), shoulder_rpy),
        _origin((0.0, 0.0, 0.0)),
        _origin((0.0, 0.0, 0.0)),
        _origin((0.0, 0.0, dimensions.upper_arm_length)),
    ]
    out = [
        _link(links[0]),
        _link(links[1]),
        _link(
            links[2],
            _cylinder_geometry(
                dimensions.upper_arm_mesh_start,
                dimensions.upper_arm_length,
                dimensions.upper_arm_radius,
                f'{s}_upper_arm',
            ),
        ),
        _link(
            links[3],
            _cylinder_geometry(
                0.0, dimensions.forearm_length, dimensions.forearm_radius, f'{s}_forearm'
            ),
        ),
        _link(HAND_LINKS[side]),
    ]
    parent = 'torso'
    chain = zip(_CHAIN, links, origins, _AXES[side], strict=True)
    for (suffix, angle), child, origin, axis in chain:
        bounds = (float(limits.lower[angle]), float(limits.upper[angle]))
        out.append(_joint(f'{s}_{suffix}', 'revolute', parent, child, origin, axis, bounds))
        parent = child
    out.append(
        _joint(
            f'{s}_hand_fixed',
            'fixed',
            parent,
            HAND_LINKS[side],
            _origin((0.0, 0.0, dimensions.forearm_length)),
        )
    )
    return ''.join(out)


def urdf_from_dimensions(
    dimensions: BodyDimensions, limits: JointLimits, robot_name: str = 'upper_body'
) -> str:
    """URDF text of the model with these (already scaled) dimensions and limits.

    Args:
        dimensions: body dimensions, in metres.
        limits: canonical joint limits (shared by both arms).
        robot_name: the ``<robot name>``.

    Returns:
        The URDF document.

    """
    origin = np.zeros(3)
    head = dimensions.head_center
    parts = [
        '<?xml version="1.0"?>\n',
        f'<robot name={quoteattr(robot_name)}>\n',
        _link(ROOT_LINK, _box_geometry(dimensions.hips_box, origin, 'hips')),
        _link('torso', _box_geometry(dimensions.torso_box, origin, 'torso')),
        _link('head', _box_geometry(dimensions.head_box, head, 'head')),
        _joint('torso_fixed', 'fixed', ROOT_LINK, 'torso', _origin(origin)),
        _joint('head_fixed', 'fixed', 'torso', 'head', _origin(head)),
        _arm(dimensions, limits, 'left'),
        _arm(dimensions, limits, 'right'),
        '</robot>\n',
    ]
    return ''.join(parts)


def urdf_from_model(model: BodyModel, ratio: float = 1.0, robot_name: str = 'upper_body') -> str:
    """URDF of ``model`` scaled to ``ratio`` times the model height.

    Raises:
        ValueError: ``ratio`` is not a positive finite number.

    """
    scaled = model.scaled(ratio) if ratio != 1.0 else model
    return urdf_from_dimensions(scaled.dimensions, scaled.limits, robot_name)
