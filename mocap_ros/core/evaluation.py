"""Accuracy and latency of a recorded run against its ground truth (pure: arrays in, numbers out).

A run is a set of stamped streams (:class:`Stream`): capture stamps, receive times and values.
Estimates and truth are matched by identical capture stamp, the stamp the graph carries from
the camera to the joint states. The frames of the run are the stamps of its input stream
(the camera_info of the driver, else the ground truth); outputs stamped outside the first and
last input stamp were produced before or after the recording saw the input, so they are counted
apart and left out of the rates.

Units: positions in metres in, errors reported in centimetres; angles in radians in, errors
reported in degrees; times in integer nanoseconds in, latencies reported in milliseconds.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    JOINT_NAMES,
    BodyModel,
    FloatArray,
    arm_forward_kinematics,
    joint_positions_to_angles,
    shoulder_rotation,
)

IntArray = npt.NDArray[np.int64]

REGIONS: tuple[str, ...] = ('head', 'left_hand', 'right_hand')
ELBOWS: tuple[str, ...] = ('left_elbow', 'right_elbow')
SHOULDERS: tuple[str, ...] = ('left_shoulder', 'right_shoulder')
UPPER_ARMS: tuple[str, ...] = ('left_upper_arm', 'right_upper_arm')
LIMIT_TOLERANCE_RAD = 1e-6
#: A capture-to-arrival time above this means the stamps are not live (a bag replayed with
#: its original stamps): latencies are then measured from the first recorded stage's arrival.
LIVE_LATENCY_LIMIT_NS = 10_000_000_000


@dataclass(frozen=True)
class Stream:
    """One topic of a run, in arrival order.

    Attributes:
        stamps: ``(N,)`` capture stamps (header stamps), ns.
        received: ``(N,)`` receive times (bag timestamps), ns.
        values: ``(N, D)`` payload (a point, joint positions, a pose as x y z qx qy qz qw...).

    """

    stamps: IntArray
    received: IntArray
    values: FloatArray

    @staticmethod
    def of(stamps: Sequence[int], received: Sequence[int], values: object) -> Stream:
        """Build a stream from sequences; ``values`` gets shape ``(N, D)``."""
        array = np.asarray(values, dtype=np.float64)
        if array.ndim == 1:
            array = array.reshape(len(stamps), -1) if len(stamps) else array.reshape(0, 0)
        stream = Stream(np.asarray(stamps, dtype=np.int64), np.asarray(received, dtype=np.int64),
                        array)
        if not len(stream.stamps) == len(stream.received) == len(stream.values):
            raise ValueError('stamps, received and values must have the same length')
        return stream

    def __len__(self) -> int:
        return len(self.stamps)


@dataclass(frozen=True)
class Stats:
    """Summary of a set of errors or latencies.

    Attributes:
        count: how many values.
        median: median, or None when empty.
        p95: 95th percentile, or None when empty.
        max: maximum, or None when empty.

    """

    count: int
    median: float | None
    p95: float | None
    max: float | None

    @staticmethod
    def of(values: npt.ArrayLike, scale: float = 1.0) -> Stats:
        """Stats of ``values * scale`` (NaNs dropped)."""
        array = np.asarray(values, dtype=np.float64).ravel() * scale
        array = array[np.isfinite(array)]
        if array.size == 0:
            return Stats(0, None, None, None)
        return Stats(int(array.size), float(np.median(array)), float(np.percentile(array, 95)),
                     float(array.max()))

    def as_dict(self) -> dict[str, float | int | None]:
        """JSON-friendly form."""
        return {'count': self.count, 'median': self.median, 'p95': self.p95, 'max': self.max}


def match_stamps(a: IntArray, b: IntArray) -> tuple[IntArray, IntArray]:
    """Return indices ``(i, j)`` with ``a[i] == b[j]`` (a repeated stamp: its first occurrence)."""
    _, first_a = np.unique(a, return_index=True)
    _, first_b = np.unique(b, return_index=True)
    common, ia, ib = np.intersect1d(a[first_a], b[first_b], return_indices=True)
    del common
    return first_a[ia].astype(np.int64), first_b[ib].astype(np.int64)


def position_errors(truth: Stream, estimate: Stream) -> FloatArray:
    """Euclidean distance (m) of every estimate whose stamp has a true position."""
    it, ie = match_stamps(truth.stamps, estimate.stamps)
    return np.asarray(np.linalg.norm(truth.values[it, :3] - estimate.values[ie, :3], axis=1))


def detection_rate(frames: IntArray, estimate: Stream) -> float | None:
    """Fraction of input frames that got an estimate (None without frames)."""
    if frames.size == 0:
        return None
    return float(np.isin(frames, estimate.stamps).mean())


def wrap_angle(angle: FloatArray) -> FloatArray:
    """Map angles to ``[-pi, pi)``."""
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi)


def joint_angle_errors(truth: Stream, estimate: Stream) -> FloatArray:
    """Return ``(M, 8)`` absolute angle errors (rad) of stamp-matched frames, as JOINT_NAMES."""
    it, ie = match_stamps(truth.stamps, estimate.stamps)
    return np.abs(wrap_angle(estimate.values[ie, :8] - truth.values[it, :8]))


def shoulder_rotation_errors(truth: Stream, estimate: Stream) -> FloatArray:
    """Return ``(M, 2)`` angles (rad) between true and estimated shoulder rotations per arm.

    The angle of ``R_true^T R_estimate`` for each arm of the stamp-matched frames (left, right),
    ``R = Rx(theta1) Ry(theta2) Rz(theta3)`` as :func:`shoulder_rotation`. Unlike the three
    raw angles it does not depend on the parameterisation: near ``theta2 = +-90 deg`` theta1
    and theta3 turn fast and in opposite directions for a small motion of the arm, and
    ``(theta1 + pi, pi - theta2, theta3 + pi)`` is the same rotation as ``(theta1, theta2,
    theta3)``, so their raw errors may be large while the arm is where it should be. It
    includes the upper arm's twist about its own axis, which a nearly straight elbow hides
    from the camera: :func:`upper_arm_direction_errors` leaves that out.
    """
    true, estimated = _shoulder_rotations(truth, estimate)
    # trace(A^T B) is the sum of the element-wise products.
    cosine = (np.einsum('mkij,mkij->mk', true, estimated) - 1.0) / 2.0
    return np.asarray(np.arccos(np.clip(cosine, -1.0, 1.0)))


def upper_arm_direction_errors(truth: Stream, estimate: Stream) -> FloatArray:
    """Return ``(M, 2)`` angles (rad) between the true and estimated upper arms, per arm.

    The angle between the shoulder-to-elbow directions (the third column of each shoulder
    rotation): the rotation's error less any twist of the arm about its own axis, so the part
    that does not vanish from view when the elbow is straight.
    """
    true, estimated = _shoulder_rotations(truth, estimate)
    cosine = np.einsum('mki,mki->mk', true[..., 2], estimated[..., 2])
    return np.asarray(np.arccos(np.clip(cosine, -1.0, 1.0)))


def _shoulder_rotations(truth: Stream, estimate: Stream) -> tuple[FloatArray, FloatArray]:
    """True and estimated shoulder rotations ``(M, 2, 3, 3)`` of stamp-matched frames."""
    it, ie = match_stamps(truth.stamps, estimate.stamps)
    true = np.zeros((len(it), 2, 3, 3))
    estimated = np.zeros((len(it), 2, 3, 3))
    for row, (kt, ke) in enumerate(zip(it, ie, strict=True)):
        true_arms = joint_positions_to_angles(truth.values[kt, :8])
        estimated_arms = joint_positions_to_angles(estimate.values[ke, :8])
        for side in range(2):
            true[row, side] = shoulder_rotation(*true_arms[side][:3])
            estimated[row, side] = shoulder_rotation(*estimated_arms[side][:3])
    return true, estimated


def quaternion_matrix(q: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion ``(x, y, z, w)`` (normalised here)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def elbow_positions(
    model: BodyModel, positions: FloatArray, root_poses: FloatArray, scales: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Elbows in the points' (camera) frame from joint positions, the root pose and the scale.

    Args:
        model: the unscaled body model.
        positions: ``(N, 8)`` joint positions as :data:`JOINT_NAMES`.
        root_poses: ``(N, 7)`` pose of ``body`` in the camera frame: x y z qx qy qz qw.
        scales: ``(N,)`` model scale of each frame.

    Returns:
        ``(N, 3)`` left and right elbows.

    """
    left_out = np.empty((len(positions), 3))
    right_out = np.empty((len(positions), 3))
    for k, (joints, pose, scale) in enumerate(zip(positions, root_poses, scales, strict=True)):
        dims = model.dimensions.scaled(float(scale))
        left, right = joint_positions_to_angles(joints)
        rotation, translation = quaternion_matrix(pose[3:7]), pose[:3]
        left_out[k] = rotation @ arm_forward_kinematics(dims, 'left', left).elbow + translation
        right_out[k] = rotation @ arm_forward_kinematics(dims, 'right', right).elbow + translation
    return left_out, right_out


