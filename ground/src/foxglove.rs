//! The standard-type channels Foxglove's built-in panels (and rviz2, and `ros2 bag`) read, derived
//! from the drones' own keys as the recorder writes them: `/tf` (world to each body), each drone's
//! camera as a thinned `sensor_msgs/CompressedImage` with its `CameraInfo`, the inspection captures
//! as JPEGs, the planned path as `nav_msgs/Path`, the inspection targets and the plant as
//! `visualization_msgs/MarkerArray`. Topics follow ROS 2's names (`/tf`, `/uav1/path`, ...); the
//! drone's own keys stay in the file beside them, unchanged. `config/foxglove/layout.json` lays
//! the panels out over these topics.

use std::collections::HashMap;

use uav_autonomy::world::{World, WorldBox};
use uav_protocol::bus::Envelope;
use uav_protocol::keys::{self, Id, KeySpec};
use uav_protocol::msg::{
    CameraInfo, CompressedImage, Header, Image, InspectionCapture, InspectionTarget, Marker, MarkerArray,
    Message, Point, Pose, PoseStamped, TFMessage, Vector3,
};
use uav_protocol::ros_views::{self, body_transform, marker, rgba};
pub use uav_protocol::ros_views::{TF, TF_STATIC, topic};
use uav_protocol::{StampNs, frames};

/// The camera stream's rate in the recording, Hz: enough to follow the flight in an Image panel at a
/// twentieth of the raw stream's bytes (the captures are kept whole and apart).
pub const CAMERA_HZ: f64 = 1.0;

/// JPEG quality of the thinned camera stream.
const CAMERA_JPEG_QUALITY: u8 = 80;

/// JPEG quality of the inspection captures: the evidence, nearly lossless.
const CAPTURE_JPEG_QUALITY: u8 = 95;

/// How often the plant is written again, ns: a viewer that opens the file or seeks anywhere finds it
/// within this much of log time.
const PLANT_PERIOD_NS: u64 = 10_000_000_000;

/// The plant's topic: boxes, exploration points, flight bounds.
pub const PLANT: &str = "/plant";

/// An rgb8 image as JPEG bytes; `None` if it is not a whole rgb8 image.
pub fn jpeg(image: &Image, quality: u8) -> Option<Vec<u8>> {
    if image.encoding != "rgb8" || image.data.len() != (image.width as usize) * (image.height as usize) * 3 {
        return None;
    }
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
        .encode(&image.data, image.width, image.height, image::ExtendedColorType::Rgb8)
        .ok()?;
    Some(bytes)
}

/// One derived message: its topic, type and CDR bytes.
fn derived<T: Message>(topic: &str, msg: &T) -> Option<Envelope> {
    match Envelope::encode(topic, msg) {
        Ok(envelope) => Some(envelope),
        Err(e) => {
            tracing::warn!("foxglove: {topic}: {e}");
            None
        }
    }
}

