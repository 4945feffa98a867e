//! A square marker's pose from its four corners: the two closed-form IPPE solutions (Collins and
//! Bartoli, "Infinitesimal Plane-based Pose Estimation", 2014), each polished by Levenberg-Marquardt
//! on the pixel reprojection error through the full camera model, the ambiguity resolved by that
//! error; the covariance from the final Jacobian.
//!
//! Marker frame as OpenCV's ArUco: x right, y up, z out of the face; corners TL, TR, BR, BL at
//! (∓s/2, ±s/2, 0) as `SOLVEPNP_IPPE_SQUARE` expects them.

use nalgebra::{
    Isometry3, Matrix2, Matrix3, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector2,
    Vector3,
};

use super::homography::SquareToQuad;
use crate::camera::CameraModel;

/// Corner noise assumed at least, px: the covariance does not collapse on a perfect fit.
const CORNER_NOISE_FLOOR_PX: f64 = 0.1;

/// A marker pose estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerPose {
    /// Marker frame in the camera's optical frame.
    pub camera_from_marker: Isometry3<f64>,
    /// RMS corner reprojection error, px.
    pub reprojection_error_px: f64,
    /// The other IPPE solution's error, px (close to the chosen one: the pose is ambiguous).
    pub alternative_error_px: f64,
    /// The other IPPE solution (the plane mirrored about the line of sight), if it lies in front of
    /// the camera: when the two errors are close, only other views can tell which one is true.
    pub alternative: Option<Isometry3<f64>>,
    /// Covariance of (x, y, z, rx, ry, rz): translation in m, a rotation perturbation in the
    /// camera frame in rad.
    pub covariance: SMatrix<f64, 6, 6>,
}

/// The marker corners TL, TR, BR, BL in the marker frame.
pub fn model_corners(side_m: f64) -> [Point3<f64>; 4] {
    let h = side_m / 2.0;
    [Point3::new(-h, h, 0.0), Point3::new(h, h, 0.0), Point3::new(h, -h, 0.0), Point3::new(-h, -h, 0.0)]
}

type Residuals = SVector<f64, 8>;

fn residuals(
    camera: &CameraModel,
    pose: &Isometry3<f64>,
    model: &[Point3<f64>; 4],
    corners: &[[f64; 2]; 4],
) -> Option<Residuals> {
    let mut r = Residuals::zeros();
    for (i, (m, c)) in model.iter().zip(corners).enumerate() {
        let p = camera.project(&(pose * m))?;
        r[2 * i] = p[0] - c[0];
        r[2 * i + 1] = p[1] - c[1];
    }
    Some(r)
}

/// `pose` moved by (dx, dy, dz, rx, ry, rz), the rotation applied in the camera frame.
fn perturbed(pose: &Isometry3<f64>, delta: &SVector<f64, 6>) -> Isometry3<f64> {
    let rotation =
        UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5])) * pose.rotation;
    let translation = pose.translation.vector + Vector3::new(delta[0], delta[1], delta[2]);
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

fn jacobian(
    camera: &CameraModel,
    pose: &Isometry3<f64>,
    model: &[Point3<f64>; 4],
    corners: &[[f64; 2]; 4],
) -> Option<SMatrix<f64, 8, 6>> {
    let mut j = SMatrix::<f64, 8, 6>::zeros();
    for k in 0..6 {
        let step = if k < 3 { 1e-6 * pose.translation.vector.norm().max(1e-3) } else { 1e-6 };
        let mut d = SVector::<f64, 6>::zeros();
        d[k] = step;
        let plus = residuals(camera, &perturbed(pose, &d), model, corners)?;
        d[k] = -step;
        let minus = residuals(camera, &perturbed(pose, &d), model, corners)?;
        j.set_column(k, &((plus - minus) / (2.0 * step)));
    }
    Some(j)
}

