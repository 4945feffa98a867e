//! `config/drone.toml`: raw form (serde, unknown keys rejected) and checked form.

use serde::Deserialize;
use uav_protocol::config::{ConfigError, Validate, check_range};

/// The nodes `uav-drone run` can host, by their names in `drone.toml` and on `--nodes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// The bridge to PX4: pose, state, setpoints, flight commands, safety.
    Fc,
    /// CPU, memory and loop times.
    Health,
    /// Depth frames into the occupancy map.
    Mapping,
    /// Markers in the colour images, inspection targets.
    Detection,
    /// The onboard plan service.
    Planner,
    /// The mission: the executive, the navigator, the captures.
    Mission,
}

impl NodeKind {
    /// Every node, in the order a drone hosts them by default.
    pub const ALL: [Self; 6] =
        [Self::Fc, Self::Health, Self::Mapping, Self::Detection, Self::Planner, Self::Mission];

    /// Its name in `drone.toml`, on `--nodes` and in logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fc => "fc",
            Self::Health => "health",
            Self::Mapping => "mapping",
            Self::Detection => "detection",
            Self::Planner => "planner",
            Self::Mission => "mission",
        }
    }
}

/// Raw `drone.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawDroneConfig {
    /// Default node set.
    pub nodes: Vec<NodeKind>,
    /// `[health]`.
    pub health: RawHealth,
    /// `[fc]`.
    pub fc: RawFc,
    /// `[cameras]`.
    pub cameras: crate::config_sensing::RawCameras,
    /// `[mapping]`.
    pub mapping: crate::config_sensing::RawMapping,
    /// `[detection]`.
    pub detection: crate::config_detection::RawDetection,
    /// `[offload]`.
    pub offload: uav_planning::offload::RawOffload,
    /// `[mission]`.
    pub mission: crate::config_mission::RawMissionConfig,
    /// `[ros2]`.
    pub ros2: crate::nodes::ros2::RawRos2,
}

/// Raw `[fc]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawFc {
    /// MAVLink URL of the autopilot.
    pub url: String,
    /// The autopilot's system id.
    pub system_id: u32,
    /// Setpoint stream rate, Hz.
    pub setpoint_rate_hz: f64,
    /// `fc/state` rate, Hz.
    pub state_rate_hz: f64,
    /// A pose older than this while flying is stale, s.
    pub stale_pose_s: f64,
    /// `hold` or `land` on a stale pose.
    pub stale_action: String,
    /// `hold` or `land` when the process stops while flying.
    pub shutdown_action: String,
    /// MAVLink 2 signing key, 64 hex digits; empty = unsigned.
    pub signing_key: String,
    /// Setpoints closer than this to the geofence (the world bounds) are refused, m.
    pub geofence_margin_m: f64,
}

impl Default for RawFc {
    fn default() -> Self {
        Self {
            url: "udpin://0.0.0.0:14540".into(),
            system_id: 1,
            setpoint_rate_hz: 30.0,
            state_rate_hz: 5.0,
            stale_pose_s: 0.25,
            stale_action: "land".into(),
            shutdown_action: "land".into(),
            signing_key: String::new(),
            geofence_margin_m: 0.3,
        }
    }
}

/// What the fc node does when something goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyAction {
    /// Hold the position.
    Hold,
    /// Land where the vehicle is.
    Land,
}

fn safety_action(file: &str, key: &str, value: &str) -> Result<SafetyAction, ConfigError> {
    match value {
        "hold" => Ok(SafetyAction::Hold),
        "land" => Ok(SafetyAction::Land),
        other => Err(ConfigError::invalid(file, key, format!("`{other}`: expected \"hold\" or \"land\""))),
    }
}

