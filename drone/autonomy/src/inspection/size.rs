//! A marker's printed side measured with the depth camera. The colour image alone fixes a marker's
//! pose only up to scale: a pose computed for a side `s` puts the marker at `k` times the distance
//! when its true side is `k s`, along the same line of sight. The depth camera measures that
//! distance, so the line of sight from the colour camera through the marker's centre is followed
//! until it meets the depth reading there; the ratio is the side's. A marker is flat on its box,
//! so the depth at its centre is the face's.
//!
//! Readings of one id are pooled ([`SideEstimate`]): their median, with the uncertainty of the
//! median. Where the operator states a side in the mission, a measured one that disagrees beyond
//! that uncertainty is a dispute ([`SideEstimate::disputes`]).
//!
//! The depth there also gives the face's normal ([`face_normal`]): a plane fitted to the depth
//! pixels inside the marker. A small or distant marker's orientation from its corners is
//! ambiguous (the plane mirrored about the line of sight fits almost as well); the face's is not.

/// Printed sides an operator may state, m: outside it is a typo (10 for 0.10), not a marker the
/// detector and the side check are made for.
pub const STATED_SIDE_RANGE_M: (f64, f64) = (0.01, 5.0);

use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Vector3};

use crate::camera::CameraModel;
use crate::map::depth::DepthPixels;

/// One depth image, placed in the world at its stamp.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    /// Its pixels.
    pub pixels: DepthPixels<'a>,
    /// Its intrinsics (rectified: no distortion applied).
    pub camera: &'a CameraModel,
    /// The depth camera's optical frame in the world at the image's stamp.
    pub world_from_depth: Isometry3<f64>,
    /// Depth noise: sigma = `noise_per_m` * z^2, m.
    pub noise_per_m: f64,
}

/// A side measured from one sighting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideReading {
    /// The printed side, m.
    pub side_m: f64,
    /// Its standard deviation, m.
    pub sigma_m: f64,
}

/// Half the pixel window whose median depth is read: 5 x 5 pixels, inside any marker the detector
/// finds (its side spans at least ~15 depth pixels at the distances it is read from).
const WINDOW_HALF_PX: i64 = 2;
/// Fixed-point iterations along the line of sight (the depth camera sits beside the colour one).
const ITERATIONS: usize = 5;
/// Relative error the time between the two images and the two cameras' calibration leave.
const RELATIVE_FLOOR: f64 = 0.01;

/// The side of a marker whose pose, computed for `assumed_side_m`, is `camera_from_marker` in the
/// colour camera at `world_from_rgb`, from the depth at its centre in `depth`; `relative_pose_sigma`
/// is the pose's own relative uncertainty along the line of sight. `None` where the depth image has
/// no reading there or the line of sight does not meet it.
pub fn measure_side(
    world_from_rgb: &Isometry3<f64>,
    camera_from_marker: &Isometry3<f64>,
    assumed_side_m: f64,
    relative_pose_sigma: f64,
    depth: &DepthView<'_>,
) -> Option<SideReading> {
    let origin = world_from_rgb * Point3::origin();
    let centre = world_from_rgb * Point3::from(camera_from_marker.translation.vector);
    // In the depth camera's frame, the line of sight is a + k b; k = 1 is the assumed side's centre.
    let depth_from_world = depth.world_from_depth.inverse();
    let a = depth_from_world * origin;
    let b = depth_from_world.rotation * (centre - origin);
    if b.z <= 1e-6 {
        return None;
    }
    let mut k = 1.0;
    let mut z_m = f64::NAN;
    for _ in 0..ITERATIONS {
        let [u, v] = depth.camera.project(&(a + b * k))?;
        z_m = median_depth(depth, u, v)?;
        let next = (z_m - a.z) / b.z;
        if !(next.is_finite() && next > 0.0) {
            return None;
        }
        let done = (next - k).abs() < 1e-5;
        k = next;
        if done {
            break;
        }
    }
    // Depth noise relative to the depth: noise_per_m * z^2 / z.
    let depth_relative = depth.noise_per_m * z_m;
    let relative = (depth_relative.powi(2) + relative_pose_sigma.powi(2) + RELATIVE_FLOOR.powi(2)).sqrt();
    let side_m = assumed_side_m * k;
    Some(SideReading { side_m, sigma_m: side_m * relative })
}

/// Fewest depth pixels a face normal is fitted to.
const MIN_NORMAL_POINTS: usize = 12;
/// Half the window of the fit at most, px.
const MAX_NORMAL_HALF_PX: f64 = 8.0;

