//! `[detection]` of `drone.toml`: the marker detector, how sightings are fused, and where the
//! inspection viewpoints go.

use std::collections::BTreeMap;

use serde::Deserialize;
use uav_autonomy::aruco::Predefined;
use uav_autonomy::inspection::fusion::FusionParams;
use uav_autonomy::inspection::viewpoints::ViewpointParams;
use uav_protocol::config::{ConfigError, check_range};

/// Raw `[detection]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawDetection {
    /// Dictionary, by OpenCV name.
    pub dictionary: String,
    /// Printed side of the markers' black square, m.
    pub marker_size_m: f64,
    /// Per-id sides, m (`"7" = 0.15`).
    pub marker_sizes: BTreeMap<String, f64>,
    /// Images processed per second at most (the rest are skipped, counted).
    pub rate_hz: f64,
    /// Poses reprojecting worse than this are not used, px.
    pub max_reprojection_px: f64,
    /// Sightings held per marker.
    pub window: usize,
    /// Sightings farther than this from the median are outliers, m.
    pub outlier_m: f64,
    /// Or turned more than this, degrees.
    pub outlier_deg: f64,
    /// Agreeing sightings that make a target.
    pub min_sightings: usize,
    /// Corner noise assumed when weighing a sighting's two pose solutions, px.
    pub corner_sigma_px: f64,
    /// A sighting's id counts once read this many bits nearer it than any other id.
    pub min_margin_bits: u32,
    /// Two ids fused nearer than this are one place, m: a conflict, the better read wins.
    pub conflict_m: f64,
    /// Depth noise, sigma = depth_noise_per_m * z^2, m: how far a marker's measured side is trusted.
    pub depth_noise_per_m: f64,
    /// Approach distance in front of the marker, m.
    pub standoff_m: f64,
    /// Inspection square side, m.
    pub square_side_m: f64,
    /// Smallest standoff an adjustment may use, m.
    pub min_standoff_m: f64,
    /// Smallest square an adjustment may use, m.
    pub min_square_side_m: f64,
}

impl Default for RawDetection {
    fn default() -> Self {
        let (f, v) = (FusionParams::default(), ViewpointParams::default());
        Self {
            dictionary: "DICT_4X4_50".into(),
            marker_size_m: 0.2,
            marker_sizes: BTreeMap::new(),
            rate_hz: 10.0,
            max_reprojection_px: 2.0,
            window: f.window,
            outlier_m: f.outlier_m,
            outlier_deg: f.outlier_deg,
            min_sightings: f.min_sightings,
            corner_sigma_px: f.corner_sigma_px,
            min_margin_bits: f.min_margin_bits,
            conflict_m: f.conflict_m,
            depth_noise_per_m: 0.002,
            standoff_m: v.standoff_m,
            square_side_m: v.square_side_m,
            min_standoff_m: v.min_standoff_m,
            min_square_side_m: v.min_square_side_m,
        }
    }
}

/// Checked `[detection]`.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionConfig {
    /// The dictionary.
    pub dictionary: Predefined,
    /// Default side, m.
    pub marker_size_m: f64,
    /// Per-id sides, m.
    pub marker_sizes: BTreeMap<u32, f64>,
    /// Rate cap, Hz.
    pub rate_hz: f64,
    /// Reprojection limit, px.
    pub max_reprojection_px: f64,
    /// Fusion.
    pub fusion: FusionParams,
    /// Viewpoints.
    pub viewpoints: ViewpointParams,
    /// Depth noise coefficient, m (sigma = this * z^2).
    pub depth_noise_per_m: f64,
}

impl DetectionConfig {
    /// The side of marker `id`, m.
    pub fn side_of(&self, id: u32) -> f64 {
        self.marker_sizes.get(&id).copied().unwrap_or(self.marker_size_m)
    }
}

