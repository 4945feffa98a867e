//! Fault injection at given simulated times, from a TOML file (`--faults FILE`):
//!
//! ```toml
//! [[fault]]
//! at_s = 20.0                # when, simulated seconds
//! kind = "estimate_freeze"   # the RealSense odometry freezes of the paper
//! duration_s = 2.0
//! vehicle = 0                # optional: one vehicle; default all
//! ```
//!
//! Kinds: `estimate_freeze` (duration_s), `estimate_jump` (offset_m), `mavlink_loss` (duration_s,
//! probability), `mavlink_latency` (duration_s, latency_ms), `gust` (duration_s, wind_m_s),
//! `low_battery` (remaining), `obstacle` (center, size, yaw_deg: a box appears in the world),
//! `camera_dropout` (duration_s, camera = "rgb", "depth" or "both").

use serde::Deserialize;
use uav_autonomy::world::WorldBox;
use uav_protocol::StampNs;
use uav_protocol::clock::secs_to_ns;
use uav_protocol::config::{ConfigError, Validate, check_range};

/// Raw fault file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFaults {
    /// The faults, in any order.
    #[serde(default)]
    pub fault: Vec<RawFault>,
}

/// One raw fault; which fields apply depends on `kind`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFault {
    /// Simulated time, s.
    pub at_s: f64,
    /// What happens.
    pub kind: String,
    /// Vehicle index; all when absent.
    pub vehicle: Option<u8>,
    /// How long, s.
    pub duration_s: Option<f64>,
    /// Estimate jump, m.
    pub offset_m: Option<[f64; 3]>,
    /// Frame loss probability 0..1.
    pub probability: Option<f64>,
    /// Added one-way latency, ms.
    pub latency_ms: Option<f64>,
    /// Gust wind added to the steady wind, m/s.
    pub wind_m_s: Option<[f64; 3]>,
    /// Battery charge left 0..1.
    pub remaining: Option<f64>,
    /// Obstacle centre, m.
    pub center: Option<[f64; 3]>,
    /// Obstacle size, m.
    pub size: Option<[f64; 3]>,
    /// Obstacle yaw, degrees.
    pub yaw_deg: Option<f64>,
    /// Which camera drops out: `rgb`, `depth` or `both` (default).
    pub camera: Option<String>,
}

/// A checked fault.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    /// The estimate stops updating for a while.
    EstimateFreeze {
        /// How long, ns.
        duration_ns: u64,
    },
    /// The estimate jumps (reset counter increments).
    EstimateJump {
        /// Offset, m.
        offset_m: [f64; 3],
    },
    /// MAVLink frames are lost, both ways.
    MavlinkLoss {
        /// How long, ns.
        duration_ns: u64,
        /// Loss probability per frame.
        probability: f64,
    },
    /// MAVLink frames are delayed, both ways.
    MavlinkLatency {
        /// How long, ns.
        duration_ns: u64,
        /// Added one-way latency, ns.
        latency_ns: u64,
    },
    /// Extra wind.
    Gust {
        /// How long, ns.
        duration_ns: u64,
        /// Wind, m/s.
        wind_m_s: [f64; 3],
    },
    /// The battery drops to a low charge.
    LowBattery {
        /// Charge left.
        remaining: f64,
    },
    /// A box appears.
    Obstacle(WorldBox),
    /// Cameras deliver no frames.
    CameraDropout {
        /// How long, ns.
        duration_ns: u64,
        /// The colour camera drops out.
        rgb: bool,
        /// The depth camera drops out.
        depth: bool,
    },
}

/// A fault at a time, for one vehicle or all.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// When, ns of simulated time.
    pub at_ns: StampNs,
    /// Vehicle index, or all.
    pub vehicle: Option<u8>,
    /// What.
    pub kind: FaultKind,
}

/// Faults sorted by time.
pub type Faults = Vec<Fault>;

fn need<T>(file: &str, i: usize, name: &str, v: Option<T>) -> Result<T, ConfigError> {
    v.ok_or_else(|| ConfigError::invalid(file, &format!("fault[{i}].{name}"), "missing for this kind"))
}

