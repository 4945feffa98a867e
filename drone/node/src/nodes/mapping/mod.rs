//! The mapping node: depth images and the pose into the occupancy map, and the map out to whoever
//! follows it.
//!
//! Each depth frame is placed with the body pose interpolated at the image's own stamp and the depth
//! camera's extrinsics, back-projected and inserted (`uav_autonomy::map`). The changes are merged
//! and published as versioned deltas (reliable) at most `delta_rate_hz`, stamped with the newest frame
//! in them; a frame that changed nothing still sends an empty delta (a heartbeat: followers tell a
//! map that has stopped following the drone from one with nothing new to say); the full map is served as a
//! snapshot on `map/snapshot` for late joiners; occupied voxel centres go out as a point cloud for
//! viewers at `cloud_rate_hz`. Frames wait in a queue of `queue_frames`: when integration falls
//! behind, the oldest is dropped and counted (health's `dropped_frames`), so memory and latency stay
//! bounded. Integration is work the host runs off the async threads. When each of these is due is
//! [`Schedule`]'s decision, a state machine on simulated time; [`MappingNode`] is the node around it.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Isometry3;
use uav_autonomy::camera::CameraModel;
use uav_autonomy::map::depth::{DepthError, DepthPixels, world_points};
use uav_autonomy::map::{MapDelta, Occupancy, OccupancyMap, VoxelKey};
use uav_autonomy::pose_buffer::{PoseBuffer, PoseLookupError};
use uav_planning::map_wire::{delta_to_msg, occupied_cloud, snapshot_to_msg};
use uav_protocol::keys::{self, Id, Key};
use uav_protocol::msg::{self, Image};
use uav_protocol::{Answer, BusError, Computed, Envelope, Input, Node, Outbox, Reply, RequestId, StampNs};

use crate::config_sensing::MappingConfig;

mod schedule;
pub use schedule::{Due, Schedule};

/// Counters the health node reports.
#[derive(Debug, Default)]
pub struct MappingStats {
    /// Frames dropped because integration fell behind.
    pub dropped_frames: AtomicU64,
    /// Frames integrated.
    pub integrated_frames: AtomicU64,
    /// Frames that could not be placed (no pose or intrinsics at their stamp, bad image).
    pub rejected_frames: AtomicU64,
}

