//! Repeated sightings of one marker fused into one estimate: the component-wise median position,
//! sightings farther than a tolerance from it (in position or in orientation) rejected, the rest
//! averaged (positions by mean, orientations by the sign-aligned quaternion mean). A marker
//! becomes an inspection target once enough sightings agree.
//!
//! A small or distant marker's pose is ambiguous: IPPE's two solutions (the plane mirrored about
//! the line of sight) reproject almost equally well, and the better one is sometimes the wrong one
//! (a plant run fused a marker turned by 53 degrees from a few such sightings). So a sighting keeps
//! both, each with its probability from the two reprojection errors, and the orientation is the
//! one most probability agrees with. The true orientation is common to views from different
//! directions; each view's mirror image is its own.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Fusion settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Sightings kept per marker (the newest).
    pub window: usize,
    /// A sighting farther than this from the median position is an outlier, m.
    pub outlier_m: f64,
    /// Or turned more than this from the fused orientation, degrees.
    pub outlier_deg: f64,
    /// Agreeing sightings that make a target.
    pub min_sightings: usize,
    /// Corner noise assumed when weighing a sighting's two solutions, px.
    pub corner_sigma_px: f64,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self { window: 30, outlier_m: 0.25, outlier_deg: 10.0, min_sightings: 3, corner_sigma_px: 0.5 }
    }
}

/// One sighting of a marker in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// The pose that reprojects best.
    pub best: Isometry3<f64>,
    /// The other solution and the probability that it is the true one, if there is one.
    pub alternative: Option<(Isometry3<f64>, f64)>,
}

impl Sighting {
    /// A sighting with a single pose.
    pub fn certain(pose: Isometry3<f64>) -> Self {
        Self { best: pose, alternative: None }
    }

    /// A sighting whose best pose has RMS corner error `best_px` and whose other solution has
    /// `alternative_px`, with corner noise `sigma_px`: the probability of each from the likelihood
    /// of its residuals (four corners, two coordinates each).
    pub fn ambiguous(
        best: Isometry3<f64>,
        best_px: f64,
        alternative: Isometry3<f64>,
        alternative_px: f64,
        sigma_px: f64,
    ) -> Self {
        // Likelihood ratio exp(-(SSE_a - SSE_b) / 2 sigma^2), SSE = 4 rms^2.
        let excess = 2.0 * (alternative_px.powi(2) - best_px.powi(2)) / sigma_px.max(1e-3).powi(2);
        let p_alternative = 1.0 / (1.0 + excess.max(0.0).exp());
        if !p_alternative.is_finite() || p_alternative < 1e-3 {
            return Self::certain(best);
        }
        Self { best, alternative: Some((alternative, p_alternative)) }
    }

    /// Its poses with their probabilities, the best first.
    fn candidates(&self) -> impl Iterator<Item = (Isometry3<f64>, f64)> {
        let p_alternative = self.alternative.map_or(0.0, |a| a.1);
        std::iter::once((self.best, 1.0 - p_alternative)).chain(self.alternative)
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
    sightings: BTreeMap<u32, Vec<Sighting>>,
}

/// Times the fused orientation is re-centred on the candidates that agree with it.
const REFINEMENTS: usize = 3;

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

    /// Its settings.
    pub fn params(&self) -> &FusionParams {
        &self.params
    }

    /// Adds a sighting of `id` with one pose; returns the updated estimate.
    pub fn add(&mut self, id: u32, world_from_marker: Isometry3<f64>) -> Option<Fused> {
        self.add_sighting(id, Sighting::certain(world_from_marker))
    }