impl Validate for RawFaults {
    type Output = Faults;
    fn validate(self, file: &str) -> Result<Faults, ConfigError> {
        let mut out = Vec::new();
        for (i, f) in self.fault.into_iter().enumerate() {
            let key = |k: &str| format!("fault[{i}].{k}");
            let at_s = check_range(file, &key("at_s"), f.at_s, 0.0, 1e6)?;
            let duration = |f: &RawFault| -> Result<u64, ConfigError> {
                let d = need(file, i, "duration_s", f.duration_s)?;
                Ok(secs_to_ns(check_range(file, &key("duration_s"), d, 0.0, 1e5)?))
            };
            let kind = match f.kind.as_str() {
                "estimate_freeze" => FaultKind::EstimateFreeze { duration_ns: duration(&f)? },
                "estimate_jump" => {
                    FaultKind::EstimateJump { offset_m: need(file, i, "offset_m", f.offset_m)? }
                }
                "mavlink_loss" => FaultKind::MavlinkLoss {
                    duration_ns: duration(&f)?,
                    probability: check_range(
                        file,
                        &key("probability"),
                        f.probability.unwrap_or(1.0),
                        0.0,
                        1.0,
                    )?,
                },
                "mavlink_latency" => FaultKind::MavlinkLatency {
                    duration_ns: duration(&f)?,
                    latency_ns: secs_to_ns(
                        check_range(
                            file,
                            &key("latency_ms"),
                            need(file, i, "latency_ms", f.latency_ms)?,
                            0.0,
                            10_000.0,
                        )? / 1e3,
                    ),
                },
                "gust" => FaultKind::Gust {
                    duration_ns: duration(&f)?,
                    wind_m_s: need(file, i, "wind_m_s", f.wind_m_s)?,
                },
                "low_battery" => FaultKind::LowBattery {
                    remaining: check_range(
                        file,
                        &key("remaining"),
                        need(file, i, "remaining", f.remaining)?,
                        0.0,
                        1.0,
                    )?,
                },
                "obstacle" => FaultKind::Obstacle(WorldBox {
                    name: format!("fault_obstacle_{i}"),
                    kind: "appeared".into(),
                    center: need(file, i, "center", f.center)?,
                    size: need(file, i, "size", f.size)?,
                    yaw_deg: f.yaw_deg.unwrap_or(0.0),
                }),
                "camera_dropout" => {
                    let (rgb, depth) = match f.camera.as_deref().unwrap_or("both") {
                        "rgb" => (true, false),
                        "depth" => (false, true),
                        "both" => (true, true),
                        other => {
                            return Err(ConfigError::invalid(
                                file,
                                &key("camera"),
                                format!("`{other}`: expected rgb, depth or both"),
                            ));
                        }
                    };
                    FaultKind::CameraDropout { duration_ns: duration(&f)?, rgb, depth }
                }
                other => {
                    return Err(ConfigError::invalid(
                        file,
                        &key("kind"),
                        format!(
                            "unknown fault `{other}`; known: estimate_freeze, estimate_jump, mavlink_loss, \
                             mavlink_latency, gust, low_battery, obstacle, camera_dropout"
                        ),
                    ));
                }
            };
            out.push(Fault { at_ns: secs_to_ns(at_s), vehicle: f.vehicle, kind });
        }
        out.sort_by_key(|f| f.at_ns);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::config::parse_toml;

    #[test]
    fn parses_and_sorts_faults() {
        let text = r#"
            [[fault]]
            at_s = 20.0
            kind = "estimate_freeze"
            duration_s = 2.0
            [[fault]]
            at_s = 5.0
            kind = "mavlink_latency"
            duration_s = 1.0
            latency_ms = 150
            vehicle = 1
        "#;
        let faults = parse_toml::<RawFaults>(text, "f.toml").unwrap().validate("f.toml").unwrap();
        assert_eq!(faults.len(), 2);
        assert_eq!(
            faults[0].kind,
            FaultKind::MavlinkLatency { duration_ns: 1_000_000_000, latency_ns: 150_000_000 }
        );
        assert_eq!(faults[0].vehicle, Some(1));
        assert_eq!(faults[1].at_ns, 20_000_000_000);
    }

    #[test]
    fn camera_dropouts_name_their_camera() {
        let text = "[[fault]]\nat_s = 3.0\nkind = \"camera_dropout\"\nduration_s = 1.0\ncamera = \"depth\"\n";
        let faults = parse_toml::<RawFaults>(text, "f.toml").unwrap().validate("f.toml").unwrap();
        assert_eq!(
            faults[0].kind,
            FaultKind::CameraDropout { duration_ns: 1_000_000_000, rgb: false, depth: true }
        );
        let bad = text.replace("depth", "thermal");
        let e = parse_toml::<RawFaults>(&bad, "f.toml").unwrap().validate("f.toml").unwrap_err().to_string();
        assert!(e.contains("fault[0].camera") && e.contains("rgb, depth or both"), "{e}");
    }

    #[test]
    fn errors_name_the_fault_and_the_field() {
        let bad = |text: &str| {
            parse_toml::<RawFaults>(text, "f.toml").unwrap().validate("f.toml").unwrap_err().to_string()
        };
        let e = bad("[[fault]]\nat_s = 1.0\nkind = \"meteor\"\n");
        assert!(e.contains("fault[0].kind") && e.contains("meteor") && e.contains("estimate_freeze"), "{e}");
        let e = bad("[[fault]]\nat_s = 1.0\nkind = \"estimate_freeze\"\n");
        assert!(e.contains("fault[0].duration_s") && e.contains("missing"), "{e}");
        let e = bad("[[fault]]\nat_s = 1.0\nkind = \"mavlink_loss\"\nduration_s = 1.0\nprobability = 2.0\n");
        assert!(e.contains("fault[0].probability"), "{e}");
    }
}