/// The plant as markers in the world frame: each box, the exploration points (numbered) and the
/// flight bounds.
pub fn plant(world: &World, stamp_ns: StampNs) -> MarkerArray {
    let header = Header::new(stamp_ns, frames::WORLD);
    let mut markers = Vec::new();
    for (i, b) in world.boxes.iter().enumerate() {
        let q =
            nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), b.yaw_deg.to_radians());
        let [sx, sy, sz] = b.size;
        markers.push(Marker {
            pose: Pose::new(b.center.into(), q),
            scale: Vector3 { x: sx, y: sy, z: sz },
            color: rgba(0.55, 0.57, 0.6, 0.8),
            // Viewers draw a cube without its text; `plant_of` reads the name back.
            text: b.name.clone(),
            ..marker(&header, "boxes", i as i32, Marker::CUBE)
        });
        markers.push(Marker {
            pose: Pose::new(
                nalgebra::Vector3::new(b.center[0], b.center[1], b.center[2] + sz / 2.0 + 0.3),
                q,
            ),
            scale: Vector3 { x: 0.0, y: 0.0, z: 0.3 },
            color: rgba(1.0, 1.0, 1.0, 1.0),
            text: b.name.clone(),
            ..marker(&header, "box_names", i as i32, Marker::TEXT_VIEW_FACING)
        });
    }
    let point = |p: &[f64; 3]| Point { x: p[0], y: p[1], z: p[2] };
    markers.push(Marker {
        scale: Vector3 { x: 0.25, y: 0.25, z: 0.25 },
        color: rgba(0.0, 0.78, 1.0, 1.0),
        points: world.exploration_points.iter().map(point).collect(),
        pose: Pose::default(),
        ..marker(&header, "exploration_points", 0, Marker::SPHERE_LIST)
    });
    for (i, p) in world.exploration_points.iter().enumerate() {
        markers.push(Marker {
            pose: Pose::new(
                nalgebra::Vector3::new(p[0], p[1], p[2] + 0.35),
                nalgebra::UnitQuaternion::identity(),
            ),
            scale: Vector3 { x: 0.0, y: 0.0, z: 0.25 },
            color: rgba(0.0, 0.78, 1.0, 1.0),
            text: format!("E{}", i + 1),
            ..marker(&header, "exploration_labels", i as i32, Marker::TEXT_VIEW_FACING)
        });
    }
    // The twelve edges of the flight volume.
    let (lo, hi) = (world.bounds.min, world.bounds.max);
    let corner = |i: usize| Point {
        x: if i & 1 == 0 { lo[0] } else { hi[0] },
        y: if i & 2 == 0 { lo[1] } else { hi[1] },
        z: if i & 4 == 0 { lo[2] } else { hi[2] },
    };
    let edges = (0..8usize)
        .flat_map(|i| [1usize, 2, 4].into_iter().filter(move |bit| i & bit == 0).map(move |bit| (i, i | bit)))
        .flat_map(|(a, b)| [corner(a), corner(b)])
        .collect();
    markers.push(Marker {
        scale: Vector3 { x: 0.03, y: 0.0, z: 0.0 },
        color: rgba(1.0, 0.6, 0.0, 0.8),
        points: edges,
        pose: Pose::default(),
        ..marker(&header, "bounds", 0, Marker::LINE_LIST)
    });
    MarkerArray { markers }
}

/// The plant read back from [`plant`]'s markers (a recording's [`PLANT`]): its boxes, with their
/// names, and its exploration points.
pub fn plant_of(markers: &MarkerArray) -> (Vec<WorldBox>, Vec<[f64; 3]>) {
    let boxes = markers
        .markers
        .iter()
        .filter(|m| m.ns == "boxes" && m.kind == Marker::CUBE)
        .map(|m| {
            let (p, s) = (m.pose.position, m.scale);
            let yaw = m.pose.orientation.to_unit().map_or(0.0, |q| q.euler_angles().2);
            WorldBox {
                name: m.text.clone(),
                kind: String::new(),
                center: [p.x, p.y, p.z],
                size: [s.x, s.y, s.z],
                yaw_deg: yaw.to_degrees(),
            }
        })
        .collect();
    let points = markers
        .markers
        .iter()
        .filter(|m| m.ns == "exploration_points")
        .flat_map(|m| m.points.iter().map(|p| [p.x, p.y, p.z]))
        .collect();
    (boxes, points)
}

/// What is kept between samples.
#[derive(Debug, Default)]
pub struct FoxgloveView {
    /// Last camera frame written, per drone, ns.
    camera_at_ns: HashMap<Id, StampNs>,
    /// Last camera calibration written, per drone, ns.
    info_at_ns: HashMap<Id, StampNs>,
    /// The plant, and when it was last written (log time).
    plant: Option<(World, Option<u64>)>,
}

impl FoxgloveView {
    /// A view drawing `world` on [`PLANT`], if it is given.
    pub fn new(world: Option<World>) -> Self {
        Self { plant: world.map(|w| (w, None)), ..Self::default() }
    }

    /// The plant again if it is due at `log_time_ns`.
    pub fn plant_due(&mut self, log_time_ns: u64, stamp_ns: StampNs) -> Option<Envelope> {
        let (world, last) = self.plant.as_mut()?;
        if last.is_some_and(|at| log_time_ns.saturating_sub(at) < PLANT_PERIOD_NS) {
            return None;
        }
        *last = Some(log_time_ns);
        derived(PLANT, &plant(world, stamp_ns))
    }

    /// The standard-type messages `sample` turns into (none for most keys). The camera is
    /// thinned by its stamp before it is decoded: most frames are left, and decoding one is a
    /// copy of the whole image.
    pub fn derive(&mut self, sample: &Envelope) -> Vec<Envelope> {
        let Some((Some(id), spec)) = keys::parse(&sample.key) else { return Vec::new() };
        let out = self.derive_from(&id, spec, sample);
        if let Err(e) = &out {
            tracing::debug!("foxglove: {}: {e}", sample.key);
        }
        out.unwrap_or_default()
    }

