"""sensor_msgs/CameraInfo <-> the core camera calibration."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from mocap_ros.core.camera_info import (
    CameraCalibration,
    StereoCalibration,
    calibration_from_fields,
    roi_of,
)


def calibration_to_msg(calibration: CameraCalibration, stamp: Time, frame_id: str) -> CameraInfo:
    """Build the CameraInfo message of ``calibration`` (no binning, full-image ROI)."""
    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(calibration.width), int(calibration.height)
    msg.distortion_model = calibration.distortion_model
    msg.d = [float(v) for v in calibration.D.reshape(-1)]
    msg.k = [float(v) for v in calibration.K.reshape(-1)]
    msg.r = [float(v) for v in calibration.R.reshape(-1)]
    msg.p = [float(v) for v in calibration.P.reshape(-1)]
    return msg


def restamped(template: CameraInfo, stamp: Time) -> CameraInfo:
    """A new CameraInfo holding ``template``'s calibration under ``stamp``.

    A message is never changed once published: in ``mocap_container`` the subscribers of the
    same process receive the published object itself (:mod:`mocap_ros.ros.intra_process`), so
    a driver that reused one message per camera would change frames still queued. About 25 µs.
    """
    return CameraInfo(
        header=Header(stamp=stamp, frame_id=template.header.frame_id),
        height=template.height, width=template.width,
        distortion_model=template.distortion_model,
        d=template.d, k=template.k, r=template.r, p=template.p,
        binning_x=template.binning_x, binning_y=template.binning_y, roi=template.roi,
    )


def msg_to_calibration(msg: CameraInfo, name: str = '') -> CameraCalibration:
    """Return the validated calibration of the images ``msg`` describes (binning, ROI applied).

    Raises:
        ValueError: the message is uncalibrated (all zeros) or malformed.

    """
    calibration = calibration_from_fields(
        msg.width, msg.height, name or msg.header.frame_id, msg.distortion_model, msg.d,
        msg.k, msg.r, msg.p, msg.binning_x, msg.binning_y, roi_of(msg))
    calibration.validate()
    return calibration


def msgs_to_stereo(left: CameraInfo, right: CameraInfo) -> StereoCalibration:
    """Return the validated stereo calibration of a left/right CameraInfo pair.

    Raises:
        ValueError: either message is invalid, or they do not form a rectified pair.

    """
    stereo = StereoCalibration(msg_to_calibration(left, 'left camera_info'),
                               msg_to_calibration(right, 'right camera_info'))
    stereo.validate()
    return stereo
