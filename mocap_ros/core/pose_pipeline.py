"""From camera-frame head and hand points to a solved upper body: what the pose_generator runs.

:class:`PointFramePairer` groups the three point streams into frames by capture stamp (the head
is required, a hand that does not come in time is left out so that arm holds).
:class:`PosePipeline` turns one frame into a result: it checks the points, estimates the root
(:class:`RootEstimator`), expresses the hands in ``body``, runs the
:class:`UpperBodySolver` and offers the outputs the node publishes (joint positions, root pose
as a quaternion, the hands and elbows in the camera frame, the meshes in the camera frame).
The node keeps no math of its own.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import SIDES, BodyDimensions, BodyModel, Side
from mocap_ros.core.meshes import link_meshes, link_transforms
from mocap_ros.core.pose_solver import UpperBodyResult, UpperBodySolver
from mocap_ros.core.root_estimator import RootEstimator, RootPose
from mocap_ros.core.stamp_sync import JUMP_BACK_NS
from mocap_ros.core.urdf import urdf_from_dimensions

FloatArray = npt.NDArray[np.float64]
Stream = Literal['head', 'left', 'right']
STREAMS: tuple[Stream, Stream, Stream] = ('head', 'left', 'right')


#: Model scales accepted (a person 0.4 to 4.3 m tall); the height estimate clamps far inside.
SCALE_RANGE = (0.25, 2.5)


@dataclass
class PointFrame:
    """The points of one capture stamp; a missing hand is None.

    Attributes:
        stamp_ns: capture stamp in nanoseconds.
        frame_id: frame of the head point.
        head: head centre in the camera frame.
        hands: hand centres per side (None: not received in time).
        hand_frame_ids: frame ids of the received hands.

    """

    stamp_ns: int
    frame_id: str = ''
    head: FloatArray | None = None
    hands: dict[Side, FloatArray | None] = field(
        default_factory=lambda: {'left': None, 'right': None}
    )
    hand_frame_ids: dict[Side, str] = field(default_factory=dict)
    first_arrival_s: float = 0.0
    head_arrival_s: float = 0.0

    def complete(self) -> bool:
        """Whether the head and both hands are in."""
        return self.head is not None and all(self.hands[s] is not None for s in SIDES)


class PointFramePairer:
    """Pair head and hand points by identical stamp, emitting frames in stamp order.

    A frame is emitted by :meth:`add` once it has the head and both hands or a newer head
    stamp arrives, and by :meth:`poll` once ``timeout_s`` has passed since its head arrived;
    the missing hands stay None. Only :meth:`poll` ends a wait, so its caller decides when the
    points already on their way have been added (the node first lets its executor take the
    hands that are queued). With ``timeout_s`` 0 a head does not wait: :meth:`add` emits it
    at once.

    Attention publishes a frame's hands before its head, so a hand that is not in when the
    head comes was most likely not found: the wait after the head only has to cover points of
    one frame overtaking each other on the way. Points for an already emitted (or older) stamp
    are dropped, and so is a repeated or older head stamp, and a point stamped 0 (not stamped
    by its publisher); :meth:`add` says why. A point more
    than :data:`~mocap_ros.core.stamp_sync.JUMP_BACK_NS` older than the last frame emitted
    means the source's clock restarted: the pairing starts afresh from it.

    Args:
        timeout_s: how long a frame's head waits for the hands.
        max_pending: incomplete stamps kept at most (the oldest is dropped beyond it).

    """

    def __init__(self, timeout_s: float, max_pending: int = 30) -> None:
        if not timeout_s >= 0.0 or max_pending < 1:
            raise ValueError('timeout_s must be >= 0 and max_pending >= 1')
        self._timeout = timeout_s
        self._max_pending = max_pending
        self._pending: OrderedDict[int, PointFrame] = OrderedDict()
        #: The stamps of the last frames emitted, to tell a late point from an out-of-order one.
        self._recently_emitted: deque[int] = deque(maxlen=max_pending)
        self.dropped = 0
        #: Hand points dropped because no head point came with their stamp (in ``dropped`` too).
        self.headless = 0
        #: Times the stamps jumped back by more than :data:`JUMP_BACK_NS` and pairing restarted.
        self.restarts = 0

    def add(
        self, stream: Stream, stamp_ns: int, point: FloatArray, frame_id: str, now_s: float
    ) -> tuple[list[PointFrame], str | None]:
        """Add one point; return the frames now ready and a reason if the point was dropped."""
        self._drop_stale_headless(now_s)
        if stamp_ns <= 0:
            self.dropped += 1
            return [], (f'{stream} point has stamp {stamp_ns} (its publisher did not stamp it '
                        'with the capture time); dropped')
        restarted = None
        if self._last_emitted is not None and self._last_emitted - stamp_ns > JUMP_BACK_NS:
            back_s = (self._last_emitted - stamp_ns) * 1e-9
            restarted = (f'{stream} point stamp {stamp_ns} is {back_s:.3g} s older than the last '
                         'frame posed: the stamps jumped back, so the pairing starts afresh')
            self._pending.clear()
            self._recently_emitted.clear()
            self.restarts += 1
        if self._last_emitted is not None and stamp_ns <= self._last_emitted:
            self.dropped += 1
            if stream != 'head' and stamp_ns in self._recently_emitted:
                # Its head came first and the wait for the hands ran out.
                return [], (f'{stream} point stamp {stamp_ns} came after its frame was posed '
                            '(later than pairing_timeout_s after its head); dropped')
            if stamp_ns in self._recently_emitted:
                return [], f'{stream} point stamp {stamp_ns} is repeated; dropped'
            back_ms = (self._last_emitted - stamp_ns) * 1e-6
            return [], (f'{stream} point stamp {stamp_ns} is out of order ({back_ms:.1f} ms '
                        'older than the last frame posed); dropped')
        frame = self._pending.get(stamp_ns)
        if frame is None:
            frame = PointFrame(stamp_ns=stamp_ns, first_arrival_s=now_s)
            self._pending[stamp_ns] = frame
            self._pending = OrderedDict(sorted(self._pending.items()))
            while len(self._pending) > self._max_pending:
                self._pending.popitem(last=False)
                self.dropped += 1
        reason = None
        if stream == 'head':
            if frame.head is not None:
                reason = f'second head point for stamp {stamp_ns}; kept the first'
            else:
                frame.head = np.asarray(point, dtype=np.float64)
                frame.frame_id = frame_id
                frame.head_arrival_s = now_s
        else:
            if frame.hands[stream] is not None:
                reason = f'second {stream} hand point for stamp {stamp_ns}; kept the first'
            else:
                frame.hands[stream] = np.asarray(point, dtype=np.float64)
                frame.hand_frame_ids[stream] = frame_id
        ready = []
        if stream == 'head':
            # A newer head means the hands of older frames are not coming any more.
            ready += self._emit_older_than(stamp_ns)
        no_wait = stream == 'head' and self._timeout == 0.0
        if stamp_ns in self._pending and (frame.complete() or no_wait):
            ready += self._emit_older_than(stamp_ns)
            ready.append(self._pop(stamp_ns))
        return ready, restarted or reason

    @property
    def waiting(self) -> bool:
        """Whether a frame with its head waits for its hands (:meth:`poll` will emit it).

        Hands still waiting for their head need no poll: a later point's :meth:`add` drops
        them once stale, and at most ``max_pending`` stamps are kept.
        """
        return self.next_deadline() is not None

    def next_deadline(self) -> float | None:
        """When :meth:`poll` emits the oldest frame whose head waits (None: no such frame)."""
        for frame in self._pending.values():
            if frame.head is not None:
                return frame.head_arrival_s + self._timeout
        return None

    def poll(self, now_s: float) -> list[PointFrame]:
        """Emit frames whose head waited ``timeout_s``; drop stale head-less stamps."""
        self._drop_stale_headless(now_s)
        ready: list[PointFrame] = []
        for stamp in list(self._pending):
            frame = self._pending[stamp]
            if frame.head is None:
                continue
            if now_s < frame.head_arrival_s + self._timeout:  # as next_deadline() says
                break  # frames leave in stamp order
            ready += self._emit_older_than(stamp)
            ready.append(self._pop(stamp))
        return ready

    def _drop_stale_headless(self, now_s: float) -> None:
        for stamp in [s for s, f in self._pending.items() if f.head is None]:
            if now_s - self._pending[stamp].first_arrival_s >= 4.0 * self._timeout + 0.5:
                self._drop_headless(stamp)  # hands whose head never came

    def _drop_headless(self, stamp_ns: int) -> None:
        frame = self._pending.pop(stamp_ns)
        hands = sum(point is not None for point in frame.hands.values())
        self.dropped += hands
        self.headless += hands

    def _emit_older_than(self, stamp_ns: int) -> list[PointFrame]:
        ready = []
        for stamp in [s for s in self._pending if s < stamp_ns]:
            if self._pending[stamp].head is not None:
                ready.append(self._pop(stamp))
            else:
                self._drop_headless(stamp)  # a newer head came: this one will not
        return ready

    @property
    def _last_emitted(self) -> int | None:
        return self._recently_emitted[-1] if self._recently_emitted else None

    def _pop(self, stamp_ns: int) -> PointFrame:
        self._recently_emitted.append(stamp_ns)
        return self._pending.pop(stamp_ns)

    def reset(self) -> None:
        """Forget pending frames and the last emitted stamp."""
        self._pending.clear()
        self._recently_emitted.clear()


@dataclass(frozen=True)
class PipelineResult:
    """The outcome of one frame.

    Attributes:
        stamp_ns: capture stamp.
        frame_id: camera frame of the inputs and of every camera-frame output.
        root: pose of ``body`` in the camera frame.
        solution: the solver's result (angles, statuses).
        hands_camera: where the model put each hand centre, camera frame.
        elbows_camera: the model's elbows, camera frame.
        warnings: why an input point was ignored (that arm then holds).
        rejected_hands: per side whose hand point was ignored, why.
        rescaled: the model's scale moved towards a new one for this frame (its URDF changed).

    """

    stamp_ns: int
    frame_id: str
    root: RootPose
    solution: UpperBodyResult
    hands_camera: dict[Side, FloatArray]
    elbows_camera: dict[Side, FloatArray]
    warnings: tuple[str, ...]
    rejected_hands: dict[Side, str] = field(default_factory=dict)
    rescaled: bool = False

    @property
    def joint_positions(self) -> list[float]:
        """Joint positions in ``JOINT_NAMES`` order."""
        return self.solution.joint_positions()

    @property
    def root_quaternion_xyzw(self) -> tuple[float, float, float, float]:
        """Orientation of the root as a unit quaternion ``(x, y, z, w)``."""
        return rotation_to_quaternion_xyzw(self.root.rotation)


def rotation_to_quaternion_xyzw(rotation: FloatArray) -> tuple[float, float, float, float]:
    """Return the unit quaternion ``(x, y, z, w)``, w >= 0, of a rotation (Shepperd)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(m))
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    quat = np.asarray(q, dtype=np.float64)
    quat /= np.linalg.norm(quat)
    if quat[3] < 0.0:
        quat = -quat
    return float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])


