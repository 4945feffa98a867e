//! What the camera nodes (mapping, detection) share: `sensor_msgs/CameraInfo` as a camera model,
//! and the pose buffer that places each frame at its own stamp.

use uav_autonomy::camera::CameraModel;
use uav_autonomy::pose_buffer::PoseBuffer;
use uav_protocol::msg::CameraInfo;

/// Poses kept for placing frames: 4 s at PX4's 50 Hz odometry.
const POSE_BUFFER_LEN: usize = 200;
/// A frame stamped up to this much after the latest pose gets the latest pose, ns.
const POSE_NEWER_TOLERANCE_NS: i64 = 50_000_000;

/// An empty buffer of body poses for placing camera frames.
pub fn frame_poses() -> PoseBuffer {
    PoseBuffer::new(POSE_BUFFER_LEN, POSE_NEWER_TOLERANCE_NS)
}

/// The camera a `CameraInfo` describes: K, and D for the plumb-bob model (other distortion models
/// are not understood and are taken as undistorted).
pub fn camera_model(info: &CameraInfo) -> CameraModel {
    let mut cam = CameraModel::pinhole(info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5]);
    if matches!(info.distortion_model.as_str(), "plumb_bob" | "") {
        for (slot, v) in cam.distortion.iter_mut().zip(&info.d) {
            *slot = *v;
        }
    }
    cam
}
