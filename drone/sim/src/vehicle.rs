//! Multirotor dynamics with a PX4-like cascaded controller, in the world frame (ENU, body FLU).
//!
//! The controller is PX4's multicopter position controller in shape: a P loop from position to
//! velocity (MPC_XY_P, MPC_Z_P), a PID loop from velocity to acceleration (MPC_*_VEL_*_ACC), feed-forward
//! of the setpoint's velocity and acceleration, limits on speed, acceleration and tilt, and the
//! acceleration turned into a thrust direction and collective thrust. Attitude follows its setpoint with a
//! first-order lag and a rate limit (the attitude and rate loops of a real vehicle are far faster than
//! anything the drone does with its setpoints). Physics: thrust along body z, gravity, linear drag
//! against the air (which moves with the wind), a floor that stops the vehicle.
//!
//! The controller reads the vehicle's *estimate* (see [`crate::estimator`]), as PX4 does; physics moves
//! the truth. A drifting estimate therefore moves the real vehicle, as it does in flight.

use nalgebra::{UnitQuaternion, Vector3};
use uav_fc::frames::wrap_pi;

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f64 = 9.806_65;

/// Heading P gain, 1/s (MC_YAW_P).
const YAW_P: f64 = 2.8;

/// Vehicle and controller parameters (PX4 defaults where PX4 has one).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    /// MPC_XY_P.
    pub pos_xy_p: f64,
    /// MPC_Z_P.
    pub pos_z_p: f64,
    /// MPC_XY_VEL_P_ACC.
    pub vel_xy_p: f64,
    /// MPC_XY_VEL_I_ACC.
    pub vel_xy_i: f64,
    /// MPC_XY_VEL_D_ACC.
    pub vel_xy_d: f64,
    /// MPC_Z_VEL_P_ACC.
    pub vel_z_p: f64,
    /// MPC_Z_VEL_I_ACC.
    pub vel_z_i: f64,
    /// MPC_XY_VEL_MAX, m/s.
    pub max_speed_xy_m_s: f64,
    /// MPC_Z_VEL_MAX_UP, m/s.
    pub max_speed_up_m_s: f64,
    /// MPC_Z_VEL_MAX_DN, m/s.
    pub max_speed_down_m_s: f64,
    /// MPC_ACC_HOR_MAX, m/s².
    pub max_acc_xy_m_s2: f64,
    /// MPC_ACC_UP_MAX, m/s².
    pub max_acc_up_m_s2: f64,
    /// MPC_ACC_DOWN_MAX, m/s².
    pub max_acc_down_m_s2: f64,
    /// MPC_TILTMAX_AIR, rad.
    pub max_tilt_rad: f64,
    /// MPC_YAWRAUTO_MAX, rad/s.
    pub max_yaw_rate_rad_s: f64,
    /// Attitude response time constant, s.
    pub attitude_tau_s: f64,
    /// Linear drag per unit mass, 1/s.
    pub drag_per_s: f64,
    /// Largest thrust as a multiple of hover thrust.
    pub max_thrust_to_weight: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            pos_xy_p: 0.95,
            pos_z_p: 1.0,
            vel_xy_p: 1.8,
            vel_xy_i: 0.4,
            vel_xy_d: 0.2,
            vel_z_p: 4.0,
            vel_z_i: 2.0,
            max_speed_xy_m_s: 12.0,
            max_speed_up_m_s: 3.0,
            max_speed_down_m_s: 1.5,
            max_acc_xy_m_s2: 5.0,
            max_acc_up_m_s2: 4.0,
            max_acc_down_m_s2: 3.0,
            max_tilt_rad: 45f64.to_radians(),
            max_yaw_rate_rad_s: 45f64.to_radians(),
            attitude_tau_s: 0.08,
            drag_per_s: 0.35,
            max_thrust_to_weight: 2.0,
        }
    }
}

