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
//! bounded. Integration runs on a blocking thread, off the async runtime. When each of these is due is
//! [`Schedule`]'s decision, a state machine on simulated time; `run` is its shell.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use nalgebra::Isometry3;
use tokio::sync::Notify;
use uav_autonomy::camera::CameraModel;
use uav_autonomy::map::depth::{DepthError, DepthPixels, world_points};
use uav_autonomy::map::{MapDelta, Occupancy, OccupancyMap, VoxelKey};
use uav_autonomy::pose_buffer::{PoseBuffer, PoseLookupError};
use uav_planning::map_wire::{delta_to_msg, occupied_cloud, snapshot_to_msg};
use uav_protocol::keys::{self};
use uav_protocol::msg::Image;
use uav_protocol::{BusError, NodeContext, StampNs};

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

/// What the subscriber tasks share with the integration loop.
struct Shared {
    poses: Mutex<PoseBuffer>,
    intrinsics: Mutex<Option<CameraModel>>,
    frames: Mutex<VecDeque<Image>>,
    ready: Notify,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Runs the mapping node for drone `id` until `shutdown`.
pub async fn run(
    ctx: NodeContext,
    config: MappingConfig,
    body_from_depth: Isometry3<f64>,
    stats: Arc<MappingStats>,
) -> Result<(), BusError> {
    let NodeContext { id, bus, clock, mut shutdown } = ctx;
    let depth = bus.subscriber(&keys::depth(&id)).await?;
    let info = bus.subscriber(&keys::depth_info(&id)).await?;
    let pose = bus.subscriber(&keys::pose(&id)).await?;
    let snapshots = bus.queryable(&keys::map_snapshot(&id)).await?;
    let mut delta_pub = bus.publisher(&keys::map_delta(&id)).await?;
    let mut cloud_pub = bus.publisher(&keys::map_cloud(&id)).await?;
    let shared = Arc::new(Shared {
        poses: Mutex::new(crate::camera_info::frame_poses()),
        intrinsics: Mutex::new(None),
        frames: Mutex::new(VecDeque::new()),
        ready: Notify::new(),
    });
    let mut tasks = tokio::task::JoinSet::new();
    let s = shared.clone();
    tasks.spawn(async move {
        while let Ok(m) = pose.recv().await {
            if let Some(p) = m.msg.pose.to_isometry() {
                lock(&s.poses).push(m.msg.header.stamp.as_ns() as i64, p);
            }
        }
    });
    let s = shared.clone();
    tasks.spawn(async move {
        while let Ok(m) = info.recv().await {
            *lock(&s.intrinsics) = Some(crate::camera_info::camera_model(&m.msg));
        }
    });
    let (s, st, queue_frames) = (shared.clone(), stats.clone(), config.queue_frames);
    tasks.spawn(async move {
        while let Ok(m) = depth.recv().await {
            let mut frames = lock(&s.frames);
            frames.push_back(m.msg);
            while frames.len() > queue_frames {
                frames.pop_front();
                st.dropped_frames.fetch_add(1, Ordering::Relaxed);
            }
            drop(frames);
            s.ready.notify_one();
        }
    });

    let integrator = Arc::new(Mutex::new(Integrator::new(&config, body_from_depth)));
    let mut schedule = Schedule::new(&config, clock.now_ns());
    // One warning per run for frames that cannot be placed; the count is in the stats.
    let mut warned = false;
    loop {
        let frame_waiting = !lock(&shared.frames).is_empty();
        tokio::select! {
            biased;
            _ = shutdown.changed() => if *shutdown.borrow() { break },
            () = clock.sleep_until(schedule.publish_wake_ns()) => {
                let now = clock.now_ns();
                let due = schedule.due(now);
                if let Some((delta, stamp)) = due.delta {
                    delta_pub.put(&delta_to_msg(&delta, stamp)).await?;
                }
                if due.cloud {
                    let cloud = occupied_cloud(&lock(&integrator).map, now);
                    cloud_pub.put(&cloud).await?;
                }
            }
            () = shared.ready.notified(), if !frame_waiting => {}
            request = snapshots.recv() => {
                let Ok((_, request)) = request else { break };
                let snapshot = lock(&integrator).map.snapshot();
                let reply = snapshot_to_msg(&snapshot, clock.now_ns());
                if let Err(e) = request.reply(&reply).await {
                    tracing::warn!("mapping: snapshot reply failed: {e}");
                }
            }
            // Integration last, in its own arm: publications and a waiting snapshot request go
            // first (answering the request after the frame instead changed what the followers
            // saw, and the lockstep plant mission by 5.6 s).
            () = clock.sleep_until(schedule.integrate_wake_ns()), if frame_waiting => {
                let Some(frame) = lock(&shared.frames).pop_front() else { continue };
                let (started, frame_ns) = (clock.now_ns(), frame.header.stamp.as_ns());
                let (integrator, shared) = (integrator.clone(), shared.clone());
                let done = clock.compute(move || {
                    let k = (*lock(&shared.intrinsics)).ok_or(FrameError::NoIntrinsics)?;
                    let poses = lock(&shared.poses).clone();
                    lock(&integrator).integrate(&frame, &k, &poses)
                })
                .await;
                match done {
                    Ok(Ok(delta)) => {
                        stats.integrated_frames.fetch_add(1, Ordering::Relaxed);
                        schedule.integrated(started, delta, frame_ns);
                    }
                    Ok(Err(e)) => {
                        stats.rejected_frames.fetch_add(1, Ordering::Relaxed);
                        if !warned {
                            tracing::warn!("mapping: frame skipped: {e}");
                            warned = true;
                        }
                    }
                    Err(e) => tracing::error!("mapping: integration task failed: {e}"),
                }
            }
        }
    }
    // What was integrated is not lost: the last changes go out before the node stops.
    if let Some((delta, stamp)) = schedule.rest() {
        delta_pub.put(&delta_to_msg(&delta, stamp)).await?;
    }
    tasks.abort_all();
    Ok(())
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
