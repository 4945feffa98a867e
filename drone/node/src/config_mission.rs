//! `[mission]` in `drone.toml`: what the mission does when every ground station has gone (as PX4's
//! `NAV_DLL_ACT` says what it does on a lost data link).

use serde::Deserialize;
use uav_protocol::config::{ConfigError, check_range};

/// The action on a lost ground link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GroundLost {
    /// Go on: the drone needs the ground only to start and end (the default).
    #[default]
    Continue,
    /// Hold where it is until a ground station is back, then go on.
    Hold,
    /// End the mission and land.
    Land,
}

/// Raw `[mission]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawMissionConfig {
    /// `continue`, `hold` or `land`.
    pub ground_lost: GroundLost,
    /// The ground counts as lost after this long without one alive, s (liveliness already
    /// takes Zenoh's lease to notice a ground that vanished without closing its session).
    pub ground_lost_after_s: f64,
}

impl Default for RawMissionConfig {
    fn default() -> Self {
        Self { ground_lost: GroundLost::Continue, ground_lost_after_s: 2.0 }
    }
}

/// Checked `[mission]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionConfig {
    /// The action on a lost ground link.
    pub ground_lost: GroundLost,
    /// Grace before it applies, s.
    pub ground_lost_after_s: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        let r = RawMissionConfig::default();
        Self { ground_lost: r.ground_lost, ground_lost_after_s: r.ground_lost_after_s }
    }
}

impl RawMissionConfig {
    /// Checks the values.
    pub fn validate(self, file: &str) -> Result<MissionConfig, ConfigError> {
        Ok(MissionConfig {
            ground_lost: self.ground_lost,
            ground_lost_after_s: check_range(
                file,
                "mission.ground_lost_after_s",
                self.ground_lost_after_s,
                0.0,
                600.0,
            )?,
        })
    }
}
