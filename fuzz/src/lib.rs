//! One fuzz target per decoder: arbitrary bytes give a value or an error, never a panic, and what
//! decodes comes back the same through our own encoder or writer. Each target is a plain function
//! here, so `cargo test` runs every one on seeded inputs in each CI build; `fuzz_targets/` wraps
//! each in libFuzzer for long runs (`cargo fuzz run --features libfuzzer decode_pose_stamped`).

use nalgebra::{Isometry3, Point3};
use uav_autonomy::aruco::{
    CameraModel, Detector, DetectorParams, Dictionary, GrayImage, Predefined, estimate_pose,
};
use uav_autonomy::executive::Mission;
use uav_autonomy::map::OccupancyMap;
use uav_autonomy::map::{MapParams, bt, pcd};
use uav_autonomy::world::{Bounds, World};
use uav_planning::map_wire::{delta_to_msg, snapshot_to_msg};
use uav_planning::mirror::MapMirror;
use uav_planning::service::{MAX_BUDGET_MS, PlanService};
use uav_wire::codec::{decode, encode};
use uav_wire::keys::Id;
use uav_wire::msg::{self, Message};

/// Decoding `data` as `T` returns a value or an error; whatever decodes re-encodes to bytes that
/// decode to the same encoding (the codec is canonical).
pub fn decode_message<T: Message>(data: &[u8]) {
    if let Ok(m) = decode::<T>(data) {
        let again = encode(&m).expect("a decoded message encodes");
        assert_eq!(decode::<T>(&again).map(|m| encode(&m).ok()), Ok(Some(again.clone())));
    }
}

/// A message's seed: the one given, else its default.
macro_rules! seed {
    ($ty:ty) => {
        <$ty>::default()
    };
    ($ty:ty, $seed:expr) => {
        $seed
    };
}

/// A target per message type, `decode_<message>` (with the seed message of a type that has no
/// default), and [`TARGETS`] listing every target.
macro_rules! decoders {
    ($($name:ident => $ty:ident $(($seed:expr))?),* $(,)?) => {
        $(
            #[doc = concat!("[`decode_message`] for `", stringify!($ty), "`.")]
            pub fn $name(data: &[u8]) {
                decode_message::<msg::$ty>(data);
            }
        )*
        /// A valid input per message decoder (its seed message, encoded): a campaign's corpus
        /// starts from these and [`seeds`]'s, so it explores past the CDR header from its first run.
        fn decoder_seeds() -> Vec<(&'static str, Vec<u8>)> {
            vec![$((stringify!($name), encode(&seed!(msg::$ty $(, $seed)?)).expect("a seed message encodes")),)*]
        }

        /// Every target by its name (the cargo-fuzz binary's).
        pub const TARGETS: &[(&str, fn(&[u8]))] = &[
            $((stringify!($name), $name),)*
            ("apply_map_delta", apply_map_delta),
            ("decode_mavlink", decode_mavlink),
            ("decode_rmw_attachment", decode_rmw_attachment),
            ("detect_markers", detect_markers),
            ("parse_mission", parse_mission),
            ("plan_request", plan_request),
            ("read_bt", read_bt),
            ("read_pcd", read_pcd),
            ("read_world", read_world),
        ];
    };
}

