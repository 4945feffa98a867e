//! From marker sightings to inspection targets: each sighting placed in the world (eq. 2 of the
//! paper: world_from_body * body_from_camera * camera_from_marker), sightings of one id fused into
//! one robust estimate (`fusion.rs`), each marker's printed side measured with the depth camera
//! (`size.rs`), and the fused marker turned into the approach viewpoint and
//! the square of four (eqs. 3-4), moved where the map says they are unsafe or blind
//! (`viewpoints.rs`).

pub mod fusion;
pub mod size;
pub mod viewpoints;

use nalgebra::Isometry3;

/// Eq. 2: a marker's world pose from the body pose at the image stamp, the camera's extrinsics
/// and the marker's pose in the camera's optical frame.
pub fn world_from_marker(
    world_from_body: &Isometry3<f64>,
    body_from_camera: &Isometry3<f64>,
    camera_from_marker: &Isometry3<f64>,
) -> Isometry3<f64> {
    world_from_body * body_from_camera * camera_from_marker
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

    use super::*;
    use crate::camera_mount::forward_camera;

    #[test]
    fn a_marker_ahead_of_a_turned_drone_lands_where_it_is() {
        // Drone at (1, 2, 1.5) facing +y (yaw 90°); camera 0.1 m ahead, level; a marker 2 m
        // straight ahead of the camera, facing back at it.
        let world_from_body = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 1.5),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let body_from_camera = forward_camera(Vector3::new(0.1, 0.0, 0.0), 0.0);
        let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let camera_from_marker = Isometry3::from_parts(Translation3::new(0.0, 0.0, 2.0), facing);
        let m = world_from_marker(&world_from_body, &body_from_camera, &camera_from_marker);
        assert!((m.translation.vector - Vector3::new(1.0, 4.1, 1.5)).norm() < 1e-9, "{m}");
        // The marker's normal (its z) points back at the drone, along -y; its y is up.
        assert!((m.rotation * Vector3::z() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9);
        assert!((m.rotation * Vector3::y() - Vector3::z()).norm() < 1e-9);
        assert!((m * Point3::origin() - Point3::new(1.0, 4.1, 1.5)).norm() < 1e-9);
    }
}