def limit_violations(model: BodyModel, positions: FloatArray) -> int:
    """Frames with any arm angle outside the model's joint limits."""
    count = 0
    for joints in positions:
        arms = joint_positions_to_angles(joints)
        if not all(model.limits.contains(arm, LIMIT_TOLERANCE_RAD) for arm in arms):
            count += 1
    return count


def collision_frames(model: BodyModel, positions: FloatArray, scales: FloatArray) -> int:
    """Frames whose pose makes two checked links of the model collide (python-fcl)."""
    from mocap_ros.core.collision import CollisionChecker  # FCL only when asked for

    checkers: dict[float, CollisionChecker] = {}
    count = 0
    for joints, scale in zip(positions, scales, strict=True):
        key = round(float(scale), 3)  # a checker per scale; the scale changes rarely
        if key not in checkers:
            checkers[key] = CollisionChecker(model.dimensions.scaled(key))
        left, right = joint_positions_to_angles(joints)
        count += bool(checkers[key].collides(left, right))
    return count


def scale_at(received: IntArray, scale: Stream, default: float) -> FloatArray:
    """Model scale in force when each message was received (``default`` before the first)."""
    if len(scale) == 0:
        return np.full(len(received), default)
    order = np.argsort(scale.received, kind='stable')
    times, values = scale.received[order], scale.values[order, 0]
    index = np.searchsorted(times, received, side='right') - 1
    return np.where(index >= 0, values[np.clip(index, 0, None)], default)


