//! `config/sim.toml`: raw form (serde, unknown keys rejected) and checked form.

use serde::Deserialize;
use uav_protocol::config::{ConfigError, Validate, check_range};

use crate::px4::Profile;

/// Raw `sim.toml`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawSimConfig {
    /// `[clock]`.
    pub clock: RawClock,
    /// `[physics]`.
    pub physics: RawPhysics,
    /// `[vehicle]`.
    pub vehicle: RawVehicle,
    /// `[estimator]`.
    pub estimator: RawEstimator,
    /// `[mavlink]`.
    pub mavlink: RawMavlink,
    /// `[cameras]`.
    pub cameras: RawCameras,
}

/// Raw `[cameras]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawCameras {
    /// Render and publish images.
    pub enabled: bool,
    /// OpenCV name of the marker dictionary.
    pub dictionary: String,
    /// `[cameras.rgb]`.
    pub rgb: RawCamera,
    /// `[cameras.depth]`.
    pub depth: RawCamera,
}

impl Default for RawCameras {
    fn default() -> Self {
        Self {
            enabled: true,
            dictionary: "DICT_4X4_50".into(),
            rgb: RawCamera {
                width: 640,
                height: 480,
                hfov_deg: 69.0,
                rate_hz: 30.0,
                noise: 2.0,
                ..RawCamera::default()
            },
            depth: RawCamera {
                width: 424,
                height: 240,
                hfov_deg: 87.0,
                rate_hz: 15.0,
                ..RawCamera::default()
            },
        }
    }
}

/// Raw `[cameras.rgb]` / `[cameras.depth]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawCamera {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Frame rate, simulated Hz.
    pub rate_hz: f64,
    /// Position on the body (FLU), m.
    pub position_m: [f64; 3],
    /// Downward tilt, degrees.
    pub pitch_down_deg: f64,
    /// RGB: pixel noise, grey levels (1 sigma).
    pub noise: f64,
    /// RGB: box-blur radius, pixels.
    pub blur_px: u32,
    /// Depth: nearest valid depth, m.
    pub min_m: f64,
    /// Depth: farthest valid depth, m.
    pub max_m: f64,
    /// Depth: noise sigma per square metre of depth, 1/m.
    pub noise_per_m: f64,
}

impl Default for RawCamera {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            hfov_deg: 69.0,
            rate_hz: 30.0,
            position_m: [0.1, 0.0, 0.0],
            pitch_down_deg: 0.0,
            noise: 0.0,
            blur_px: 0,
            min_m: 0.3,
            max_m: 8.0,
            noise_per_m: 0.002,
        }
    }
}

/// A checked camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Intrinsics.
    pub pinhole: crate::camera::Pinhole,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Mounting.
    pub position_m: [f64; 3],
    /// Tilt, degrees.
    pub pitch_down_deg: f64,
    /// RGB noise.
    pub colour: crate::camera::ColourModel,
    /// Depth model.
    pub depth: crate::camera::DepthModel,
}

impl RawCamera {
    fn validate(&self, file: &str, table: &str) -> Result<CameraConfig, ConfigError> {
        let key = |k: &str| format!("cameras.{table}.{k}");
        let width = check_range(file, &key("width"), f64::from(self.width), 16.0, 4096.0)? as u32;
        let height = check_range(file, &key("height"), f64::from(self.height), 16.0, 4096.0)? as u32;
        let hfov = check_range(file, &key("hfov_deg"), self.hfov_deg, 10.0, 170.0)?;
        let min_m = check_range(file, &key("min_m"), self.min_m, 0.01, 100.0)?;
        Ok(CameraConfig {
            pinhole: crate::camera::Pinhole::from_hfov(width, height, hfov),
            rate_hz: check_range(file, &key("rate_hz"), self.rate_hz, 0.1, 120.0)?,
            position_m: self.position_m,
            pitch_down_deg: check_range(file, &key("pitch_down_deg"), self.pitch_down_deg, -90.0, 90.0)?,
            colour: crate::camera::ColourModel {
                noise: check_range(file, &key("noise"), self.noise, 0.0, 50.0)?,
                blur_px: check_range(file, &key("blur_px"), f64::from(self.blur_px), 0.0, 20.0)? as u32,
            },
            depth: crate::camera::DepthModel {
                min_m,
                max_m: check_range(file, &key("max_m"), self.max_m, min_m, 100.0)?,
                noise_per_m: check_range(file, &key("noise_per_m"), self.noise_per_m, 0.0, 1.0)?,
                ..crate::camera::DepthModel::default()
            },
        })
    }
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

/// Raw `[physics]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawPhysics {
    /// Physics and autopilot step rate, simulated Hz.
    pub rate_hz: f64,
    /// Seed of every random process (noise, drift, faults).
    pub seed: u64,
    /// Number of vehicles.
    pub vehicles: u32,
    /// `gps` or `vio`.
    pub profile: String,
    /// Steady wind in the world frame, m/s.
    pub wind_m_s: [f64; 3],
    /// Truth pose publication rate on `sim/truth/<id>/pose`, Hz.
    pub truth_rate_hz: f64,
}