/// What the controller tracks; NaN components are not controlled (PX4's trajectory setpoint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// World position, m.
    pub position: Vector3<f64>,
    /// World velocity (feed-forward when a position is set), m/s.
    pub velocity: Vector3<f64>,
    /// World acceleration (feed-forward), m/s².
    pub acceleration: Vector3<f64>,
    /// Heading (ENU), rad.
    pub yaw_rad: f64,
    /// Heading rate, rad/s (used when `yaw_rad` is NaN).
    pub yaw_rate_rad_s: f64,
}

impl Target {
    /// Hold `position` with heading `yaw_rad`.
    pub fn hold(position: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            position,
            velocity: Vector3::repeat(f64::NAN),
            acceleration: Vector3::repeat(f64::NAN),
            yaw_rad,
            yaw_rate_rad_s: f64::NAN,
        }
    }
}

/// The physical state (truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// World position of the body origin, m.
    pub position: Vector3<f64>,
    /// World velocity, m/s.
    pub velocity: Vector3<f64>,
    /// `world_from_body`.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rate (FLU), rad/s.
    pub rate_body: Vector3<f64>,
    /// Collective specific thrust, m/s².
    pub thrust_m_s2: f64,
    /// Resting on the floor.
    pub on_ground: bool,
}

/// The estimate the controller uses (position, velocity, heading).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// World position, m.
    pub position: Vector3<f64>,
    /// World velocity, m/s.
    pub velocity: Vector3<f64>,
    /// `world_from_body`.
    pub attitude: UnitQuaternion<f64>,
}

/// A multirotor: state, controller memory and parameters.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Parameters.
    pub params: VehicleParams,
    /// Truth.
    pub state: State,
    vel_integral: Vector3<f64>,
    prev_vel_error: Vector3<f64>,
    yaw_sp_rad: f64,
    impact_m_s: f64,
}