/// Checked `[fc]`.
#[derive(Debug, Clone, PartialEq)]
pub struct FcConfig {
    /// MAVLink URL.
    pub url: String,
    /// Autopilot system id.
    pub system_id: u8,
    /// Setpoint rate, Hz.
    pub setpoint_rate_hz: f64,
    /// State rate, Hz.
    pub state_rate_hz: f64,
    /// Stale-pose threshold, s.
    pub stale_pose_s: f64,
    /// On a stale pose.
    pub stale_action: SafetyAction,
    /// On shutdown in flight.
    pub shutdown_action: SafetyAction,
    /// Signing key.
    pub signing_key: Option<[u8; 32]>,
    /// Geofence margin, m.
    pub geofence_margin_m: f64,
}

fn signing_key(file: &str, hex: &str) -> Result<Option<[u8; 32]>, ConfigError> {
    if hex.is_empty() {
        return Ok(None);
    }
    uav_fc::wire::parse_signing_key(hex)
        .map(Some)
        .map_err(|e| ConfigError::invalid(file, "fc.signing_key", e))
}

impl RawFc {
    fn validate(self, file: &str) -> Result<FcConfig, ConfigError> {
        uav_fc::link::check_url(&self.url)
            .map_err(|e| ConfigError::invalid(file, "fc.url", e.to_string()))?;
        Ok(FcConfig {
            system_id: check_range(file, "fc.system_id", f64::from(self.system_id), 1.0, 255.0)? as u8,
            setpoint_rate_hz: check_range(file, "fc.setpoint_rate_hz", self.setpoint_rate_hz, 20.0, 50.0)?,
            state_rate_hz: check_range(file, "fc.state_rate_hz", self.state_rate_hz, 0.5, 50.0)?,
            stale_pose_s: check_range(file, "fc.stale_pose_s", self.stale_pose_s, 0.05, 0.5)?,
            stale_action: safety_action(file, "fc.stale_action", &self.stale_action)?,
            shutdown_action: safety_action(file, "fc.shutdown_action", &self.shutdown_action)?,
            signing_key: signing_key(file, &self.signing_key)?,
            geofence_margin_m: check_range(file, "fc.geofence_margin_m", self.geofence_margin_m, 0.0, 5.0)?,
            url: self.url,
        })
    }
}

/// Raw `[health]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawHealth {
    /// Report rate, Hz.
    pub rate_hz: f64,
}

impl Default for RawDroneConfig {
    fn default() -> Self {
        Self {
            nodes: vec![NodeKind::Fc, NodeKind::Health, NodeKind::Mapping],
            health: RawHealth::default(),
            fc: RawFc::default(),
            cameras: crate::config_sensing::RawCameras::default(),
            mapping: crate::config_sensing::RawMapping::default(),
            detection: crate::config_detection::RawDetection::default(),
            offload: uav_planning::offload::RawOffload::default(),
            mission: crate::config_mission::RawMissionConfig::default(),
            ros2: crate::nodes::ros2::RawRos2::default(),
        }
    }
}

impl Default for RawHealth {
    fn default() -> Self {
        Self { rate_hz: 1.0 }
    }
}

/// Checked drone configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneConfig {
    /// Default node set.
    pub nodes: Vec<NodeKind>,
    /// Health report rate, Hz.
    pub health_rate_hz: f64,
    /// The fc node.
    pub fc: FcConfig,
    /// Camera extrinsics.
    pub cameras: crate::config_sensing::Cameras,
    /// The mapping node.
    pub mapping: crate::config_sensing::MappingConfig,
    /// The detection node.
    pub detection: crate::config_detection::DetectionConfig,
    /// Where the navigator's plans are computed.
    pub offload: uav_planning::offload::OffloadConfig,
    /// The mission node's safety behaviour.
    pub mission: crate::config_mission::MissionConfig,
    /// The drone's ROS 2 face.
    pub ros2: crate::nodes::ros2::Ros2Config,
}

/// Checks a node list: at least one node (names are checked as they are read).
pub fn check_nodes(file: &str, key: &str, nodes: &[NodeKind]) -> Result<Vec<NodeKind>, ConfigError> {
    if nodes.is_empty() {
        return Err(ConfigError::invalid(file, key, "at least one node is needed"));
    }
    Ok(nodes.to_vec())
}