impl Default for RawPhysics {
    fn default() -> Self {
        Self {
            rate_hz: 250.0,
            seed: 1,
            vehicles: 1,
            profile: "gps".into(),
            wind_m_s: [0.0; 3],
            truth_rate_hz: 50.0,
        }
    }
}

/// Raw `[vehicle]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawVehicle {
    /// Spawn point of vehicle 0 on the floor (x, y); empty = the world's `start`, else the free
    /// floor nearest below the first exploration point.
    pub spawn: Vec<f64>,
    /// Distance between the spawn points of consecutive vehicles along x, m.
    pub spacing_m: f64,
    /// Battery capacity, mAh.
    pub battery_mah: f64,
    /// Current at hover, A.
    pub hover_current_a: f64,
}

impl Default for RawVehicle {
    fn default() -> Self {
        Self { spawn: Vec::new(), spacing_m: 1.0, battery_mah: 5000.0, hover_current_a: 18.0 }
    }
}

/// Raw `[estimator]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawEstimator {
    /// Position white noise, m (1 sigma).
    pub position_noise_m: f64,
    /// Velocity white noise, m/s (1 sigma).
    pub velocity_noise_m_s: f64,
    /// Position random walk, m/sqrt(s).
    pub drift_m_per_sqrt_s: f64,
    /// Heading random walk, rad/sqrt(s).
    pub yaw_drift_rad_per_sqrt_s: f64,
}

impl Default for RawEstimator {
    fn default() -> Self {
        let d = crate::estimator::EstimatorParams::default();
        Self {
            position_noise_m: d.position_noise_m,
            velocity_noise_m_s: d.velocity_noise_m_s,
            drift_m_per_sqrt_s: d.drift_m_per_sqrt_s,
            yaw_drift_rad_per_sqrt_s: d.yaw_drift_rad_per_sqrt_s,
        }
    }
}

/// Raw `[mavlink]` (used as is: ports need no checking beyond their type): PX4 SITL's ports; instance `i` adds `i` to each.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawMavlink {
    /// Onboard (API) link: local port (0 = any free port).
    pub onboard_local_port: u16,
    /// Onboard link: where the companion listens.
    pub onboard_remote_port: u16,
    /// Run the GCS link too.
    pub gcs_link: bool,
    /// GCS link: local port (0 = any free port).
    pub gcs_local_port: u16,
    /// GCS link: where the ground station listens (not offset per instance, as PX4).
    pub gcs_remote_port: u16,
    /// MAVLink 2 signing key, 64 hex digits; empty = unsigned. With a key the simulator signs what it
    /// sends and drops unsigned frames, as PX4 does once signing is configured.
    pub signing_key: String,
}

impl Default for RawMavlink {
    fn default() -> Self {
        Self {
            onboard_local_port: 14580,
            onboard_remote_port: 14540,
            gcs_link: true,
            gcs_local_port: 18570,
            gcs_remote_port: 14550,
            signing_key: String::new(),
        }
    }
}

/// Checked simulator configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Publication rate of `sim/clock`, simulated Hz.
    pub clock_rate_hz: f64,
    /// Simulated seconds per real second.
    pub speed: f64,
    /// Physics rate, Hz.
    pub physics_rate_hz: f64,
    /// Random seed.
    pub seed: u64,
    /// Number of vehicles.
    pub vehicles: u32,
    /// Sensor profile.
    pub profile: Profile,
    /// Steady wind, m/s.
    pub wind_m_s: [f64; 3],
    /// Truth pose rate, Hz.
    pub truth_rate_hz: f64,
    /// Spawn of vehicle 0, if given.
    pub spawn_xy: Option<[f64; 2]>,
    /// Spawn spacing, m.
    pub spacing_m: f64,
    /// Spawns of the first vehicles, each one's own (`--spawn`; the rest follow vehicle 0's at
    /// `spacing_m`).
    pub spawns: Vec<[f64; 2]>,
    /// Battery capacity, mAh.
    pub battery_mah: f64,
    /// Hover current, A.
    pub hover_current_a: f64,
    /// Estimator noise and drift.
    pub estimator: crate::estimator::EstimatorParams,
    /// MAVLink ports.
    pub mavlink: RawMavlink,
    /// Cameras (`None`: disabled).
    pub cameras: Option<Cameras>,
}

/// Checked `[cameras]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Cameras {
    /// Marker dictionary.
    pub dictionary: uav_autonomy::aruco::Predefined,
    /// The colour camera.
    pub rgb: CameraConfig,
    /// The depth camera.
    pub depth: CameraConfig,
}

