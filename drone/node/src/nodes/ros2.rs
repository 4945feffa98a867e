//! What the drone shows ROS 2 (`[ros2]` in `drone.toml`, on by default): one node, `/uav<id>/drone`,
//! publishing the drone's state, map, plan, images and findings under `/uav<id>/...` (with `/tf` and
//! `/tf_static` shared by every drone, as ROS 2 has them), and the mission commands as
//! `std_srvs/srv/Trigger` services: `ros2 service call /uav1/hold std_srvs/srv/Trigger`. A service
//! sends the same `MissionCommand` the ground station's `uav-ground hold` sends, on `uav/<id>/cmd`,
//! so the mission node answers both the same way.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use serde::Deserialize;
use uav_protocol::codec;
use uav_protocol::config::{ConfigError, check_range};
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{
    CommandKind, Header, Message, MissionCommand, PoseStamped, TriggerRequest, TriggerResponse,
};
use uav_protocol::rmw_zenoh::{Distro, Qos};
use uav_protocol::ros_views::{self, TF, TF_STATIC};
use uav_protocol::ros2::{FaceConfig, Handler, Service, Topic};
use uav_protocol::{Bus, Clock, frames};

/// How long a service waits for the mission node's answer.
const COMMAND_TIMEOUT: Duration = Duration::from_secs(5);

/// Raw `[ros2]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawRos2 {
    /// Show the drone to ROS 2.
    pub enabled: bool,
    /// ROS domain id.
    pub domain_id: u32,
    /// `jazzy` (type hashes; also Kilted and Rolling) or `humble`.
    pub distro: Distro,
}

impl Default for RawRos2 {
    fn default() -> Self {
        Self { enabled: true, domain_id: 0, distro: Distro::Jazzy }
    }
}

/// Checked `[ros2]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ros2Config {
    /// Show the drone to ROS 2.
    pub enabled: bool,
    /// ROS domain id.
    pub domain_id: u32,
    /// The rmw_zenoh variant.
    pub distro: Distro,
}

impl RawRos2 {
    /// Checks the domain against ROS 2's range.
    pub fn validate(self, file: &str) -> Result<Ros2Config, ConfigError> {
        let domain = check_range(file, "ros2.domain_id", f64::from(self.domain_id), 0.0, 232.0)?;
        Ok(Ros2Config { enabled: self.enabled, domain_id: domain as u32, distro: self.distro })
    }
}

/// The face of drone `id`: its node's name and domain.
pub fn face(id: &Id, config: &Ros2Config) -> FaceConfig {
    FaceConfig {
        domain: config.domain_id,
        distro: config.distro,
        namespace: ros_views::namespace(id),
        node: "drone".into(),
    }
}

fn own<T: Message>(key: &keys::Key<T>, name: String, qos: Qos) -> Topic {
    Topic { key: key.as_str().to_string(), name, type_name: T::TYPE_NAME, qos, derive: None }
}

/// A topic of standard type `R` built from each sample of `key`; a sample that does not decode is
/// skipped.
fn derived<T: Message, R: Message>(
    key: &keys::Key<T>,
    name: String,
    qos: Qos,
    f: impl Fn(&T) -> R + Send + Sync + 'static,
) -> Topic {
    let derive = move |bytes: &[u8]| codec::encode(&f(&codec::decode::<T>(bytes).ok()?)).ok();
    Topic {
        key: key.as_str().to_string(),
        name,
        type_name: R::TYPE_NAME,
        qos,
        derive: Some(Arc::new(derive)),
    }
}

/// Every topic drone `id` shows, from the keys its processes publish.
pub fn topics(id: &Id) -> Vec<Topic> {
    let t = |suffix: &str| ros_views::topic(id, suffix);
    let sensor = Qos::SENSOR_DATA;
    let reliable = Qos::DEFAULT;
    let body = frames::body(id);
    vec![
        own(&keys::pose(id), t("pose"), sensor),
        own(&keys::odom(id), t("odom"), sensor),
        derived(&keys::pose(id), TF.into(), sensor, move |p: &PoseStamped| {
            ros_views::body_transform(p, body.clone())
        }),
        own(&keys::tf_static(id), TF_STATIC.into(), reliable),
        own(&keys::rgb(id), t("camera/image"), sensor),
        own(&keys::rgb_info(id), t("camera/camera_info"), sensor),
        own(&keys::depth(id), t("depth/image"), sensor),
        own(&keys::depth_info(id), t("depth/camera_info"), sensor),
        own(&keys::map_cloud(id), t("map/cloud"), reliable),
        derived(&keys::trajectory(id), t("path"), reliable, ros_views::path),
        derived(&keys::targets(id), t("targets/markers"), reliable, ros_views::target),
        own(&keys::targets(id), t("targets"), reliable),
        own(&keys::detections(id), t("detections"), reliable),
        own(&keys::capture(id), t("capture"), reliable),
        own(&keys::fc_state(id), t("fc/state"), sensor),
        own(&keys::mission_status(id), t("mission/status"), reliable),
        own(&keys::executive(id), t("executive"), reliable),
        own(&keys::health(id), t("health"), reliable),
    ]
}

/// The mission commands as services: `/uav<id>/start` (the drone's configured mission), `stop`,
/// `hold`, `resume`, `land`, `abort`.
pub fn services(id: &Id, bus: &Bus, clock: &Clock) -> Vec<Service> {
    let sequence = Arc::new(AtomicU64::new(0));
    let command = |name: &str, command: CommandKind| {
        let service_name = ros_views::topic(id, name);
        let (id, bus, clock, sequence) = (id.clone(), bus.clone(), clock.clone(), sequence.clone());
        let handler: Handler = Arc::new(move |request: Vec<u8>| {
            let (id, bus, clock, sequence) = (id.clone(), bus.clone(), clock.clone(), sequence.clone());
            Box::pin(async move {
                codec::decode::<TriggerRequest>(&request)
                    .map_err(|e| format!("not a Trigger request: {e}"))?;
                let msg = MissionCommand {
                    header: Header::new(clock.now_ns(), frames::WORLD),
                    command,
                    mission: String::new(),
                    issuer: "ros2".into(),
                    sequence: sequence.fetch_add(1, Ordering::Relaxed) + 1,
                };
                let response = match bus.query(&keys::cmd(&id), &msg, COMMAND_TIMEOUT).await {
                    Ok(ack) => TriggerResponse {
                        success: ack.accepted,
                        message: if ack.reason.is_empty() { format!("{:?}", ack.phase) } else { ack.reason },
                    },
                    Err(e) => TriggerResponse { success: false, message: e.to_string() },
                };
                codec::encode(&response).map_err(|e| e.to_string())
            })
        });
        Service { name: service_name, type_name: "std_srvs/srv/Trigger", handler }
    };
    vec![
        command("start", CommandKind::Start),
        command("stop", CommandKind::Stop),
        command("hold", CommandKind::Hold),
        command("resume", CommandKind::Resume),
        command("land", CommandKind::Land),
        command("abort", CommandKind::Abort),
    ]
}