decoders! {
    decode_camera_info => CameraInfo,
    decode_clock => Clock,
    decode_collision => Collision,
    decode_executive_state => ExecutiveState,
    decode_fc_command => FcCommand(msg::FcCommand {
        header: msg::Header::default(),
        command: msg::FcCommandKind::Takeoff,
        altitude_m: 1.5,
    }),
    decode_fc_command_ack => FcCommandAck(msg::FcCommandAck {
        header: msg::Header::default(),
        command: msg::FcCommandKind::Takeoff,
        accepted: true,
        reason: String::new(),
    }),
    decode_fc_state => FcState,
    decode_health => Health,
    decode_image => Image,
    decode_inspection_capture => InspectionCapture,
    decode_inspection_target => InspectionTarget,
    decode_map_delta => MapDelta,
    decode_map_snapshot => MapSnapshot,
    decode_marker_detection_array => MarkerDetectionArray,
    decode_mission_command => MissionCommand(msg::MissionCommand {
        header: msg::Header::default(),
        command: msg::CommandKind::Start,
        mission: "explore_inspect".into(),
        issuer: "ground".into(),
        sequence: 1,
    }),
    decode_mission_command_ack => MissionCommandAck(msg::MissionCommandAck {
        header: msg::Header::default(),
        sequence: 1,
        command: msg::CommandKind::Start,
        accepted: true,
        reason: String::new(),
        phase: msg::MissionPhase::Exploring,
    }),
    decode_mission_status => MissionStatus,
    decode_odometry => Odometry,
    decode_plan_reply => PlanReply,
    decode_plan_request => PlanRequest,
    decode_point_cloud2 => PointCloud2,
    decode_pose_stamped => PoseStamped,
    decode_setpoint => Setpoint,
    decode_tf_message => TFMessage,
    decode_path => Path,
    decode_compressed_image => CompressedImage,
    decode_marker_array => MarkerArray,
    decode_trigger_request => TriggerRequest,
    decode_trigger_response => TriggerResponse,
}

/// rmw_zenoh's sample attachment: what decodes encodes back to the same bytes.
pub fn decode_rmw_attachment(data: &[u8]) {
    if let Ok(a) = uav_wire::rmw_zenoh::Attachment::decode(data) {
        assert_eq!(a.encode().as_slice(), data);
    }
}

/// A map delta from the wire, as every follower takes it (`MapMirror`): refused, or applied; a
/// map that took it hands a snapshot to a new follower, which then holds the same map.
pub fn apply_map_delta(data: &[u8]) {
    let Ok(delta) = decode::<msg::MapDelta>(data) else { return };
    let mut mirror = MapMirror::new(MapParams::default());
    mirror.apply(&delta, delta.header.stamp.as_ns());
    let map = mirror.map();
    let mut follower = MapMirror::new(MapParams::default());
    assert!(follower.take_snapshot(&snapshot_to_msg(&map.snapshot(), 0)), "our own snapshot is taken");
    assert_eq!((follower.map().version(), follower.map().checksum()), (map.version(), map.checksum()));
}

/// The volume the fuzzed planner plans in (the plant's, with a margin).
const PLANNER_BOUNDS: Bounds = Bounds { min: [-5.0, -5.0, 0.0], max: [25.0, 15.0, 6.0] };

/// A plan request from the wire, as a planner takes it: refused with a reason, or a job inside the
/// planner's volume, with a finite start and goal and a bounded budget.
pub fn plan_request(data: &[u8]) {
    let Ok(request) = decode::<msg::PlanRequest>(data) else { return };
    let own = PLANNER_BOUNDS;
    let service = PlanService::onboard(&Id::new("1").expect("a valid id"));
    let Ok(job) = service.job(&own, &request, true) else { return };
    for axis in 0..3 {
        let (lo, hi) = (job.bounds.min[axis], job.bounds.max[axis]);
        assert!(own.min[axis] <= lo && lo < hi && hi <= own.max[axis], "{:?} inside {own:?}", job.bounds);
    }
    assert!(job.problem.start.iter().chain(job.problem.goal.iter()).all(|c| c.is_finite()));
    assert!(job.settings.budget_ms <= f64::from(MAX_BUDGET_MS) && job.settings.radius_m < 5.0);
}

/// A mission file, as the drone parses one before flying it: a mission or an error naming the
/// problem, never a panic nor an expansion without end.
pub fn parse_mission(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Err(e) = Mission::parse(text, "fuzz.toml") {
        assert!(!e.to_string().is_empty());
    }
}