    /// Adds a sighting of `id`; returns the updated estimate.
    pub fn add_sighting(&mut self, id: u32, sighting: Sighting) -> Option<Fused> {
        let all = self.sightings.entry(id).or_default();
        all.push(sighting);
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
        let tolerance = self.params.outlier_deg.to_radians();
        let centre =
            Vector3::from_fn(|i, _| median(all.iter().map(|s| s.best.translation.vector[i]).collect()));
        // The candidate each sighting puts nearest `r`, if within the tolerance.
        let agreeing = |s: &Sighting, r: &UnitQuaternion<f64>| {
            s.candidates()
                .map(|(c, p)| (c.rotation.angle_to(r), c, p))
                .filter(|(angle, ..)| *angle <= tolerance)
                .min_by(|a, b| a.0.total_cmp(&b.0))
        };
        // The orientation most probability agrees with (ties: the least summed angle).
        let candidates: Vec<(UnitQuaternion<f64>, f64, f64)> = all
            .iter()
            .flat_map(Sighting::candidates)
            .map(|(c, _)| {
                let (support, spread) = all
                    .iter()
                    .filter_map(|s| agreeing(s, &c.rotation))
                    .fold((0.0, 0.0), |(sum, angles), (angle, _, p)| (sum + p, angles + angle));
                (c.rotation, support, spread)
            })
            .collect();
        let &(pivot, ..) = candidates.iter().max_by(|a, b| a.1.total_cmp(&b.1).then(b.2.total_cmp(&a.2)))?;
        // The mean of the agreeing candidates, re-centred a few times: a pivot between two
        // clusters would otherwise gather both and average them into neither.
        let mut orientation = pivot;
        let mut inliers: Vec<(Isometry3<f64>, f64)> = Vec::new();
        for _ in 0..REFINEMENTS {
            inliers = all
                .iter()
                .filter_map(|s| agreeing(s, &orientation).map(|(_, c, p)| (c, p)))
                .filter(|(c, _)| (c.translation.vector - centre).norm() <= self.params.outlier_m)
                .collect();
            let q = inliers.iter().fold(Quaternion::new(0.0, 0.0, 0.0, 0.0), |acc, (s, _)| {
                let q = s.rotation.into_inner();
                // q and -q are one rotation: align signs before summing.
                if q.dot(&orientation.into_inner()) < 0.0 { acc - q } else { acc + q }
            });
            if inliers.is_empty() {
                break;
            }
            orientation = UnitQuaternion::from_quaternion(q);
        }
        let position = if inliers.is_empty() {
            centre
        } else {
            inliers.iter().map(|(s, _)| s.translation.vector).sum::<Vector3<f64>>() / inliers.len() as f64
        };
        Some(Fused {
            world_from_marker: Isometry3::from_parts(Translation3::from(position), orientation),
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
    fn an_ambiguous_sighting_weighs_its_two_solutions_by_their_errors() {
        let (a, b) = (pose(4.0, 0.0), pose(4.0, 40.0));
        let even = Sighting::ambiguous(a, 0.3, b, 0.3, 0.5);
        assert!((even.alternative.unwrap().1 - 0.5).abs() < 1e-9);
        let leaning = Sighting::ambiguous(a, 0.2, b, 0.4, 0.5);
        let p = leaning.alternative.unwrap().1;
        assert!(0.1 < p && p < 0.4, "{p}");
        assert_eq!(Sighting::ambiguous(a, 0.2, b, 3.0, 0.5), Sighting::certain(a));
    }

    #[test]
    fn views_from_two_directions_outvote_a_mirror_image_that_fits_better() {
        // From one side the mirror image (turned +50 degrees) fits a little better three times;
        // from the other the truth fits clearly better, its mirror image turned the other way.
        let mut f = MarkerFusion::new(FusionParams::default());
        let truth = pose(4.0, 0.0);
        for _ in 0..3 {
            f.add_sighting(1, Sighting::ambiguous(pose(4.0, 50.0), 0.25, truth, 0.3, 0.5));
        }
        for _ in 0..2 {
            f.add_sighting(1, Sighting::ambiguous(truth, 0.2, pose(4.0, -40.0), 0.5, 0.5));
        }
        let fused = f.estimate(1).unwrap();
        let angle = fused.world_from_marker.rotation.angle_to(&truth.rotation).to_degrees();
        assert!(angle < 1e-6, "fused {angle} degrees off");
        assert_eq!(fused.inliers, 5, "each sighting agrees through one of its solutions");
        // With single poses the three would have won.
        let mut single = MarkerFusion::new(FusionParams::default());
        for p in [pose(4.0, 50.0), pose(4.0, 50.0), pose(4.0, 50.0), truth, truth] {
            single.add(1, p);
        }
        assert!(single.estimate(1).unwrap().world_from_marker.rotation.angle_to(&truth.rotation) > 0.8);
    }

    #[test]
    fn two_clusters_are_not_averaged_into_neither() {
        // A marker and its mirror image 24 degrees apart, and a sighting between them that agrees
        // with both: the fused orientation is one of the two, not their mean.
        let mut f = MarkerFusion::new(FusionParams::default());
        for yaw in [0.0, 24.0, 1.0, 23.0, -1.0, 25.0, 12.0] {
            f.add(1, pose(4.0, yaw));
        }
        let fused = f.estimate(1).unwrap();
        let yaw = fused.world_from_marker.rotation.euler_angles().2.to_degrees();
        assert!(yaw.abs() < 5.0 || (yaw - 24.0).abs() < 5.0, "fused at {yaw} degrees");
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