#: Time step assumed for a first frame or a stamp that does not advance.
NOMINAL_FRAME_S = 1.0 / 30.0
#: Longest gap between frames that still widens the elbow-swing bound.
MAX_FRAME_GAP_S = 0.5


class PosePipeline:
    """Root estimation plus the upper-body solver, on camera-frame points.

    Args:
        model: the unscaled body model.
        alternatives: N, alternatives checked on an invalid pose (paper equation 1).
        prefer_lower_elbow: check the two nearest alternatives of a valid pose for a lower elbow.
        camera_pitch_rad: downward pitch of the camera (0 = level).
        root_smoothing: weight of the previous head in the root's exponential smoothing.
        root_facing: the person sits square to the camera (``'optical_axis'``) or turned
            toward it (``'camera'``); see :class:`RootEstimator`.
        root_reset_distance_m: a head jump this large restarts the root smoothing.
        max_point_distance_m: points farther from the camera are rejected as absurd.
        scale_change_threshold: relative scale change below which a new scale is ignored (so
            the published URDF and the solver always use the same dimensions).
        max_scale_rate_per_s: once frames are posed, a new scale is reached at most this
            fraction of the current scale per second of frame stamps (inf = at once): the
            angles are solved for the body's size, and a size estimate that arrived whole had
            bent a straight elbow by 1 rad in one frame.
        max_elbow_swing_rate_rad_s: alternatives that swing the elbow round its circle faster
            than this (over the time between the frames' stamps) are not taken and the arm
            holds instead; inf = the paper's search of the whole circle.
        reacquire_after_s: an arm held this long searches the whole circle again (inf =
            never).
        elbow_prior: ``'none'`` (the paper's continuity) or ``'head'`` (the elbow turns
            towards the swivel that points the flexing hand at the head; see
            :class:`UpperBodySolver`).
        swivel_time_constant_s: how fast the elbow settles on the prior's swivel.
        swivel_gravity_weight: weight of the elbow's height in the prior.
        solver: a solver built for ``model`` (e.g. :meth:`UpperBodySolver.from_params`) to use
            instead of one from the solver arguments above, which are then ignored.

    """

    def __init__(
        self,
        model: BodyModel,
        alternatives: int = 20,
        prefer_lower_elbow: bool = True,
        camera_pitch_rad: float = 0.0,
        root_smoothing: float = 0.0,
        root_reset_distance_m: float = 0.5,
        max_point_distance_m: float = 8.0,
        scale_change_threshold: float = 0.005,
        max_scale_rate_per_s: float = math.inf,
        max_elbow_swing_rate_rad_s: float = math.inf,
        reacquire_after_s: float = math.inf,
        root_facing: str = 'optical_axis',
        elbow_prior: str = 'none',
        swivel_time_constant_s: float = 0.2,
        swivel_gravity_weight: float = 0.0,
        solver: UpperBodySolver | None = None,
    ) -> None:
        self._model = model
        self._solver = solver if solver is not None else UpperBodySolver(
            model,
            alternatives=alternatives,
            prefer_lower_elbow=prefer_lower_elbow,
            max_elbow_swing_rate=max_elbow_swing_rate_rad_s,
            reacquire_after_s=reacquire_after_s,
            elbow_prior=elbow_prior,
            swivel_time_constant=swivel_time_constant_s,
            swivel_gravity_weight=swivel_gravity_weight,
        )
        self._last_stamp_ns: int | None = None
        self._root = RootEstimator(
            camera_pitch_rad=camera_pitch_rad,
            smoothing=root_smoothing,
            reset_distance_m=root_reset_distance_m,
            facing=root_facing,
        )
        self._max_distance = max_point_distance_m
        self._scale_threshold = scale_change_threshold
        if not max_scale_rate_per_s > 0.0:
            raise ValueError(f'max_scale_rate_per_s {max_scale_rate_per_s} must be positive')
        self._scale_rate = max_scale_rate_per_s
        self._scale = 1.0
        self._target_scale = 1.0
        self._meshes: dict[str, tuple[FloatArray, npt.NDArray[np.int_]]] | None = None

    @classmethod
    def from_params(cls, model: BodyModel, params: Mapping[str, Any]) -> PosePipeline:
        """Build the pipeline from pose_generator parameters (``config/pose_generator.yaml``).

        Raises:
            KeyError: a parameter is missing.
            ValueError: a value is out of range.

        """
        return cls(
            model,
            camera_pitch_rad=float(params['camera_pitch_rad']),
            root_smoothing=float(params['root_smoothing']),
            root_facing=str(params['root_facing']),
            root_reset_distance_m=float(params['root_reset_distance_m']),
            max_point_distance_m=float(params['max_point_distance_m']),
            scale_change_threshold=float(params['scale_change_threshold']),
            max_scale_rate_per_s=float(params['max_scale_rate_per_s']),
            solver=UpperBodySolver.from_params(model, params),
        )

    @property
    def scale(self) -> float:
        """Ratio the model is currently scaled by."""
        return self._scale

    @property
    def dimensions(self) -> BodyDimensions:
        """Current (scaled) dimensions."""
        return self._solver.dimensions

    @property
    def target_scale(self) -> float:
        """The scale the model is moving to (:attr:`scale` once it is reached)."""
        return self._target_scale

    def set_scale(self, ratio: float) -> bool:
        """Scale the model to ``ratio`` if it differs enough from the current scale.

        Before the first frame the model is scaled at once; after it, :meth:`process` moves the
        scale there by at most ``max_scale_rate_per_s``.

        Returns:
            Whether the scale changed now (then the URDF and meshes change too).

        Raises:
            ValueError: ``ratio`` is not a positive finite number within
                :data:`SCALE_RANGE`.

        """
        if not np.isfinite(ratio) or ratio <= 0.0:
            raise ValueError(f'model scale must be a positive finite number, got {ratio!r}')
        if not SCALE_RANGE[0] <= ratio <= SCALE_RANGE[1]:
            # A body scaled this far breaks the solver's geometry (overflow, underflow).
            raise ValueError(f'model scale {ratio!r} is outside the plausible range '
                             f'[{SCALE_RANGE[0]}, {SCALE_RANGE[1]}]')
        if abs(ratio - self._scale) <= self._scale_threshold * self._scale:
            self._target_scale = self._scale
            return False
        self._target_scale = float(ratio)
        if self._last_stamp_ns is None or math.isinf(self._scale_rate):
            self._apply_scale(float(ratio))
            return True
        return False

    def _apply_scale(self, ratio: float) -> None:
        self._solver.set_scale(ratio)
        self._scale = ratio
        self._meshes = None

    def _step_scale(self, dt: float) -> bool:
        """Move the scale towards its target, ``dt`` after the last frame; whether it moved."""
        gap = self._target_scale - self._scale
        if gap == 0.0:
            return False
        step = self._scale_rate * dt * self._scale
        self._apply_scale(self._target_scale if abs(gap) <= step
                          else self._scale + math.copysign(step, gap))
        return True

    def urdf(self) -> str:
        """URDF of the model at the current scale."""
        return urdf_from_dimensions(self.dimensions, self._model.limits)

    def check_point(self, point: FloatArray) -> str | None:
        """Why a camera-frame point is unusable (None if it is fine)."""
        values = np.asarray(point, dtype=np.float64)
        if values.shape != (3,) or not np.all(np.isfinite(values)):
            return f'point {values.tolist()} is not three finite numbers'
        if values[2] <= 0.0:
            return f'point {values.tolist()} is not in front of the camera (z <= 0)'
        # A coordinate beyond the limit puts the point beyond it; the norm of ~1e308 overflows.
        if float(np.max(np.abs(values))) > self._max_distance:
            return f'point {values.tolist()} is more than {self._max_distance} m away'
        distance = float(np.linalg.norm(values))
        if distance > self._max_distance:
            return f'point {values.tolist()} is {distance:.1f} m away (max {self._max_distance})'
        return None

    def process(self, frame: PointFrame) -> PipelineResult:
        """Solve one frame.

        Raises:
            ValueError: the head is missing or unusable (the frame cannot be solved).

        """
        if frame.head is None:
            raise ValueError(f'frame {frame.stamp_ns} has no head point')
        reason = self.check_point(frame.head)
        if reason is not None:
            raise ValueError(f'head {reason}')
        warnings: list[str] = []
        rejected: dict[Side, str] = {}
        targets: dict[Side, FloatArray | None] = {}
        dt = self._frame_dt(frame)
        rescaled = self._step_scale(dt)
        root = self._root.update(frame.head, self.dimensions)
        for side in SIDES:
            hand = frame.hands.get(side)
            targets[side] = None
            if hand is None:
                continue
            hand_frame = frame.hand_frame_ids.get(side, frame.frame_id)
            reason = self.check_point(hand)
            if hand_frame != frame.frame_id:
                reason = f'frame_id {hand_frame!r} differs from the head frame {frame.frame_id!r}'
            if reason is not None:
                warnings.append(f'{side} hand: {reason}; arm held')
                rejected[side] = reason
                continue
            targets[side] = root.to_body(hand)
        solution = self._solver.solve(targets['left'], targets['right'], dt)
        arms = {'left': solution.left, 'right': solution.right}
        return PipelineResult(
            stamp_ns=frame.stamp_ns,
            frame_id=frame.frame_id,
            root=root,
            solution=solution,
            hands_camera={s: root.to_camera(arms[s].pose.hand) for s in SIDES},
            elbows_camera={s: root.to_camera(arms[s].pose.elbow) for s in SIDES},
            warnings=tuple(warnings),
            rejected_hands=rejected,
            rescaled=rescaled,
        )

    def _frame_dt(self, frame: PointFrame) -> float:
        """Seconds since the previous frame's stamp (nominal 1/30 s for the first frame)."""
        last, self._last_stamp_ns = self._last_stamp_ns, frame.stamp_ns
        if last is None or frame.stamp_ns <= last:
            return NOMINAL_FRAME_S
        return min((frame.stamp_ns - last) * 1e-9, MAX_FRAME_GAP_S)

    def solve_camera_points(
        self,
        stamp_ns: int,
        head: FloatArray,
        left: FloatArray | None,
        right: FloatArray | None,
        frame_id: str = 'camera',
    ) -> PipelineResult:
        """Run :meth:`process` on a frame built from the given points."""
        frame = PointFrame(stamp_ns=stamp_ns, frame_id=frame_id, head=np.asarray(head))
        for side, point in (('left', left), ('right', right)):
            if point is not None:
                frame.hands[side] = np.asarray(point, dtype=np.float64)  # type: ignore[index]
                frame.hand_frame_ids[side] = frame_id  # type: ignore[index]
        return self.process(frame)

    def mesh_triangles(self, result: PipelineResult) -> dict[str, FloatArray]:
        """Triangle corners of every link in the camera frame, ``(3T, 3)`` per link.

        Consecutive rows are one triangle (the layout of a ``TRIANGLE_LIST`` marker).
        """
        if self._meshes is None:
            self._meshes = {
                name: (np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.triangles))
                for name, mesh in link_meshes(self.dimensions).items()
            }
        left = result.solution.left.pose.angles
        right = result.solution.right.pose.angles
        out: dict[str, FloatArray] = {}
        for name, (rotation, translation) in link_transforms(
            self.dimensions, left, right
        ).items():
            if name not in self._meshes:
                continue
            vertices, triangles = self._meshes[name]
            body = vertices @ np.asarray(rotation).T + np.asarray(translation)
            camera = body @ result.root.rotation.T + result.root.translation
            out[name] = np.asarray(camera[triangles.reshape(-1)])
        return out

    def reset(self) -> None:
        """Forget the root smoothing and the solver's previous poses."""
        self._root.reset()
        self._solver.reset()
