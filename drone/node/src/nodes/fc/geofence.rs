//! The geofence: setpoints that would take the vehicle out of the flight volume are refused before
//! they reach the autopilot (PX4's own fence acts later and lands, which is not what a refusal wants).

use nalgebra::Vector3;
use uav_autonomy::world::Bounds;
use uav_protocol::msg::Setpoint;

/// How far ahead a velocity setpoint is checked against the geofence, s: about the time to stop.
const FENCE_LOOKAHEAD_S: f64 = 1.5;

/// Refuses a setpoint outside the geofence shrunk by `margin_m`: a position outside it, or a velocity
/// (without a position) that would carry the vehicle at `here` out of it within the look-ahead;
/// any infinite component; and an axis held by neither a position nor a velocity (acceleration
/// alone, or nothing), which no fence can bound and PX4 would fly open-loop.
pub(super) fn check_geofence(
    sp: &Setpoint,
    here: Option<Vector3<f64>>,
    fence: Option<&Bounds>,
    margin_m: f64,
) -> Result<(), String> {
    let p: Vector3<f64> = sp.position.into();
    let v: Vector3<f64> = sp.velocity.into();
    let a: Vector3<f64> = sp.acceleration.into();
    let yaws = [sp.yaw_rad, sp.yaw_rate_rad_s];
    if p.iter().chain(v.iter()).chain(a.iter()).chain(yaws.iter()).any(|x| x.is_infinite()) {
        return Err("a setpoint component is infinite".into());
    }
    if let Some(axis) = (0..3).find(|&i| p[i].is_nan() && v[i].is_nan()) {
        let held = if a[axis].is_nan() { "nothing" } else { "an acceleration alone" };
        return Err(format!(
            "axis {} is held by {held}: a position or a velocity is needed",
            ["x", "y", "z"][axis]
        ));
    }
    let Some(fence) = fence else { return Ok(()) };
    let inside = |q: &Vector3<f64>| {
        (0..3).all(|i| {
            // The floor itself is allowed (landing); a NaN axis is not controlled.
            let lo = if i == 2 { fence.min[2] } else { fence.min[i] + margin_m };
            let hi = fence.max[i] - margin_m;
            !q[i].is_finite() || (lo..=hi).contains(&q[i])
        })
    };
    if !inside(&p) {
        return Err(format!(
            "setpoint ({:.2}, {:.2}, {:.2}) is outside the geofence {:?}..{:?} less {margin_m} m",
            p.x, p.y, p.z, fence.min, fence.max
        ));
    }
    if let Some(here) = here {
        // Velocity on axes without a position: where it leads within the look-ahead.
        let ahead = Vector3::from_fn(|i, _| {
            if p[i].is_nan() && v[i].is_finite() { here[i] + v[i] * FENCE_LOOKAHEAD_S } else { f64::NAN }
        });
        if !inside(&ahead) {
            return Err(format!(
                "velocity ({:.2}, {:.2}, {:.2}) m/s would leave the geofence",
                v.x, v.y, v.z
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, z: f64) -> Setpoint {
        uav_fc::flight::hold_setpoint(Vector3::new(x, y, z), 0.0, 0)
    }

    #[test]
    fn geofence_refuses_setpoints_near_or_outside_the_bounds() {
        let fence = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
        let here = Some(Vector3::new(4.0, 2.5, 1.5));
        assert!(check_geofence(&at(2.5, 2.5, 1.5), here, Some(&fence), 0.3).is_ok());
        assert!(check_geofence(&at(2.5, 2.5, 0.0), here, Some(&fence), 0.3).is_ok(), "landing on the floor");
        assert!(check_geofence(&at(4.8, 2.5, 1.5), here, Some(&fence), 0.3).is_err());
        assert!(check_geofence(&at(-1.0, 2.5, 1.5), here, Some(&fence), 0.3).is_err());
        assert!(
            check_geofence(&at(2.5, 2.5, 2.9), here, Some(&fence), 0.3).unwrap_err().contains("geofence")
        );
        let open = check_geofence(&at(f64::NAN, 2.5, 1.5), here, Some(&fence), 0.3).unwrap_err();
        assert!(open.contains("axis x is held by nothing"), "{open}");
        assert!(check_geofence(&at(99.0, 0.0, 0.0), here, None, 0.3).is_ok());
        assert!(check_geofence(&at(f64::INFINITY, 2.5, 1.5), here, None, 0.3).is_err(), "infinite");
        // Velocity only: towards the near wall at 1 m/s leaves the fence within the look-ahead.
        let mut towards_wall = at(f64::NAN, f64::NAN, 1.5);
        towards_wall.velocity = uav_protocol::msg::Vector3 { x: 1.0, y: 0.0, z: 0.0 };
        assert!(check_geofence(&towards_wall, here, Some(&fence), 0.3).unwrap_err().contains("velocity"));
        towards_wall.velocity.x = -1.0;
        assert!(check_geofence(&towards_wall, here, Some(&fence), 0.3).is_ok(), "away from it");
        // Acceleration only: refused with or without a fence.
        let mut pushed = at(2.5, 2.5, f64::NAN);
        pushed.acceleration = uav_protocol::msg::Vector3 { x: 0.0, y: 0.0, z: 3.0 };
        let why = check_geofence(&pushed, here, None, 0.3).unwrap_err();
        assert!(why.contains("axis z is held by an acceleration alone"), "{why}");
    }
}