/// MAVLink frames: each decoded frame re-encodes to one that decodes to the same message.
pub fn decode_mavlink(data: &[u8]) {
    for (header, m) in uav_fc::wire::decode(data).frames {
        let again = uav_fc::wire::decode(&uav_fc::wire::encode(header, &m));
        assert_eq!(again.frames.len(), 1);
        assert_eq!(again.frames[0].1, m);
    }
}

/// A world file: one that loads serializes back to the same world, and has a start.
pub fn read_world(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(world) = World::from_json(text, "fuzz.json") {
        let _ = world.start_xy();
        let again = serde_json::to_string(&world).expect("a world serializes");
        assert_eq!(World::from_json(&again, "again.json").expect("our own file loads"), world);
    }
}

/// An OctoMap `.bt` file: one that reads writes back to the same map.
pub fn read_bt(data: &[u8]) {
    if let Ok(map) = bt::read(&mut &data[..], &MapParams::default()) {
        let mut out = Vec::new();
        bt::write(&map, &mut out).expect("writing to memory");
        let again = bt::read(&mut out.as_slice(), map.params()).expect("our own file reads back");
        assert_eq!(again.checksum(), map.checksum());
    }
}

/// A PCL `.pcd` file: one that reads writes back to the same points (an organized cloud's pixels
/// without a reading stay NaN).
pub fn read_pcd(data: &[u8]) {
    if let Ok(scan) = pcd::read(&mut &data[..]) {
        let mut out = Vec::new();
        pcd::write(&scan, &mut out).expect("writing to memory");
        let again = pcd::read(&mut out.as_slice()).expect("our own file reads back");
        let same = |a: f32, b: f32| a == b || (a.is_nan() && b.is_nan());
        assert_eq!((again.points.len(), again.width), (scan.points.len(), scan.width));
        for (a, b) in again.points.iter().zip(&scan.points) {
            assert!(a.iter().zip(b.iter()).all(|(&a, &b)| same(a, b)), "{a:?} read back as {b:?}");
        }
    }
}

/// An image (the first four bytes pick its size, encoding and dictionary): every marker found has
/// finite corners and, where a pose is estimated, a finite reprojection error.
pub fn detect_markers(data: &[u8]) {
    let [w, h, e, d, pixels @ ..] = data else { return };
    let (w, h) = (usize::from(*w) + 1, usize::from(*h) + 1);
    let encoding = ["mono8", "rgb8", "bgr8", "rgba8", "bgra8", "16UC1"][usize::from(*e) % 6];
    let which = [Predefined::Dict4x4_50, Predefined::AprilTag36h11][usize::from(*d) % 2];
    let channels = match encoding {
        "mono8" => 1,
        "rgb8" | "bgr8" => 3,
        _ => 4,
    };
    let Ok(image) = GrayImage::from_encoded(encoding, w, h, w * channels, pixels) else { return };
    let mut detector = Detector::new(Dictionary::predefined(which), DetectorParams::default());
    let camera = CameraModel::pinhole(w as u32, h as u32, 300.0, 300.0, w as f64 / 2.0, h as f64 / 2.0);
    for m in detector.detect(&image) {
        assert!(m.corners.iter().flatten().all(|v| v.is_finite()));
        if let Some(pose) = estimate_pose(&camera, &m.corners, 0.2) {
            assert!(pose.reprojection_error_px.is_finite());
        }
    }
}

