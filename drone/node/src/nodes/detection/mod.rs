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
use std::sync::atomic::AtomicU64;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use uav_autonomy::aruco::{
    CameraModel, Detector, DetectorParams, Dictionary, GrayImage, MarkerPose, estimate_pose,
};
use uav_autonomy::executive::StatedSides;
use uav_autonomy::inspection::fusion::{Fused, MarkerFusion, Sighting};
use uav_autonomy::inspection::size::{DepthView, SideEstimate, face_normal, measure_side};
use uav_autonomy::inspection::viewpoints::{self, Placement, TargetViewpoints};
use uav_autonomy::inspection::world_from_marker;
use uav_protocol::msg::{
    self, Image, InspectionTarget, MarkerDetection, MarkerDetectionArray, Pose, ViewpointStatus,
};

use crate::config_detection::DetectionConfig;

mod node;
mod targets;
pub use node::DetectionNode;
pub use targets::{TargetBook, Verdict};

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
    /// Each id's side as the depth camera measures it.
    sides: BTreeMap<u32, SideEstimate>,
    /// The sides the running mission states (over `config.marker_sizes`).
    mission_sides: StatedSides,
}

/// The side marker poses assume, and where it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct Side {
    /// The printed side, m.
    pub side_m: f64,
    /// Why the mission's stated side is not to be trusted (the depth camera measures another),
    /// if it is not.
    pub dispute: Option<String>,
}

impl Perception {
    /// A detector for `config` with the colour camera at `body_from_camera`.
    pub fn new(config: DetectionConfig, body_from_camera: Isometry3<f64>) -> Self {
        let detector = Detector::new(Dictionary::predefined(config.dictionary), DetectorParams::default());
        Self {
            detector,
            fusion: MarkerFusion::new(config.fusion),
            config,
            body_from_camera,
            sides: BTreeMap::new(),
            mission_sides: StatedSides::default(),
        }
    }

    /// Takes the sides a mission states; true if they changed. Sightings placed by the old sides
    /// are then dropped, since their distances scale with the side assumed.
    pub fn state_sides(&mut self, sides: StatedSides) -> bool {
        if sides == self.mission_sides {
            return false;
        }
        self.mission_sides = sides;
        self.fusion = MarkerFusion::new(self.config.fusion);
        true
    }

    /// The side stated for marker `id`: the mission's (by id, then for all), else `drone.toml`'s.
    fn stated(&self, id: u32) -> Option<f64> {
        self.mission_sides.of(id).or_else(|| self.config.marker_sizes.get(&id).copied())
    }

    /// The side marker `id`'s poses assume: the stated one where the mission or `drone.toml`
    /// states one (disputed if the depth camera measures another), else the measured one, else
    /// the default.
    pub fn side_of(&self, id: u32) -> Side {
        let measured = self.sides.get(&id);
        match self.stated(id) {
            Some(stated) => Side { side_m: stated, dispute: measured.and_then(|m| m.disputes(stated)) },
            None => Side {
                side_m: measured.and_then(SideEstimate::side).map_or(self.config.marker_size_m, |r| r.side_m),
                dispute: None,
            },
        }
    }

