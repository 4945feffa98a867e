//! The detection node's state machine: images, depth, poses, camera infos, map deltas and mission
//! statuses in; detections and targets out. The search through an image and the placement of a
//! target's viewpoints are work the host runs off the async threads.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use uav_autonomy::aruco::CameraModel;
use uav_autonomy::executive::StatedSides;
use uav_autonomy::inspection::fusion::Fused;
use uav_autonomy::inspection::size::DepthView;
use uav_autonomy::inspection::viewpoints::{self, Placement, TargetViewpoints, ViewpointParams};
use uav_autonomy::map::depth::DepthPixels;
use uav_autonomy::plan::env::{DroneShape, Environment, UnknownPolicy, Validity};
use uav_autonomy::pose_buffer::PoseBuffer;
use uav_autonomy::world::Bounds;
use uav_planning::mirror::MapMirror;
use uav_protocol::bus::note_malformed;
use uav_protocol::clock::{StampNs, secs_to_ns};
use uav_protocol::keys::{self, Id, Key};
use uav_protocol::msg::{self, CameraInfo, Image, MarkerDetectionArray, PoseStamped};
use uav_protocol::{Computed, Envelope, Input, Message, Node, Outbox};

use super::{DetectionStats, Perception, Side, TargetBook, VIEWPOINT_MARGIN_M, Verdict, target_msg};
use crate::config_detection::DetectionConfig;
use crate::config_sensing::Cameras;

/// Depth frames kept to pair with colour ones.
const DEPTH_FRAMES: usize = 4;
/// A depth frame farther than this from a colour frame's stamp is not paired with it, ns. The
/// marker stands still and each frame is placed with the body pose at its own stamp, so the two
/// need not be simultaneous: 1.5 periods of a 15 Hz stream, whichever arrives first.
const DEPTH_PAIRING_NS: u64 = 100_000_000;

/// Work and request tokens.
const SEARCH: u64 = 0;
const PLACE: u64 = 1;
const SNAPSHOT: u64 = 2;

/// What the search through one image gives back: the perception (moved into the work and out
/// again, so no lock is needed), and the image's markers with their fused estimates.
type Searched = (Perception, Result<(MarkerDetectionArray, Vec<(u32, Fused)>), String>);

/// A target's viewpoints, placed.
struct Placed {
    marker: u32,
    fused: Fused,
    side: Side,
    header: msg::Header,
    viewpoints: TargetViewpoints,
}

/// The keys the node reads and writes for its drone.
struct Keys {
    rgb: Key<Image>,
    rgb_info: Key<CameraInfo>,
    depth: Key<Image>,
    depth_info: Key<CameraInfo>,
    pose: Key<PoseStamped>,
    map_delta: Key<msg::MapDelta>,
    status: Key<msg::MissionStatus>,
}

/// The detection node of one drone (see the module docs of [`super`]).
pub struct DetectionNode {
    id: Id,
    keys: Keys,
    config: DetectionConfig,
    cameras: Cameras,
    bounds: Bounds,
    shape: DroneShape,
    stats: Arc<DetectionStats>,
    /// `None` only while an image's search runs.
    perception: Option<Perception>,
    book: TargetBook,
    mirror: MapMirror,
    poses: PoseBuffer,
    camera: Option<CameraModel>,
    depth_camera: Option<CameraModel>,
    depth_frames: VecDeque<Arc<Image>>,
    period_ns: u64,
    next_frame_ns: StampNs,
}

impl DetectionNode {
    /// The node of drone `id`, its viewpoints inside `bounds` for a drone of `radius_m`, its map
    /// mirrored in the voxels of `map`; it counts what it does into `stats`.
    pub fn new(
        id: Id,
        config: DetectionConfig,
        cameras: Cameras,
        (bounds, radius_m): (Bounds, f64),
        map: uav_autonomy::map::MapParams,
        stats: Arc<DetectionStats>,
    ) -> Self {
        let keys = Keys {
            rgb: keys::rgb(&id),
            rgb_info: keys::rgb_info(&id),
            depth: keys::depth(&id),
            depth_info: keys::depth_info(&id),
            pose: keys::pose(&id),
            map_delta: keys::map_delta(&id),
            status: keys::mission_status(&id),
        };
        Self {
            keys,
            perception: Some(Perception::new(config.clone(), cameras.body_from_rgb)),
            period_ns: secs_to_ns(1.0 / config.rate_hz),
            id,
            config,
            cameras,
            bounds,
            shape: DroneShape::Sphere { radius_m },
            stats,
            book: TargetBook::default(),
            mirror: MapMirror::new(map),
            poses: crate::camera_info::frame_poses(),
            camera: None,
            depth_camera: None,
            depth_frames: VecDeque::with_capacity(DEPTH_FRAMES + 1),
            next_frame_ns: 0,
        }
    }

