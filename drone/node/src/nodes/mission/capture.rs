//! Inspection captures: at each viewpoint, the newest colour image after the drone settled, the body
//! pose at its stamp, and where the marker (its fused pose) falls in it, on `uav/<id>/capture` for the
//! ground's report.

use nalgebra::Isometry3;
use uav_autonomy::aruco::pose::model_corners;
use uav_autonomy::camera::CameraModel;
use uav_autonomy::pose_buffer::PoseBuffer;
use uav_protocol::bus::{Publisher, Subscriber};
use uav_protocol::clock::secs_to_ns;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{self, CameraInfo, Image, InspectionCapture, Pose, PoseStamped};
use uav_protocol::{Bus, BusError};

use crate::camera_info::{camera_model, frame_poses};

/// An image must come within this long of asking, s of simulated time.
pub const IMAGE_PATIENCE_S: f64 = 5.0;

/// The colour camera as the captures need it.
pub struct Camera {
    images: Subscriber<Image>,
    infos: Subscriber<CameraInfo>,
    poses: Subscriber<PoseStamped>,
    out: Publisher<InspectionCapture>,
    model: Option<CameraModel>,
    buffer: PoseBuffer,
    newest: Option<Image>,
    mount: Isometry3<f64>,
    /// Captures published.
    pub count: u32,
}

/// Where the marker's corners fall in the image (TL, TR, BR, BL as x, y pairs) and whether all four
/// are inside it, in front of the camera.
pub fn marker_box(
    camera: &CameraModel,
    world_from_camera: &Isometry3<f64>,
    world_from_marker: &Isometry3<f64>,
    side_m: f64,
) -> ([f64; 8], bool) {
    let camera_from_marker = world_from_camera.inverse() * world_from_marker;
    let mut corners = [f64::NAN; 8];
    let mut inside = true;
    for (k, m) in model_corners(side_m).iter().enumerate() {
        match camera.project(&(camera_from_marker * m)) {
            Some([x, y]) => {
                corners[2 * k] = x;
                corners[2 * k + 1] = y;
                let (w, h) = (f64::from(camera.width), f64::from(camera.height));
                inside &= (-0.5..w - 0.5).contains(&x) && (-0.5..h - 0.5).contains(&y);
            }
            None => inside = false,
        }
    }
    (corners, inside)
}

impl Camera {
    /// Subscribes drone `id`'s colour camera; `mount` is its mount.
    pub async fn new(bus: &Bus, id: &Id, mount: Isometry3<f64>) -> Result<Self, BusError> {
        Ok(Self {
            images: bus.subscriber(&keys::rgb(id)).await?,
            infos: bus.subscriber(&keys::rgb_info(id)).await?,
            poses: bus.subscriber(&keys::pose(id)).await?,
            out: bus.publisher(&keys::capture(id)).await?,
            model: None,
            buffer: frame_poses(),
            newest: None,
            mount,
            count: 0,
        })
    }

    /// Takes in what arrived; the newest image stamped at or after `since_ns`, if any.
    fn poll(&mut self, since_ns: u64) -> Option<&Image> {
        for p in self.poses.drain() {
            if let Some(pose) = p.msg.pose.to_isometry() {
                self.buffer.push(p.msg.header.stamp.as_ns() as i64, pose);
            }
        }
        for i in self.infos.drain() {
            self.model = Some(camera_model(&i.msg));
        }
        for i in self.images.drain() {
            self.newest = Some(i.msg);
        }
        self.newest.as_ref().filter(|i| i.header.stamp.as_ns() >= since_ns)
    }

    /// The capture of marker `marker_id` (pose `world_from_marker`, side `side_m`) at `viewpoint`
    /// from the newest image stamped at or after `since_ns`, or `None` while there is none (or no
    /// camera info or pose to place it yet).
    pub fn take(
        &mut self,
        since_ns: u64,
        marker_id: u32,
        viewpoint: &str,
        world_from_marker: &Isometry3<f64>,
        side_m: f64,
    ) -> Option<InspectionCapture> {
        let image = self.poll(since_ns)?.clone();
        let camera = self.model?;
        let stamp = image.header.stamp.as_ns();
        let world_from_body = self.buffer.at(stamp as i64).ok()?;
        let (marker_corners_px, marker_in_view) =
            marker_box(&camera, &(world_from_body * self.mount), world_from_marker, side_m);
        Some(InspectionCapture {
            header: msg::Header::new(stamp, "world"),
            marker_id,
            viewpoint: viewpoint.to_string(),
            image,
            world_from_body: Pose::new(world_from_body.translation.vector, world_from_body.rotation),
            marker_corners_px,
            marker_in_view,
        })
    }

    /// Publishes a capture.
    pub async fn publish(&mut self, capture: &InspectionCapture) -> Result<(), BusError> {
        self.count += 1;
        self.out.put(capture).await
    }
}

/// How long to wait between looks for a new image, ns.
pub const POLL_NS: u64 = 100_000_000;
/// The same in passing a corner, ns: under a frame period, so the image is the one after the pass.
pub const PASSING_POLL_NS: u64 = 20_000_000;

/// Patience in ns.
pub fn patience_ns() -> u64 {
    secs_to_ns(IMAGE_PATIENCE_S)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;

    #[test]
    fn a_marker_straight_ahead_is_in_the_box_and_one_behind_is_not() {
        let camera = CameraModel::pinhole(640, 480, 600.0, 600.0, 319.5, 239.5);
        let world_from_camera = Isometry3::identity();
        // Facing the camera 2 m ahead: the marker's z points back at it.
        let ahead = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 2.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let (c, inside) = marker_box(&camera, &world_from_camera, &ahead, 0.2);
        assert!(inside);
        // TL is left of and above the centre, as OpenCV orders the corners.
        assert!(c[0] < 319.5 && c[1] < 239.5, "{c:?}");
        assert!((c[2] - c[0] - 60.0).abs() < 1e-6, "0.2 m at 2 m with f = 600 is 60 px: {c:?}");
        let behind = Isometry3::translation(0.0, 0.0, -2.0);
        assert!(!marker_box(&camera, &world_from_camera, &behind, 0.2).1);
        let aside = Isometry3::translation(3.0, 0.0, 2.0);
        assert!(!marker_box(&camera, &world_from_camera, &aside, 0.2).1);
    }
}