    /// The markers in `image`, with world poses when `world_from_body` is known; each placed one
    /// is added to the fusion and returned with its updated estimate. With a `depth` image near
    /// the stamp, each marker's side is measured too.
    pub fn process(
        &mut self,
        image: &Image,
        camera: &CameraModel,
        world_from_body: Option<&Isometry3<f64>>,
        depth: Option<&DepthView<'_>>,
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
            let assumed = self.side_of(m.id).side_m;
            let Some(mut pose) = estimate_pose(camera, &m.corners, assumed) else { continue };
            if pose.reprojection_error_px > self.config.max_reprojection_px {
                continue;
            }
            let mut side = assumed;
            if let (Some(b), Some(d)) = (world_from_body, depth) {
                let t = pose.camera_from_marker.translation.vector;
                let relative_sigma = pose.covariance[(2, 2)].max(0.0).sqrt() / t.z.max(1e-3);
                let world_from_rgb = b * self.body_from_camera;
                let stated = self.stated(m.id).is_some();
                if let Some(r) =
                    measure_side(&world_from_rgb, &pose.camera_from_marker, assumed, relative_sigma, d)
                {
                    let estimate = self.sides.entry(m.id).or_default();
                    estimate.add(r);
                    // Until enough readings pool, this sighting's own (unless the mission states it).
                    if !stated {
                        side = estimate.side().map_or(r.side_m, |p| p.side_m);
                    }
                }
            }
            if (side - assumed).abs() > 1e-9 {
                let Some(again) = estimate_pose(camera, &m.corners, side) else { continue };
                pose = again;
            }
            let mut world = world_from_body
                .map(|b| world_from_marker(b, &self.body_from_camera, &pose.camera_from_marker));
            // The face's normal from the depth settles the orientation the corners leave ambiguous.
            let normal = match (&world, depth) {
                (Some(w), Some(d)) => face_normal(&Point3::from(w.translation.vector), side, d),
                _ => None,
            };
            if let (Some(w), Some(n)) = (world.as_mut(), normal) {
                w.rotation = on_normal(&w.rotation, &n);
            }
            if let (Some(b), Some(w)) = (world_from_body, world) {
                let sighting = match normal {
                    Some(_) => Sighting::certain(w),
                    None => self.sighting(b, w, &pose),
                };
                if let Some(f) = self.fusion.add_sighting(m.id, sighting.read_with(m.margin_bits)) {
                    fused.push((m.id, f));
                }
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

    /// Whether fused marker `id` may be published as a target, given the targets already out: its
    /// id read consistently, and its place neither won by another id nor already another target's.
    /// `Err` names the conflict.
    pub fn may_target<'a>(
        &self,
        id: u32,
        fused: &Fused,
        mut published: impl Iterator<Item = (u32, &'a Isometry3<f64>)>,
    ) -> Result<bool, String> {
        if !self.fusion.is_target(fused) {
            return Ok(false);
        }
        let place = fused.world_from_marker.translation.vector;
        let near =
            |p: &Isometry3<f64>| (p.translation.vector - place).norm() < self.fusion.params().conflict_m;
        if let Some((other, _)) = published.find(|(other, p)| *other != id && near(p)) {
            return Err(format!("marker {other}, already a target, is at the place of marker {id}"));
        }
        if let Some((other, f)) = self.fusion.rival(id, fused) {
            return Err(format!(
                "marker {other} ({} sightings read) wins the place of marker {id} ({} read)",
                f.read, fused.read
            ));
        }
        Ok(true)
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

/// `rotation` turned the least that puts its z (a marker's normal) on `normal`.
fn on_normal(rotation: &UnitQuaternion<f64>, normal: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = rotation * Vector3::z();
    UnitQuaternion::rotation_between(&z, normal).map_or(*rotation, |turn| turn * rotation)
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

/// The wire form of a target whose pose assumes `side`.
pub fn target_msg(
    id: u32,
    fused: &Fused,
    side: &Side,
    v: &TargetViewpoints,
    header: msg::Header,
) -> InspectionTarget {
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
        marker_side_m: side.side_m,
        side_dispute: side.dispute.clone().unwrap_or_default(),
        position_spread_m: fused.position_spread_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_missions_side_wins_and_a_new_statement_drops_the_sightings() {
        let mut config = crate::config_detection::RawDetection::default().validate("drone.toml").unwrap();
        config.marker_sizes.insert(3, 0.3);
        let mut p = Perception::new(config, Isometry3::identity());
        assert_eq!(p.side_of(3).side_m, 0.3, "drone.toml's");
        let mission = StatedSides { all_m: Some(0.1), by_id_m: BTreeMap::new() };
        assert!(p.state_sides(mission.clone()));
        assert!(!p.state_sides(mission), "the same statement again changes nothing");
        assert_eq!((p.side_of(3).side_m, p.side_of(9).side_m), (0.1, 0.1));
    }
}
