"""BVH motion-capture files: hierarchy, motion frames and forward kinematics.

A BVH file describes a skeleton (joints with an ``OFFSET`` from their parent and a list of
``CHANNELS``) and a table of channel values, one row per frame. Rotation channels are Euler
angles in degrees applied in the order they are listed: ``Zrotation Xrotation Yrotation``
means ``R = Rz @ Rx @ Ry``, which maps the joint's local vectors into its parent's frame.

Two dialects of the CMU database are known to work: the MotionBuilder (cgspeed) skeleton
(``RightArm/RightForeArm/RightHand/Head``, ``Zrot Yrot Xrot``, units of about 0.0564 m) and the
DAZ skeleton (``rShldr/rForeArm/rHand/head``, ``Zrot Xrot Yrot``, centimetres). Joint roles
(head, shoulders, elbows, wrists, finger base) are looked up by name patterns and, along the
arms, by the hierarchy, so both read the same way, as do the names of Mixamo, 3ds Max Biped,
Unreal, Unity, Xsens, Daz Genesis, VRoid, Character Creator, Kinect, SMPL and Rigify's arms
(Rigify names its head ``spine.006``, which is not recognised). A joint's name is the rest of its
``ROOT``/``JOINT`` line, so Biped's ``Bip01 L UpperArm`` keeps its spaces. Every malformed file
raises :class:`ValueError` with a message naming the problem.
"""

from __future__ import annotations

import codecs
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

_AXES = {'X': 0, 'Y': 1, 'Z': 2}
_CHANNEL_RE = re.compile(r'^([XYZ])(position|rotation)$', re.IGNORECASE)

#: Metres per file unit that BVH exporters use: metres, centimetres, inches, millimetres and
#: the CMU/cgspeed unit (1/0.45 inch).
UNIT_CANDIDATES_M: tuple[float, ...] = (1.0, 0.01, 0.0254, 0.001, 0.0254 / 0.45)

#: Head-joint (top of the neck) height over stature of an adult, for the unit guess only.
_HEAD_JOINT_OVER_STATURE = 0.87
#: Shoulder-to-wrist length (upper arm plus forearm) over stature of an adult: the unit guess
#: of a skeleton without legs, whose lowest joint says nothing about the stature.
_ARM_OVER_STATURE = 0.33
#: A skeleton has legs when a joint outside the arms lies this far below the hips, in units of
#: the head's height above the hips (about 1.3-2.2 with legs, at most 0 without).
_LEGS_BELOW_HIPS = 0.5

#: Longest ``Frame Time`` accepted, seconds: no motion capture records slower than 1 Hz, and a
#: larger value is usually the frame rate written where seconds per frame belong.
MAX_FRAME_TIME_S = 1.0
#: Shortest ``Frame Time`` accepted, seconds (10 kHz, beyond any motion capture system).
MIN_FRAME_TIME_S = 1e-4

