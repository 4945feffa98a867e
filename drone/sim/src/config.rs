//! `config/sim.toml`: raw form (serde, unknown keys rejected) and checked form.

use serde::Deserialize;
use uav_protocol::config::{ConfigError, Validate, check_range};

/// Raw `sim.toml`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawSimConfig {
    /// `[clock]`.
    pub clock: RawClock,
}

/// Raw `[clock]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawClock {
    /// Publication rate of `sim/clock` in simulated Hz.
    pub rate_hz: f64,
    /// Speed-up.
    pub speed: f64,
}

impl Default for RawClock {
    fn default() -> Self {
        Self { rate_hz: 100.0, speed: 1.0 }
    }
}

/// Checked simulator configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Publication rate of `sim/clock`, simulated Hz.
    pub clock_rate_hz: f64,
    /// Simulated seconds per real second.
    pub speed: f64,
}

/// Allowed speed-up range.
pub const SPEED_RANGE: (f64, f64) = (0.1, 1000.0);

impl Validate for RawSimConfig {
    type Output = SimConfig;
    fn validate(self, file: &str) -> Result<SimConfig, ConfigError> {
        Ok(SimConfig {
            clock_rate_hz: check_range(file, "clock.rate_hz", self.clock.rate_hz, 10.0, 1000.0)?,
            speed: check_range(file, "clock.speed", self.clock.speed, SPEED_RANGE.0, SPEED_RANGE.1)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::config::{load_validated, parse_toml, source_config_dir};

    #[test]
    fn shipped_file_equals_built_in_defaults() {
        let path = source_config_dir().unwrap().join("sim.toml");
        assert_eq!(
            load_validated::<RawSimConfig>(Some(&path)).unwrap(),
            load_validated::<RawSimConfig>(None).unwrap()
        );
    }

    #[test]
    fn bad_speed_is_named() {
        let raw: RawSimConfig = parse_toml("[clock]\nspeed = 0\n", "s.toml").unwrap();
        assert!(raw.validate("s.toml").unwrap_err().to_string().contains("clock.speed"));
    }
}
