//! The one home of every ENU/NED conversion. The world frame is ENU (x east, y north, z up) and the
//! body frame FLU (x forward, y left, z up); PX4 speaks local NED (x north, y east, z down) and body
//! FRD (x forward, y right, z down). The simulator calls these same functions, so the drone and its
//! test partner can never disagree about a sign.
//!
//! Both swaps are involutions: applying a conversion twice gives back the input, which is why each
//! pair of functions shares one implementation.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// `ned_from_enu` as a rotation matrix (a reflection composed with a rotation would not be a
/// rotation; this one is proper: det = +1 because both frames are right-handed).
fn ned_from_enu_matrix() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// `flu_from_frd` (a rotation of pi about x).
fn flu_from_frd_matrix() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
}

/// A world (ENU) position or velocity in local NED.
pub fn enu_to_ned(v_enu: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_enu.y, v_enu.x, -v_enu.z)
}

/// A local NED position or velocity in the world frame (ENU).
pub fn ned_to_enu(v_ned: &Vector3<f64>) -> Vector3<f64> {
    enu_to_ned(v_ned)
}

/// A body FLU vector (angular rate, body velocity) in FRD.
pub fn flu_to_frd(v_flu: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_flu.x, -v_flu.y, -v_flu.z)
}

/// A body FRD vector in FLU.
pub fn frd_to_flu(v_frd: &Vector3<f64>) -> Vector3<f64> {
    flu_to_frd(v_frd)
}

/// `world_from_body` (ENU from FLU) as PX4's attitude `ned_from_frd`.
pub fn enu_flu_to_ned_frd(world_from_body: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let ned_from_enu = Rotation3::from_matrix_unchecked(ned_from_enu_matrix());
    let flu_from_frd = Rotation3::from_matrix_unchecked(flu_from_frd_matrix());
    let r = ned_from_enu * world_from_body.to_rotation_matrix() * flu_from_frd;
    UnitQuaternion::from_rotation_matrix(&r)
}

/// PX4's attitude `ned_from_frd` as `world_from_body` (ENU from FLU).
pub fn ned_frd_to_enu_flu(ned_from_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    // Both matrices are their own inverses, so the same sandwich converts back.
    enu_flu_to_ned_frd(ned_from_frd)
}

/// World heading (ENU: 0 = east, counter-clockwise) as PX4 yaw (NED: 0 = north, clockwise), in
/// (-pi, pi].
pub fn yaw_enu_to_ned(yaw_enu_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_enu_rad)
}

/// PX4 yaw (NED) as world heading (ENU), in (-pi, pi].
pub fn yaw_ned_to_enu(yaw_ned_rad: f64) -> f64 {
    yaw_enu_to_ned(yaw_ned_rad)
}

/// A heading rate: counter-clockwise about up is clockwise about down with the opposite sign.
pub fn yaw_rate_enu_to_ned(yaw_rate_enu_rad_s: f64) -> f64 {
    -yaw_rate_enu_rad_s
}

/// The inverse of [`yaw_rate_enu_to_ned`].
pub fn yaw_rate_ned_to_enu(yaw_rate_ned_rad_s: f64) -> f64 {
    -yaw_rate_ned_rad_s
}

/// An angle wrapped into (-pi, pi]; NaN stays NaN (an uncontrolled yaw).
pub fn wrap_pi(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let a = (angle_rad + PI).rem_euclid(2.0 * PI) - PI;
    if a <= -PI { a + 2.0 * PI } else { a }
}

/// MAVLink's quaternion order (w, x, y, z) from a nalgebra quaternion, as f32.
pub fn quat_to_wxyz_f32(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

/// A nalgebra quaternion from MAVLink's (w, x, y, z); `None` unless all four are finite and the norm
/// is not near zero.
pub fn quat_from_wxyz_f32(q: [f32; 4]) -> Option<UnitQuaternion<f64>> {
    let [w, x, y, z] = q.map(f64::from);
    let raw = nalgebra::Quaternion::new(w, x, y, z);
    if !(w.is_finite() && x.is_finite() && y.is_finite() && z.is_finite()) || raw.norm() < 1e-6 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(raw))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn vec3() -> impl Strategy<Value = Vector3<f64>> {
        (-1e3..1e3f64, -1e3..1e3f64, -1e3..1e3f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
    }

    fn quat() -> impl Strategy<Value = UnitQuaternion<f64>> {
        (-PI..PI, -PI..PI, -PI..PI).prop_map(|(r, p, y)| UnitQuaternion::from_euler_angles(r, p, y))
    }

    proptest! {
        #[test]
        fn positions_round_trip(v in vec3()) {
            prop_assert_eq!(ned_to_enu(&enu_to_ned(&v)), v);
            prop_assert_eq!(frd_to_flu(&flu_to_frd(&v)), v);
        }

        #[test]
        fn quaternions_round_trip(q in quat()) {
            let back = ned_frd_to_enu_flu(&enu_flu_to_ned_frd(&q));
            prop_assert!(back.angle_to(&q) < 1e-9);
        }

        #[test]
        fn attitude_conversion_rotates_vectors_consistently(q in quat(), v in vec3()) {
            // Rotating a body vector in ENU/FLU and converting must equal converting then rotating.
            let world = q * v;
            let ned = enu_flu_to_ned_frd(&q) * flu_to_frd(&v);
            prop_assert!((enu_to_ned(&world) - ned).norm() < 1e-6 * (1.0 + v.norm()));
        }

        #[test]
        fn yaw_round_trips(yaw in -10.0..10.0f64) {
            let back = yaw_ned_to_enu(yaw_enu_to_ned(yaw));
            prop_assert!(wrap_pi(back - yaw).abs() < 1e-9);
            prop_assert_eq!(yaw_rate_ned_to_enu(yaw_rate_enu_to_ned(yaw)), yaw);
        }

        #[test]
        fn yaw_matches_the_quaternion(yaw in -PI..PI) {
            let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            let (_, _, yaw_ned) = enu_flu_to_ned_frd(&q).euler_angles();
            prop_assert!(wrap_pi(yaw_ned - yaw_enu_to_ned(yaw)).abs() < 1e-9);
        }

        #[test]
        fn wxyz_round_trips(q in quat()) {
            let back = quat_from_wxyz_f32(quat_to_wxyz_f32(&q)).unwrap();
            prop_assert!(back.angle_to(&q) < 1e-5);
        }
    }

    #[test]
    fn axes_are_where_px4_expects_them() {
        // East in ENU is y in NED; up is -z.
        assert_eq!(enu_to_ned(&Vector3::new(1.0, 2.0, 3.0)), Vector3::new(2.0, 1.0, -3.0));
        // Facing east in ENU (yaw 0) is yaw +90 degrees in NED.
        assert!((yaw_enu_to_ned(0.0) - FRAC_PI_2).abs() < 1e-12);
        // Facing north: 0 in NED.
        assert!(yaw_enu_to_ned(FRAC_PI_2).abs() < 1e-12);
        // Level, facing east: the FRD body x axis points to NED east (0, 1, 0).
        let q = enu_flu_to_ned_frd(&UnitQuaternion::identity());
        assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!((q * Vector3::z() - Vector3::z()).norm() < 1e-12, "FRD down is NED down");
    }

    #[test]
    fn wrap_and_bad_quaternions() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!(wrap_pi(f64::NAN).is_nan());
        assert!(quat_from_wxyz_f32([f32::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(quat_from_wxyz_f32([0.0; 4]).is_none());
    }
}