#: Name patterns of each joint role after normalisation (see :func:`_normalise`), tried in
#: order: CMU's two dialects (cgspeed, Daz), Mixamo, 3ds Max Biped (``Bip01 L UpperArm``),
#: Unreal (``upperarm_l``), Blender's Rigify arms (``upper_arm.L``), Unity and Xsens
#: (``LeftUpperArm``), Daz Genesis 3 and 8 (``lShldrBend``), VRoid (``J_Bip_L_UpperArm``),
#: Character Creator (``CC_Base_L_Upperarm``), Kinect (``ShoulderLeft``, ``ElbowLeft``,
#: ``WristLeft``), side suffixes (``Shoulder_L``, ``Arm_L``, ``Elbow_L``, ``Wrist_L``) and
#: skeletons whose ``LeftShoulder`` is the upper arm (below a ``LeftCollar``). cgspeed's and
#: Mixamo's ``LeftShoulder`` is the clavicle above ``LeftArm``: the chain
#: (:data:`_CHAIN_BELOW`) passes it over.
_ROLE_PATTERNS: dict[str, tuple[str, ...]] = {
    'hips': ('hips', 'hip', 'pelvis', 'chips', 'root'),
    'head': ('head', 'chead'),
    'left_shoulder': ('leftarm', 'lshldr', 'leftuparm', 'lshoulder', 'lupperarm', 'upperarml',
                      'leftupperarm', 'lshldrbend', 'leftshoulder', 'shoulderl', 'shoulderleft',
                      'arml', 'upperarmleft'),
    'right_shoulder': ('rightarm', 'rshldr', 'rightuparm', 'rshoulder', 'rupperarm',
                       'upperarmr', 'rightupperarm', 'rshldrbend', 'rightshoulder', 'shoulderr',
                       'shoulderright', 'armr', 'upperarmright'),
    'left_elbow': ('leftforearm', 'lforearm', 'leftlowarm', 'lelbow', 'leftelbow', 'lowerarml',
                   'forearml', 'leftlowerarm', 'llowerarm', 'lforearmbend', 'elbowl',
                   'elbowleft', 'forearmleft', 'lowerarmleft'),
    'right_elbow': ('rightforearm', 'rforearm', 'rightlowarm', 'relbow', 'rightelbow',
                    'lowerarmr', 'forearmr', 'rightlowerarm', 'rlowerarm', 'rforearmbend',
                    'elbowr', 'elbowright', 'forearmright', 'lowerarmright'),
    'left_wrist': ('lefthand', 'lhand', 'lwrist', 'leftwrist', 'handl', 'wristl', 'wristleft',
                   'handleft'),
    'right_wrist': ('righthand', 'rhand', 'rwrist', 'rightwrist', 'handr', 'wristr',
                    'wristright', 'handright'),
    # Base of the middle finger (the hand's far end); cgspeed's FingerBase sits on the wrist.
    'left_finger_base': ('lmid1', 'lefthandmiddle1', 'leftmiddle1', 'leftfingerbase', 'lfinger2',
                         'middle01l', 'fmiddle01l', 'lmiddle1'),
    'right_finger_base': ('rmid1', 'righthandmiddle1', 'rightmiddle1', 'rightfingerbase',
                          'rfinger2', 'middle01r', 'fmiddle01r', 'rmiddle1'),
}

#: The arm joint each arm role lies above: of the joints named for a role, the one nearest
#: above this one plays it (a clavicle named ``LeftShoulder`` sits above ``LeftArm``).
_CHAIN_BELOW: dict[str, str] = {
    'left_shoulder': 'left_elbow',
    'right_shoulder': 'right_elbow',
    'left_elbow': 'left_wrist',
    'right_elbow': 'right_wrist',
}

#: Of several joints named for a wrist, the one below a joint named for this role plays it.
_CHAIN_ABOVE: dict[str, str] = {'left_wrist': 'left_elbow', 'right_wrist': 'right_elbow'}

# 3ds Max Biped names every bone after its biped ("Bip01 L UpperArm").
_BIPED_PREFIX = re.compile(r'^bip0*1')
# Blender re-exports Mixamo's "mixamorig:" namespace as "mixamorig_" (or "mixamorig1_" for a
# second character); Rigify's deform bones are "DEF-upper_arm.L", Character Creator's
# "CC_Base_L_Upperarm", VRoid's "J_Bip_L_UpperArm" (and "J_Bip_C_Head" in the centre).
_EXPORTER_PREFIX = re.compile(r'^(?:mixamorig\d*[_:]?|DEF[-_.]|CC_Base_|J_Bip_)', re.IGNORECASE)

#: Roles :meth:`BvhClip.role` resolves.
ROLES: tuple[str, ...] = tuple(_ROLE_PATTERNS)


@dataclass(frozen=True)
class BvhJoint:
    """One joint (or ``End Site``) of the hierarchy.

    Attributes:
        name: joint name; an end site is named ``<parent>_end``.
        parent: index of the parent joint, -1 for the root.
        offset: offset from the parent joint in file units, in the parent's frame.
        channels: channel names in file order, e.g. ``('Zrotation', 'Xrotation', 'Yrotation')``.
        channel_start: column of the first channel in the motion table.
        end_site: whether this is an ``End Site`` (no channels).

    """

    name: str
    parent: int
    offset: FloatArray
    channels: tuple[str, ...]
    channel_start: int
    end_site: bool = False


