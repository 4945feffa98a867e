//! The detection node: markers in the colour camera's images, placed in the world, fused into
//! inspection targets with their viewpoints.
//!
//! Each image (at most `rate_hz`; the others are skipped and counted) is converted to grey and
//! searched for markers (`uav_autonomy::aruco`); each marker's pose comes from its corners and the
//! camera info, and its world pose from the body pose interpolated at the image's stamp and the
//! camera's extrinsics (eq. 2). `uav/<id>/detections` carries every image's markers. Sightings of
//! one id are fused; once enough agree, the marker is a target: its viewpoints (eqs. 3-4) are
//! checked against the map mirrored from `uav/<id>/map` and published on `uav/<id>/targets` each
//! time the estimate gains a sighting.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use tokio::sync::watch;
use uav_autonomy::aruco::{
    CameraModel, Detector, DetectorParams, Dictionary, GrayImage, MarkerPose, estimate_pose,
};
use uav_autonomy::inspection::fusion::{Fused, MarkerFusion, Sighting};
use uav_autonomy::inspection::viewpoints::{self, Placement, TargetViewpoints};
use uav_autonomy::inspection::world_from_marker;
use uav_autonomy::plan::env::{DroneShape, Environment, UnknownPolicy, Validity};
use uav_autonomy::world::World;
use uav_protocol::clock::secs_to_ns;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{
    self, Image, InspectionTarget, MarkerDetection, MarkerDetectionArray, Pose, ViewpointStatus,
};
use uav_protocol::{Bus, BusError, Clock};

use super::mapping::MapMirror;
use crate::config_detection::DetectionConfig;

/// Safety margin around the drone's radius for viewpoints, m.
const VIEWPOINT_MARGIN_M: f64 = 0.1;

/// Counters the health node can report.
#[derive(Debug, Default)]
pub struct DetectionStats {
    /// Images searched.
    pub processed_frames: AtomicU64,
    /// Images skipped by the rate cap or while busy.
    pub skipped_frames: AtomicU64,
    /// Markers found.
    pub markers: AtomicU64,
}

/// Detection without I/O: an image, the camera, the body pose at its stamp in; the markers out.
pub struct Perception {
    detector: Detector,
    config: DetectionConfig,
    body_from_camera: Isometry3<f64>,
    /// Fused sightings.
    pub fusion: MarkerFusion,
}

impl Perception {
    /// A detector for `config` with the colour camera at `body_from_camera`.
    pub fn new(config: DetectionConfig, body_from_camera: Isometry3<f64>) -> Self {
        let detector = Detector::new(Dictionary::predefined(config.dictionary), DetectorParams::default());
        Self { detector, fusion: MarkerFusion::new(config.fusion), config, body_from_camera }
    }

    /// The markers in `image`, with world poses when `world_from_body` is known; each placed one
    /// is added to the fusion and returned with its updated estimate.
    pub fn process(
        &mut self,
        image: &Image,
        camera: &CameraModel,
        world_from_body: Option<&Isometry3<f64>>,
    ) -> Result<(MarkerDetectionArray, Vec<(u32, Fused)>), String> {
        let grey = GrayImage::from_encoded(
            &image.encoding,
            image.width as usize,
            image.height as usize,
            image.step as usize,
            &image.data,
        )
        .map_err(|e| e.to_string())?;
        let mut detections = Vec::new();
        let mut fused = Vec::new();
        for m in self.detector.detect(&grey) {
            let side = self.config.side_of(m.id);
            let Some(pose) = estimate_pose(camera, &m.corners, side) else { continue };
            if pose.reprojection_error_px > self.config.max_reprojection_px {
                continue;
            }
            let world = world_from_body
                .map(|b| world_from_marker(b, &self.body_from_camera, &pose.camera_from_marker));
            if let (Some(b), Some(w)) = (world_from_body, world)
                && let Some(f) = self.fusion.add_sighting(m.id, self.sighting(b, w, &pose))
            {
                fused.push((m.id, f));
            }
            let as_msg = |p: &Isometry3<f64>| Pose::new(p.translation.vector, p.rotation);
            detections.push(MarkerDetection {
                marker_id: m.id,
                dictionary: self.detector.dictionary().name.to_string(),
                side_m: side,
                corners_px: std::array::from_fn(|i| m.corners[i / 2][i % 2]),
                camera_from_marker: as_msg(&pose.camera_from_marker),
                // Unknown without a body pose at the stamp: NaN, as ROS marks unknown values.
                world_from_marker: world
                    .as_ref()
                    .map_or_else(|| Pose::new(Vector3::repeat(f64::NAN), UnitQuaternion::identity()), as_msg),
                reprojection_error_px: pose.reprojection_error_px,
                covariance: std::array::from_fn(|i| pose.covariance[(i / 6, i % 6)]),
            });
        }
        Ok((MarkerDetectionArray { header: image.header.clone(), detections }, fused))
    }