    fn derive_from(
        &mut self,
        id: &Id,
        spec: &'static KeySpec,
        sample: &Envelope,
    ) -> Result<Vec<Envelope>, uav_protocol::BusError> {
        let stamp_ns = || uav_protocol::codec::header_stamp_ns(&sample.payload).unwrap_or(0);
        let one = |e: Option<Envelope>| e.into_iter().collect::<Vec<_>>();
        Ok(if *spec == keys::POSE {
            let pose: PoseStamped = sample.decode()?;
            one(derived(TF, &body_transform(&pose, frames::body(id))))
        } else if *spec == keys::TRUTH_POSE {
            let pose: PoseStamped = sample.decode()?;
            one(derived(TF, &body_transform(&pose, frames::true_body(id))))
        } else if *spec == keys::TF_STATIC {
            let tf: TFMessage = sample.decode()?;
            one(derived(TF_STATIC, &tf))
        } else if *spec == keys::RGB {
            if !due(&mut self.camera_at_ns, id, stamp_ns()) {
                return Ok(Vec::new());
            }
            let image: Image = sample.decode()?;
            one(compressed(id, &image, CAMERA_JPEG_QUALITY)
                .and_then(|c| derived(&topic(id, "camera/image/compressed"), &c)))
        } else if *spec == keys::RGB_INFO {
            if !due(&mut self.info_at_ns, id, stamp_ns()) {
                return Ok(Vec::new());
            }
            let mut info: CameraInfo = sample.decode()?;
            info.header.frame_id = frames::rgb_camera(id);
            one(derived(&topic(id, "camera/camera_info"), &info))
        } else if *spec == keys::CAPTURE {
            let capture: InspectionCapture = sample.decode()?;
            one(compressed(id, &capture.image, CAPTURE_JPEG_QUALITY)
                .and_then(|c| derived(&topic(id, "capture/image/compressed"), &c)))
        } else if *spec == keys::TRAJECTORY {
            let plan: uav_protocol::msg::PlanReply = sample.decode()?;
            one(derived(&topic(id, "path"), &ros_views::path(&plan)))
        } else if *spec == keys::TARGETS {
            let t: InspectionTarget = sample.decode()?;
            one(derived(&topic(id, "targets"), &ros_views::target(&t)))
        } else {
            Vec::new()
        })
    }
}

/// True (and remembered) if drone `id`'s stream is due again at `stamp_ns` at [`CAMERA_HZ`].
fn due(last: &mut HashMap<Id, StampNs>, id: &Id, stamp_ns: StampNs) -> bool {
    let period_ns = (1e9 / CAMERA_HZ) as u64;
    match last.get(id) {
        Some(&at) if stamp_ns >= at && stamp_ns - at < period_ns => false,
        _ => {
            last.insert(id.clone(), stamp_ns);
            true
        }
    }
}

/// The image as JPEG in drone `id`'s colour camera frame.
fn compressed(id: &Id, image: &Image, quality: u8) -> Option<CompressedImage> {
    Some(CompressedImage {
        header: Header { frame_id: frames::rgb_camera(id), ..image.header.clone() },
        format: "jpeg".into(),
        data: jpeg(image, quality)?,
    })
}

#[cfg(test)]
mod tests {
    use uav_protocol::msg::{Path, Quaternion, Viewpoint, ViewpointStatus};

    use super::*;

    fn rgb(stamp_ns: u64) -> Image {
        Image {
            header: Header::new(stamp_ns, "camera_color_optical"),
            height: 4,
            width: 6,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 18,
            data: (0..72).map(|i| (i * 3) as u8).collect(),
        }
    }

