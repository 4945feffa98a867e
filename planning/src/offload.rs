//! `[offload]` in `drone.toml`: when the navigator sends its plan requests to a ground planner.

use serde::Deserialize;
use uav_protocol::config::{ConfigError, check_range};

/// When plans go to the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum OffloadPolicy {
    /// When the CPU has been saturated for the window and the ground answers in time.
    #[default]
    Auto,
    /// Every plan, while the ground answers (onboard when it does not).
    Always,
    /// Never: every plan onboard.
    Never,
}

impl OffloadPolicy {
    /// The three, by their names in `drone.toml`.
    pub const ALL: [(Self, &'static str); 3] =
        [(Self::Auto, "auto"), (Self::Always, "always"), (Self::Never, "never")];

    /// Its name in `drone.toml`.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(p, _)| *p == self).map_or("auto", |(_, n)| n)
    }
}

/// Raw `[offload]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawOffload {
    /// `auto`, `always` or `never`.
    pub policy: OffloadPolicy,
    /// CPU (all cores, percent) above which the computer counts as saturated.
    pub cpu_threshold_pct: f64,
    /// It must have been saturated this long, s.
    pub window_s: f64,
    /// A ground whose measured round trip is above this is not used, ms.
    pub max_rtt_ms: f64,
    /// The ground plans with this many times the onboard budget.
    pub ground_budget_factor: f64,
}

impl Default for RawOffload {
    fn default() -> Self {
        Self {
            policy: OffloadPolicy::Auto,
            cpu_threshold_pct: 80.0,
            window_s: 10.0,
            max_rtt_ms: 200.0,
            ground_budget_factor: 4.0,
        }
    }
}

/// Checked `[offload]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffloadConfig {
    /// When.
    pub policy: OffloadPolicy,
    /// Saturation threshold, percent of all cores.
    pub cpu_threshold_pct: f64,
    /// Saturation window, s.
    pub window_s: f64,
    /// Round-trip limit, ms.
    pub max_rtt_ms: f64,
    /// The ground's budget multiplier.
    pub ground_budget_factor: f64,
}

impl Default for OffloadConfig {
    fn default() -> Self {
        let r = RawOffload::default();
        Self {
            policy: r.policy,
            cpu_threshold_pct: r.cpu_threshold_pct,
            window_s: r.window_s,
            max_rtt_ms: r.max_rtt_ms,
            ground_budget_factor: r.ground_budget_factor,
        }
    }
}

impl RawOffload {
    /// Checks the values.
    pub fn validate(self, file: &str) -> Result<OffloadConfig, ConfigError> {
        Ok(OffloadConfig {
            policy: self.policy,
            cpu_threshold_pct: check_range(
                file,
                "offload.cpu_threshold_pct",
                self.cpu_threshold_pct,
                0.0,
                100.0,
            )?,
            window_s: check_range(file, "offload.window_s", self.window_s, 0.0, 600.0)?,
            max_rtt_ms: check_range(file, "offload.max_rtt_ms", self.max_rtt_ms, 1.0, 10_000.0)?,
            ground_budget_factor: check_range(
                file,
                "offload.ground_budget_factor",
                self.ground_budget_factor,
                1.0,
                20.0,
            )?,
        })
    }
}
