//! `uav-ground view`: every drone on the network, live in the Rerun viewer (or saved to an `.rrd`).
//!
//! Entities, all on the `sim_time` timeline (each message's own stamp):
//! - `world/boxes`, `world/exploration_points`: the world file, when given (static);
//! - `world/<id>/body` (pose), `world/<id>/trail/<k>` (the flown path in pieces of 100 points),
//!   `world/<id>/setpoint`, `world/<id>/path` (the latest plan), `world/<id>/map` (occupied
//!   voxels, every 20 s and at the end), `world/<id>/markers/<m>` (each target's estimated pose)
//!   and `world/<id>/viewpoints/<m>` (approach and square);
//! - `camera/<id>/image` (JPEG) with `camera/<id>/detections` drawn on it,
//!   `captures/<id>/<m>/<viewpoint>` (JPEG);
//! - `executive/<id>`: the task tree, the running node and why the others wait;
//! - `plots/<id>/{x,y,z,yaw}/<command>`: position and yaw coloured by the executive's command
//!   (take-off, exploration, approach, square, landing), like the paper's Figs. 7 and 8.
//!
//! What is logged is thinned where a viewer loses nothing, so the `.rrd` stays under 5 MB per
//! simulated minute: poses at 5 Hz, the trail logged piece by piece, images as JPEG.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use crate::command::Command;
use anyhow::Context;
use rerun::{RecordingStream, RecordingStreamBuilder};
use uav_autonomy::world::World;
use uav_protocol::keys::{self, Key};
use uav_protocol::msg::{
    ExecutiveState, Image, InspectionCapture, InspectionTarget, MarkerDetectionArray, MissionPhase,
    MissionStatus, PlanReply, PointCloud2, PoseStamped, Setpoint, TaskState,
};
use uav_protocol::{Bus, Message};

/// Where the viewer's data goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// Start a Rerun viewer (the `rerun` binary on the PATH) and stream to it.
    Spawn,
    /// Stream to a running viewer at this gRPC URL (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
    /// Write an `.rrd` file.
    Save(PathBuf),
}

/// Viewer settings.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Where to send.
    pub sink: Sink,
    /// The world to draw (boxes, exploration points).
    pub world: Option<World>,
    /// Colour images shown per second per drone (each is 0.9 MB at 640x480).
    pub image_rate_hz: f64,
}

/// Poses go to the plots and the trail at most this often, ns.
const PLOT_PERIOD_NS: u64 = 200_000_000;
/// The trail is logged in pieces of this many points, only the growing piece again at each pose:
/// the whole trail each time would grow the recording with the square of the flight's length.
const TRAIL_PIECE: usize = 100;
/// The map's voxels are drawn at most this often, ns (each cloud is all of them), and once more
/// as the mission ends.
const CLOUD_PERIOD_NS: u64 = 20_000_000_000;
/// JPEG quality of the camera stream and the captures in the viewer (the report keeps PNGs).
const JPEG_QUALITY: u8 = 85;
/// Setpoints are drawn at most this often, ns.
const SETPOINT_PERIOD_NS: u64 = 200_000_000;

#[derive(Debug, Default)]
struct DroneView {
    trail: Vec<[f32; 3]>,
    last_plot_ns: u64,
    last_setpoint_ns: u64,
    last_cloud_ns: Option<u64>,
    /// The newest cloud not drawn yet (drawn when the mission ends).
    pending_cloud: Option<PointCloud2>,
    /// The body's axes are logged (once: they are static).
    framed: bool,
    last_image_ns: Option<u64>,
    phase: MissionPhase,
    executive: Option<ExecutiveState>,
    /// The command the plots are coloured by now.
    command: Command,
    executive_text: String,
}

/// The colour of `command` in the viewer.
fn color_of(command: Command) -> rerun::Color {
    let [r, g, b] = command.rgb();
    rerun::Color::from_rgb(r, g, b)
}

fn f32s(p: &uav_protocol::msg::Point) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// An rgb8 image as a JPEG for the viewer (a tenth to a twentieth of its raw size); `None` if it
/// is not a whole rgb8 image.
fn jpeg(image: &Image) -> Option<rerun::EncodedImage> {
    let bytes = crate::foxglove::jpeg(image, JPEG_QUALITY)?;
    Some(rerun::EncodedImage::new(bytes).with_media_type(rerun::MediaType::JPEG))
}

