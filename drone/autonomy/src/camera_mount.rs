//! Where a camera sits on the body: the one definition the simulator renders with and the drone's
//! mapping and perception place their measurements with.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// `body_from_camera` (camera optical frame: x right, y down, z forward) for a camera at
/// `position_m` (body FLU) looking along body x, tilted down by `pitch_down_deg`.
pub fn forward_camera(position_m: Vector3<f64>, pitch_down_deg: f64) -> Isometry3<f64> {
    // Optical axes in body FLU: x right = -y, y down = -z, z forward = x.
    let optical = Rotation3::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let pitch = Rotation3::from_axis_angle(&Vector3::y_axis(), pitch_down_deg.to_radians());
    Isometry3::from_parts(
        Translation3::from(position_m),
        UnitQuaternion::from_rotation_matrix(&(pitch * optical)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optical_z_looks_forward_and_tilts_down() {
        let level = forward_camera(Vector3::new(0.1, 0.0, 0.0), 0.0);
        assert!((level.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((level.rotation * Vector3::x() + Vector3::y()).norm() < 1e-12, "x right");
        let down = forward_camera(Vector3::zeros(), 90.0);
        assert!((down.rotation * Vector3::z() + Vector3::z()).norm() < 1e-12);
    }
}