/// Levenberg-Marquardt from `start`; the polished pose and its residuals.
fn polish(
    camera: &CameraModel,
    start: Isometry3<f64>,
    model: &[Point3<f64>; 4],
    corners: &[[f64; 2]; 4],
) -> Option<(Isometry3<f64>, Residuals)> {
    let mut pose = start;
    let mut r = residuals(camera, &pose, model, corners)?;
    let mut lambda = 1e-3;
    for _ in 0..30 {
        let j = jacobian(camera, &pose, model, corners)?;
        let jtj = j.transpose() * j;
        let g = j.transpose() * r;
        let damped =
            jtj + SMatrix::<f64, 6, 6>::from_diagonal(&jtj.diagonal().map(|d| d.max(1e-12) * lambda));
        let Some(step) = damped.lu().solve(&(-g)) else { break };
        let candidate = perturbed(&pose, &step);
        match residuals(camera, &candidate, model, corners) {
            Some(rc) if rc.norm_squared() < r.norm_squared() => {
                let gain = r.norm_squared() - rc.norm_squared();
                pose = candidate;
                r = rc;
                lambda = (lambda * 0.3).max(1e-9);
                if gain < 1e-14 || step.norm() < 1e-12 {
                    break;
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e6 {
                    break;
                }
            }
        }
    }
    Some((pose, r))
}

/// The two IPPE rotations for the homography `h` (model plane to normalized image) at the
/// model's origin.
fn ippe_rotations(h: &Matrix3<f64>) -> Option<[Rotation3<f64>; 2]> {
    let h = h / h[(2, 2)];
    // The origin's image v, and the homography's Jacobian there.
    let v = Vector2::new(h[(0, 2)], h[(1, 2)]);
    let jac = Matrix2::new(
        h[(0, 0)] - h[(2, 0)] * v.x,
        h[(0, 1)] - h[(2, 1)] * v.x,
        h[(1, 0)] - h[(2, 0)] * v.y,
        h[(1, 1)] - h[(2, 1)] * v.y,
    );
    // With R = Rv R', where Rv turns the optical axis onto the origin's ray,
    // J = [I | -v] Rv[:, :2] R'[:2, :2] / depth, and R'[:2, :2]'s larger singular value is one.
    let ray = Vector3::new(v.x, v.y, 1.0).normalize();
    let rv = Rotation3::rotation_between(&Vector3::z(), &ray).unwrap_or_else(Rotation3::identity);
    let m = rv.matrix();
    let b = Matrix2::new(
        m[(0, 0)] - v.x * m[(2, 0)],
        m[(0, 1)] - v.x * m[(2, 1)],
        m[(1, 0)] - v.y * m[(2, 0)],
        m[(1, 1)] - v.y * m[(2, 1)],
    );
    let a = b.try_inverse()? * jac;
    let gamma = a.svd(false, false).singular_values.max();
    if !(gamma.is_finite() && gamma > 1e-12) {
        return None;
    }
    let r2 = a / gamma;
    // Complete the first two columns to unit length; they must be orthogonal, which fixes the
    // sign of b1 relative to b0; the two solutions are the two signs of b0.
    let b0 = (1.0 - r2[(0, 0)].powi(2) - r2[(1, 0)].powi(2)).max(0.0).sqrt();
    let mut b1 = (1.0 - r2[(0, 1)].powi(2) - r2[(1, 1)].powi(2)).max(0.0).sqrt();
    if r2[(0, 0)] * r2[(0, 1)] + r2[(1, 0)] * r2[(1, 1)] > 0.0 {
        b1 = -b1;
    }
    let solution = |s: f64| {
        let c0 = Vector3::new(r2[(0, 0)], r2[(1, 0)], s * b0);
        let c1 = Vector3::new(r2[(0, 1)], r2[(1, 1)], s * b1);
        let local = Matrix3::from_columns(&[c0, c1, c0.cross(&c1)]);
        // Re-orthonormalize against rounding.
        rv * Rotation3::from_matrix(&local)
    };
    Some([solution(1.0), solution(-1.0)])
}

/// The translation that best places the model with `rotation` on the normalized points.
fn translation_for(
    rotation: &Rotation3<f64>,
    model: &[Point3<f64>; 4],
    normalized: &[[f64; 2]; 4],
) -> Option<Vector3<f64>> {
    // (R m + t) x [u, v, 1] = 0, two rows per point, linear in t.
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (m, n) in model.iter().zip(normalized) {
        let p = rotation * m.coords;
        for (row, rhs) in [
            (Vector3::new(1.0, 0.0, -n[0]), n[0] * p.z - p.x),
            (Vector3::new(0.0, 1.0, -n[1]), n[1] * p.z - p.y),
        ] {
            ata += row * row.transpose();
            atb += row * rhs;
        }
    }
    ata.lu().solve(&atb)
}

/// The pose of a marker of side `side_m` whose corners TL, TR, BR, BL are at `corners_px`;
/// `None` when the corners cannot be a square seen from the front.
pub fn estimate(camera: &CameraModel, corners_px: &[[f64; 2]; 4], side_m: f64) -> Option<MarkerPose> {
    if !(side_m.is_finite() && side_m > 0.0) || corners_px.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let model = model_corners(side_m);
    let normalized = corners_px.map(|p| camera.undistort(p));
    // Unit square -> normalized image, composed with model plane -> unit square.
    let square_to_image = SquareToQuad::new(&normalized)?.h;
    let h = side_m / 2.0;
    #[rustfmt::skip]
    let model_to_square = Matrix3::new(
        1.0 / side_m, 0.0, h / side_m,
        0.0, -1.0 / side_m, h / side_m,
        0.0, 0.0, 1.0,
    );
    let homography = square_to_image * model_to_square;
    let mut solutions: Vec<(Isometry3<f64>, Residuals)> = ippe_rotations(&homography)?
        .iter()
        .filter_map(|r| {
            let t = translation_for(r, &model, &normalized)?;
            let start = Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(r));
            polish(camera, start, &model, corners_px)
        })
        .filter(|(pose, _)| pose.translation.vector.z > 0.0)
        .collect();
    solutions.sort_by(|a, b| a.1.norm_squared().total_cmp(&b.1.norm_squared()));
    let (best, r) = solutions.first()?;
    let rms = |r: &Residuals| (r.norm_squared() / 4.0).sqrt();
    let j = jacobian(camera, best, &model, corners_px)?;
    // Two degrees of freedom are left over from eight residuals and six parameters.
    let sigma2 = (r.norm_squared() / 2.0).max(CORNER_NOISE_FLOOR_PX * CORNER_NOISE_FLOOR_PX);
    let covariance = (j.transpose() * j).try_inverse()? * sigma2;
    Some(MarkerPose {
        camera_from_marker: *best,
        reprojection_error_px: rms(r),
        alternative_error_px: solutions.get(1).map_or(f64::INFINITY, |s| rms(&s.1)),
        alternative: solutions.get(1).map(|s| s.0),
        covariance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> CameraModel {
        CameraModel::pinhole(640, 480, 462.0, 462.0, 319.5, 239.5)
    }

    fn project_all(cam: &CameraModel, pose: &Isometry3<f64>, side: f64) -> [[f64; 2]; 4] {
        model_corners(side).map(|m| cam.project(&(pose * m)).unwrap())
    }

    #[test]
    fn exact_corners_give_the_exact_pose_at_any_tilt() {
        let mut cam = camera();
        for (k, distortion) in [[0.0; 5], [-0.2, 0.05, 0.001, 0.0005, 0.0]].iter().enumerate() {
            cam.distortion = *distortion;
            for tilt_deg in [0.0f64, 20.0, 45.0, 70.0] {
                // Marker facing the camera (its z towards -z of the camera), tilted about its y axis.
                let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
                let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt_deg.to_radians());
                let truth = Isometry3::from_parts(Translation3::new(0.3, -0.2, 2.5), facing * tilt);
                let corners = project_all(&cam, &truth, 0.2);
                let est = estimate(&cam, &corners, 0.2).unwrap();
                let dt = (est.camera_from_marker.translation.vector - truth.translation.vector).norm();
                let dr = est.camera_from_marker.rotation.angle_to(&truth.rotation);
                assert!(dt < 1e-6 && dr < 1e-6, "case {k} tilt {tilt_deg}: {dt} m {dr} rad");
                assert!(est.reprojection_error_px < 1e-6);
                assert!(est.covariance[(2, 2)] > 0.0, "depth has some uncertainty");
            }
        }
    }

    #[test]
    fn noisy_corners_give_a_close_pose_and_bad_input_none() {
        let cam = camera();
        let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let truth = Isometry3::from_parts(Translation3::new(0.0, 0.0, 2.0), facing);
        let mut corners = project_all(&cam, &truth, 0.2);
        corners[0][0] += 0.3;
        corners[2][1] -= 0.3;
        let est = estimate(&cam, &corners, 0.2).unwrap();
        let dt = (est.camera_from_marker.translation.vector - truth.translation.vector).norm();
        assert!(dt < 0.02, "{dt}");
        assert!(est.reprojection_error_px > 0.01);
        assert!(estimate(&cam, &corners, 0.0).is_none());
        assert!(estimate(&cam, &[[1.0, 1.0]; 4], 0.2).is_none());
        assert!(estimate(&cam, &[[f64::NAN, 1.0]; 4], 0.2).is_none());
    }
}
