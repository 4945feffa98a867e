//! The mapping node over real Zenoh sessions: depth frames rendered by the simulator's camera go in,
//! a ground-side mirror follows the deltas, and mirror, snapshot and a map built locally from the
//! same frames agree voxel for voxel. A burst of frames is bounded by the queue, not queued whole.
//! That deltas keep their rate while frames flood in is the node's schedule's to decide, tested on
//! simulated time in `uav_drone::nodes::mapping::Schedule`.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tokio::sync::watch;
use uav_autonomy::aruco::{Dictionary, Predefined};
use uav_autonomy::map::OccupancyMap;
use uav_autonomy::pose_buffer::PoseBuffer;
use uav_autonomy::world::World;
use uav_drone::config::{DroneConfig, RawDroneConfig};
use uav_drone::nodes::mapping::{self, MappingStats};
use uav_protocol::clock::NS_PER_S;
use uav_protocol::config::load_validated;
use uav_protocol::msg::{Header, MapSnapshot, Pose, PoseStamped};
use uav_protocol::{Clock, Id, keys};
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

/// Waits (bounded) until `f` holds, polling every few milliseconds of wall time.
async fn until(what: &str, f: impl Fn() -> bool) {
    for _ in 0..2_000 {
        if f() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("timed out waiting for {what}");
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

/// A mapping node over a loopback pair of Zenoh sessions, up and answering. Each test has its own
/// drone `id`: tests run at once, and loopback sessions may hear each other.
struct Rig {
    id: Id,
    ground: uav_protocol::Bus,
    clock: Clock,
    feed: uav_protocol::clock::ClockFeed,
    stop: watch::Sender<bool>,
    stats: Arc<MappingStats>,
    node: tokio::task::JoinHandle<Result<(), uav_protocol::BusError>>,
}

async fn start(
    mapping_config: &uav_drone::config_sensing::MappingConfig,
    body_from_depth: Isometry3<f64>,
    id: &str,
) -> Rig {
    let (drone_bus, ground, _) = uav_protocol::testing::loopback_pair().await.unwrap();
    let id = Id::new(id).unwrap();
    let (clock, feed) = Clock::follower();
    let (stop, stop_rx) = watch::channel(false);
    let stats = Arc::new(MappingStats::default());
    let node = tokio::spawn(mapping::run(
        uav_protocol::NodeContext::new(id.clone(), drone_bus.clone(), clock.clone(), stop_rx),
        mapping_config.clone(),
        body_from_depth,
        stats.clone(),
    ));
    // The node is up once its snapshot service answers (its subscribers were declared before it).
    for _ in 0..50 {
        if ground
            .query(&keys::map_snapshot(&id), &MapSnapshot::default(), Duration::from_secs(2))
            .await
            .is_ok()
        {
            return Rig { id, ground, clock, feed, stop, stats, node };
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("map/snapshot never answered");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_mirror_follows_the_drone_map_exactly() {
    let (mapping_config, body_from_depth) = mapping_config(60.0);
    let Rig { id, ground, clock, feed, stop, stats, node } =
        start(&mapping_config, body_from_depth, "7").await;
    let deltas = ground.subscriber(&keys::map_delta(&id)).await.unwrap();
    let mut pose_pub = ground.publisher(&keys::pose(&id)).await.unwrap();
    let mut info_pub = ground.publisher(&keys::depth_info(&id)).await.unwrap();
    let mut depth_pub = ground.publisher(&keys::depth(&id)).await.unwrap();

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
    let mut mirror = OccupancyMap::new(mapping_config.map.clone()).unwrap();
    let frames = route(12);
    for (i, body) in frames.iter().enumerate() {
        let t = (i as u64 + 1) * NS_PER_S / 10;
        feed.set(t);
        let pose = PoseStamped {
            header: Header::new(t, "world"),
            pose: Pose::new(body.translation.vector, body.rotation),
        };
        pose_pub.put(&pose).await.unwrap();
        info_pub.put(&cam.info(Header::new(t, "uav7/depth_optical"))).await.unwrap();
        let image = frame(body, t);
        local_poses.push(t as i64, *body);
        local.integrate(&image, &intrinsics, &local_poses).unwrap();
        // The node needs the pose and the intrinsics before the frame: sent first, on other keys, so
        // wait until a frame is integrated (re-sending it while it is rejected).
        let before = stats.integrated_frames.load(Ordering::Relaxed);
        let mut rejected = stats.rejected_frames.load(Ordering::Relaxed);
        depth_pub.put(&image).await.unwrap();
        let mut tries = 0;
        while stats.integrated_frames.load(Ordering::Relaxed) == before {
            // 30 s: under a loaded CI machine the integration thread can wait its turn for seconds.
            assert!(tries < 6_000, "frame {i} never integrated; rejected {rejected}");
            // Re-sent only once rejected (pose or intrinsics not there yet), so never integrated twice.
            if stats.rejected_frames.load(Ordering::Relaxed) > rejected {
                rejected = stats.rejected_frames.load(Ordering::Relaxed);
                pose_pub.put(&pose).await.unwrap();
                info_pub.put(&cam.info(Header::new(t, "uav7/depth_optical"))).await.unwrap();
                tokio::time::sleep(Duration::from_millis(20)).await;
                depth_pub.put(&image).await.unwrap();
            }
            tries += 1;
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // Let the delta go out: it is due one delta period later in simulated time.
        feed.set(t + NS_PER_S / 20);
    }
    until("the local map to be matched by the node's", || {
        stats.integrated_frames.load(Ordering::Relaxed) >= frames.len() as u64
    })
    .await;
    // Follow the deltas until the mirror reaches the local map's version.
    let want = local.map.version();
    for _ in 0..200 {
        if mirror.version() >= want {
            break;
        }
        feed.set(clock.now_ns() + NS_PER_S / 10);
        if let Ok(Ok(d)) = tokio::time::timeout(Duration::from_millis(50), deltas.recv()).await {
            mirror.apply_delta(&uav_planning::map_wire::delta_from_msg(&d.msg).unwrap()).unwrap();
        }
    }
    assert_eq!(mirror.version(), want);
    assert_eq!(mirror.checksum(), local.map.checksum(), "mirror vs a map built from the same frames");
    let (free, occupied) = mirror.counts();
    assert!(occupied > 1_000 && free > 10_000, "{free} free, {occupied} occupied");
    // A late joiner: the snapshot alone gives the same map.
    let snap: MapSnapshot = ground
        .query(&keys::map_snapshot(&id), &MapSnapshot::default(), Duration::from_secs(5))
        .await
        .unwrap();
    let mut joiner = OccupancyMap::new(mapping_config.map.clone()).unwrap();
    joiner.apply_delta(&uav_planning::map_wire::snapshot_from_msg(&snap).unwrap()).unwrap();
    assert_eq!(joiner.checksum(), local.map.checksum());

    // A burst: ten frames at once. The node integrates some and drops the oldest of the rest; it
    // never holds more than its queue.
    let before = stats.integrated_frames.load(Ordering::Relaxed);
    let body = frames[0];
    let t = clock.now_ns() + NS_PER_S;
    feed.set(t);
    pose_pub
        .put(&PoseStamped {
            header: Header::new(t, "world"),
            pose: Pose::new(body.translation.vector, body.rotation),
        })
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let image = frame(&body, t);
    for _ in 0..10 {
        depth_pub.put(&image).await.unwrap();
    }
    until("the burst to be handled", || stats.integrated_frames.load(Ordering::Relaxed) > before).await;
    let integrated = stats.integrated_frames.load(Ordering::Relaxed) - before;
    let dropped = stats.dropped_frames.load(Ordering::Relaxed);
    assert!(integrated + dropped <= 10, "{integrated} integrated, {dropped} dropped");
    stop.send_replace(true);
    node.await.unwrap().unwrap();
}