    fn on_image(&mut self, image: Image, out: &mut Outbox) {
        let stamp = image.header.stamp.as_ns();
        let Some(camera) = self.camera else { return };
        // Over the rate, or (never expected: hosts return the work's result before the next event)
        // while the last image's search still holds the perception.
        if stamp < self.next_frame_ns || self.perception.is_none() {
            self.stats.skipped_frames.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let Some(mut perception) = self.perception.take() else { return };
        self.next_frame_ns = stamp.saturating_add(self.period_ns);
        let body = self.poses.at(stamp as i64).ok();
        let depth = paired_depth(&self.depth_frames, stamp, &self.poses, &self.cameras.body_from_depth);
        let (depth_camera, noise_per_m) = (self.depth_camera, self.config.depth_noise_per_m);
        out.compute(SEARCH, move || -> Searched {
            let view =
                match (&depth, &depth_camera) {
                    (Some((depth, world_from_depth)), Some(k)) => {
                        DepthPixels::from_encoding(&depth.encoding, &depth.data).ok().map(|pixels| {
                            DepthView { pixels, camera: k, world_from_depth: *world_from_depth, noise_per_m }
                        })
                    }
                    _ => None,
                };
            let found = perception.process(&image, &camera, body.as_ref(), view.as_ref());
            (perception, found)
        });
    }

    fn on_searched(&mut self, searched: Searched, out: &mut Outbox) {
        let (perception, found) = searched;
        let perception = self.perception.insert(perception);
        let (array, fused) = match found {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("detection: bad image: {e}");
                return;
            }
        };
        self.stats.processed_frames.fetch_add(1, Ordering::Relaxed);
        self.stats.markers.fetch_add(array.detections.len() as u64, Ordering::Relaxed);
        let header = msg::Header::new(array.header.stamp.as_ns(), "world");
        if !array.detections.is_empty() {
            out.publish(&keys::detections(&self.id), &array);
        }
        for (marker, fused) in fused {
            let may_target = perception.may_target(marker, &fused, self.book.published());
            let side = perception.side_of(marker);
            match self.book.decide(marker, &fused.world_from_marker, may_target, side.dispute.is_some()) {
                Verdict::Publish => {}
                Verdict::Conflict { reason, first: true } => {
                    tracing::warn!("detection: id conflict: {reason}; one place, one target");
                    continue;
                }
                Verdict::Conflict { .. } | Verdict::NotYet | Verdict::Unchanged => continue,
            }
            if let Some(why) = &side.dispute {
                tracing::warn!("marker {marker}: {why}: not inspected from where the stated side puts it");
            }
            let params = ViewpointParams { marker_side_m: side.side_m, ..self.config.viewpoints };
            let (map, bounds, shape, header) =
                (self.mirror.map().clone(), self.bounds, self.shape, header.clone());
            // Tens of sight lines through the map.
            out.compute(PLACE, move || {
                let env = Environment::map(map, bounds, UnknownPolicy::Free);
                let validity = Validity::new(&env, shape, VIEWPOINT_MARGIN_M, 0.1);
                let viewpoints = viewpoints::place(&fused.world_from_marker, &params, &validity);
                Placed { marker, fused, side, header, viewpoints }
            });
        }
    }

    fn on_placed(&self, p: Placed, out: &mut Outbox) {
        if p.viewpoints.placement == Placement::Infeasible {
            tracing::warn!("marker {}: no feasible viewpoints: {}", p.marker, p.viewpoints.reason);
        }
        out.publish(
            &keys::targets(&self.id),
            &target_msg(p.marker, &p.fused, &p.side, &p.viewpoints, p.header),
        );
    }

    fn on_status(&mut self, status: &msg::MissionStatus) {
        let Some(sides) = stated_sides(status) else {
            tracing::warn!(
                "detection: a mission status with {} marker ids and {} sides: ignored",
                status.stated_marker_ids.len(),
                status.stated_marker_sides_m.len()
            );
            return;
        };
        if let Some(p) = self.perception.as_mut()
            && p.state_sides(sides.clone())
        {
            tracing::info!("detection: the mission states marker sides {sides:?}: sightings so far dropped");
            self.book.clear();
        }
    }
}

/// The message on `key`, if `envelope` is on it; an undecodable one is logged and dropped.
fn on<T: Message>(key: &Key<T>, envelope: &Envelope) -> Option<T> {
    if envelope.key != key.as_str() {
        return None;
    }
    envelope.decode().map_err(|e| note_malformed(&envelope.key, &e)).ok()
}