def _normalise(name: str) -> str:
    """Lower case, without separators (``_ .-``) or prefixes.

    The prefixes dropped are a ``namespace:``, Blender's ``mixamorig_``, Rigify's ``DEF-``,
    Character Creator's ``CC_Base_``, VRoid's ``J_Bip_`` and Biped's ``Bip01``.
    """
    plain = _EXPORTER_PREFIX.sub('', name.split(':')[-1])
    return _BIPED_PREFIX.sub('', re.sub(r'[_.\s-]', '', plain).lower())


class BvhClip:
    """A parsed BVH clip: skeleton, motion table and forward kinematics.

    Attributes:
        joints: the hierarchy in file order (parents before children), end sites included.
        frame_time: seconds per frame, from ``Frame Time`` or the loader's override.
        motion: ``(F, C)`` channel values in file units and degrees.

    """

    def __init__(
        self, joints: tuple[BvhJoint, ...], frame_time: float, motion: FloatArray
    ) -> None:
        self.joints = joints
        self.frame_time = frame_time
        self.motion = motion
        self._index = {joint.name: k for k, joint in enumerate(joints)}

    @property
    def joint_names(self) -> list[str]:
        """Names of every joint in file order (end sites as ``<parent>_end``)."""
        return [joint.name for joint in self.joints]

    @property
    def frame_count(self) -> int:
        """Number of motion frames."""
        return int(self.motion.shape[0])

    def index(self, name: str) -> int:
        """Return the index of the joint called ``name``.

        Raises:
            KeyError: no joint has that name.

        """
        return self._index[name]

    def role(self, name: str) -> int:
        """Return the index of the joint playing role ``name`` (see :data:`ROLES`).

        A joint is found by its name (:data:`_ROLE_PATTERNS`) and, along an arm, by the chain:
        the shoulder is the named one nearest above the elbow, the elbow the one nearest above
        the wrist. So a clavicle named like a shoulder (cgspeed's and Mixamo's
        ``LeftShoulder`` above ``LeftArm``) is passed over. Without a named hips joint the
        root plays the hips.

        Raises:
            ValueError: unknown role, the skeleton has no joint matching it, or no joint so
                named lies above the arm's next joint.

        """
        patterns = _ROLE_PATTERNS.get(name)
        if patterns is None:
            raise ValueError(f'unknown joint role {name!r}; known roles: {", ".join(ROLES)}')
        found = self._named(patterns)
        below = _CHAIN_BELOW.get(name)
        if found and below is not None and self._named(_ROLE_PATTERNS[below]):
            child = self.role(below)
            ancestors = self._ancestors(child)
            for k in ancestors:  # nearest first
                if k in found:
                    return k
            names = ', '.join(self.joints[k].name for k in found)
            raise ValueError(
                f'no joint named for the role {name!r} ({names}) lies above the joint '
                f'{self.joints[child].name!r} playing {below!r} in the hierarchy')
        above = _CHAIN_ABOVE.get(name)
        if len(found) > 1 and above is not None:
            # A wrist hangs from an elbow: a prop named like a hand, elsewhere, does not. Of
            # a wrist and a hand below it (SMPL's Left_wrist, Left_hand), the wrist is the one
            # nearest the elbow.
            elbows = set(self._named(_ROLE_PATTERNS[above]))
            steps = {k: next((n for n, a in enumerate(self._ancestors(k)) if a in elbows), None)
                     for k in found}
            in_arm = sorted((k for k in found if steps[k] is not None),
                            key=lambda k: steps[k] or 0)
            found = in_arm or found
        if found:
            return found[0]
        if name == 'hips':
            return next(k for k, joint in enumerate(self.joints) if joint.parent < 0)
        joints = ', '.join(joint.name for joint in self.joints if not joint.end_site)
        raise ValueError(f'no joint of the skeleton plays the role {name!r} (named one of '
                         f'{", ".join(patterns)} once lower-cased without separators); its '
                         f'joints: {joints}')

    def _named(self, patterns: tuple[str, ...]) -> list[int]:
        """Joints (no end sites) named by one of ``patterns``, in the patterns' order."""
        normalised = [
            (_normalise(joint.name), k)
            for k, joint in enumerate(self.joints)
            if not joint.end_site
        ]
        return [k for pattern in patterns for joint_name, k in normalised
                if joint_name == pattern]

    def _ancestors(self, index: int) -> list[int]:
        """Joints above ``index``, its parent first."""
        out = []
        parent = self.joints[index].parent
        while parent >= 0:
            out.append(parent)
            parent = self.joints[parent].parent
        return out

    def has_role(self, name: str) -> bool:
        """Return whether :meth:`role` resolves ``name``."""
        try:
            self.role(name)
        except ValueError:
            return False
        return True

    def rest_positions(self) -> FloatArray:
        """``(J, 3)`` joint positions with every channel at zero, in file units."""
        positions = np.zeros((len(self.joints), 3))
        for k, joint in enumerate(self.joints):
            if joint.parent >= 0:
                positions[k] = positions[joint.parent] + joint.offset
            else:
                positions[k] = joint.offset
        return positions

    def unit_scale(self) -> float:
        """Guess metres per file unit from the rest skeleton's size.

        The stature is estimated from the head's height above the lowest joint, measured along
        the rest skeleton's own hips-to-head direction, so a file written Z-up (or with its
        rest pose along any axis) gives the same guess; the head joint sits at about 0.87 of
        the stature. A skeleton without legs (no joint outside the arms well below the hips)
        is measured by its arms instead: shoulder to wrist is about 0.33 of the stature. Of the
        usual units (:data:`UNIT_CANDIDATES_M`) the one giving a stature closest to 1.70 m (in
        ratio) wins.

        Raises:
            ValueError: the skeleton has no head or no vertical extent.

        """
        rest = self.rest_positions()
        head, hips = self.role('head'), self.role('hips')
        up = rest[head] - rest[hips]
        length = float(np.linalg.norm(up))
        if not np.isfinite(length) or length <= 0.0:
            raise ValueError('cannot guess the BVH unit: the head is not above the hips')
        heights = rest @ (up / length)
        extent = heights[head] - float(np.min(heights))
        if not np.isfinite(extent) or extent <= 0.0:
            raise ValueError('cannot guess the BVH unit: the head is not above the lowest joint')
        stature_units = extent / _HEAD_JOINT_OVER_STATURE
        arm = self._rest_arm_length(rest)
        if arm is not None:
            trunk = np.ones(len(self.joints), dtype=bool)
            for side in ('left', 'right'):
                trunk[self._subtree(self.role(f'{side}_shoulder'))] = False
            lowest = float(np.min(heights[trunk])) - heights[hips]
            # Head over the lowest joint is the stature only down to the feet: an upper body
            # alone would read as a child-sized subject (centimetres taken for inches).
            if lowest > -_LEGS_BELOW_HIPS * length:
                stature_units = arm / _ARM_OVER_STATURE
        errors = [abs(np.log(stature_units * unit / 1.70)) for unit in UNIT_CANDIDATES_M]
        return UNIT_CANDIDATES_M[int(np.argmin(errors))]

    def _rest_arm_length(self, rest: FloatArray) -> float | None:
        """Mean shoulder-to-wrist length of the rest skeleton, None without both whole arms."""
        lengths = []
        for side in ('left', 'right'):
            roles = (f'{side}_shoulder', f'{side}_elbow', f'{side}_wrist')
            if not all(self.has_role(role) for role in roles):
                return None
            shoulder, elbow, wrist = (rest[self.role(role)] for role in roles)
            lengths.append(np.linalg.norm(elbow - shoulder) + np.linalg.norm(wrist - elbow))
        arm = float(np.mean(lengths))
        return arm if np.isfinite(arm) and arm > 0.0 else None

    def _subtree(self, root: int) -> list[int]:
        """Indices of joint ``root`` and all its descendants."""
        inside = {root}
        for k, joint in enumerate(self.joints):
            if joint.parent in inside:
                inside.add(k)
        return sorted(inside)

    def world_transforms(self) -> tuple[FloatArray, FloatArray]:
        """Forward kinematics in file units and axes.

        Returns:
            ``(rotations (F, J, 3, 3), positions (F, J, 3))``: each joint's orientation and
            position in the file's world frame.

        """
        frames = self.frame_count
        count = len(self.joints)
        rotations = np.empty((frames, count, 3, 3))
        positions = np.empty((frames, count, 3))
        for k, joint in enumerate(self.joints):
            local_rotation = np.broadcast_to(np.eye(3), (frames, 3, 3)).copy()
            translation = np.zeros((frames, 3))
            for c, channel in enumerate(joint.channels):
                values = self.motion[:, joint.channel_start + c]
                axis = _AXES[channel[0].upper()]
                if channel[1:].lower() == 'position':
                    translation[:, axis] = values
                else:
                    local_rotation = local_rotation @ _axis_rotations(axis, np.radians(values))
            local_position = joint.offset + translation
            if joint.parent < 0:
                rotations[:, k] = local_rotation
                positions[:, k] = local_position
            else:
                parent_rotation = rotations[:, joint.parent]
                rotations[:, k] = parent_rotation @ local_rotation
                positions[:, k] = positions[:, joint.parent] + np.einsum(
                    'fij,fj->fi', parent_rotation, local_position
                )
        return rotations, positions

    def positions(self, scale: float | None = None, z_up: bool = False) -> FloatArray:
        """World positions of every joint per frame, ``(F, J, 3)``, in metres.

        Args:
            scale: metres per file unit; None uses :meth:`unit_scale`.
            z_up: rotate to z up, with the subject of the first frame facing +x and its left
                at +y, whatever the file's axes (see :meth:`z_up_rotation`); for CMU's Y-up
                files facing +Z that is ``(X, Y, Z) -> (Z, X, Y)``.

        Returns:
            Joint positions, end sites included, in :attr:`joint_names` order.

        """
        world = self.world_transforms()[1]
        metres = world * (self.unit_scale() if scale is None else scale)
        if z_up:
            metres = metres @ self.z_up_rotation(world).T
        return np.ascontiguousarray(metres)

    def z_up_rotation(self, world: FloatArray | None = None) -> FloatArray:
        """Rotation from the file's axes to z up, x forward, y left (right-handed).

        Up is the file axis nearest the subject's hips-to-head direction, averaged over the
        frames; left the one nearest its right-to-left shoulder direction in the first frame.
        So a Z-up file, one facing -Z, and one that stands a Y-up rig up by a turn of its
        root (as exporters write Z-up) read the same as CMU's Y-up files facing +Z. Axes are
        snapped rather than taken exactly so that a subject leaning a little does not tilt the
        whole clip. Where the frames give no direction, the rest skeleton's is taken; a
        skeleton without a head, hips or shoulders gets CMU's convention.

        Args:
            world: the clip's joint positions in file axes, ``(F, J, 3)``
                (:meth:`world_transforms`); None computes them.

        """
        cmu = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        try:
            head, hips, left, right = (self.role(name) for name in (
                'head', 'hips', 'left_shoulder', 'right_shoulder'))
        except ValueError:
            return cmu
        if world is None:
            world = self.world_transforms()[1]
        rest = self.rest_positions()
        for up, across in (
                (_mean_direction(world[:, head] - world[:, hips]),
                 world[0, left] - world[0, right]),
                (rest[head] - rest[hips], rest[left] - rest[right])):
            rotation = _snapped_axes(up, across)
            if rotation is not None:
                return rotation
        return cmu


