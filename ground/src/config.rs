//! `config/ground.toml`: raw form (serde, unknown keys rejected) and checked form.

use serde::Deserialize;
use uav_protocol::config::{ConfigError, Validate, check_range};

/// Raw `ground.toml`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawGroundConfig {
    /// `[status]`.
    pub status: RawStatus,
}

/// Raw `[status]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawStatus {
    /// Listening window of `status`, s.
    pub listen_s: f64,
}

impl Default for RawStatus {
    fn default() -> Self {
        Self { listen_s: 2.0 }
    }
}

/// Checked ground configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundConfig {
    /// Listening window of `status`, s.
    pub status_listen_s: f64,
}

impl Validate for RawGroundConfig {
    type Output = GroundConfig;
    fn validate(self, file: &str) -> Result<GroundConfig, ConfigError> {
        Ok(GroundConfig {
            status_listen_s: check_range(file, "status.listen_s", self.status.listen_s, 0.2, 30.0)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::config::{load_validated, source_config_dir};

    #[test]
    fn shipped_file_equals_built_in_defaults() {
        let path = source_config_dir().unwrap().join("ground.toml");
        assert_eq!(
            load_validated::<RawGroundConfig>(Some(&path)).unwrap(),
            load_validated::<RawGroundConfig>(None).unwrap()
        );
    }
}
