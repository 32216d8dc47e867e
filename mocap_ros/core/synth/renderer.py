"""Software stereo renderer of the body model: both cameras, z-buffered, textured, lit, noisy.

The person is the body model of :mod:`mocap_ros.core.body_model` drawn with round shapes of the
model's dimensions (elliptic tubes inside the hips and torso boxes, an ellipsoid inside the head
box, capsules along the arm segments of :func:`~mocap_ros.core.body_model.arm_forward_kinematics`)
in front of a textured wall parallel to the image plane. Each camera's image is rasterised from
the 3D geometry with a depth buffer (:mod:`mocap_ros.core.synth.raster`), so occlusions and
disparity (``fx * baseline / Z``) are physically right; the depth buffer is returned as ground
truth.

Speed: everything that does not move with the arms (wall, hips, torso, neck, head) is rendered
once per camera when the renderer is built; a frame copies that layer and rasterises only the
arms (about a thousand front-facing triangles) on top of it, then applies the global lighting
drift and sensor noise with two OpenCV calls.

Appearance: a long-sleeved patterned shirt (torso, shoulders, arms down to the wrist), patterned
trousers, skin-coloured hands (flat ellipsoids 10 cm long centred on the hand centre that the
tracker measures, so the skin blob's centroid is the hand centre), and a head with a real face
photo on its front, hair on top and at the back. Shading is Lambertian per triangle normal
from a light above-left of the camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    MIRROR_BODY,
    R_BODY_SHOULDER,
    BodyDimensions,
    Side,
    arm_forward_kinematics,
    rot_x,
    shoulder_rotation,
)
from mocap_ros.core.synth import textures
from mocap_ros.core.synth.primitives import (
    SurfaceMesh,
    capsule,
    ellipsoid,
    elliptic_tube,
    frame_from_axis,
    merge,
)
from mocap_ros.core.synth.raster import PinholeCamera, rasterize

FloatArray = npt.NDArray[np.float64]
ImageU8 = npt.NDArray[np.uint8]
DepthImage = npt.NDArray[np.float32]

#: Direction towards the light in the camera frame: above, left of and behind the camera.
LIGHT_DIRECTION: FloatArray = np.array([-0.35, -0.55, -1.0]) / np.linalg.norm([-0.35, -0.55, -1.0])


@dataclass(frozen=True)
class StereoIntrinsics:
    """A rectified, distortion-free stereo rig: shared intrinsics and the baseline.

    The right camera sits ``baseline`` metres along the left camera's +x axis with the same
    orientation, so a point at depth ``Z`` has disparity ``fx * baseline / Z`` pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    width: int
    height: int

    @classmethod
    def default(cls, width: int = 320, height: int = 240) -> StereoIntrinsics:
        """Return the team's default rig (320x240, f = 300 px, 0.12 m) scaled to the size."""
        if width <= 0 or height <= 0:
            raise ValueError(f'image size must be positive, got {width}x{height}')
        return cls(
            fx=300.0 * width / 320.0,
            fy=300.0 * height / 240.0,
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            baseline=0.12,
            width=int(width),
            height=int(height),
        )

    @property
    def camera(self) -> PinholeCamera:
        """The pinhole model shared by both (rectified) cameras."""
        return PinholeCamera(self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    def disparity(self, depth: npt.NDArray[np.floating]) -> npt.NDArray[np.float32]:
        """Disparity in pixels of depths in metres (0 where the depth is not finite)."""
        with np.errstate(divide='ignore'):
            disparity = self.fx * self.baseline / depth.astype(np.float64)
        return np.where(np.isfinite(disparity), disparity, 0.0).astype(np.float32)

    def projection_matrices(self) -> tuple[FloatArray, FloatArray]:
        """Return the 3x4 projection matrices ``P_left, P_right`` (ROS CameraInfo ``P``)."""
        left = np.array(
            [[self.fx, 0.0, self.cx, 0.0], [0.0, self.fy, self.cy, 0.0], [0.0, 0.0, 1.0, 0.0]]
        )
        right = left.copy()
        right[0, 3] = -self.fx * self.baseline
        return left, right


@dataclass(frozen=True)
class RenderOptions:
    """Appearance and image-formation settings.

    Attributes:
        background_depth: distance of the textured wall from the left camera, metres.
        noise_sigma: standard deviation of the additive sensor noise, grey levels.
        gain_drift: amplitude of the slow global gain variation (0.06 = +-6 %).
        offset_drift: amplitude of the slow global offset variation, grey levels.
        right_gain: fixed gain of the right sensor relative to the left.
        ambient: share of light that does not depend on the surface normal.
        hand_size: thickness, width and length of the skin-coloured hand, an ellipsoid
            centred on the hand centre, metres (scaled with the person).
        noise_bank: number of pre-drawn noise images per camera cycled at random.

    """

    background_depth: float = 3.5
    noise_sigma: float = 2.0
    gain_drift: float = 0.06
    offset_drift: float = 5.0
    right_gain: float = 0.98
    ambient: float = 0.55
    hand_size: tuple[float, float, float] = (0.05, 0.09, 0.10)
    noise_bank: int = 8

    @classmethod
    def compact(cls) -> RenderOptions:
        """Return bag-friendly options: no sensor noise, no lighting drift, equal sensors.

        Noise is incompressible (about 3 bits per pixel and channel at sigma 2) and a
        drifting gain changes every pixel of every frame; without both, the static parts of
        consecutive frames are byte-identical and compress well.
        """
        return cls(noise_sigma=0.0, gain_drift=0.0, offset_drift=0.0, right_gain=1.0)


#: Values of the per-pixel part labels (ground-truth segmentation) of :class:`StereoRender`.
LABEL_WALL, LABEL_BODY, LABEL_HEAD = 0, 1, 2
LABEL_LEFT_ARM, LABEL_RIGHT_ARM, LABEL_LEFT_HAND, LABEL_RIGHT_HAND = 3, 4, 5, 6


@dataclass(frozen=True)
class StereoRender:
    """One rendered stereo pair with its depth buffers and part labels.

    Attributes:
        left: left BGR image.
        right: right BGR image.
        left_depth: ``Z`` of the visible surface per left pixel, metres (``inf``: nothing).
        right_depth: the same for the right camera.
        left_labels: which part each left pixel shows (``LABEL_*``; the person's sides).
        right_labels: the same for the right camera.

    """

    left: ImageU8
    right: ImageU8
    left_depth: DepthImage
    right_depth: DepthImage
    left_labels: ImageU8
    right_labels: ImageU8


@dataclass
class _Layer:
    colour: ImageU8
    depth: DepthImage
    labels: ImageU8


@dataclass(frozen=True)
class _ArmTemplate:
    """Local meshes of one arm, merged; per-vertex segment index 0 upper, 1 forearm, 2 hand."""

    mesh: SurfaceMesh
    vertex_segment: npt.NDArray[np.int64]
    triangle_segment: npt.NDArray[np.int64]


@dataclass
class _Textures:
    shirt: textures.Texture
    trousers: textures.Texture
    wall: textures.Texture
    skin: textures.Texture
    face: ImageU8
    skin_bgr: FloatArray
    hair_bgr: FloatArray


def _lambert(normals: FloatArray, ambient: float) -> FloatArray:
    lengths = np.linalg.norm(normals, axis=1)
    unit = normals / np.maximum(lengths, 1e-12)[:, None]
    return np.asarray(ambient + (1.0 - ambient) * np.clip(unit @ LIGHT_DIRECTION, 0.0, 1.0))


def _triangle_normals(vertices: FloatArray, triangles: npt.NDArray[np.int64]) -> FloatArray:
    v0 = vertices[triangles[:, 0]]
    return np.cross(vertices[triangles[:, 1]] - v0, vertices[triangles[:, 2]] - v0)


class StereoRenderer:
    """Renders the body model, posed by its 8 arm angles, into both cameras of a stereo rig."""

    def __init__(
        self,
        intrinsics: StereoIntrinsics,
        dimensions: BodyDimensions,
        camera_from_body: tuple[FloatArray, FloatArray],
        options: RenderOptions | None = None,
        seed: int = 0,
    ) -> None:
        """Build the static layer of both cameras.

        Args:
            intrinsics: the stereo rig.
            dimensions: the person's (scaled) body dimensions.
            camera_from_body: ``(R, t)`` mapping ``body`` points into the left optical frame.
            options: appearance settings (defaults if None).
            seed: seed of the textures, the noise and the lighting drift.

        """
        self.intrinsics = intrinsics
        self.dimensions = dimensions
        self.rotation = np.asarray(camera_from_body[0], dtype=np.float64)
        self.translation = np.asarray(camera_from_body[1], dtype=np.float64)
        self.options = options or RenderOptions()
        rng = np.random.default_rng(seed)
        face = textures.load_face()
        skin_bgr = textures.face_skin_colour(face)
        self._textures = _Textures(
            shirt=textures.shirt_texture(rng),
            trousers=textures.trousers_texture(rng),
            wall=textures.background_texture(rng),
            skin=textures.skin_texture(rng, skin_bgr),
            face=face,
            skin_bgr=skin_bgr,
            hair_bgr=textures.face_hair_colour(face),
        )
        self._camera = intrinsics.camera
        self._right_offset = np.array([intrinsics.baseline, 0.0, 0.0])
        self._arm = self._arm_template()
        arm = self._arm
        # Both arms share the template: topology and surface coordinates of the pair, once.
        self._arms_topology = (
            np.concatenate([arm.mesh.triangles, arm.mesh.triangles + arm.mesh.vertices.shape[0]]),
            np.concatenate([arm.triangle_segment, arm.triangle_segment]),
            np.concatenate([arm.mesh.surface, arm.mesh.surface]),
        )
        is_hand = arm.triangle_segment == 2
        self._arm_labels = np.concatenate(
            [
                np.where(is_hand, LABEL_LEFT_HAND, LABEL_LEFT_ARM),
                np.where(is_hand, LABEL_RIGHT_HAND, LABEL_RIGHT_ARM),
            ]
        ).astype(np.uint8)
        self._layers = (self._static_layer(np.zeros(3)), self._static_layer(self._right_offset))
        self._noise = self._noise_bank(rng)
        self._rng = rng
        self._phases = rng.uniform(0.0, 2.0 * np.pi, 3)

    # ----------------------------------------------------------------- static layer
    def _to_camera(self, points: FloatArray, offset: FloatArray) -> FloatArray:
        return np.asarray(points @ self.rotation.T + self.translation - offset)

    def _static_parts(self) -> list[tuple[str, SurfaceMesh]]:
        d = self.dimensions
        scale = d.height / 1.70
        hips, torso, head = d.hips_box, d.torso_box, d.head_box
        parts: list[tuple[str, SurfaceMesh]] = []
        for name, box in (('trousers', hips), ('shirt', torso)):
            centre, size = box.center, box.size
            tube = elliptic_tube(size[0] / 2, size[1] / 2, box.bounds[4], box.bounds[5])
            parts.append(
                (name, tube.transformed(np.eye(3), np.array([centre[0], centre[1], 0.0])))
            )
        left_shoulder, right_shoulder = d.shoulder_position('left'), d.shoulder_position('right')
        across = left_shoulder - right_shoulder
        yoke = capsule(float(np.linalg.norm(across)), 1.15 * d.upper_arm_radius)
        rotation = frame_from_axis(across, np.array([0.0, 0.0, 1.0]))
        parts.append(('shirt', yoke.transformed(rotation, right_shoulder)))
        neck_bottom = torso.bounds[5] - 0.05 * scale
        neck_top = head.bounds[4] + 0.05 * scale
        neck = capsule(neck_top - neck_bottom, 0.05 * scale)
        neck_centre = np.array([torso.center[0], 0.0, neck_bottom])
        parts.append(('shirt', neck.transformed(np.eye(3), neck_centre)))
        head_mesh = ellipsoid(head.size / 2)
        parts.append(('head', head_mesh.transformed(np.eye(3), head.center)))
        return parts

    def _static_layer(self, offset: FloatArray) -> _Layer:
        camera, opts = self._camera, self.options
        width, height = camera.width, camera.height
        depth = np.full((height, width), np.inf, dtype=np.float32)
        colour = np.zeros((height * width, 3), dtype=np.uint8)
        labels = np.full(height * width, LABEL_WALL, dtype=np.uint8)

        # The wall: a plane at the set depth in the left camera, seen by both cameras.
        z = opts.background_depth
        half_w = 1.5 * z * max(camera.cx + 1, width - camera.cx) / camera.fx + abs(offset[0])
        half_h = 1.5 * z * max(camera.cy + 1, height - camera.cy) / camera.fy
        corners = np.array(
            [
                [-half_w, -half_h, z],
                [half_w, -half_h, z],
                [half_w, half_h, z],
                [-half_w, half_h, z],
            ]
        )
        wall = corners - offset
        tris = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
        frags = rasterize(camera, wall, tris, corners[:, :2].copy(), depth, cull_back_faces=False)
        colour[frags.pixels] = self._textures.wall.sample(frags.attributes).astype(np.uint8)

        parts = self._static_parts()
        for name, mesh in parts:
            local_centre = mesh.vertices.mean(axis=0)
            vertices = self._to_camera(mesh.vertices, offset)
            attributes = np.concatenate([mesh.surface, mesh.vertices - local_centre], axis=1)
            frags = rasterize(camera, vertices, mesh.triangles, attributes, depth)
            if frags.pixels.size == 0:
                continue
            normals = _triangle_normals(vertices, mesh.triangles)[frags.triangles]
            if name == 'head':
                values = self._head_colours(frags.attributes[:, 2:], normals)
            else:
                texture = self._textures.shirt if name == 'shirt' else self._textures.trousers
                shade = _lambert(normals, opts.ambient)
                values = texture.sample(frags.attributes[:, :2]) * shade[:, None]
            colour[frags.pixels] = np.clip(values, 0, 255).astype(np.uint8)
            labels[frags.pixels] = LABEL_HEAD if name == 'head' else LABEL_BODY
        return _Layer(colour.reshape(height, width, 3), depth, labels.reshape(height, width))

    def _head_colours(self, local: FloatArray, normals: FloatArray) -> FloatArray:
        """Face photo on the front (orthographic along the body x axis), hair and skin elsewhere.

        ``local`` is the surface point relative to the head centre in ``body`` axes.
        """
        semi = self.dimensions.head_box.size / 2
        face = self._textures.face
        fh, fw = face.shape[:2]
        # Body +y is the person's left, which a facing camera sees on the image's right, as
        # the photo shows it.
        col = np.clip(((local[:, 1] / semi[1] + 1.0) / 2.0 * fw).astype(np.int64), 0, fw - 1)
        row = np.clip(((1.0 - local[:, 2] / semi[2]) / 2.0 * fh).astype(np.int64), 0, fh - 1)
        photo = face[row, col].astype(np.float64)
        frontness = local[:, 0] / semi[0]
        towards_face = np.clip((frontness - 0.15) / 0.35, 0.0, 1.0)[:, None]
        hair = (local[:, 2] / semi[2] > 0.35) | (frontness < -0.2)
        plain = np.where(hair[:, None], self._textures.hair_bgr, self._textures.skin_bgr)
        values = towards_face * photo + (1.0 - towards_face) * plain
        # The photo is lit already: shade the head gently so the face stays recognisable.
        shade = _lambert(normals, 0.8)
        return np.asarray(values * shade[:, None])

    # ----------------------------------------------------------------- the arms
    def _arm_template(self) -> _ArmTemplate:
        d = self.dimensions
        scale = d.height / 1.70
        hand = 0.5 * scale * np.array(self.options.hand_size)
        # The sleeve's rounded cuff ends where the hand begins.
        sleeve = max(d.forearm_length - hand[2] - d.forearm_radius, 0.01)
        meshes = [
            capsule(d.upper_arm_length, d.upper_arm_radius),
            capsule(sleeve, d.forearm_radius),
            # The hand: a flat ellipsoid centred on the hand centre, palm facing along x_2.
            ellipsoid(hand, around=16, rings=10).transformed(
                np.eye(3), np.array([0.0, 0.0, d.forearm_length])
            ),
        ]
        merged, triangle_part = merge(meshes)
        vertex_part = np.concatenate(
            [np.full(m.vertices.shape[0], k, dtype=np.int64) for k, m in enumerate(meshes)]
        )
        return _ArmTemplate(merged, vertex_part, triangle_part)

    def _arm_frames(self, side: Side, angles: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotations ``(3, 3, 3)`` and origins ``(3, 3)`` of upper arm, forearm, hand in body."""
        theta = np.asarray(angles, dtype=np.float64)
        pose = arm_forward_kinematics(self.dimensions, side, theta)
        upper = R_BODY_SHOULDER @ shoulder_rotation(theta[0], theta[1], theta[2])
        fore = upper @ rot_x(-theta[3])
        if side == 'right':
            # Mirror the canonical frames through the sagittal plane, as proper rotations.
            upper = MIRROR_BODY @ upper @ MIRROR_BODY
            fore = MIRROR_BODY @ fore @ MIRROR_BODY
        rotations = np.stack([upper, fore, fore])
        origins = np.stack([pose.shoulder, pose.elbow, pose.elbow])
        return rotations, origins

    def _arms_in_body(self, left: FloatArray, right: FloatArray) -> FloatArray:
        template = self._arm.mesh.vertices
        out = []
        for side, angles in (('left', left), ('right', right)):
            rotations, origins = self._arm_frames(side, angles)  # type: ignore[arg-type]
            seg = self._arm.vertex_segment
            out.append(np.einsum('vij,vj->vi', rotations[seg], template) + origins[seg])
        return np.concatenate(out)

    # ----------------------------------------------------------------- frames
    def _noise_bank(self, rng: np.random.Generator) -> list[ImageU8]:
        shape = (self._camera.height, self._camera.width, 3)
        sigma = self.options.noise_sigma
        if sigma <= 0.0:
            return []
        return [
            np.clip(128.0 + sigma * rng.standard_normal(shape), 0, 255).astype(np.uint8)
            for _ in range(max(1, self.options.noise_bank) * 2)
        ]

    def _expose(self, colour: ImageU8, gain: float, offset: float) -> ImageU8:
        """Apply the global gain and offset and add sensor noise (saturating)."""
        if self._noise:
            noise = self._noise[int(self._rng.integers(len(self._noise)))]
            return np.asarray(cv2.addWeighted(colour, gain, noise, 1.0, offset - 128.0), np.uint8)
        if gain == 1.0 and offset == 0.0:
            return colour
        return np.asarray(cv2.addWeighted(colour, gain, colour, 0.0, offset), np.uint8)

    def _lighting(self, time_s: float) -> tuple[float, float]:
        opts, p = self.options, self._phases
        gain = 1.0 + opts.gain_drift * (
            0.7 * np.sin(2 * np.pi * time_s / 9.0 + p[0])
            + 0.3 * np.sin(2 * np.pi * time_s / 3.7 + p[1])
        )
        offset = opts.offset_drift * np.sin(2 * np.pi * time_s / 13.0 + p[2])
        return float(gain), float(offset)

    def render(
        self,
        left_angles: FloatArray,
        right_angles: FloatArray,
        time_s: float = 0.0,
        clean: bool = False,
    ) -> StereoRender:
        """Render both cameras with the arms at the given canonical angles.

        Args:
            left_angles: ``theta1..theta4`` of the left arm.
            right_angles: ``theta1..theta4`` of the right arm (canonical convention).
            time_s: scene time, drives the lighting drift.
            clean: skip lighting drift and noise (exact texture values, for tests).

        Returns:
            The images (BGR), depth buffers and part labels of both cameras.

        """
        body_vertices = self._arms_in_body(np.asarray(left_angles), np.asarray(right_angles))
        triangles, triangle_segment, surface = self._arms_topology
        gain, offset = self._lighting(time_s)
        images: list[ImageU8] = []
        depths: list[DepthImage] = []
        part_labels: list[ImageU8] = []
        for k, layer in enumerate(self._layers):
            camera_offset = self._right_offset if k == 1 else np.zeros(3)
            vertices = self._to_camera(body_vertices, camera_offset)
            depth = layer.depth.copy()
            colour = layer.colour.copy()
            labels = layer.labels.copy()
            frags = rasterize(self._camera, vertices, triangles, surface, depth)
            if frags.pixels.size:
                normals = _triangle_normals(vertices, triangles)[frags.triangles]
                shade = _lambert(normals, self.options.ambient)
                is_hand = triangle_segment[frags.triangles] == 2
                values = (
                    np.where(
                        is_hand[:, None],
                        self._textures.skin.sample(frags.attributes),
                        self._textures.shirt.sample(frags.attributes),
                    )
                    * shade[:, None]
                )
                colour.reshape(-1, 3)[frags.pixels] = np.clip(values, 0, 255).astype(np.uint8)
                labels.reshape(-1)[frags.pixels] = self._arm_labels[frags.triangles]
            if not clean:
                camera_gain = gain * (self.options.right_gain if k == 1 else 1.0)
                colour = self._expose(colour, camera_gain, offset)
            images.append(colour)
            depths.append(depth)
            part_labels.append(labels)
        return StereoRender(
            images[0], images[1], depths[0], depths[1], part_labels[0], part_labels[1]
        )
