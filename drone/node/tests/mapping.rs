//! The mapping node on the deterministic host: depth frames rendered by the simulator's camera go in,
//! a ground-side mirror follows the deltas, and mirror, snapshot and a map built locally from the
//! same frames agree voxel for voxel. A burst of frames is bounded by the queue, not queued whole.
//! That deltas keep their rate while frames flood in is the node's schedule's to decide, tested on
//! simulated time in `uav_drone::nodes::mapping::Schedule`.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uav_autonomy::aruco::{Dictionary, Predefined};
use uav_autonomy::map::OccupancyMap;
use uav_autonomy::pose_buffer::PoseBuffer;
use uav_autonomy::world::World;
use uav_drone::config::{DroneConfig, RawDroneConfig};
use uav_drone::nodes::mapping::{self, MappingNode, MappingStats};
use uav_protocol::clock::NS_PER_S;
use uav_protocol::config::load_validated;
use uav_protocol::lockstep::Lockstep;
use uav_protocol::msg::{Header, MapSnapshot, Pose, PoseStamped};
use uav_protocol::{Envelope, Id, keys};
use uav_sim::camera::{DepthModel, Pinhole, Scene, render_depth};

fn plant() -> World {
    let dir = uav_protocol::config::source_config_dir().unwrap();
    World::load(&dir.join("worlds/plant_20x10.json")).unwrap()
}

/// Body poses along the plant's first aisle, turning.
fn route(n: usize) -> Vec<Isometry3<f64>> {
    (0..n)
        .map(|i| {
            let s = i as f64 / n as f64;
            Isometry3::from_parts(
                Translation3::new(2.0 + 4.0 * s, 4.5, 1.5),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 1.3 - 2.0 * s),
            )
        })
        .collect()
}

/// The default mapping configuration integrating up to 60 frames/s, publishing deltas at
/// `delta_rate_hz`, and the depth camera's mount.
fn mapping_config(delta_rate_hz: f64) -> (uav_drone::config_sensing::MappingConfig, Isometry3<f64>) {
    let config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
    let mut mapping = config.mapping.clone();
    mapping.integrate_rate_hz = 60.0;
    mapping.delta_rate_hz = delta_rate_hz;
    (mapping, config.cameras.body_from_depth)
}

#[test]
fn a_ground_mirror_follows_the_drone_map_exactly() {
    let (mapping_config, body_from_depth) = mapping_config(60.0);
    let id = Id::new("7").unwrap();
    let stats = Arc::new(MappingStats::default());
    let mut host = Lockstep::new();
    let node = MappingNode::new(id.clone(), &mapping_config, body_from_depth, 0, stats.clone());
    host.add(Box::new(node)).unwrap();
    let deltas = host.tap(keys::map_delta(&id).as_str()).unwrap();
    let clouds = host.tap(keys::map_cloud(&id).as_str()).unwrap();

    let scene = Scene::new(&plant(), Dictionary::predefined(Predefined::Dict4x4_50));
    let cam = Pinhole::from_hfov(424, 240, 87.0);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // A depth frame seen from `body` at `t`.
    let mut frame = |body: &Isometry3<f64>, t: u64| {
        let header = Header::new(t, "uav7/depth_optical");
        render_depth(&scene, &cam, &(body * body_from_depth), &DepthModel::default(), &mut rng, &header)
    };
    let mut local = mapping::Integrator::new(&mapping_config, body_from_depth);
    let mut local_poses = PoseBuffer::new(16, 0);
    let intrinsics = uav_drone::camera_info::camera_model(&cam.info(Header::default()));
    let frames = route(12);
    let pose_at = |body: &Isometry3<f64>, t: u64| PoseStamped {
        header: Header::new(t, "world"),
        pose: Pose::new(body.translation.vector, body.rotation),
    };
    for (i, body) in frames.iter().enumerate() {
        let t = (i as u64 + 1) * NS_PER_S / 10;
        host.run_until(t, |_| false).unwrap();
        host.publish(keys::pose(&id).as_str(), &pose_at(body, t)).unwrap();
        host.publish(keys::depth_info(&id).as_str(), &cam.info(Header::new(t, "uav7/depth_optical")))
            .unwrap();
        let image = frame(body, t);
        local_poses.push(t as i64, *body);
        local.integrate(&image, &intrinsics, &local_poses).unwrap();
        host.publish(keys::depth(&id).as_str(), &image).unwrap();
        // At once, or a nanosecond later where the node ticked at this instant already.
        host.run_until(t + 1, |_| false).unwrap();
        assert_eq!(stats.integrated_frames.load(Ordering::Relaxed), i as u64 + 1, "frame {i} at once");
    }
    // The last delta is due a delta period after the last frame.
    host.run_until(2 * NS_PER_S, |_| false).unwrap();
    assert_eq!(stats.rejected_frames.load(Ordering::Relaxed), 0);
    let mut mirror = OccupancyMap::new(mapping_config.map.clone()).unwrap();
    for (_, d) in host.tapped(deltas).decoded::<uav_protocol::msg::MapDelta>() {
        mirror.apply_delta(&uav_planning::map_wire::delta_from_msg(&d).unwrap()).unwrap();
    }
    assert_eq!(mirror.version(), local.map.version());
    assert_eq!(mirror.checksum(), local.map.checksum(), "mirror vs a map built from the same frames");
    let (free, occupied) = mirror.counts();
    assert!(occupied > 1_000 && free > 10_000, "{free} free, {occupied} occupied");
    // The cloud for viewers at its rate: at 0, 1 and 2 s.
    assert_eq!(host.tapped(clouds).samples.len(), 3);
    // A late joiner: the snapshot alone gives the same map.
    let request = Envelope::encode(keys::map_snapshot(&id).as_str(), &MapSnapshot::default()).unwrap();
    let snap: MapSnapshot = host.query(&request).unwrap().decode().unwrap();
    let mut joiner = OccupancyMap::new(mapping_config.map.clone()).unwrap();
    joiner.apply_delta(&uav_planning::map_wire::snapshot_from_msg(&snap).unwrap()).unwrap();
    assert_eq!(joiner.checksum(), local.map.checksum());

    // A burst: ten frames at one instant. The queue keeps the newest and drops the oldest; the
    // node integrates what it kept, one frame per integration period.
    let body = frames[0];
    let t = 3 * NS_PER_S;
    host.run_until(t, |_| false).unwrap();
    host.publish(keys::pose(&id).as_str(), &pose_at(&body, t)).unwrap();
    let image = frame(&body, t);
    for _ in 0..10 {
        host.publish(keys::depth(&id).as_str(), &image).unwrap();
    }
    host.run_until(4 * NS_PER_S, |_| false).unwrap();
    let queue = mapping_config.queue_frames as u64;
    assert_eq!(stats.dropped_frames.load(Ordering::Relaxed), 10 - queue, "all but the queue dropped");
    assert_eq!(stats.integrated_frames.load(Ordering::Relaxed), frames.len() as u64 + queue);
    // What was integrated and not yet published goes out as the node stops.
    let before = host.tapped(deltas).samples.len();
    host.stop().unwrap();
    assert!(host.tapped(deltas).samples.len() <= before + 1);
}