impl Validate for RawDroneConfig {
    type Output = DroneConfig;
    fn validate(self, file: &str) -> Result<DroneConfig, ConfigError> {
        Ok(DroneConfig {
            nodes: check_nodes(file, "nodes", &self.nodes)?,
            health_rate_hz: check_range(file, "health.rate_hz", self.health.rate_hz, 0.1, 10.0)?,
            fc: self.fc.validate(file)?,
            cameras: self.cameras.validate(file)?,
            mapping: self.mapping.validate(file)?,
            detection: self.detection.validate(file)?,
            offload: self.offload.validate(file)?,
            mission: self.mission.validate(file)?,
            ros2: self.ros2.validate(file)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::config::{load_validated, parse_toml, source_config_dir};

    #[test]
    fn shipped_file_equals_built_in_defaults() {
        let path = source_config_dir().unwrap().join("drone.toml");
        let from_file = load_validated::<RawDroneConfig>(Some(&path)).unwrap();
        assert_eq!(from_file, load_validated::<RawDroneConfig>(None).unwrap());
    }

    #[test]
    fn node_names_are_the_same_in_drone_toml_and_on_the_command_line() {
        use clap::ValueEnum;
        for node in NodeKind::ALL {
            let toml: RawDroneConfig =
                parse_toml(&format!("nodes = [\"{}\"]\n", node.name()), "d.toml").unwrap();
            assert_eq!(toml.nodes, [node]);
            assert_eq!(node.to_possible_value().unwrap().get_name(), node.name());
        }
    }

    #[test]
    fn bad_values_name_the_key() {
        let raw: RawDroneConfig = parse_toml("[health]\nrate_hz = 50.0\n", "d.toml").unwrap();
        let err = raw.validate("d.toml").unwrap_err().to_string();
        assert!(err.contains("health.rate_hz") && err.contains("0.1..=10"), "{err}");
        let err = parse_toml::<RawDroneConfig>("nodes = [\"warp\"]\n", "d.toml").unwrap_err().to_string();
        assert!(err.contains("unknown variant `warp`") && err.contains("`mission`"), "{err}");
        let raw: RawDroneConfig = parse_toml("[fc]\nurl = \"udp:1\"\n", "d.toml").unwrap();
        let err = raw.validate("d.toml").unwrap_err().to_string();
        assert!(err.contains("fc.url") && err.contains("udpin://"), "{err}");
        let raw: RawDroneConfig = parse_toml("[fc]\nstale_action = \"panic\"\n", "d.toml").unwrap();
        assert!(raw.validate("d.toml").unwrap_err().to_string().contains("fc.stale_action"));
        let raw: RawDroneConfig = parse_toml("[fc]\nsigning_key = \"abc\"\n", "d.toml").unwrap();
        assert!(raw.validate("d.toml").unwrap_err().to_string().contains("64 hexadecimal"));
        let key = "00".repeat(31) + "ff";
        let raw: RawDroneConfig = parse_toml(&format!("[fc]\nsigning_key = \"{key}\"\n"), "d.toml").unwrap();
        assert_eq!(raw.validate("d.toml").unwrap().fc.signing_key.unwrap()[31], 0xff);
        let raw: RawDroneConfig = parse_toml("[ros2]\ndomain_id = 300\n", "d.toml").unwrap();
        assert!(raw.validate("d.toml").unwrap_err().to_string().contains("ros2.domain_id"));
        let err =
            parse_toml::<RawDroneConfig>("[ros2]\ndistro = \"iron\"\n", "d.toml").unwrap_err().to_string();
        assert!(err.contains("unknown variant `iron`") && err.contains("`jazzy`"), "{err}");
        let err = parse_toml::<RawDroneConfig>("[health]\nrate = 1\n", "d.toml").unwrap_err().to_string();
        assert!(err.contains("d.toml") && err.contains("rate"), "{err}");
    }
}