def _mean_direction(vectors: FloatArray) -> FloatArray:
    """Mean of the unit directions of the finite, non-zero ``(N, 3)`` vectors.

    Zeros if there are none, or if they disagree so much that the mean is shorter than a half:
    a subject tumbling through the clip has no direction of its own.
    """
    lengths = np.linalg.norm(vectors, axis=1)
    usable = np.isfinite(lengths) & (lengths > 0.0)
    if not usable.any():
        return np.zeros(3)
    mean = np.mean(vectors[usable] / lengths[usable, None], axis=0)
    return np.asarray(mean if np.linalg.norm(mean) >= 0.5 else np.zeros(3))


def _snapped_axes(up: FloatArray, left: FloatArray) -> FloatArray | None:
    """Rows forward, left, up: the file axes nearest ``up`` and ``left`` (None if undefined)."""
    if not (np.all(np.isfinite(up)) and np.all(np.isfinite(left))) or not up.any():
        return None
    up_axis = _nearest_axis(up)
    across = left - (left @ up_axis) * up_axis
    if not np.linalg.norm(across) > 1e-9 * np.linalg.norm(left):
        return None
    left_axis = _nearest_axis(across)
    return np.vstack([np.cross(left_axis, up_axis), left_axis, up_axis])


def _nearest_axis(vector: FloatArray) -> FloatArray:
    """The signed unit axis closest in direction to ``vector``."""
    axis = np.zeros(3)
    largest = int(np.argmax(np.abs(vector)))
    axis[largest] = np.sign(vector[largest])
    return axis