/// The outward normal (towards the camera) of the flat face around a marker of `side_m` centred at
/// `centre_world`, in the world: a plane fitted to the depth pixels inside the marker. `None`
/// where too few pixels have a reading or they are not flat (an edge, a corner).
pub fn face_normal(centre_world: &Point3<f64>, side_m: f64, depth: &DepthView<'_>) -> Option<Vector3<f64>> {
    let k = depth.camera;
    let c = depth.world_from_depth.inverse() * centre_world;
    let [u, v] = k.project(&c)?;
    // Inside the marker: a little less than half its side either way.
    let half = (0.4 * side_m * k.fx / c.z).min(MAX_NORMAL_HALF_PX);
    if half < 2.0 {
        return None;
    }
    let (w, h) = (i64::from(k.width), i64::from(k.height));
    let r = half.floor() as i64;
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let mut points = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
    for y in cv - r..=cv + r {
        for x in cu - r..=cu + r {
            if !((0..w).contains(&x) && (0..h).contains(&y)) {
                continue;
            }
            let Some(z) = depth.pixels.metres((y * w + x) as usize).filter(|z| *z > 0.0) else { continue };
            let (nx, ny) = ((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy);
            points.push(Vector3::new(nx * z, ny * z, z));
        }
    }
    if points.len() < MIN_NORMAL_POINTS {
        return None;
    }
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let scatter = points.iter().fold(Matrix3::zeros(), |acc, p| acc + (p - mean) * (p - mean).transpose());
    let eigen = SymmetricEigen::new(scatter / points.len() as f64);
    let (smallest, _) = eigen.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut n = eigen.eigenvectors.column(smallest).into_owned();
    // Flat to within the depth noise (and a few millimetres of quantization).
    let rms_m = eigen.eigenvalues[smallest].max(0.0).sqrt();
    if rms_m > 3.0 * depth.noise_per_m * mean.z * mean.z + 0.004 {
        return None;
    }
    if n.dot(&mean) > 0.0 {
        n = -n;
    }
    Some(depth.world_from_depth.rotation * n.normalize())
}

/// The median depth in the window around pixel (`u`, `v`), m; `None` if fewer than half of its
/// pixels have a reading.
fn median_depth(depth: &DepthView<'_>, u: f64, v: f64) -> Option<f64> {
    let (w, h) = (i64::from(depth.camera.width), i64::from(depth.camera.height));
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let mut readings = Vec::with_capacity(25);
    for y in cv - WINDOW_HALF_PX..=cv + WINDOW_HALF_PX {
        for x in cu - WINDOW_HALF_PX..=cu + WINDOW_HALF_PX {
            if (0..w).contains(&x) && (0..h).contains(&y) {
                readings.extend(depth.pixels.metres((y * w + x) as usize).filter(|z| *z > 0.0));
            }
        }
    }
    let window = (2 * WINDOW_HALF_PX + 1).pow(2) as usize;
    if readings.len() * 2 < window {
        return None;
    }
    readings.sort_by(f64::total_cmp);
    Some(readings[readings.len() / 2])
}

/// The readings of one id's side.
#[derive(Debug, Clone, Default)]
pub struct SideEstimate {
    readings: Vec<SideReading>,
}

/// Readings pooled per id (the newest).
const READINGS: usize = 30;
/// Readings before a pooled side is used or disputes a stated one.
pub const MIN_READINGS: usize = 3;

impl SideEstimate {
    /// Adds a reading.
    pub fn add(&mut self, r: SideReading) {
        if r.side_m.is_finite() && r.side_m > 0.0 && r.sigma_m.is_finite() {
            self.readings.push(r);
            if self.readings.len() > READINGS {
                self.readings.remove(0);
            }
        }
    }

    /// The pooled side: the median reading, with the uncertainty of a median of that many (from
    /// the readings' median absolute deviation, and never below their own sigma over sqrt(n)).
    pub fn side(&self) -> Option<SideReading> {
        if self.readings.len() < MIN_READINGS {
            return None;
        }
        let mut sides: Vec<f64> = self.readings.iter().map(|r| r.side_m).collect();
        sides.sort_by(f64::total_cmp);
        let median = sides[sides.len() / 2];
        let mut deviations: Vec<f64> = sides.iter().map(|s| (s - median).abs()).collect();
        deviations.sort_by(f64::total_cmp);
        let n = self.readings.len() as f64;
        let spread = 1.4826 * deviations[deviations.len() / 2];
        let own = self.readings.iter().map(|r| r.sigma_m).sum::<f64>() / n;
        // A median's standard error is sqrt(pi/2) times the mean's.
        let sigma_m = 1.2533 * spread.max(own) / n.sqrt();
        Some(SideReading { side_m: median, sigma_m })
    }

    /// Why `stated_m` (the mission's side) is wrong, if the pooled reading says so: beyond three
    /// sigma and 5% apart.
    pub fn disputes(&self, stated_m: f64) -> Option<String> {
        let m = self.side()?;
        let gap = (m.side_m - stated_m).abs();
        (gap > 3.0 * m.sigma_m && gap > 0.05 * stated_m).then(|| {
            format!(
                "the mission states a side of {stated_m:.3} m but the depth camera measures {:.3} +/- {:.3} m",
                m.side_m, m.sigma_m
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;

    /// A forward optical frame at `x`, 1.5 m up, looking along world +y.
    fn optical_at(x: f64) -> Isometry3<f64> {
        let r = UnitQuaternion::from_basis_unchecked(&[Vector3::x(), -Vector3::z(), Vector3::y()]);
        Isometry3::from_parts(Translation3::new(x, 0.0, 1.5), r)
    }

    /// A depth image of a wall at y = `wall_m`, seen from `optical_at(0)`.
    fn wall(camera: &CameraModel, wall_m: f64) -> Vec<u8> {
        let mm = (wall_m * 1000.0).round() as u16;
        (0..camera.width * camera.height).flat_map(|_| mm.to_le_bytes()).collect()
    }

    #[test]
    fn a_marker_twice_the_assumed_side_is_measured_twice_as_large() {
        let depth_cam = CameraModel::pinhole(424, 240, 223.0, 223.0, 212.0, 120.0);
        // A 0.3 m marker on a wall 3 m ahead: its pose for an assumed 0.15 m puts it at 1.5 m.
        let data = wall(&depth_cam, 3.0);
        let view = DepthView {
            pixels: DepthPixels::Millimetres(&data),
            camera: &depth_cam,
            // The depth camera 5 cm to the side of the colour one.
            world_from_depth: optical_at(0.05),
            noise_per_m: 0.002,
        };
        let at_assumed = Isometry3::translation(0.2, 0.1, 1.5);
        let r = measure_side(&optical_at(0.0), &at_assumed, 0.15, 0.0, &view).unwrap();
        assert!((r.side_m - 0.3).abs() < 1e-3, "{r:?}");
        assert!(r.sigma_m > 0.0 && r.sigma_m < 0.02, "{r:?}");
        // No reading there: no measurement.
        let empty = vec![0u8; data.len()];
        let blind = DepthView { pixels: DepthPixels::Millimetres(&empty), ..view };
        assert_eq!(measure_side(&optical_at(0.0), &at_assumed, 0.15, 0.0, &blind), None);
    }

    #[test]
    fn the_face_normal_comes_from_the_depth_inside_the_marker() {
        let depth_cam = CameraModel::pinhole(424, 240, 223.0, 223.0, 212.0, 120.0);
        // A wall at y = 3 facing the camera: its normal is -y in the world.
        let data = wall(&depth_cam, 3.0);
        let view = DepthView {
            pixels: DepthPixels::Millimetres(&data),
            camera: &depth_cam,
            world_from_depth: optical_at(0.0),
            noise_per_m: 0.002,
        };
        let n = face_normal(&Point3::new(0.3, 3.0, 1.4), 0.2, &view).unwrap();
        assert!((n - Vector3::new(0.0, -1.0, 0.0)).norm() < 0.01, "{n}");
        // Too small to fit in the image, or no reading: none.
        assert_eq!(face_normal(&Point3::new(0.3, 3.0, 1.4), 0.02, &view), None);
        let empty = vec![0u8; data.len()];
        assert_eq!(
            face_normal(
                &Point3::new(0.3, 3.0, 1.4),
                0.2,
                &DepthView { pixels: DepthPixels::Millimetres(&empty), ..view }
            ),
            None
        );
    }

    #[test]
    fn pooled_readings_dispute_a_wrong_stated_side_only() {
        let mut e = SideEstimate::default();
        assert_eq!(e.side(), None);
        for s in [0.148, 0.151, 0.152, 0.149, 0.5] {
            e.add(SideReading { side_m: s, sigma_m: 0.003 });
        }
        let pooled = e.side().unwrap();
        assert!((pooled.side_m - 0.151).abs() < 1e-9, "the median shrugs off the outlier");
        assert!(e.disputes(0.15).is_none());
        let why = e.disputes(0.2).unwrap();
        assert!(why.contains("0.200") && why.contains("0.151"), "{why}");
    }
}