/// Turns the drones' messages into Rerun entities.
pub struct Viewer {
    rec: RecordingStream,
    drones: BTreeMap<String, DroneView>,
    image_period_ns: u64,
    /// Messages logged.
    pub logged: u64,
}

impl Viewer {
    /// A viewer sending to `opts.sink`, with the world drawn if given.
    pub fn new(opts: &ViewOptions) -> anyhow::Result<Self> {
        let builder = RecordingStreamBuilder::new("uav_inspection");
        let rec = match &opts.sink {
            Sink::Spawn => {
                builder.spawn().context("cannot start the Rerun viewer (is `rerun` on the PATH?)")?
            }
            Sink::Connect(url) => {
                builder.connect_grpc_opts(url.clone()).with_context(|| format!("cannot connect to {url}"))?
            }
            Sink::Save(path) => {
                builder.save(path).with_context(|| format!("cannot write {}", path.display()))?
            }
        };
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let viewer = Self {
            rec,
            drones: BTreeMap::new(),
            image_period_ns: if opts.image_rate_hz > 0.0 {
                (1e9 / opts.image_rate_hz) as u64
            } else {
                u64::MAX
            },
            logged: 0,
        };
        if let Some(w) = &opts.world {
            viewer.world(w)?;
        }
        Ok(viewer)
    }

    fn world(&self, w: &World) -> anyhow::Result<()> {
        let centers: Vec<[f32; 3]> = w.boxes.iter().map(|b| b.center.map(|c| c as f32)).collect();
        let halves: Vec<[f32; 3]> = w.boxes.iter().map(|b| b.size.map(|s| (s / 2.0) as f32)).collect();
        let turns: Vec<rerun::RotationAxisAngle> = w
            .boxes
            .iter()
            .map(|b| {
                rerun::RotationAxisAngle::new([0.0, 0.0, 1.0], rerun::Angle::from_degrees(b.yaw_deg as f32))
            })
            .collect();
        let names: Vec<String> = w.boxes.iter().map(|b| b.name.clone()).collect();
        self.rec.log_static(
            "world/boxes",
            &rerun::Boxes3D::from_centers_and_half_sizes(centers, halves)
                .with_rotation_axis_angles(turns)
                .with_labels(names)
                .with_colors([rerun::Color::from_rgb(120, 120, 130)]),
        )?;
        let points: Vec<[f32; 3]> = w.exploration_points.iter().map(|p| p.map(|c| c as f32)).collect();
        let labels: Vec<String> = (0..points.len()).map(|i| format!("WP[{i}]")).collect();
        self.rec.log_static(
            "world/exploration_points",
            &rerun::Points3D::new(points)
                .with_labels(labels)
                .with_radii([0.08])
                .with_colors([rerun::Color::from_rgb(0, 200, 255)]),
        )?;
        Ok(())
    }

    fn at(&self, stamp_ns: u64) {
        self.rec.set_duration_secs("sim_time", stamp_ns as f64 * 1e-9);
    }

    fn drone(&mut self, id: &str) -> &mut DroneView {
        self.drones.entry(id.to_string()).or_default()
    }

    /// A body pose.
    pub fn pose(&mut self, id: &str, m: &PoseStamped) -> anyhow::Result<()> {
        let stamp = m.header.stamp.as_ns();
        self.at(stamp);
        let q = m.pose.orientation;
        self.rec.log(
            format!("world/{id}/body"),
            &rerun::Transform3D::from_translation_rotation(
                f32s(&m.pose.position),
                rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
            ),
        )?;
        if !self.drone(id).framed {
            self.rec.log_static(format!("world/{id}/body/frame"), &rerun::TransformAxes3D::new(0.3))?;
            self.drone(id).framed = true;
        }
        let d = self.drone(id);
        if stamp.saturating_sub(d.last_plot_ns) < PLOT_PERIOD_NS {
            return Ok(());
        }
        d.last_plot_ns = stamp;
        d.trail.push(f32s(&m.pose.position));
        let name = d.command.name();
        // The growing piece, from the last point of the piece before so the line is unbroken.
        let piece = (d.trail.len() - 1) / TRAIL_PIECE;
        let trail = d.trail[(piece * TRAIL_PIECE).saturating_sub(1)..].to_vec();
        let yaw = m.pose.orientation.to_unit().map_or(0.0, |u| u.euler_angles().2);
        let p = m.pose.position;
        for (axis, v) in [("x", p.x), ("y", p.y), ("z", p.z), ("yaw", yaw)] {
            self.rec.log(format!("plots/{id}/{axis}/{name}"), &rerun::Scalars::single(v))?;
        }
        self.rec.log(format!("world/{id}/trail/{piece}"), &rerun::LineStrips3D::new([trail]))?;
        self.logged += 1;
        Ok(())
    }

