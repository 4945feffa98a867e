//! The vehicle's own estimate, as a VIO-fed EKF produces it: the truth plus white noise plus a slow
//! drift (a random walk in position and heading), with a reset counter that increments on every jump.
//! The faults of the paper live here too: a frozen estimate (the RealSense odometry freezes) and a
//! sudden jump (a relocalisation).

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use uav_protocol::StampNs;

use crate::vehicle::{Estimate, State};

/// Noise and drift magnitudes.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorParams {
    /// Position white noise, standard deviation, m.
    pub position_noise_m: f64,
    /// Velocity white noise, standard deviation, m/s.
    pub velocity_noise_m_s: f64,
    /// Position random walk, m per sqrt(s).
    pub drift_m_per_sqrt_s: f64,
    /// Heading random walk, rad per sqrt(s).
    pub yaw_drift_rad_per_sqrt_s: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            position_noise_m: 0.005,
            velocity_noise_m_s: 0.01,
            drift_m_per_sqrt_s: 0.002,
            yaw_drift_rad_per_sqrt_s: 0.0005,
        }
    }
}

/// The estimator's state.
#[derive(Debug, Clone)]
pub struct Estimator {
    params: EstimatorParams,
    rng: ChaCha8Rng,
    drift_m: Vector3<f64>,
    yaw_drift_rad: f64,
    frozen_until_ns: Option<StampNs>,
    latest: Estimate,
    latest_stamp_ns: StampNs,
    control: Estimate,
    dead_reckoning_m: Vector3<f64>,
    dead_reckoning_m_s: Vector3<f64>,
    /// Incremented on every jump.
    pub reset_counter: u8,
}

impl Estimator {
    /// An estimator starting at the truth `state`.
    pub fn new(params: EstimatorParams, rng: ChaCha8Rng, state: &State) -> Self {
        Self {
            params,
            rng,
            drift_m: Vector3::zeros(),
            yaw_drift_rad: 0.0,
            frozen_until_ns: None,
            latest: Estimate { position: state.position, velocity: state.velocity, attitude: state.attitude },
            latest_stamp_ns: 0,
            control: Estimate {
                position: state.position,
                velocity: state.velocity,
                attitude: state.attitude,
            },
            dead_reckoning_m: Vector3::zeros(),
            dead_reckoning_m_s: Vector3::zeros(),
            reset_counter: 0,
        }
    }

    /// Updates from the truth after a step of `dt_s` ending at `now_ns`. Returns false while frozen:
    /// no new estimate is published (the streams that send on update fall silent), while the
    /// autopilot's own control keeps flying on inertial dead reckoning, whose error grows (a velocity
    /// random walk integrated into position) until the vision input returns.
    pub fn update(&mut self, now_ns: StampNs, dt_s: f64, truth: &State) -> bool {
        let sqrt_dt = dt_s.sqrt();
        for i in 0..3 {
            self.drift_m[i] += gauss(&mut self.rng) * self.params.drift_m_per_sqrt_s * sqrt_dt;
        }
        self.yaw_drift_rad += gauss(&mut self.rng) * self.params.yaw_drift_rad_per_sqrt_s * sqrt_dt;
        let frozen = self.frozen_until_ns.is_some_and(|t| now_ns < t);
        if frozen {
            for i in 0..3 {
                self.dead_reckoning_m_s[i] += gauss(&mut self.rng) * DEAD_RECKONING_M_S_PER_SQRT_S * sqrt_dt;
            }
            self.dead_reckoning_m += self.dead_reckoning_m_s * dt_s;
        } else {
            self.frozen_until_ns = None;
            // Vision is back: the EKF snaps back onto it.
            self.dead_reckoning_m = Vector3::zeros();
            self.dead_reckoning_m_s = Vector3::zeros();
        }
        let noise = Vector3::from_fn(|_, _| gauss(&mut self.rng) * self.params.position_noise_m);
        let vel_noise = Vector3::from_fn(|_, _| gauss(&mut self.rng) * self.params.velocity_noise_m_s);
        let yaw_error = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw_drift_rad);
        self.control = Estimate {
            position: truth.position + self.drift_m + self.dead_reckoning_m + noise,
            velocity: truth.velocity + self.dead_reckoning_m_s + vel_noise,
            attitude: yaw_error * truth.attitude,
        };
        if frozen {
            return false;
        }
        self.latest = self.control;
        self.latest_stamp_ns = now_ns;
        true
    }

    /// Fuses an external vision position (an EKF fed by VIO): the estimate is pulled towards it
    /// with a 0.2 s time constant, so the autopilot follows the external estimate, errors and all.
    pub fn fuse_external(&mut self, position_m: &Vector3<f64>, truth: &State, dt_s: f64) {
        let gain = (dt_s / EXTERNAL_TAU_S).min(1.0);
        self.drift_m += (position_m - (truth.position + self.drift_m)) * gain;
    }

    /// What the autopilot's controller flies on (always current, dead-reckoned while frozen).
    pub fn control(&self) -> &Estimate {
        &self.control
    }

    /// The latest estimate and the time it was taken.
    pub fn latest(&self) -> (Estimate, StampNs) {
        (self.latest, self.latest_stamp_ns)
    }

    /// Position error of the estimate (estimate minus truth drift part), m.
    pub fn drift_m(&self) -> Vector3<f64> {
        self.drift_m
    }

    /// Freezes the estimate until `until_ns`.
    pub fn freeze(&mut self, until_ns: StampNs) {
        self.frozen_until_ns = Some(until_ns);
    }

    /// Jumps the estimate by `offset_m` (a relocalisation) and counts the reset.
    pub fn jump(&mut self, offset_m: Vector3<f64>) {
        self.drift_m += offset_m;
        self.reset_counter = self.reset_counter.wrapping_add(1);
    }
}