impl Vehicle {
    /// A vehicle resting at `position` facing `yaw_rad`.
    pub fn new(params: VehicleParams, position: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            params,
            state: State {
                position,
                velocity: Vector3::zeros(),
                attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
                rate_body: Vector3::zeros(),
                thrust_m_s2: 0.0,
                on_ground: true,
            },
            vel_integral: Vector3::zeros(),
            prev_vel_error: Vector3::zeros(),
            yaw_sp_rad: yaw_rad,
            impact_m_s: 0.0,
        }
    }

    /// Speed at which the vehicle hit the floor during the last step (0 if it did not), m/s.
    pub fn impact_speed_m_s(&self) -> f64 {
        self.impact_m_s
    }

    /// Heading of the truth, rad (ENU).
    pub fn yaw_rad(&self) -> f64 {
        self.state.attitude.euler_angles().2
    }

    /// Advances by `dt_s`: with `target` (motors running, controller on `estimate`) or without
    /// (disarmed: no thrust). `wind` is the air velocity in the world frame.
    pub fn step(&mut self, dt_s: f64, target: Option<&Target>, estimate: &Estimate, wind_m_s: &Vector3<f64>) {
        let (thrust_dir, thrust, yaw_rate) = if let Some(t) = target {
            self.control(dt_s, t, estimate)
        } else {
            self.reset_controller();
            (self.state.attitude * Vector3::z(), 0.0, 0.0)
        };
        self.attitude_step(dt_s, &thrust_dir, yaw_rate);
        self.state.thrust_m_s2 = thrust;
        let s = &mut self.state;
        let air_velocity = s.velocity - wind_m_s;
        let acc = s.attitude * Vector3::new(0.0, 0.0, thrust)
            - Vector3::new(0.0, 0.0, GRAVITY_M_S2)
            - air_velocity * self.params.drag_per_s;
        s.velocity += acc * dt_s;
        s.position += s.velocity * dt_s;
        // The floor at z = 0 carries the vehicle: no sinking, no sliding.
        self.impact_m_s = 0.0;
        if s.position.z <= 0.0 {
            s.position.z = 0.0;
            if !s.on_ground {
                self.impact_m_s = s.velocity.norm();
            }
            if s.velocity.z < 0.0 {
                s.velocity = Vector3::zeros();
            }
            s.on_ground = thrust < GRAVITY_M_S2;
            if s.on_ground {
                s.velocity = Vector3::zeros();
                let yaw = s.attitude.euler_angles().2;
                s.attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            }
        } else {
            s.on_ground = false;
        }
    }

    fn reset_controller(&mut self) {
        self.vel_integral = Vector3::zeros();
        self.prev_vel_error = Vector3::zeros();
        self.yaw_sp_rad = self.yaw_rad();
    }

    /// PX4's position and velocity loops; returns the thrust direction (world), the collective thrust
    /// and the heading rate to fly.
    fn control(&mut self, dt_s: f64, t: &Target, est: &Estimate) -> (Vector3<f64>, f64, f64) {
        let p = &self.params;
        let mut vel_sp = Vector3::zeros();
        for i in 0..3 {
            let kp = if i < 2 { p.pos_xy_p } else { p.pos_z_p };
            let ff = if t.velocity[i].is_finite() { t.velocity[i] } else { 0.0 };
            vel_sp[i] = if t.position[i].is_finite() {
                ff + kp * (t.position[i] - est.position[i])
            } else if t.velocity[i].is_finite() {
                t.velocity[i]
            } else {
                // Acceleration-only axis: the velocity loop does not act.
                est.velocity[i]
            };
        }
        limit_xy(&mut vel_sp, p.max_speed_xy_m_s);
        vel_sp.z = vel_sp.z.clamp(-p.max_speed_down_m_s, p.max_speed_up_m_s);

        let err = vel_sp - est.velocity;
        let d_err = (err - self.prev_vel_error) / dt_s.max(1e-6);
        self.prev_vel_error = err;
        let mut acc_sp = Vector3::zeros();
        for i in 0..3 {
            let (kp, ki, kd) =
                if i < 2 { (p.vel_xy_p, p.vel_xy_i, p.vel_xy_d) } else { (p.vel_z_p, p.vel_z_i, 0.0) };
            let ff = if t.acceleration[i].is_finite() { t.acceleration[i] } else { 0.0 };
            acc_sp[i] = ff + kp * err[i] + ki * self.vel_integral[i] + kd * d_err[i];
        }
        limit_xy(&mut acc_sp, p.max_acc_xy_m_s2);
        acc_sp.z = acc_sp.z.clamp(-p.max_acc_down_m_s2, p.max_acc_up_m_s2);
        // Anti-windup: integrate only while the output is not saturated along that axis.
        for i in 0..3 {
            let ki = if i < 2 { p.vel_xy_i } else { p.vel_z_i };
            let next = self.vel_integral[i] + err[i] * dt_s;
            if (ki * next).abs() < 2.0 {
                self.vel_integral[i] = next;
            }
        }

        // Thrust direction from the acceleration plus gravity compensation, with the tilt limited.
        let mut f = acc_sp + Vector3::new(0.0, 0.0, GRAVITY_M_S2);
        f.z = f.z.max(0.1 * GRAVITY_M_S2);
        let horizontal = f.xy().norm();
        let max_horizontal = f.z * p.max_tilt_rad.tan();
        if horizontal > max_horizontal {
            let scale = max_horizontal / horizontal;
            f.x *= scale;
            f.y *= scale;
        }
        let dir = f.normalize();
        // Collective thrust so that the vertical component is what was asked for.
        let tilt_cos = (self.state.attitude * Vector3::z()).z.max(0.3);
        let thrust = (f.z / tilt_cos).min(p.max_thrust_to_weight * GRAVITY_M_S2);

        let yaw_rate = if t.yaw_rad.is_finite() {
            self.yaw_sp_rad = t.yaw_rad;
            (YAW_P * wrap_pi(t.yaw_rad - self.yaw_rad())).clamp(-p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s)
        } else if t.yaw_rate_rad_s.is_finite() {
            t.yaw_rate_rad_s.clamp(-p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s)
        } else {
            // Neither: hold the heading the vehicle had.
            (YAW_P * wrap_pi(self.yaw_sp_rad - self.yaw_rad()))
                .clamp(-p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s)
        };
        (dir, thrust, yaw_rate)
    }

    /// Turns the body z axis toward `thrust_dir` with a first-order lag and spins about it at
    /// `yaw_rate`.
    fn attitude_step(&mut self, dt_s: f64, thrust_dir: &Vector3<f64>, yaw_rate_rad_s: f64) {
        let s = &mut self.state;
        let z_now = s.attitude * Vector3::z();
        let alpha = (dt_s / self.params.attitude_tau_s).min(1.0);
        let tilt = UnitQuaternion::rotation_between(&z_now, thrust_dir)
            .map_or_else(UnitQuaternion::identity, |r| {
                UnitQuaternion::from_scaled_axis(r.scaled_axis() * alpha)
            });
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rate_rad_s * dt_s);
        let before = s.attitude;
        s.attitude = yaw * tilt * s.attitude;
        s.attitude.renormalize();
        // Body rate from the attitude change over the step.
        let delta = before.inverse() * s.attitude;
        s.rate_body = delta.scaled_axis() / dt_s.max(1e-6);
    }
}