    /// The mission status: with the executive's running behaviour, the command that colours the
    /// plots.
    pub fn status(&mut self, id: &str, m: &MissionStatus) -> anyhow::Result<()> {
        self.drone(id).phase = m.phase;
        if m.phase.has_ended()
            && let Some(cloud) = self.drone(id).pending_cloud.take()
        {
            self.draw_cloud(id, &cloud)?;
        }
        self.recolour(id)
    }

    /// Starts the plots' series of the command now, if it changed.
    fn recolour(&mut self, id: &str) -> anyhow::Result<()> {
        let d = self.drone(id);
        let command = Command::of(d.phase, d.executive.as_ref());
        if d.command == command {
            return Ok(());
        }
        d.command = command;
        let (name, color) = (command.name(), color_of(command));
        for axis in ["x", "y", "z", "yaw"] {
            self.rec.log_static(
                format!("plots/{id}/{axis}/{name}"),
                &rerun::SeriesPoints::new().with_colors([color]).with_names([name]).with_marker_sizes([1.5]),
            )?;
        }
        Ok(())
    }

    /// The occupied voxels (at most every `CLOUD_PERIOD_NS`, the newest when the mission ends).
    pub fn cloud(&mut self, id: &str, m: &PointCloud2) -> anyhow::Result<()> {
        let stamp = m.header.stamp.as_ns();
        let d = self.drone(id);
        if d.last_cloud_ns.is_some_and(|t| stamp.saturating_sub(t) < CLOUD_PERIOD_NS) {
            d.pending_cloud = Some(m.clone());
            return Ok(());
        }
        d.last_cloud_ns = Some(stamp);
        d.pending_cloud = None;
        self.draw_cloud(id, m)
    }

    fn draw_cloud(&mut self, id: &str, m: &PointCloud2) -> anyhow::Result<()> {
        self.at(m.header.stamp.as_ns());
        let step = m.point_step as usize;
        if step < 12 || m.is_bigendian {
            return Ok(());
        }
        let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let points: Vec<[f32; 3]> =
            m.data.chunks_exact(step).map(|c| [f(&c[0..4]), f(&c[4..8]), f(&c[8..12])]).collect();
        let colors: Vec<rerun::Color> = points
            .iter()
            .map(|p| {
                let t = (p[2] / 4.0).clamp(0.0, 1.0);
                rerun::Color::from_rgb(
                    (60.0 + 180.0 * t) as u8,
                    (160.0 - 60.0 * t) as u8,
                    (220.0 - 180.0 * t) as u8,
                )
            })
            .collect();
        self.rec.log(
            format!("world/{id}/map"),
            &rerun::Points3D::new(points).with_colors(colors).with_radii([0.05]),
        )?;
        self.logged += 1;
        Ok(())
    }

    /// A plan: its path.
    pub fn trajectory(&mut self, id: &str, m: &PlanReply) -> anyhow::Result<()> {
        self.at(m.header.stamp.as_ns());
        let path: Vec<[f32; 3]> = m.path.iter().map(f32s).collect();
        self.rec.log(
            format!("world/{id}/path"),
            &rerun::LineStrips3D::new([path]).with_colors([rerun::Color::from_rgb(0, 220, 120)]),
        )?;
        self.logged += 1;
        Ok(())
    }

    /// The setpoint the executive streams.
    pub fn setpoint(&mut self, id: &str, m: &Setpoint) -> anyhow::Result<()> {
        let stamp = m.header.stamp.as_ns();
        let d = self.drone(id);
        if stamp.saturating_sub(d.last_setpoint_ns) < SETPOINT_PERIOD_NS {
            return Ok(());
        }
        d.last_setpoint_ns = stamp;
        self.at(stamp);
        self.rec.log(
            format!("world/{id}/setpoint"),
            &rerun::Points3D::new([f32s(&m.position)])
                .with_radii([0.06])
                .with_colors([rerun::Color::from_rgb(255, 0, 200)]),
        )?;
        self.logged += 1;
        Ok(())
    }