impl RawDetection {
    /// Checks the values.
    pub fn validate(&self, file: &str) -> Result<DetectionConfig, ConfigError> {
        let dictionary = self
            .dictionary
            .parse::<Predefined>()
            .map_err(|e| ConfigError::invalid(file, "detection.dictionary", e))?;
        let (lo, hi) = uav_autonomy::inspection::size::STATED_SIDE_RANGE_M;
        let side = |key: &str, v: f64| check_range(file, key, v, lo, hi);
        let mut marker_sizes = BTreeMap::new();
        for (id, size) in &self.marker_sizes {
            let key = format!("detection.marker_sizes.{id}");
            let n = id
                .parse::<u32>()
                .map_err(|_| ConfigError::invalid(file, &key, "the key must be a marker id"))?;
            marker_sizes.insert(n, side(&key, *size)?);
        }
        let standoff_m = check_range(file, "detection.standoff_m", self.standoff_m, 0.3, 10.0)?;
        let square_side_m = check_range(file, "detection.square_side_m", self.square_side_m, 0.0, 5.0)?;
        Ok(DetectionConfig {
            dictionary,
            marker_size_m: side("detection.marker_size_m", self.marker_size_m)?,
            marker_sizes,
            rate_hz: check_range(file, "detection.rate_hz", self.rate_hz, 0.1, 60.0)?,
            max_reprojection_px: check_range(
                file,
                "detection.max_reprojection_px",
                self.max_reprojection_px,
                0.1,
                50.0,
            )?,
            fusion: FusionParams {
                window: check_range(file, "detection.window", self.window as f64, 1.0, 1000.0)? as usize,
                outlier_m: check_range(file, "detection.outlier_m", self.outlier_m, 0.01, 5.0)?,
                outlier_deg: check_range(file, "detection.outlier_deg", self.outlier_deg, 1.0, 180.0)?,
                min_sightings: check_range(
                    file,
                    "detection.min_sightings",
                    self.min_sightings as f64,
                    1.0,
                    1000.0,
                )? as usize,
                corner_sigma_px: check_range(
                    file,
                    "detection.corner_sigma_px",
                    self.corner_sigma_px,
                    0.01,
                    10.0,
                )?,
                min_margin_bits: check_range(
                    file,
                    "detection.min_margin_bits",
                    f64::from(self.min_margin_bits),
                    1.0,
                    64.0,
                )? as u32,
                conflict_m: check_range(file, "detection.conflict_m", self.conflict_m, 0.0, 5.0)?,
            },
            depth_noise_per_m: check_range(
                file,
                "detection.depth_noise_per_m",
                self.depth_noise_per_m,
                0.0,
                0.1,
            )?,
            viewpoints: ViewpointParams {
                standoff_m,
                square_side_m,
                min_standoff_m: check_range(
                    file,
                    "detection.min_standoff_m",
                    self.min_standoff_m,
                    0.3,
                    standoff_m,
                )?,
                min_square_side_m: check_range(
                    file,
                    "detection.min_square_side_m",
                    self.min_square_side_m,
                    0.0,
                    square_side_m,
                )?,
                ..ViewpointParams::default()
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_bad_values_name_their_key() {
        let c = RawDetection::default().validate("drone.toml").unwrap();
        assert_eq!((c.viewpoints.standoff_m, c.viewpoints.square_side_m), (2.0, 1.0));
        assert_eq!(c.dictionary, Predefined::Dict4x4_50);
        let bad = RawDetection { dictionary: "DICT_9X9".into(), ..RawDetection::default() };
        assert!(bad.validate("d.toml").unwrap_err().to_string().contains("detection.dictionary"));
        let mut sizes = RawDetection::default();
        sizes.marker_sizes.insert("x".into(), 0.1);
        assert!(sizes.validate("d.toml").unwrap_err().to_string().contains("marker_sizes.x"));
        sizes.marker_sizes.clear();
        sizes.marker_sizes.insert("7".into(), 0.15);
        let c = sizes.validate("d.toml").unwrap();
        assert_eq!((c.side_of(7), c.side_of(1)), (0.15, 0.2));
    }
}