fn limit_xy(v: &mut Vector3<f64>, max: f64) {
    let n = v.xy().norm();
    if n > max {
        v.x *= max / n;
        v.y *= max / n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth_estimate(v: &Vehicle) -> Estimate {
        Estimate { position: v.state.position, velocity: v.state.velocity, attitude: v.state.attitude }
    }

    fn fly(v: &mut Vehicle, target: &Target, seconds: f64) {
        let dt = 0.004;
        for _ in 0..(seconds / dt) as usize {
            let est = truth_estimate(v);
            v.step(dt, Some(target), &est, &Vector3::zeros());
        }
    }

    #[test]
    fn takes_off_and_holds_a_point() {
        let mut v = Vehicle::new(VehicleParams::default(), Vector3::zeros(), 0.0);
        let target = Target::hold(Vector3::new(1.0, -1.0, 1.5), 1.0);
        fly(&mut v, &target, 12.0);
        assert!((v.state.position - target.position).norm() < 0.05, "{:?}", v.state.position);
        assert!(v.state.velocity.norm() < 0.05);
        assert!(wrap_pi(v.yaw_rad() - 1.0).abs() < 0.02);
        assert!(!v.state.on_ground);
    }

    #[test]
    fn speed_and_tilt_stay_within_limits() {
        let mut v = Vehicle::new(VehicleParams::default(), Vector3::new(0.0, 0.0, 2.0), 0.0);
        v.state.on_ground = false;
        let target = Target::hold(Vector3::new(1000.0, 0.0, 2.0), 0.0);
        let dt = 0.004;
        let max_tilt = v.params.max_tilt_rad;
        for _ in 0..5000 {
            let est = truth_estimate(&v);
            v.step(dt, Some(&target), &est, &Vector3::zeros());
            let tilt = (v.state.attitude * Vector3::z()).z.acos();
            assert!(tilt <= max_tilt + 0.02, "tilt {tilt}");
            assert!(v.state.velocity.xy().norm() <= v.params.max_speed_xy_m_s + 0.5);
        }
        assert!(v.state.velocity.x > 8.0, "cruising: {:?}", v.state.velocity);
    }

    #[test]
    fn disarmed_vehicle_falls_and_rests_on_the_floor() {
        let mut v = Vehicle::new(VehicleParams::default(), Vector3::new(0.0, 0.0, 1.0), 0.0);
        let est = truth_estimate(&v);
        for _ in 0..1000 {
            v.step(0.004, None, &est, &Vector3::zeros());
        }
        assert_eq!(v.state.position.z, 0.0);
        assert!(v.state.on_ground);
        assert_eq!(v.state.velocity, Vector3::zeros());
    }

    #[test]
    fn wind_is_rejected_by_the_integrator() {
        let mut v = Vehicle::new(VehicleParams::default(), Vector3::new(0.0, 0.0, 1.5), 0.0);
        let target = Target::hold(Vector3::new(0.0, 0.0, 1.5), 0.0);
        let wind = Vector3::new(3.0, 0.0, 0.0);
        let dt = 0.004;
        for _ in 0..(30.0 / dt) as usize {
            let est = truth_estimate(&v);
            v.step(dt, Some(&target), &est, &wind);
        }
        assert!((v.state.position - target.position).norm() < 0.1, "{:?}", v.state.position);
    }
}