    /// A target: the marker's estimated pose and its viewpoints.
    pub fn target(&mut self, id: &str, m: &InspectionTarget) -> anyhow::Result<()> {
        self.at(m.header.stamp.as_ns());
        let q = m.world_from_marker.orientation;
        let marker = m.marker_id;
        self.rec.log(
            format!("world/{id}/markers/{marker}"),
            &rerun::Transform3D::from_translation_rotation(
                f32s(&m.world_from_marker.position),
                rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
            ),
        )?;
        self.rec.log(
            format!("world/{id}/markers/{marker}/square"),
            &rerun::Boxes3D::from_half_sizes([[0.1, 0.1, 0.005]])
                .with_labels([format!("marker {marker} ({} sightings)", m.sightings)])
                .with_colors([rerun::Color::from_rgb(255, 60, 60)]),
        )?;
        let vps: Vec<&uav_protocol::msg::Viewpoint> = std::iter::once(&m.approach).chain(&m.square).collect();
        let points: Vec<[f32; 3]> = vps.iter().map(|v| f32s(&v.position)).collect();
        let labels: Vec<String> = vps.iter().map(|v| v.name.clone()).collect();
        self.rec.log(
            format!("world/{id}/viewpoints/{marker}"),
            &rerun::Points3D::new(points.clone())
                .with_labels(labels)
                .with_radii([0.05])
                .with_colors([rerun::Color::from_rgb(255, 200, 0)]),
        )?;
        let mut square: Vec<[f32; 3]> = points[1..].to_vec();
        square.push(points[1]);
        self.rec
            .log(format!("world/{id}/viewpoints/{marker}/square"), &rerun::LineStrips3D::new([square]))?;
        self.logged += 1;
        Ok(())
    }

    /// A colour image (at most `image_rate_hz`).
    pub fn image(&mut self, id: &str, m: &Image) -> anyhow::Result<()> {
        let stamp = m.header.stamp.as_ns();
        let period = self.image_period_ns;
        let d = self.drone(id);
        if d.last_image_ns.is_some_and(|t| stamp.saturating_sub(t) < period) || m.encoding != "rgb8" {
            return Ok(());
        }
        d.last_image_ns = Some(stamp);
        if m.data.len() != (m.width * m.height * 3) as usize {
            return Ok(());
        }
        self.at(stamp);
        if let Some(image) = jpeg(m) {
            self.rec.log(format!("camera/{id}/image"), &image)?;
        }
        self.logged += 1;
        Ok(())
    }

    /// The markers found in one image, drawn on it.
    pub fn detections(&mut self, id: &str, m: &MarkerDetectionArray) -> anyhow::Result<()> {
        self.at(m.header.stamp.as_ns());
        let quads: Vec<Vec<[f32; 2]>> = m
            .detections
            .iter()
            .map(|d| {
                let c = |k: usize| [d.corners_px[2 * k] as f32, d.corners_px[2 * k + 1] as f32];
                vec![c(0), c(1), c(2), c(3), c(0)]
            })
            .collect();
        let labels: Vec<String> = m.detections.iter().map(|d| format!("id {}", d.marker_id)).collect();
        self.rec.log(
            format!("camera/{id}/image/detections"),
            &rerun::LineStrips2D::new(quads)
                .with_labels(labels)
                .with_colors([rerun::Color::from_rgb(0, 255, 0)]),
        )?;
        self.logged += 1;
        Ok(())
    }

    /// An inspection capture: its image, under the marker and viewpoint.
    pub fn capture(&mut self, id: &str, m: &InspectionCapture) -> anyhow::Result<()> {
        self.at(m.header.stamp.as_ns());
        let i = &m.image;
        if let Some(image) = jpeg(i) {
            let path = format!("captures/{id}/{}/{}", m.marker_id, m.viewpoint);
            self.rec.log(path.as_str(), &image)?;
            let c = &m.marker_corners_px;
            let quad: Vec<[f32; 2]> =
                [0, 1, 2, 3, 0].iter().map(|&k| [c[2 * k] as f32, c[2 * k + 1] as f32]).collect();
            self.rec.log(format!("{path}/marker"), &rerun::LineStrips2D::new([quad]))?;
        }
        self.logged += 1;
        Ok(())
    }

