//! Repeated sightings of one marker fused into one estimate: the component-wise median position,
//! sightings farther than a tolerance from it (in position or in orientation) rejected, the rest
//! averaged (positions by mean, orientations by the sign-aligned quaternion mean). A marker
//! becomes an inspection target once enough sightings agree.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Fusion settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Sightings kept per marker (the newest).
    pub window: usize,
    /// A sighting farther than this from the median position is an outlier, m.
    pub outlier_m: f64,
    /// Or turned more than this from the median orientation, degrees.
    pub outlier_deg: f64,
    /// Agreeing sightings that make a target.
    pub min_sightings: usize,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self { window: 30, outlier_m: 0.25, outlier_deg: 20.0, min_sightings: 3 }
    }
}

/// The fused estimate of one marker.
#[derive(Debug, Clone, PartialEq)]
pub struct Fused {
    /// Marker pose in the world.
    pub world_from_marker: Isometry3<f64>,
    /// Sightings that agree with it.
    pub inliers: usize,
    /// Sightings held.
    pub sightings: usize,
}

/// Sightings of every marker, by id.
#[derive(Debug, Clone, Default)]
pub struct MarkerFusion {
    params: FusionParams,
    sightings: BTreeMap<u32, Vec<Isometry3<f64>>>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { f64::midpoint(v[n / 2 - 1], v[n / 2]) }
}

impl MarkerFusion {
    /// An empty fusion.
    pub fn new(params: FusionParams) -> Self {
        Self { params, sightings: BTreeMap::new() }
    }

    /// Adds a sighting of `id`; returns the updated estimate.
    pub fn add(&mut self, id: u32, world_from_marker: Isometry3<f64>) -> Option<Fused> {
        let all = self.sightings.entry(id).or_default();
        all.push(world_from_marker);
        if all.len() > self.params.window.max(1) {
            all.remove(0);
        }
        self.estimate(id)
    }

    /// The current estimate of `id`.
    pub fn estimate(&self, id: u32) -> Option<Fused> {
        let all = self.sightings.get(&id)?;
        if all.is_empty() {
            return None;
        }
        let centre = Vector3::from_fn(|i, _| median(all.iter().map(|s| s.translation.vector[i]).collect()));
        // The orientation nearest to the others: the sighting whose summed angle to the rest is least.
        let pivot = all
            .iter()
            .min_by(|a, b| {
                let cost =
                    |p: &Isometry3<f64>| all.iter().map(|s| s.rotation.angle_to(&p.rotation)).sum::<f64>();
                cost(a).total_cmp(&cost(b))
            })?
            .rotation;
        let inliers: Vec<&Isometry3<f64>> = all
            .iter()
            .filter(|s| {
                (s.translation.vector - centre).norm() <= self.params.outlier_m
                    && s.rotation.angle_to(&pivot).to_degrees() <= self.params.outlier_deg
            })
            .collect();
        if inliers.is_empty() {
            return Some(Fused {
                world_from_marker: Isometry3::from_parts(Translation3::from(centre), pivot),
                inliers: 0,
                sightings: all.len(),
            });
        }
        let n = inliers.len() as f64;
        let position = inliers.iter().map(|s| s.translation.vector).sum::<Vector3<f64>>() / n;
        let q = inliers.iter().fold(Quaternion::new(0.0, 0.0, 0.0, 0.0), |acc, s| {
            let q = s.rotation.into_inner();
            // q and -q are one rotation: align signs before summing.
            if q.dot(&pivot.into_inner()) < 0.0 { acc - q } else { acc + q }
        });
        Some(Fused {
            world_from_marker: Isometry3::from_parts(
                Translation3::from(position),
                UnitQuaternion::from_quaternion(q),
            ),
            inliers: inliers.len(),
            sightings: all.len(),
        })
    }

    /// True once `fused` has enough agreeing sightings to be inspected.
    pub fn is_target(&self, fused: &Fused) -> bool {
        fused.inliers >= self.params.min_sightings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, yaw_deg: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 6.0, 1.5),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        )
    }

    #[test]
    fn outliers_are_rejected_and_the_rest_averaged() {
        let mut f = MarkerFusion::new(FusionParams::default());
        assert_eq!(f.add(7, pose(4.02, 1.0)).unwrap().inliers, 1);
        f.add(7, pose(3.98, -1.0));
        f.add(7, pose(9.0, 0.0)); // a wild position
        let fused = f.add(7, pose(4.0, 90.0)).unwrap(); // a wild orientation
        assert_eq!((fused.inliers, fused.sightings), (2, 4));
        assert!((fused.world_from_marker.translation.x - 4.0).abs() < 1e-9);
        assert!(fused.world_from_marker.rotation.angle() < 1e-9);
        assert!(!f.is_target(&fused));
        let fused = f.add(7, pose(4.0, 0.0)).unwrap();
        assert!(f.is_target(&fused));
        assert!(f.estimate(8).is_none());
    }

    #[test]
    fn the_window_keeps_the_newest_sightings() {
        let mut f = MarkerFusion::new(FusionParams { window: 3, ..FusionParams::default() });
        for x in [1.0, 1.0, 1.0, 5.0, 5.0, 5.0] {
            f.add(1, pose(x, 0.0));
        }
        let fused = f.estimate(1).unwrap();
        assert_eq!(fused.sightings, 3);
        assert!((fused.world_from_marker.translation.x - 5.0).abs() < 1e-9, "the marker moved: follow it");
    }
}
