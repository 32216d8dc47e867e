"""Synthetic stereo scenes with ground truth (ROS-free).

Modules:
    raster: vectorised z-buffer triangle rasteriser of a pinhole camera.
    primitives: dense closed meshes (capsules, ellipsoids, elliptic tubes) with surface
        coordinates.
    textures: clothing, wall and skin textures and the face photo.
    renderer: :class:`~mocap_ros.core.synth.renderer.StereoRenderer`, the body model drawn
        into both cameras of a rectified rig, with depth buffers and part labels.
    scene: person and camera placement, per-frame ground truth in the left optical frame.
    gestures: built-in motions of both arms as functions of time.
    retarget: BVH motion capture turned into the model's canonical arm angles.
    live: :class:`~mocap_ros.core.synth.live.SyntheticStereoSource` for the stereo driver.
    calibration: conversions to and from :mod:`mocap_ros.core.camera_info`.
"""