/// Allowed speed-up range (one home: the clock's).
pub use uav_protocol::clock::SPEED_RANGE;

/// Most vehicles in one simulation (PX4 instance numbers 0..).
pub const MAX_VEHICLES: u32 = 16;

impl Validate for RawSimConfig {
    type Output = SimConfig;
    fn validate(self, file: &str) -> Result<SimConfig, ConfigError> {
        let physics_rate_hz = check_range(file, "physics.rate_hz", self.physics.rate_hz, 50.0, 2000.0)?;
        let spawn_xy = match self.vehicle.spawn.as_slice() {
            [] => None,
            [x, y] => Some([*x, *y]),
            _ => {
                return Err(ConfigError::Invalid {
                    file: file.into(),
                    key: "vehicle.spawn".into(),
                    reason: "must be [x, y] or empty".into(),
                });
            }
        };
        if !self.mavlink.signing_key.is_empty() {
            uav_fc::wire::parse_signing_key(&self.mavlink.signing_key)
                .map_err(|e| ConfigError::invalid(file, "mavlink.signing_key", e))?;
        }
        let profile = self.physics.profile.parse::<Profile>().map_err(|reason| ConfigError::Invalid {
            file: file.into(),
            key: "physics.profile".into(),
            reason,
        })?;
        let cameras = if self.cameras.enabled {
            Some(Cameras {
                dictionary: self
                    .cameras
                    .dictionary
                    .parse()
                    .map_err(|e: String| ConfigError::invalid(file, "cameras.dictionary", e))?,
                rgb: self.cameras.rgb.validate(file, "rgb")?,
                depth: self.cameras.depth.validate(file, "depth")?,
            })
        } else {
            None
        };
        Ok(SimConfig {
            cameras,
            clock_rate_hz: check_range(file, "clock.rate_hz", self.clock.rate_hz, 10.0, 1000.0)?,
            speed: check_range(file, "clock.speed", self.clock.speed, SPEED_RANGE.0, SPEED_RANGE.1)?,
            physics_rate_hz,
            seed: self.physics.seed,
            vehicles: check_range(
                file,
                "physics.vehicles",
                f64::from(self.physics.vehicles),
                1.0,
                f64::from(MAX_VEHICLES),
            )? as u32,
            profile,
            wind_m_s: self.physics.wind_m_s,
            truth_rate_hz: check_range(
                file,
                "physics.truth_rate_hz",
                self.physics.truth_rate_hz,
                1.0,
                physics_rate_hz,
            )?,
            spawn_xy,
            spawns: Vec::new(),
            spacing_m: check_range(file, "vehicle.spacing_m", self.vehicle.spacing_m, 0.5, 100.0)?,
            battery_mah: check_range(
                file,
                "vehicle.battery_mah",
                self.vehicle.battery_mah,
                100.0,
                100_000.0,
            )?,
            hover_current_a: check_range(
                file,
                "vehicle.hover_current_a",
                self.vehicle.hover_current_a,
                0.1,
                500.0,
            )?,
            estimator: crate::estimator::EstimatorParams {
                position_noise_m: check_range(
                    file,
                    "estimator.position_noise_m",
                    self.estimator.position_noise_m,
                    0.0,
                    1.0,
                )?,
                velocity_noise_m_s: check_range(
                    file,
                    "estimator.velocity_noise_m_s",
                    self.estimator.velocity_noise_m_s,
                    0.0,
                    1.0,
                )?,
                drift_m_per_sqrt_s: check_range(
                    file,
                    "estimator.drift_m_per_sqrt_s",
                    self.estimator.drift_m_per_sqrt_s,
                    0.0,
                    1.0,
                )?,
                yaw_drift_rad_per_sqrt_s: check_range(
                    file,
                    "estimator.yaw_drift_rad_per_sqrt_s",
                    self.estimator.yaw_drift_rad_per_sqrt_s,
                    0.0,
                    0.1,
                )?,
            },
            mavlink: self.mavlink,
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
    fn bad_values_are_named() {
        let raw: RawSimConfig = parse_toml("[clock]\nspeed = 0\n", "s.toml").unwrap();
        assert!(raw.validate("s.toml").unwrap_err().to_string().contains("clock.speed"));
        let raw: RawSimConfig = parse_toml("[physics]\nprofile = \"lidar\"\n", "s.toml").unwrap();
        let e = raw.validate("s.toml").unwrap_err().to_string();
        assert!(e.contains("physics.profile") && e.contains("gps or vio"), "{e}");
        let raw: RawSimConfig = parse_toml("[vehicle]\nspawn = [1.0]\n", "s.toml").unwrap();
        assert!(raw.validate("s.toml").unwrap_err().to_string().contains("vehicle.spawn"));
    }
}
