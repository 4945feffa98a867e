//! `[cameras]` and `[mapping]` of `drone.toml`: where the cameras sit on the body, and how the
//! mapping node turns depth images into the occupancy map.

use nalgebra::{Isometry3, Vector3};
use serde::Deserialize;
use uav_autonomy::camera_mount::forward_camera;
use uav_autonomy::map::MapParams;
use uav_autonomy::map::depth::DepthFilter;
use uav_protocol::config::{ConfigError, check_range};

/// Raw `[cameras.rgb]` / `[cameras.depth]`: the mount (the same keys as the simulator's).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawMount {
    /// Position on the body (FLU), m.
    pub position_m: [f64; 3],
    /// Downward tilt, degrees.
    pub pitch_down_deg: f64,
}

impl Default for RawMount {
    fn default() -> Self {
        Self { position_m: [0.1, 0.0, 0.0], pitch_down_deg: 0.0 }
    }
}

impl RawMount {
    fn validate(&self, file: &str, key: &str) -> Result<Isometry3<f64>, ConfigError> {
        for (i, c) in self.position_m.iter().enumerate() {
            check_range(file, &format!("{key}.position_m[{i}]"), *c, -2.0, 2.0)?;
        }
        let pitch = check_range(file, &format!("{key}.pitch_down_deg"), self.pitch_down_deg, -90.0, 90.0)?;
        Ok(forward_camera(Vector3::from(self.position_m), pitch))
    }
}

/// Raw `[cameras]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawCameras {
    /// The colour camera.
    pub rgb: RawMount,
    /// The depth camera.
    pub depth: RawMount,
}

/// Checked `[cameras]`: `body_from_camera` of each.
#[derive(Debug, Clone, PartialEq)]
pub struct Cameras {
    /// Colour camera extrinsics.
    pub body_from_rgb: Isometry3<f64>,
    /// Depth camera extrinsics.
    pub body_from_depth: Isometry3<f64>,
}

impl RawCameras {
    /// Checks the mounts.
    pub fn validate(&self, file: &str) -> Result<Cameras, ConfigError> {
        Ok(Cameras {
            body_from_rgb: self.rgb.validate(file, "cameras.rgb")?,
            body_from_depth: self.depth.validate(file, "cameras.depth")?,
        })
    }
}

/// Raw `[mapping]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawMapping {
    /// Voxel edge, m.
    pub resolution_m: f64,
    /// Rays beyond this clear free space up to it and insert no hit, m.
    pub max_range_m: f64,
    /// Probability a hit means occupied.
    pub prob_hit: f64,
    /// Probability a miss means occupied.
    pub prob_miss: f64,
    /// Lower clamp, probability.
    pub clamp_min: f64,
    /// Upper clamp, probability.
    pub clamp_max: f64,
    /// Occupied at or above this probability.
    pub occupied_threshold: f64,
    /// Walk every point's ray (OctoMap's exact labels) instead of one per endpoint sub-voxel.
    pub every_ray: bool,
    /// Stop a ray walked back from its end after this many voxels other rays freed (0: never), for
    /// points without an image (`uav-drone map build` from unorganized PCD).
    pub merge_run_voxels: u32,
    /// The same for depth frames, whose rays also wait until they are as near as their neighbours.
    pub image_merge_run_voxels: u32,
    /// Depth readings nearer than this are skipped, m.
    pub depth_min_m: f64,
    /// Depth readings farther than this are skipped, m.
    pub depth_max_m: f64,
    /// Use every n-th pixel along both axes.
    pub pixel_stride: u32,
    /// Integrate at most this many frames per second.
    pub integrate_rate_hz: f64,
    /// Frames waiting beyond this many drop the oldest (counted in health).
    pub queue_frames: usize,
    /// Deltas published at most this often, Hz.
    pub delta_rate_hz: f64,
    /// Occupied voxel cloud for viewers, Hz.
    pub cloud_rate_hz: f64,
}

impl Default for RawMapping {
    fn default() -> Self {
        let m = MapParams::default();
        Self {
            resolution_m: m.resolution_m,
            max_range_m: m.max_range_m,
            prob_hit: m.prob_hit,
            prob_miss: m.prob_miss,
            clamp_min: m.clamp_min,
            clamp_max: m.clamp_max,
            occupied_threshold: m.occupied_threshold,
            every_ray: m.every_ray,
            merge_run_voxels: m.merge_run_voxels,
            image_merge_run_voxels: m.image_merge_run_voxels,
            depth_min_m: 0.3,
            depth_max_m: 10.0,
            pixel_stride: 1,
            integrate_rate_hz: 15.0,
            queue_frames: 2,
            delta_rate_hz: 5.0,
            cloud_rate_hz: 1.0,
        }
    }
}

/// Checked `[mapping]`.
#[derive(Debug, Clone, PartialEq)]
pub struct MappingConfig {
    /// The map's parameters.
    pub map: MapParams,
    /// Which depth pixels become points.
    pub depth: DepthFilter,
    /// Integration rate cap, Hz.
    pub integrate_rate_hz: f64,
    /// Queue bound, frames.
    pub queue_frames: usize,
    /// Delta rate cap, Hz.
    pub delta_rate_hz: f64,
    /// Cloud rate, Hz.
    pub cloud_rate_hz: f64,
}

impl RawMapping {
    /// Checks the ranges.
    pub fn validate(&self, file: &str) -> Result<MappingConfig, ConfigError> {
        let map = MapParams {
            resolution_m: check_range(file, "mapping.resolution_m", self.resolution_m, 0.02, 0.5)?,
            max_range_m: check_range(file, "mapping.max_range_m", self.max_range_m, 0.5, 50.0)?,
            prob_hit: self.prob_hit,
            prob_miss: self.prob_miss,
            clamp_min: self.clamp_min,
            clamp_max: self.clamp_max,
            occupied_threshold: self.occupied_threshold,
            every_ray: self.every_ray,
            merge_run_voxels: self.merge_run_voxels,
            image_merge_run_voxels: self.image_merge_run_voxels,
        };
        map.validate().map_err(|e| ConfigError::invalid(file, "mapping", e.to_string()))?;
        let depth_min_m = check_range(file, "mapping.depth_min_m", self.depth_min_m, 0.0, 10.0)?;
        Ok(MappingConfig {
            map,
            depth: DepthFilter {
                min_m: depth_min_m,
                max_m: check_range(file, "mapping.depth_max_m", self.depth_max_m, depth_min_m, 50.0)?,
                stride: check_range(file, "mapping.pixel_stride", f64::from(self.pixel_stride), 1.0, 16.0)?
                    as u32,
            },
            integrate_rate_hz: check_range(
                file,
                "mapping.integrate_rate_hz",
                self.integrate_rate_hz,
                0.1,
                60.0,
            )?,
            queue_frames: check_range(file, "mapping.queue_frames", self.queue_frames as f64, 1.0, 64.0)?
                as usize,
            delta_rate_hz: check_range(file, "mapping.delta_rate_hz", self.delta_rate_hz, 0.1, 60.0)?,
            cloud_rate_hz: check_range(file, "mapping.cloud_rate_hz", self.cloud_rate_hz, 0.05, 10.0)?,
        })
    }
}