    /// The executive's working memory, as an indented list (logged when it changes).
    pub fn executive(&mut self, id: &str, m: &ExecutiveState) -> anyhow::Result<()> {
        let mut text = String::new();
        for n in &m.nodes {
            let mut depth = 0;
            let mut parent = n.parent;
            while parent >= 0 && depth < 16 {
                depth += 1;
                parent =
                    m.nodes.iter().find(|p| i64::from(p.id) == i64::from(parent)).map_or(-1, |p| p.parent);
            }
            let state = match n.state {
                TaskState::Waiting => "waiting",
                TaskState::Enabled => "enabled",
                TaskState::Running => "**running**",
                TaskState::Postponed => "postponed",
                TaskState::Accomplished => "done",
                TaskState::Failed => "FAILED",
            };
            let why = if n.reason.is_empty() { String::new() } else { format!(" — {}", n.reason) };
            let emphasis = if n.concrete { format!(" (emphasis {:.2})", n.emphasis) } else { String::new() };
            let _ = writeln!(text, "{}- {} `{}`{emphasis}{why}", "  ".repeat(depth), state, n.name);
        }
        let d = self.drone(id);
        d.executive = Some(m.clone());
        self.recolour(id)?;
        let d = self.drone(id);
        if d.executive_text == text {
            return Ok(());
        }
        d.executive_text.clone_from(&text);
        self.at(m.header.stamp.as_ns());
        self.rec.log(
            format!("executive/{id}"),
            &rerun::TextDocument::new(text).with_media_type(rerun::MediaType::markdown()),
        )?;
        self.logged += 1;
        Ok(())
    }

    /// Sends everything still buffered.
    pub fn flush(&self) {
        if let Err(e) = self.rec.flush_blocking() {
            tracing::warn!("view: flush: {e}");
        }
    }
}

/// The drone id in a received key (`uav/<id>/...`).
fn drone_of(key: &str) -> String {
    key.split('/').nth(1).unwrap_or("?").to_string()
}

async fn sub<T: Message>(bus: &Bus, key: &Key<T>) -> anyhow::Result<uav_protocol::bus::Subscriber<T>> {
    Ok(bus.subscriber(key).await?)
}

/// Streams every drone's messages to `opts.sink` until `stop` resolves; returns the messages logged.
pub async fn run(bus: &Bus, opts: &ViewOptions, stop: impl Future<Output = ()>) -> anyhow::Result<u64> {
    let mut viewer = Viewer::new(opts)?;
    let poses = sub(bus, &Key::all(&keys::POSE)).await?;
    let status = sub(bus, &Key::all(&keys::MISSION_STATUS)).await?;
    let clouds = sub(bus, &Key::all(&keys::MAP_CLOUD)).await?;
    let plans = sub(bus, &Key::all(&keys::TRAJECTORY)).await?;
    let setpoints = sub(bus, &Key::all(&keys::SETPOINT)).await?;
    let targets = sub(bus, &Key::all(&keys::TARGETS)).await?;
    let images = sub(bus, &Key::all(&keys::RGB)).await?;
    let detections = sub(bus, &Key::all(&keys::DETECTIONS)).await?;
    let captures = sub(bus, &Key::all(&keys::CAPTURE)).await?;
    let executive = sub(bus, &Key::all(&keys::EXECUTIVE)).await?;
    tokio::pin!(stop);
    loop {
        let logged = tokio::select! {
            () = &mut stop => break,
            r = poses.recv_valid() => r.map(|r| viewer.pose(&drone_of(&r.key), &r.msg)),
            r = status.recv_valid() => r.map(|r| viewer.status(&drone_of(&r.key), &r.msg)),
            r = clouds.recv_valid() => r.map(|r| viewer.cloud(&drone_of(&r.key), &r.msg)),
            r = plans.recv_valid() => r.map(|r| viewer.trajectory(&drone_of(&r.key), &r.msg)),
            r = setpoints.recv_valid() => r.map(|r| viewer.setpoint(&drone_of(&r.key), &r.msg)),
            r = targets.recv_valid() => r.map(|r| viewer.target(&drone_of(&r.key), &r.msg)),
            r = images.recv_valid() => r.map(|r| viewer.image(&drone_of(&r.key), &r.msg)),
            r = detections.recv_valid() => r.map(|r| viewer.detections(&drone_of(&r.key), &r.msg)),
            r = captures.recv_valid() => r.map(|r| viewer.capture(&drone_of(&r.key), &r.msg)),
            r = executive.recv_valid() => r.map(|r| viewer.executive(&drone_of(&r.key), &r.msg)),
        };
        match logged {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!("view: {e}"),
            // A malformed sample is skipped; a closed session ends the viewer.
            Err(uav_protocol::BusError::Closed(k)) => anyhow::bail!("the session closed ({k})"),
            Err(e) => tracing::warn!("view: {e}"),
        }
    }
    viewer.flush();
    Ok(viewer.logged)
}