impl Node for DetectionNode {
    fn name(&self) -> &'static str {
        "detection"
    }

    fn inputs(&self) -> Vec<Input> {
        let k = &self.keys;
        vec![
            Input::of(&k.pose),
            Input::of(&k.rgb_info),
            Input::of(&k.depth_info),
            Input::of(&k.depth),
            Input::of(&k.map_delta),
            Input::of(&k.status),
            Input::of(&k.rgb),
        ]
    }

    fn period_ns(&self) -> Option<u64> {
        None
    }

    fn on_message(&mut self, now_ns: StampNs, envelope: &Envelope, out: &mut Outbox) {
        if let Some(m) = on(&self.keys.pose, envelope) {
            if let Some(p) = m.pose.to_isometry() {
                self.poses.push(m.header.stamp.as_ns() as i64, p);
            }
        } else if let Some(info) = on(&self.keys.rgb_info, envelope) {
            self.camera = Some(crate::camera_info::camera_model(&info));
        } else if let Some(info) = on(&self.keys.depth_info, envelope) {
            self.depth_camera = Some(crate::camera_info::camera_model(&info));
        } else if let Some(depth) = on(&self.keys.depth, envelope) {
            self.depth_frames.push_back(Arc::new(depth));
            if self.depth_frames.len() > DEPTH_FRAMES {
                self.depth_frames.pop_front();
            }
        } else if let Some(delta) = on(&self.keys.map_delta, envelope) {
            self.mirror.follow_in(&delta, &self.id, now_ns, SNAPSHOT, out);
        } else if let Some(status) = on(&self.keys.status, envelope) {
            self.on_status(&status);
        } else if let Some(image) = on(&self.keys.rgb, envelope) {
            self.on_image(image, out);
        }
    }

    fn on_reply(
        &mut self,
        _now_ns: StampNs,
        token: u64,
        reply: uav_protocol::node::QueryResult,
        _out: &mut Outbox,
    ) {
        if token == SNAPSHOT {
            self.mirror.on_snapshot(reply);
        }
    }

    fn on_computed(&mut self, _now_ns: StampNs, token: u64, result: Computed, out: &mut Outbox) {
        match token {
            SEARCH => match result.take::<Searched>() {
                Ok(searched) => self.on_searched(searched, out),
                Err(e) => {
                    // The perception went with the work: start again with a fresh one.
                    tracing::error!("detection: {e}; its sightings so far are lost");
                    self.perception = Some(Perception::new(self.config.clone(), self.cameras.body_from_rgb));
                    self.book.clear();
                }
            },
            PLACE => match result.take::<Placed>() {
                Ok(placed) => self.on_placed(placed, out),
                Err(e) => tracing::error!("detection: placing viewpoints: {e}"),
            },
            _ => {}
        }
    }
}

/// The depth frame nearest `stamp_ns`, with the depth camera's pose at its stamp.
fn paired_depth(
    frames: &VecDeque<Arc<Image>>,
    stamp_ns: u64,
    poses: &PoseBuffer,
    body_from_depth: &nalgebra::Isometry3<f64>,
) -> Option<(Arc<Image>, nalgebra::Isometry3<f64>)> {
    let nearest = frames.iter().min_by_key(|f| f.header.stamp.as_ns().abs_diff(stamp_ns))?;
    let at = nearest.header.stamp.as_ns();
    if at.abs_diff(stamp_ns) > DEPTH_PAIRING_NS {
        return None;
    }
    let body = poses.at(at as i64).ok()?;
    Some((nearest.clone(), body * body_from_depth))
}

/// The marker sides a mission status states; `None` if its lists do not pair up or a side is not
/// a positive finite length.
fn stated_sides(status: &msg::MissionStatus) -> Option<StatedSides> {
    let side = |s: f64| (s.is_finite() && s > 0.0).then_some(s);
    if status.stated_marker_ids.len() != status.stated_marker_sides_m.len() {
        return None;
    }
    let by_id_m = status
        .stated_marker_ids
        .iter()
        .zip(&status.stated_marker_sides_m)
        .map(|(&id, &s)| side(s).map(|s| (id, s)))
        .collect::<Option<_>>()?;
    let all_m =
        if status.stated_marker_side_m == 0.0 { None } else { Some(side(status.stated_marker_side_m)?) };
    Some(StatedSides { all_m, by_id_m })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stated_sides_come_from_the_status_and_bad_lists_are_refused() {
        let mut status = msg::MissionStatus::default();
        assert_eq!(stated_sides(&status), Some(StatedSides::default()), "none stated");
        status.stated_marker_side_m = 0.1;
        status.stated_marker_ids = vec![7];
        status.stated_marker_sides_m = vec![0.15];
        let sides = stated_sides(&status).unwrap();
        assert_eq!((sides.of(7), sides.of(1)), (Some(0.15), Some(0.1)));
        status.stated_marker_sides_m.push(0.2);
        assert_eq!(stated_sides(&status), None, "ids and sides unpaired");
        status.stated_marker_sides_m = vec![f64::NAN];
        assert_eq!(stated_sides(&status), None, "a side that is not a length");
    }
}