    /// A sighting at world pose `w`, with the pose's other solution when it fits the corners
    /// well enough to be accepted itself: the fusion decides between the two with other views.
    fn sighting(&self, world_from_body: &Isometry3<f64>, w: Isometry3<f64>, pose: &MarkerPose) -> Sighting {
        match pose.alternative {
            Some(alternative) if pose.alternative_error_px <= self.config.max_reprojection_px => {
                Sighting::ambiguous(
                    w,
                    pose.reprojection_error_px,
                    world_from_marker(world_from_body, &self.body_from_camera, &alternative),
                    pose.alternative_error_px,
                    self.fusion.params().corner_sigma_px,
                )
            }
            _ => Sighting::certain(w),
        }
    }
}

/// A target estimate moved this far is published again, m and degrees.
const REPUBLISH_M: f64 = 0.02;
const REPUBLISH_DEG: f64 = 1.0;

fn moved(old: &Isometry3<f64>, new: &Isometry3<f64>) -> bool {
    (old.translation.vector - new.translation.vector).norm() > REPUBLISH_M
        || old.rotation.angle_to(&new.rotation).to_degrees() > REPUBLISH_DEG
}

fn viewpoint_msg(v: &viewpoints::Viewpoint, placement: Placement, reason: &str) -> msg::Viewpoint {
    msg::Viewpoint {
        name: v.name.to_string(),
        position: msg::Point { x: v.position.x, y: v.position.y, z: v.position.z },
        yaw_rad: v.yaw_rad,
        status: match placement {
            Placement::Ideal => ViewpointStatus::Ideal,
            Placement::Adjusted => ViewpointStatus::Adjusted,
            Placement::Infeasible => ViewpointStatus::Infeasible,
        },
        reason: reason.to_string(),
    }
}