@dataclass
class Report:
    """Everything :func:`evaluate` measured (see :meth:`as_dict` for the JSON layout)."""

    frames_in: int
    frames_out: int
    outputs_outside_window: int
    unmatched_outputs: int
    regions: dict[str, tuple[float | None, Stats]]
    joint_errors: dict[str, Stats]
    joint_overall: Stats
    elbow_errors: dict[str, Stats]
    shoulder_errors: dict[str, Stats]
    upper_arm_errors: dict[str, Stats]
    limit_violations: int
    collisions: int | None
    pose_frames: int
    latency: dict[str, Stats]
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly form."""
        return {
            'frames': {
                'in': self.frames_in,
                'out': self.frames_out,
                'out_ratio': self.frames_out / self.frames_in if self.frames_in else None,
                'outputs_outside_window': self.outputs_outside_window,
                'unmatched_outputs': self.unmatched_outputs,
            },
            'regions': {
                name: {'detection_rate': rate, 'error_cm': stats.as_dict()}
                for name, (rate, stats) in self.regions.items()
            },
            'joint_angle_error_deg': {
                'overall': self.joint_overall.as_dict(),
                'per_joint': {name: s.as_dict() for name, s in self.joint_errors.items()},
            },
            'elbow_error_cm': {name: s.as_dict() for name, s in self.elbow_errors.items()},
            'shoulder_rotation_error_deg': {
                name: s.as_dict() for name, s in self.shoulder_errors.items()},
            'upper_arm_direction_error_deg': {
                name: s.as_dict() for name, s in self.upper_arm_errors.items()},
            'limit_violations': self.limit_violations,
            'collisions': self.collisions,
            'pose_frames': self.pose_frames,
            'latency_ms': {name: s.as_dict() for name, s in self.latency.items()},
            'notes': list(self.notes),
        }


#: Stages in data-flow order: (stage name, topic whose arrival ends the stage).
STAGES: tuple[tuple[str, str], ...] = (
    ('stereo_driver', 'camera_info'),
    ('disparity', 'disparity'),
    ('attention', 'head'),
    ('pose_generator', 'joint_states'),
)


def stamps_are_live(stream: Stream) -> bool:
    """Whether the stream arrived within :data:`LIVE_LATENCY_LIMIT_NS` of its capture stamps."""
    if len(stream) == 0:
        return False
    return bool(abs(np.median(stream.received - stream.stamps)) < LIVE_LATENCY_LIMIT_NS)


def stage_latencies(streams: Mapping[str, Stream]) -> dict[str, Stats]:
    """Per-stage latency (ms): arrival of a stage's output minus the previous stage's arrival.

    With live stamps the first stage is measured from the capture stamp and ``end_to_end`` is
    the joint states' arrival minus the capture stamp. With replayed stamps (see
    :func:`stamps_are_live`) the first recorded stage has no latency of its own and
    ``end_to_end`` starts at its arrival. Stages whose topic was not recorded are skipped.
    """
    recorded = [(stage, streams[key]) for stage, key in STAGES
                if key in streams and len(streams[key])]
    if not recorded:
        return {}
    out: dict[str, Stats] = {}
    first = recorded[0][1]
    live = stamps_are_live(first)
    if live:
        out[recorded[0][0]] = Stats.of(first.received - first.stamps, 1e-6)
    for (_, previous), (stage, stream) in itertools.pairwise(recorded):
        ip, ic = match_stamps(previous.stamps, stream.stamps)
        out[stage] = Stats.of(stream.received[ic] - previous.received[ip], 1e-6)
    joints = streams.get('joint_states')
    if joints is not None and len(joints):
        if live:
            out['end_to_end'] = Stats.of(joints.received - joints.stamps, 1e-6)
        else:
            i_first, i_joints = match_stamps(first.stamps, joints.stamps)
            out['end_to_end'] = Stats.of(joints.received[i_joints] - first.received[i_first],
                                         1e-6)
    return out


def _latency_notes(streams: Mapping[str, Stream]) -> list[str]:
    first = next((streams[key] for _, key in STAGES if key in streams and len(streams[key])),
                 None)
    if first is None or stamps_are_live(first):
        return []
    return ['stamps are not live (a replayed bag): latencies start at the first recorded stage']


def evaluate(
    streams: Mapping[str, Stream],
    truth: Mapping[str, Stream],
    model: BodyModel,
    *,
    check_collisions: bool = True,
    default_scale: float = 1.0,
) -> Report:
    """Measure a run.

    Args:
        streams: the graph's outputs by short name: ``camera_info`` (values unused),
            ``disparity`` (optional), ``head``, ``left_hand``, ``right_hand`` (points),
            ``joint_states`` (8 positions as JOINT_NAMES), ``root_pose`` (7), ``model_scale``
            (1; its stamps are unused, the receive time orders it).
        truth: ground truth by short name: ``head``, ``left_hand``, ``right_hand``,
            ``left_elbow``, ``right_elbow`` (points), ``joint_states`` (8).
        model: the unscaled body model (limits, FK, collisions).
        check_collisions: run the FCL check on every pose frame.
        default_scale: scale before the first ``model_scale`` message.

    Raises:
        ValueError: there is no ground truth at all.

    """
    if not any(len(s) for s in truth.values()):
        raise ValueError('no ground truth: none of /ground_truth/* has a message')
    notes: list[str] = []
    empty = Stream.of([], [], np.zeros((0, 8)))
    input_stream = next((s for s in (streams.get('camera_info'), truth.get('joint_states'),
                                     truth.get('head')) if s is not None and len(s)), empty)
    frames = np.unique(input_stream.stamps)
    joints = streams.get('joint_states', empty)
    if frames.size:
        inside = (joints.stamps >= frames[0]) & (joints.stamps <= frames[-1])
    else:
        inside = np.zeros(len(joints), dtype=bool)
    out_stamps = np.unique(joints.stamps[inside])
    frames_out = int(np.isin(out_stamps, frames).sum())
    unmatched = int(out_stamps.size - frames_out)
    repeated = int(np.count_nonzero(inside)) - int(out_stamps.size)
    if repeated:
        notes.append(f'{repeated} joint states repeat the stamp of an earlier one (input '
                     'played more than once with the same stamps?): each stamp is counted '
                     'once in the frames, every message in the limit and collision counts')
    true_stream = next((s for s in (truth.get('joint_states'), truth.get('head'))
                        if s is not None and len(s)), empty)
    if input_stream is not true_stream:
        never_input = int(np.setdiff1d(np.unique(true_stream.stamps), frames).size)
        if never_input:
            notes.append(f'{never_input} ground-truth frames never reached the graph (no '
                         'camera_info with their stamp: the driver skipped them, or the '
                         'recorder missed them); "in" counts the frames that did')
    outside = int(np.unique(joints.stamps[~inside]).size)
    if outside:
        notes.append(f'{outside} joint states are stamped outside the recorded input '
                     '(the recorder joined late or left early); not counted')
    if len(joints) == 0:
        notes.append('no joint states to evaluate (none on /upper_body/joint_states, or none '
                     'with the 8 joints): is this the recording of a run (mocap_graph '
                     '--record), not its input bag?')
    non_finite = int(np.count_nonzero(~np.all(np.isfinite(joints.values[:, :8]), axis=1))) \
        if len(joints) else 0
    if non_finite:
        notes.append(f'{non_finite} joint states hold non-finite angles (counted as limit '
                     'violations; their errors are left out)')

    regions: dict[str, tuple[float | None, Stats]] = {}
    for name in REGIONS:
        estimate = streams.get(name, empty)
        rate = detection_rate(frames, estimate)
        true = truth.get(name)
        errors = position_errors(true, estimate) if true is not None else np.zeros(0)
        regions[name] = (rate, Stats.of(errors, 100.0))

    joint_errors: dict[str, Stats] = {}
    shoulder_errors: dict[str, Stats] = {}
    upper_arm_errors: dict[str, Stats] = {}
    overall = Stats(0, None, None, None)
    true_joints = truth.get('joint_states')
    if true_joints is not None and len(true_joints) and len(joints):
        errors = joint_angle_errors(true_joints, joints)
        joint_errors = {n: Stats.of(errors[:, k], 180.0 / np.pi)
                        for k, n in enumerate(JOINT_NAMES)}
        overall = Stats.of(errors, 180.0 / np.pi)
        rotations = shoulder_rotation_errors(true_joints, joints)
        shoulder_errors = {name: Stats.of(rotations[:, k], 180.0 / np.pi)
                           for k, name in enumerate(SHOULDERS)}
        shoulder_errors['both'] = Stats.of(rotations.ravel(), 180.0 / np.pi)
        directions = upper_arm_direction_errors(true_joints, joints)
        upper_arm_errors = {name: Stats.of(directions[:, k], 180.0 / np.pi)
                            for k, name in enumerate(UPPER_ARMS)}
        upper_arm_errors['both'] = Stats.of(directions.ravel(), 180.0 / np.pi)

    scale = streams.get('model_scale', Stream.of([], [], np.zeros((0, 1))))
    if len(scale) == 0:
        notes.append(f'no /mocap/model_scale recorded: scale {default_scale} assumed')
    positions = joints.values[:, :8] if len(joints) else np.zeros((0, 8))
    scales = scale_at(joints.received, scale, default_scale)

    elbow_errors: dict[str, Stats] = {}
    root = streams.get('root_pose')
    if root is not None and len(root) and len(joints):
        ij, ir = match_stamps(joints.stamps, root.stamps)
        left, right = elbow_positions(model, positions[ij], root.values[ir, :7], scales[ij])
        all_errors = []
        for name, elbows in (('left_elbow', left), ('right_elbow', right)):
            true = truth.get(name)
            if true is None or len(true) == 0:
                continue
            errs = position_errors(true, Stream(joints.stamps[ij], joints.received[ij], elbows))
            elbow_errors[name] = Stats.of(errs, 100.0)
            all_errors.append(errs)
        if all_errors:
            elbow_errors['both'] = Stats.of(np.concatenate(all_errors), 100.0)
    elif len(joints):
        notes.append('no /upper_body/root_pose recorded: elbow error not measured')

    collisions = collision_frames(model, positions, scales) if check_collisions else None
    return Report(
        frames_in=int(frames.size),
        frames_out=frames_out,
        outputs_outside_window=outside,
        unmatched_outputs=unmatched,
        regions=regions,
        joint_errors=joint_errors,
        joint_overall=overall,
        elbow_errors=elbow_errors,
        shoulder_errors=shoulder_errors,
        upper_arm_errors=upper_arm_errors,
        limit_violations=limit_violations(model, positions),
        collisions=collisions,
        pose_frames=len(joints),
        latency=stage_latencies(streams),
        notes=notes + _latency_notes(streams),
    )