def _axis_rotations(axis: int, angles: FloatArray) -> FloatArray:
    """``(F, 3, 3)`` rotations about ``axis`` by ``angles`` radians."""
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((angles.shape[0], 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[:, axis, axis] = 1.0
    out[:, i, i] = c
    out[:, j, j] = c
    out[:, i, j] = -s
    out[:, j, i] = s
    return out


class _Tokens:
    """Whitespace tokens of the hierarchy with a cursor and line numbers for messages."""

    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        # (token, line number, start column, end column)
        self.items: list[tuple[str, int, int, int]] = [
            (match.group(), number, match.start(), match.end())
            for number, line in enumerate(self.lines, start=1)
            for match in re.finditer(r'\S+', line)
        ]
        self.pos = 0
        self.source = source

    def error(self, message: str) -> ValueError:
        line = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 0
        return ValueError(f'{self.source}: line {line}: {message}')

    def next(self, what: str) -> str:
        if self.pos >= len(self.items):
            raise ValueError(f'{self.source}: unexpected end of file, expected {what}')
        token = self.items[self.pos][0]
        self.pos += 1
        return token

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    def rest_of_line(self, what: str) -> str:
        """The text after the last token on its line (stripped), e.g. ``Bip01 L UpperArm``.

        A ``{`` ending the line stays a token of its own.
        """
        _, number, _, start = self.items[self.pos - 1]
        end = self.pos
        while end < len(self.items) and self.items[end][1] == number:
            end += 1
        if end > self.pos and self.items[end - 1][0] == '{':
            end -= 1
        if end == self.pos:
            raise self.error(f'expected {what} on the same line')
        text = self.lines[number - 1][start : self.items[end - 1][3]].strip()
        self.pos = end
        return text

    def expect(self, word: str) -> None:
        token = self.next(repr(word))
        if token.upper() != word.upper():
            self.pos -= 1
            raise self.error(f'expected {word!r}, found {token!r}')

    def number(self, what: str) -> float:
        token = self.next(what)
        try:
            value = float(token)
        except ValueError:
            self.pos -= 1
            raise self.error(f'expected a number for {what}, found {token!r}') from None
        if not np.isfinite(value):
            self.pos -= 1
            raise self.error(f'{what} is not finite: {token!r}')
        return value

    def integer(self, what: str) -> int:
        token = self.next(what)
        try:
            return int(token)
        except ValueError:
            self.pos -= 1
            raise self.error(f'expected an integer for {what}, found {token!r}') from None


def _parse_joint(
    tokens: _Tokens, name: str, parent: int, joints: list[BvhJoint], channel_count: list[int]
) -> None:
    tokens.expect('{')
    tokens.expect('OFFSET')
    offset = np.array([tokens.number(f'OFFSET of {name}') for _ in range(3)])
    channels: tuple[str, ...] = ()
    if (tokens.peek() or '').upper() == 'CHANNELS':
        tokens.next('CHANNELS')
        count = tokens.integer(f'channel count of {name}')
        if not 0 <= count <= 6:
            raise tokens.error(f'joint {name}: channel count {count} is not between 0 and 6')
        names = []
        for _ in range(count):
            channel = tokens.next(f'channel name of {name}')
            if not _CHANNEL_RE.match(channel):
                tokens.pos -= 1
                raise tokens.error(
                    f'joint {name}: {channel!r} is not a channel name (declared {count} channels)'
                )
            names.append(channel)
        if len({c.lower() for c in names}) != len(names):
            raise tokens.error(f'joint {name}: repeated channel in {names}')
        channels = tuple(names)
    index = len(joints)
    joints.append(BvhJoint(name, parent, offset, channels, channel_count[0]))
    channel_count[0] += len(channels)
    while True:
        token = tokens.next(f'JOINT, End Site or closing brace of {name}')
        keyword = token.upper()
        if keyword == '}':
            return
        if keyword == 'JOINT':
            _parse_joint(tokens, tokens.rest_of_line('a joint name'), index, joints,
                         channel_count)
        elif keyword == 'END':
            tokens.expect('Site')
            tokens.expect('{')
            tokens.expect('OFFSET')
            end = np.array([tokens.number(f'End Site OFFSET of {name}') for _ in range(3)])
            tokens.expect('}')
            joints.append(BvhJoint(f'{name}_end', index, end, (), channel_count[0], True))
        else:
            tokens.pos -= 1
            raise tokens.error(f'unexpected {token!r} in joint {name}')


def parse_bvh(text: str, source: str = '<bvh>', frame_time: float | None = None) -> BvhClip:
    """Parse the text of a BVH file.

    Args:
        text: file contents.
        source: name used in error messages.
        frame_time: seconds per frame overriding the file's ``Frame Time``, which is then
            not checked (the user knows the rate of a file that gets it wrong).

    Raises:
        ValueError: the file is malformed (the message names the line and the problem), or
            its ``Frame Time`` is not within :data:`MIN_FRAME_TIME_S`..:data:`MAX_FRAME_TIME_S`
            (without an override).

    """
    # Windows editors start the file with a byte order mark and may end it with a DOS
    # end-of-file (Ctrl-Z) character; classic Mac OS ended lines with a carriage return alone.
    text = text.removeprefix('\ufeff').replace('\r\n', '\n').replace('\r', '\n')
    text = re.sub(r'[\s\x1a]+\Z', '\n', text)
    head, motion_text = _split_motion(text, source)
    tokens = _Tokens(head, source)
    tokens.expect('HIERARCHY')
    tokens.expect('ROOT')
    joints: list[BvhJoint] = []
    channel_count = [0]
    _parse_joint(tokens, tokens.rest_of_line('the root name'), -1, joints, channel_count)
    if tokens.peek() is not None:
        raise tokens.error(f'unexpected {tokens.peek()!r} after the hierarchy (one ROOT only)')
    frame_time, motion = _parse_motion(motion_text, source, channel_count[0], frame_time)
    names = [joint.name for joint in joints]
    if len(set(names)) != len(names):
        raise ValueError(f'{source}: joint names are not unique')
    return BvhClip(tuple(joints), frame_time, motion)


def _split_motion(text: str, source: str) -> tuple[str, str]:
    match = re.search(r'^\s*MOTION\s*$', text, flags=re.M | re.I)
    if match is None:
        raise ValueError(f'{source}: no MOTION section')
    return text[: match.start()], text[match.end() :]


def _parse_motion(
    text: str, source: str, channels: int, override: float | None
) -> tuple[float, FloatArray]:
    match = re.match(
        r'\s*Frames:\s*(\S+)\s*\n\s*Frame\s+Time:\s*(\S+)\s*(?:\n|$)', text, flags=re.I
    )
    if match is None:
        raise ValueError(f'{source}: MOTION must start with "Frames: <n>" and "Frame Time: <s>"')
    try:
        frames = int(match.group(1))
        frame_time = float(match.group(2)) if override is None else float(override)
    except ValueError:
        raise ValueError(
            f'{source}: bad frame count {match.group(1)!r} or frame time {match.group(2)!r}'
        ) from None
    if frames < 1:
        raise ValueError(f'{source}: frame count {frames} is not positive')
    if not np.isfinite(frame_time) or frame_time <= 0.0:
        what = 'frame time' if override is None else 'the frame time override'
        raise ValueError(f'{source}: {what} {frame_time} is not a positive number')
    if override is None:
        _check_frame_time(frame_time, source)
    rows = [line.split() for line in text[match.end() :].splitlines() if line.strip()]
    if len(rows) < frames:
        raise ValueError(
            f'{source}: truncated: header says {frames} frames, the file has {len(rows)}'
        )
    if len(rows) > frames:
        raise ValueError(f'{source}: header says {frames} frames, the file has {len(rows)}')
    motion = np.empty((frames, channels))
    for f, row in enumerate(rows):
        if len(row) != channels:
            raise ValueError(
                f'{source}: frame {f}: {len(row)} values, the hierarchy declares {channels} '
                'channels'
            )
        try:
            motion[f] = [float(value) for value in row]
        except ValueError:
            bad = next(v for v in row if not _is_number(v))
            raise ValueError(f'{source}: frame {f}: {bad!r} is not a number') from None
    finite = np.isfinite(motion)
    if not np.all(finite):
        f, column = (int(v) for v in np.argwhere(~finite)[0])
        raise ValueError(f'{source}: frame {f}: value {column + 1} of the row, '
                         f'{float(motion[f, column])}, is not finite '
                         f'({int(np.count_nonzero(~finite))} such values in all)')
    return frame_time, motion


def _check_frame_time(frame_time: float, source: str) -> None:
    """Refuse a ``Frame Time`` no motion capture records at (a wrong unit, or a rate)."""
    if frame_time > MAX_FRAME_TIME_S:
        raise ValueError(
            f'{source}: Frame Time {frame_time:g} s per frame is longer than '
            f'{MAX_FRAME_TIME_S:g} s (slower than any motion capture records); it looks like a '
            'frame rate or milliseconds rather than seconds per frame: give the real rate '
            'with --bvh-fps'
        )
    if frame_time < MIN_FRAME_TIME_S:
        raise ValueError(
            f'{source}: Frame Time {frame_time:g} s per frame is shorter than '
            f'{MIN_FRAME_TIME_S:g} s (faster than any motion capture records): give the real '
            'rate with --bvh-fps'
        )


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def load_bvh(path: str | Path, frame_time: float | None = None) -> BvhClip:
    """Read and parse a BVH file.

    Args:
        path: the file.
        frame_time: seconds per frame overriding the file's ``Frame Time`` (see
            :func:`parse_bvh`).

    Raises:
        ValueError: the file cannot be read or is malformed.

    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ValueError(f'cannot read BVH file {path}: {exc}') from exc
    if data.startswith((codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE)):  # before UTF-16's: FF FE
        text = data.decode('utf-32', errors='replace')
    elif data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        text = data.decode('utf-16', errors='replace')  # as some Windows editors save it
    elif b'\0' in data[:4096]:
        raise ValueError(f'{path}: not a BVH text file (it holds NUL bytes: binary, or UTF-16 '
                         'without a byte-order mark)')
    else:
        text = data.decode('utf-8-sig', errors='replace')
    return parse_bvh(text, str(path), frame_time)


def hand_centre_positions(clip: BvhClip, side: str, positions: FloatArray) -> FloatArray:
    """Hand centre of ``side`` per frame: midway from the wrist to the finger base.

    Where the skeleton has no finger base, or it (nearly) coincides with the wrist (closer than
    5 % of the forearm, as cgspeed's ``LeftFingerBase``), the wrist is extended along the
    forearm by a third of the forearm length (about 8-9 cm for an adult: the palm centre).

    Args:
        clip: the clip the positions come from.
        side: ``'left'`` or ``'right'``.
        positions: ``(F, J, 3)`` from :meth:`BvhClip.positions`.

    Returns:
        ``(F, 3)`` hand centres in the units of ``positions``.

    """
    wrist = positions[:, clip.role(f'{side}_wrist')]
    elbow = positions[:, clip.role(f'{side}_elbow')]
    forearm = np.linalg.norm(wrist - elbow, axis=1)
    if clip.has_role(f'{side}_finger_base'):
        finger = positions[:, clip.role(f'{side}_finger_base')]
        hand = np.linalg.norm(finger - wrist, axis=1)
        if np.all(hand > 0.05 * forearm):
            return np.asarray(0.5 * (wrist + finger))
    direction = (wrist - elbow) / np.maximum(forearm, 1e-12)[:, None]
    return np.asarray(wrist + direction * (forearm / 3.0)[:, None])