    #[test]
    fn a_pose_becomes_the_bodys_transform_under_its_namespace() {
        let mut view = FoxgloveView::new(None);
        let pose = PoseStamped {
            header: Header::new(5, "world"),
            pose: Pose { position: Point { x: 1.0, y: 2.0, z: 3.0 }, orientation: Quaternion::default() },
        };
        let out = view.derive(&Envelope::encode("uav/3/pose", &pose).unwrap());
        assert_eq!(out.len(), 1);
        assert_eq!((out[0].key.as_str(), out[0].type_name.as_str()), (TF, "tf2_msgs/msg/TFMessage"));
        let tf: TFMessage = out[0].decode().unwrap();
        let t = &tf.transforms[0];
        assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("world", "uav3/base_link"));
        assert_eq!(t.transform.translation.z, 3.0);
        let truth = view.derive(&Envelope::encode("sim/truth/3/pose", &pose).unwrap());
        assert_eq!(truth[0].decode::<TFMessage>().unwrap().transforms[0].child_frame_id, "uav3/truth");
    }

    #[test]
    fn the_camera_is_thinned_to_its_rate_and_compressed() {
        let mut view = FoxgloveView::new(None);
        let mut kept = Vec::new();
        for i in 0..90u64 {
            // 30 Hz for three seconds.
            let sample = Envelope::encode("uav/1/sensor/rgb", &rgb(i * 33_333_333)).unwrap();
            kept.extend(view.derive(&sample));
        }
        assert_eq!(kept.len(), 3, "one a second");
        assert_eq!(kept[0].key, "/uav1/camera/image/compressed");
        let c: CompressedImage = kept[1].decode().unwrap();
        assert_eq!((c.format.as_str(), c.header.frame_id.as_str()), ("jpeg", "uav1/camera_color_optical"));
        let back = image::load_from_memory_with_format(&c.data, image::ImageFormat::Jpeg).unwrap();
        assert_eq!((back.width(), back.height()), (6, 4));
        // A depth image or a broken one gives nothing, not a panic.
        let bad = Image { encoding: "16UC1".into(), ..rgb(10_000_000_000) };
        assert!(view.derive(&Envelope::encode("uav/1/sensor/rgb", &bad).unwrap()).is_empty());
    }

    #[test]
    fn a_plan_is_a_path_and_a_target_draws_its_viewpoints() {
        let mut view = FoxgloveView::new(None);
        let plan = uav_protocol::msg::PlanReply {
            header: Header::new(1, "world"),
            path: vec![Point { x: 0.0, y: 0.0, z: 1.0 }, Point { x: 2.0, y: 0.0, z: 1.0 }],
            ..Default::default()
        };
        let out = view.derive(&Envelope::encode("uav/1/trajectory", &plan).unwrap());
        let path: Path = out[0].decode().unwrap();
        assert_eq!((out[0].key.as_str(), path.poses.len()), ("/uav1/path", 2));
        let target = InspectionTarget {
            marker_id: 4,
            marker_side_m: 0.2,
            approach: Viewpoint {
                name: "approach".into(),
                position: Point { x: 1.0, y: 1.0, z: 1.5 },
                yaw_rad: 0.5,
                status: ViewpointStatus::default(),
                reason: String::new(),
            },
            ..Default::default()
        };
        let out = view.derive(&Envelope::encode("uav/1/targets", &target).unwrap());
        let markers: MarkerArray = out[0].decode().unwrap();
        assert_eq!(markers.markers.len(), 7, "the square, its label, five viewpoints");
        assert!(markers.markers.iter().all(|m| m.ns == "target4"));
        assert_eq!(markers.markers[2].kind, Marker::ARROW);
    }

    #[test]
    fn the_plant_is_drawn_and_written_again_every_ten_seconds() {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/worlds/arena_5x5.json"))
                .unwrap();
        let world = World::from_json(&text, "arena_5x5.json").unwrap();
        let mut view = FoxgloveView::new(Some(world.clone()));
        let times = [0, 1_000_000_000, 9_999_999_999, 10_000_000_000, 15_000_000_000, 20_000_000_001];
        let written = times.iter().filter(|&&t| view.plant_due(t, t).is_some()).count();
        assert_eq!(written, 3);
        let markers = plant(&world, 0).markers;
        let cubes = markers.iter().filter(|m| m.kind == Marker::CUBE).count();
        assert_eq!(cubes, world.boxes.len());
        let bounds = markers.iter().find(|m| m.ns == "bounds").unwrap();
        assert_eq!(bounds.points.len(), 24, "twelve edges");
        // The report reads the plant back from the recording.
        let (boxes, points) = plant_of(&MarkerArray { markers });
        assert_eq!(points, world.exploration_points);
        assert_eq!(boxes.len(), world.boxes.len());
        for (got, want) in boxes.iter().zip(&world.boxes) {
            assert_eq!(
                (got.name.as_str(), got.center, got.size),
                (want.name.as_str(), want.center, want.size)
            );
            assert!((got.yaw_deg - want.yaw_deg).abs() < 1e-9);
        }
    }
}