/// The wire form of a target.
pub fn target_msg(id: u32, fused: &Fused, v: &TargetViewpoints, header: msg::Header) -> InspectionTarget {
    let vp = |x| viewpoint_msg(x, v.placement, &v.reason);
    InspectionTarget {
        header,
        marker_id: id,
        world_from_marker: Pose::new(
            fused.world_from_marker.translation.vector,
            fused.world_from_marker.rotation,
        ),
        sightings: fused.inliers as u32,
        standoff_m: v.standoff_m,
        square_side_m: v.square_side_m,
        approach: vp(&v.approach),
        square: [vp(&v.square[0]), vp(&v.square[1]), vp(&v.square[2]), vp(&v.square[3])],
        feasible: v.placement != Placement::Infeasible,
        reason: v.reason.clone(),
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Runs the detection node for drone `id` until `shutdown`.
#[allow(clippy::too_many_arguments)]
pub async fn run(
    id: Id,
    config: DetectionConfig,
    body_from_rgb: Isometry3<f64>,
    world: World,
    map_params: uav_autonomy::map::MapParams,
    bus: Bus,
    clock: Clock,
    mut shutdown: watch::Receiver<bool>,
    stats: Arc<DetectionStats>,
) -> Result<(), BusError> {
    let images = bus.subscriber(&keys::rgb(&id)).await?;
    let infos = bus.subscriber(&keys::rgb_info(&id)).await?;
    let poses = bus.subscriber(&keys::pose(&id)).await?;
    let deltas = bus.subscriber(&keys::map_delta(&id)).await?;
    let mut detections_pub = bus.publisher(&keys::detections(&id)).await?;
    let mut targets_pub = bus.publisher(&keys::targets(&id)).await?;
    let period_ns = secs_to_ns(1.0 / config.rate_hz);
    let perception = Arc::new(Mutex::new(Perception::new(config.clone(), body_from_rgb)));
    let mut pose_buffer = crate::camera_info::frame_poses();
    let mut mirror = MapMirror::new(map_params);
    let mut camera: Option<CameraModel> = None;
    let mut next_frame_ns = 0u64;
    // The last published estimate of each target.
    let mut published: BTreeMap<u32, Isometry3<f64>> = BTreeMap::new();
    let shape = DroneShape::Sphere { radius_m: world.drone.radius_m };
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => if *shutdown.borrow() { break },
            pose = poses.recv() => {
                let Ok(m) = pose else { break };
                if let Some(p) = m.msg.pose.to_isometry() {
                    pose_buffer.push(m.msg.header.stamp.as_ns() as i64, p);
                }
            }
            info = infos.recv() => {
                let Ok(m) = info else { break };
                camera = Some(crate::camera_info::camera_model(&m.msg));
            }
            delta = deltas.recv() => {
                let Ok(d) = delta else { break };
                mirror.apply(&d.msg);
                mirror.catch_up(&bus, &id, clock.now_ns()).await;
            }
            image = images.recv() => {
                let Ok(m) = image else { break };
                let stamp = m.msg.header.stamp.as_ns();
                let Some(cam) = camera else { continue };
                if stamp < next_frame_ns {
                    stats.skipped_frames.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                next_frame_ns = stamp.saturating_add(period_ns);
                let body = pose_buffer.at(stamp as i64).ok();
                let p = perception.clone();
                let done = clock.compute(move || lock(&p).process(&m.msg, &cam, body.as_ref())).await;
                let (array, fused) = match done {
                    Ok(Ok(r)) => r,
                    Ok(Err(e)) => {
                        tracing::warn!("detection: bad image: {e}");
                        continue;
                    }
                    Err(e) => {
                        tracing::error!("detection: {e}");
                        continue;
                    }
                };
                stats.processed_frames.fetch_add(1, Ordering::Relaxed);
                stats.markers.fetch_add(array.detections.len() as u64, Ordering::Relaxed);
                let header = msg::Header::new(stamp, "world");
                if !array.detections.is_empty() {
                    detections_pub.put(&array).await?;
                }
                for (marker, f) in fused {
                    let is_target = lock(&perception).fusion.is_target(&f);
                    // A full window keeps its count while the pose still settles (closer views
                    // outvote distant ambiguous ones): a target goes out again when it moved.
                    if !is_target || published.get(&marker).is_some_and(|p| !moved(p, &f.world_from_marker)) {
                        continue;
                    }
                    published.insert(marker, f.world_from_marker);
                    let params = config.viewpoints_for(marker, config.viewpoints);
                    let (map, bounds, pose) = (mirror.map().clone(), world.bounds, f.world_from_marker);
                    // Tens of sight lines through the map: off the async runtime.
                    let placed = clock.compute(move || {
                        let env = Environment::map(map, bounds, UnknownPolicy::Free);
                        viewpoints::place(&pose, &params, &Validity::new(&env, shape, VIEWPOINT_MARGIN_M, 0.1))
                    })
                    .await;
                    let Ok(v) = placed else { continue };
                    if v.placement == Placement::Infeasible {
                        tracing::warn!("marker {marker}: no feasible viewpoints: {}", v.reason);
                    }
                    targets_pub.put(&target_msg(marker, &f, &v, header.clone())).await?;
                }
            }
        }
    }
    Ok(())
}
