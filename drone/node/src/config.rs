//! `config/drone.toml`: raw form (serde, unknown keys rejected) and checked form.

use serde::Deserialize;
use uav_protocol::config::{ConfigError, Validate, check_range};

/// Node names `uav-drone run` can host.
pub const KNOWN_NODES: &[&str] = &["health"];

/// Raw `drone.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawDroneConfig {
    /// Default node set.
    pub nodes: Vec<String>,
    /// `[health]`.
    pub health: RawHealth,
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
        Self { nodes: vec!["health".into()], health: RawHealth::default() }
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
    /// Default node set, each in [`KNOWN_NODES`].
    pub nodes: Vec<String>,
    /// Health report rate, Hz.
    pub health_rate_hz: f64,
}

/// Checks a node list against [`KNOWN_NODES`].
pub fn check_nodes(file: &str, key: &str, nodes: &[String]) -> Result<Vec<String>, ConfigError> {
    for n in nodes {
        if !KNOWN_NODES.contains(&n.as_str()) {
            return Err(ConfigError::invalid(
                file,
                key,
                format!("unknown node `{n}`; known: {}", KNOWN_NODES.join(", ")),
            ));
        }
    }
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
    fn bad_values_name_the_key() {
        let raw: RawDroneConfig = parse_toml("[health]\nrate_hz = 50.0\n", "d.toml").unwrap();
        let err = raw.validate("d.toml").unwrap_err().to_string();
        assert!(err.contains("health.rate_hz") && err.contains("0.1..=10"), "{err}");
        let raw: RawDroneConfig = parse_toml("nodes = [\"warp\"]\n", "d.toml").unwrap();
        assert!(raw.validate("d.toml").unwrap_err().to_string().contains("unknown node `warp`"));
        let err = parse_toml::<RawDroneConfig>("[health]\nrate = 1\n", "d.toml").unwrap_err().to_string();
        assert!(err.contains("d.toml") && err.contains("rate"), "{err}");
    }
}