/// Why a frame was not integrated.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// No camera info yet.
    #[error("no depth camera info received yet")]
    NoIntrinsics,
    /// No pose at the stamp.
    #[error("no pose at the frame's stamp: {0}")]
    Pose(#[from] PoseLookupError),
    /// The image itself.
    #[error(transparent)]
    Depth(#[from] DepthError),
}

/// The map-building core, without I/O: frames in, deltas out.
pub struct Integrator {
    /// The map.
    pub map: OccupancyMap,
    body_from_camera: Isometry3<f64>,
    filter: uav_autonomy::map::depth::DepthFilter,
    points: Vec<nalgebra::Point3<f32>>,
}

impl Integrator {
    /// An empty map with `config`'s parameters and the depth camera at `body_from_camera`.
    pub fn new(config: &MappingConfig, body_from_camera: Isometry3<f64>) -> Self {
        Self {
            map: OccupancyMap::new(config.map.clone())
                .expect("mapping parameters are validated with the config"),
            body_from_camera,
            filter: config.depth,
            points: Vec::new(),
        }
    }

    /// Inserts one depth frame placed with the pose at its stamp.
    pub fn integrate(
        &mut self,
        image: &Image,
        k: &CameraModel,
        poses: &PoseBuffer,
    ) -> Result<MapDelta, FrameError> {
        let world_from_body = poses.at(image.header.stamp.as_ns() as i64)?;
        let world_from_camera = world_from_body * self.body_from_camera;
        let pixels = DepthPixels::from_encoding(&image.encoding, &image.data)?;
        let k = CameraModel { width: image.width, height: image.height, ..*k };
        let width = world_points(pixels, &k, &world_from_camera, &self.filter, &mut self.points)?;
        let origin = world_from_camera.translation.vector.cast::<f32>().into();
        Ok(self.map.insert_image(&origin, &self.points, width))
    }
}

/// Deltas merged between publications: the first base version, the last version, the newest state
/// per voxel (in key order: a delta's bytes do not depend on a hasher's seed), and the stamp of the
/// newest frame integrated.
#[derive(Debug, Default)]
pub struct PendingDelta {
    from_version: Option<u64>,
    to_version: u64,
    changes: BTreeMap<VoxelKey, Occupancy>,
    newest_frame_ns: Option<StampNs>,
}

impl PendingDelta {
    /// Adds the delta of the frame stamped `frame_ns` (an empty one changes no voxel, but it
    /// still says the map has followed the drone up to that stamp).
    pub fn merge(&mut self, delta: MapDelta, frame_ns: StampNs) {
        self.newest_frame_ns = Some(self.newest_frame_ns.map_or(frame_ns, |n| n.max(frame_ns)));
        self.to_version = delta.to_version;
        if delta.changes.is_empty() {
            return;
        }
        self.from_version.get_or_insert(delta.from_version);
        self.changes.extend(delta.changes);
    }

    /// True if a frame was integrated since the last [`Self::take`].
    pub fn is_due(&self) -> bool {
        self.newest_frame_ns.is_some()
    }

    /// The merged delta and the newest frame's stamp, if a frame was integrated since the last
    /// take, leaving this empty. Without changes it is a heartbeat: from and to the map's version.
    pub fn take(&mut self, resolution_m: f64) -> Option<(MapDelta, StampNs)> {
        let stamp = self.newest_frame_ns.take()?;
        Some((
            MapDelta {
                from_version: self.from_version.take().unwrap_or(self.to_version),
                to_version: self.to_version,
                resolution_m,
                changes: std::mem::take(&mut self.changes).into_iter().collect(),
            },
            stamp,
        ))
    }
}

/// Work tokens.
const INTEGRATE: u64 = 0;

/// What integrating one frame gives back: the integrator (moved into the work and out again, so
/// no lock is needed), when the work started, the frame's stamp, and its delta.
type Integrated = (Integrator, StampNs, StampNs, Result<MapDelta, FrameError>);

/// The mapping node of one drone (see the module docs).
pub struct MappingNode {
    id: Id,
    depth: Key<Image>,
    depth_info: Key<msg::CameraInfo>,
    pose: Key<msg::PoseStamped>,
    /// `None` only while a frame's integration runs.
    integrator: Option<Integrator>,
    schedule: Schedule,
    poses: PoseBuffer,
    intrinsics: Option<CameraModel>,
    frames: VecDeque<Image>,
    config: MappingConfig,
    body_from_depth: Isometry3<f64>,
    stats: Arc<MappingStats>,
    // One warning per run for frames that cannot be placed; the count is in the stats.
    warned: bool,
}

impl MappingNode {
    /// The node of drone `id` with the depth camera at `body_from_depth`, starting at `now_ns`;
    /// it counts what it does into `stats`.
    pub fn new(
        id: Id,
        config: &MappingConfig,
        body_from_depth: Isometry3<f64>,
        now_ns: StampNs,
        stats: Arc<MappingStats>,
    ) -> Self {
        Self {
            depth: keys::depth(&id),
            depth_info: keys::depth_info(&id),
            pose: keys::pose(&id),
            id,
            integrator: Some(Integrator::new(config, body_from_depth)),
            schedule: Schedule::new(config, now_ns),
            poses: crate::camera_info::frame_poses(),
            intrinsics: None,
            frames: VecDeque::new(),
            config: config.clone(),
            body_from_depth,
            stats,
            warned: false,
        }
    }

    fn integrate_next(&mut self, now_ns: StampNs, out: &mut Outbox) {
        if now_ns < self.schedule.integrate_wake_ns() || self.integrator.is_none() {
            return;
        }
        let Some(frame) = self.frames.pop_front() else { return };
        let Some(mut integrator) = self.integrator.take() else { return };
        let (k, poses) = (self.intrinsics, self.poses.clone());
        out.compute(INTEGRATE, move || -> Integrated {
            let frame_ns = frame.header.stamp.as_ns();
            let delta = match k {
                Some(k) => integrator.integrate(&frame, &k, &poses),
                None => Err(FrameError::NoIntrinsics),
            };
            (integrator, now_ns, frame_ns, delta)
        });
    }

    fn on_integrated(&mut self, (integrator, started_ns, frame_ns, delta): Integrated) {
        self.integrator = Some(integrator);
        match delta {
            Ok(delta) => {
                self.stats.integrated_frames.fetch_add(1, Ordering::Relaxed);
                self.schedule.integrated(started_ns, delta, frame_ns);
            }
            Err(e) => {
                self.stats.rejected_frames.fetch_add(1, Ordering::Relaxed);
                if !self.warned {
                    tracing::warn!("mapping: frame skipped: {e}");
                    self.warned = true;
                }
            }
        }
    }
}

impl Node for MappingNode {
    fn name(&self) -> &'static str {
        "mapping"
    }

    fn inputs(&self) -> Vec<Input> {
        vec![Input::of(&self.pose), Input::of(&self.depth_info), Input::of(&self.depth)]
    }

    fn services(&self) -> Vec<String> {
        vec![keys::map_snapshot(&self.id).as_str().to_string()]
    }

    fn period_ns(&self) -> Option<u64> {
        None
    }

    fn wake_ns(&self) -> Option<StampNs> {
        let publish = self.schedule.publish_wake_ns();
        Some(if self.frames.is_empty() { publish } else { publish.min(self.schedule.integrate_wake_ns()) })
    }

    fn on_message(&mut self, _now_ns: StampNs, envelope: &Envelope, _out: &mut Outbox) {
        let key = envelope.key.as_str();
        let bad = |e: BusError| uav_protocol::bus::note_malformed(key, &e);
        if key == self.pose.as_str() {
            match envelope.decode::<msg::PoseStamped>() {
                Ok(m) => {
                    if let Some(p) = m.pose.to_isometry() {
                        self.poses.push(m.header.stamp.as_ns() as i64, p);
                    }
                }
                Err(e) => bad(e),
            }
        } else if key == self.depth_info.as_str() {
            match envelope.decode::<msg::CameraInfo>() {
                Ok(info) => self.intrinsics = Some(crate::camera_info::camera_model(&info)),
                Err(e) => bad(e),
            }
        } else if key == self.depth.as_str() {
            match envelope.decode::<Image>() {
                Ok(frame) => {
                    self.frames.push_back(frame);
                    while self.frames.len() > self.config.queue_frames {
                        self.frames.pop_front();
                        self.stats.dropped_frames.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(e) => bad(e),
            }
        }
    }

    fn on_tick(&mut self, now_ns: StampNs, out: &mut Outbox) {
        // Publications first: a loop that integrated first held the deltas back under load.
        let due = self.schedule.due(now_ns);
        if let Some((delta, stamp)) = due.delta {
            out.publish(&keys::map_delta(&self.id), &delta_to_msg(&delta, stamp));
        }
        if due.cloud
            && let Some(integrator) = &self.integrator
        {
            out.publish(&keys::map_cloud(&self.id), &occupied_cloud(&integrator.map, now_ns));
        }
        self.integrate_next(now_ns, out);
    }

    fn on_computed(&mut self, _now_ns: StampNs, token: u64, result: Computed, _out: &mut Outbox) {
        if token != INTEGRATE {
            return;
        }
        match result.take::<Integrated>() {
            Ok(integrated) => self.on_integrated(integrated),
            Err(e) => {
                // The map went with the work; followers resynchronise from the next snapshot.
                tracing::error!("mapping: integration failed: {e}; the map starts again");
                self.integrator = Some(Integrator::new(&self.config, self.body_from_depth));
            }
        }
    }

    fn on_query(
        &mut self,
        now_ns: StampNs,
        _request: &Envelope,
        _id: RequestId,
        _out: &mut Outbox,
    ) -> Answer {
        match &self.integrator {
            Some(integrator) => Reply::encode(&snapshot_to_msg(&integrator.map.snapshot(), now_ns)).into(),
            None => Answer::Refuse("the map is being rebuilt".into()),
        }
    }

    fn on_stop(&mut self, _now_ns: StampNs, out: &mut Outbox) {
        // What was integrated is not lost: the last changes go out before the node stops.
        if let Some((delta, stamp)) = self.schedule.rest() {
            out.publish(&keys::map_delta(&self.id), &delta_to_msg(&delta, stamp));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn delta(from: u64, to: u64, changes: Vec<(VoxelKey, Occupancy)>) -> MapDelta {
        MapDelta { from_version: from, to_version: to, resolution_m: 0.1, changes }
    }

    #[test]
    fn pending_deltas_merge_and_stamp_with_the_newest_frame() {
        let mut p = PendingDelta::default();
        assert!(p.take(0.1).is_none(), "nothing integrated, nothing to say");
        p.merge(delta(3, 4, vec![([1, 2, 3], Occupancy::Occupied)]), 100);
        p.merge(delta(4, 4, vec![]), 300);
        p.merge(delta(4, 5, vec![([1, 2, 3], Occupancy::Free), ([0, 0, 0], Occupancy::Free)]), 200);
        let (d, stamp) = p.take(0.1).unwrap();
        assert_eq!((d.from_version, d.to_version, stamp), (3, 5, 300));
        assert_eq!(d.changes, vec![([0, 0, 0], Occupancy::Free), ([1, 2, 3], Occupancy::Free)]);
        assert!(p.take(0.1).is_none());
    }

    #[test]
    fn a_frame_that_changed_nothing_still_sends_a_heartbeat_a_mirror_takes_as_nothing_new() {
        let mut source = OccupancyMap::new(uav_autonomy::map::MapParams::default()).unwrap();
        let mut p = PendingDelta::default();
        p.merge(source.insert_scan(&[0.0, 0.0, 1.0].into(), &[[1.0, 0.0, 1.0].into()]), 10);
        let (first, _) = p.take(0.1).unwrap();
        let mut mirror = OccupancyMap::new(uav_autonomy::map::MapParams::default()).unwrap();
        mirror.apply_delta(&first).unwrap();
        // The same scan again changes no classification.
        p.merge(source.insert_scan(&[0.0, 0.0, 1.0].into(), &[[1.0, 0.0, 1.0].into()]), 20);
        let (beat, stamp) = p.take(0.1).unwrap();
        assert!(beat.changes.is_empty());
        assert_eq!((beat.from_version, beat.to_version, stamp), (source.version(), source.version(), 20));
        mirror.apply_delta(&beat).unwrap();
        assert_eq!(mirror.version(), source.version());
        assert_eq!(mirror.checksum(), source.checksum());
    }
}