/// Valid inputs to start a campaign's corpora from, by target: every message decoder's default
/// message, a real map delta and plan request, a map and a scan file. Mission and world files are
/// the repository's own (`scripts/fuzz-campaign.sh` copies them).
pub fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let mut seeds = decoder_seeds();
    let mut map = OccupancyMap::new(MapParams::default()).expect("the default map");
    let hits = [Point3::new(3.0, 0.1, 1.0), Point3::new(2.0, 1.5, 0.5)];
    let delta = map.insert_scan(&Point3::new(0.1, 0.1, 1.0), &hits);
    seeds.push(("apply_map_delta", encode(&delta_to_msg(&delta, 1_000_000_000)).expect("a delta encodes")));
    let request = msg::PlanRequest {
        requester: "1".into(),
        start: msg::Point { x: 1.0, y: 1.0, z: 1.0 },
        goal: msg::Point { x: 6.0, y: 4.0, z: 1.5 },
        goal_tolerance_m: 0.3,
        budget_ms: 200,
        ..msg::PlanRequest::default()
    };
    seeds.push(("plan_request", encode(&request).expect("a request encodes")));
    let mut file = Vec::new();
    bt::write(&map, &mut file).expect("writing to memory");
    seeds.push(("read_bt", file));
    let scan = pcd::Scan {
        world_from_sensor: Isometry3::identity(),
        points: hits.map(Point3::cast).to_vec(),
        width: None,
    };
    let mut file = Vec::new();
    pcd::write(&scan, &mut file).expect("writing to memory");
    seeds.push(("read_pcd", file));
    seeds
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn every_target_takes_seeded_arbitrary_inputs() {
        // Bytes after a valid CDR encapsulation header reach the message decoders' bodies; a
        // JSON, `.bt` or `.pcd` head reaches the file readers'.
        let heads: [&[u8]; 6] = [
            b"",
            &[0, 1, 0, 0],
            b"{\"name\": ",
            b"# Octomap OcTree binary file\nid OcTree\n",
            b"VERSION .7\nFIELDS x y z\n",
            b"name = \"m\"\nroot = \"mission\"\n[params]\n",
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        for &(_, target) in TARGETS {
            for k in 0..300 {
                let mut data = heads[k % heads.len()].to_vec();
                let n = rng.random_range(0..512);
                data.extend((0..n).map(|_| rng.random::<u8>()));
                target(&data);
            }
        }
    }

    #[test]
    fn every_seed_is_valid_input_to_its_target() {
        for (name, seed) in seeds() {
            let target = TARGETS.iter().find(|(n, _)| *n == name).map(|(_, t)| t);
            target.unwrap_or_else(|| panic!("{name}: no such target"))(&seed);
        }
        let decodes = |name: &str| {
            let (_, seed) = seeds().into_iter().find(|(n, _)| *n == name).unwrap();
            seed
        };
        assert!(decode::<msg::MapDelta>(&decodes("apply_map_delta")).is_ok());
        let request = decode::<msg::PlanRequest>(&decodes("plan_request")).unwrap();
        let service = PlanService::onboard(&Id::new("1").unwrap());
        assert!(service.job(&PLANNER_BOUNDS, &request, true).is_ok(), "a job");
        assert!(bt::read(&mut decodes("read_bt").as_slice(), &MapParams::default()).is_ok());
        assert_eq!(pcd::read(&mut decodes("read_pcd").as_slice()).unwrap().points.len(), 2);
    }

    #[test]
    fn an_organized_clouds_missing_pixels_read_back_missing() {
        // The campaign's first crash: NaN pixels compared equal to nothing, not even themselves.
        let mut file = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 2\n\
                         VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA binary\n"
            .to_vec();
        for p in [[1.0, 2.0, 3.0], [f32::NAN; 3], [4.0, 5.0, 6.0], [f32::NAN; 3]] {
            file.extend(p.iter().flat_map(|v: &f32| v.to_le_bytes()));
        }
        assert_eq!(pcd::read(&mut file.as_slice()).unwrap().points.len(), 4);
        read_pcd(&file);
    }

    #[test]
    fn every_binary_has_its_target_and_every_target_its_binary() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/fuzz_targets");
        let mut files: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().trim_end_matches(".rs").to_string())
            .collect();
        files.sort();
        let mut names: Vec<String> = TARGETS.iter().map(|(n, _)| (*n).to_string()).collect();
        names.sort();
        assert_eq!(files, names);
    }
}