/// Time constant of external-vision fusion, s.
const EXTERNAL_TAU_S: f64 = 0.2;

/// Growth of the inertial velocity error while vision is frozen, m/s per sqrt(s).
const DEAD_RECKONING_M_S_PER_SQRT_S: f64 = 0.02;

/// A standard normal sample (Box-Muller), so the only randomness dependency is the seeded RNG.
pub fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn at_rest() -> State {
        State {
            position: Vector3::new(1.0, 2.0, 1.5),
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            rate_body: Vector3::zeros(),
            thrust_m_s2: 9.8,
            on_ground: false,
        }
    }

    #[test]
    fn drift_grows_like_a_random_walk_and_is_seeded() {
        let truth = at_rest();
        let run = |seed| {
            let mut e = Estimator::new(EstimatorParams::default(), ChaCha8Rng::seed_from_u64(seed), &truth);
            for k in 0..25_000u64 {
                e.update(k * 4_000_000, 0.004, &truth);
            }
            e.drift_m()
        };
        assert_eq!(run(7), run(7), "same seed, same drift");
        assert_ne!(run(7), run(8));
        // 100 s at 2 mm/sqrt(s): about 2 cm per axis; never metres.
        let d = run(7).norm();
        assert!(d > 1e-4 && d < 0.2, "drift {d}");
    }

    #[test]
    fn external_vision_pulls_the_estimate() {
        let truth = at_rest();
        let mut e = Estimator::new(EstimatorParams::default(), ChaCha8Rng::seed_from_u64(3), &truth);
        let external = truth.position + Vector3::new(0.3, 0.0, 0.0);
        for k in 0..500u64 {
            e.fuse_external(&external, &truth, 0.004);
            e.update(k * 4_000_000, 0.004, &truth);
        }
        assert!((e.latest().0.position - external).norm() < 0.03, "{:?}", e.latest().0.position);
    }

    #[test]
    fn freeze_holds_the_estimate_and_jump_counts_a_reset() {
        let mut truth = at_rest();
        let mut e = Estimator::new(EstimatorParams::default(), ChaCha8Rng::seed_from_u64(1), &truth);
        assert!(e.update(1_000, 0.004, &truth));
        e.freeze(2_000_000_000);
        truth.position.x += 1.0;
        assert!(!e.update(1_000_000_000, 0.004, &truth));
        assert_eq!(e.latest().1, 1_000);
        assert!(e.update(2_000_000_000, 0.004, &truth));
        assert!((e.latest().0.position.x - 2.0).abs() < 0.1);
        e.jump(Vector3::new(0.5, 0.0, 0.0));
        assert_eq!(e.reset_counter, 1);
        e.update(2_004_000_000, 0.004, &truth);
        assert!((e.latest().0.position.x - 2.5).abs() < 0.1);
    }
}
