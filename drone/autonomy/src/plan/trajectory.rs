//! Trajectories through a path: a quintic polynomial per axis between consecutive waypoints with
//! position, velocity and acceleration imposed at both ends (eq. 1 of the paper), and the heading
//! either along the direction of travel (a quintic too, unwrapped) or locked on a point (a marker
//! under inspection). Segment durations follow from the speed, acceleration, yaw-rate and
//! yaw-acceleration limits: the shortest time at which the sampled segment respects them all.
//!
//! Along the path the heading is the paper's: aligned with the direction of travel, so the depth
//! camera looks where the drone goes. A turn sharper than [`BLEND_MAX_RAD`] at a waypoint (half of
//! it at the start, where the drone is at rest) is flown turn-then-go: the drone stops, turns on
//! the spot, and goes; a gentler one is blended into the curve through the waypoint. Once the
//! drone moves, the heading is the direction of its horizontal velocity itself
//! (`Segment::yaw_along`), within the yaw limits the segment is timed for.

use std::f64::consts::PI;

use nalgebra::{Point3, Vector3};

/// Limits a trajectory respects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Speed, m/s (the paper's real flight cruises at 0.3).
    pub speed_m_s: f64,
    /// Acceleration, m/s^2.
    pub accel_m_s2: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
    /// Yaw acceleration, rad/s^2.
    pub yaw_accel_rad_s2: f64,
}

impl Default for Limits {
    fn default() -> Self {
        // Yaw within PX4's auto-mode limits (MPC_YAWRAUTO_MAX 45 deg/s, MPC_YAWRAUTO_ACC
        // 60 deg/s^2), so the autopilot never clips the heading it is sent.
        Self { speed_m_s: 0.5, accel_m_s2: 0.5, yaw_rate_rad_s: 0.6, yaw_accel_rad_s2: 1.0 }
    }
}

impl Limits {
    /// The default limits cruising at `cruise_m_s` (kept within 0.05-5 m/s).
    pub fn cruising(cruise_m_s: f64) -> Self {
        Self { speed_m_s: cruise_m_s.clamp(0.05, 5.0), ..Self::default() }
    }
}

/// Rounds of slowing waypoints to their segments' pace; the last stops those that still do not
/// fit.
const SLOWING_ROUNDS: usize = 4;

/// The sharpest turn along the path blended into a curve, rad (30 deg: the heading then stays
/// within 15 deg of the direction of travel); sharper ones are flown turn-then-go.
pub const BLEND_MAX_RAD: f64 = std::f64::consts::FRAC_PI_6;

/// A segment shorter than this horizontally has no heading of its own (a climb or a descent keeps
/// the heading it has), m.
const HEADING_MIN_M: f64 = 0.05;

/// Along the path, from this horizontal speed on the heading is the direction of travel itself;
/// slower, it blends in from the planned yaw (which a turn on the spot follows), m/s.
const ALONG_FULL_M_S: f64 = 0.15;

/// Samples a segment is checked against its limits at.
const LIMIT_STEPS: u32 = 80;

/// A point the trajectory passes: where, how fast, facing where.
#[derive(Debug, Clone, Copy)]
struct Knot {
    at: Point3<f64>,
    velocity: Vector3<f64>,
    yaw_rad: f64,
}

/// Where the heading points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Heading {
    /// Along the direction of travel: turn-then-go where the turn is sharper than
    /// [`BLEND_MAX_RAD`], blended where it is not.
    AlongPath,
    /// Towards a point (the camera locked on a marker).
    LockedOn(Point3<f64>),
    /// Fixed.
    Fixed(f64),
}

/// `p(t) = sum c_k t^k`, k = 0..=5, on `[0, duration]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    /// Coefficients, lowest power first.
    pub c: [f64; 6],
}

impl Quintic {
    /// The quintic with position, velocity, acceleration `(p, v, a)` at 0 and at `t`.
    pub fn new(start: [f64; 3], end: [f64; 3], t: f64) -> Self {
        let [p0, v0, a0] = start;
        let [p1, v1, a1] = end;
        let (t2, t3, t4, t5) = (t * t, t * t * t, t.powi(4), t.powi(5));
        let c3 = (20.0 * (p1 - p0) - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t3);
        let c4 = (30.0 * (p0 - p1) + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2) / (2.0 * t4);
        let c5 = (12.0 * (p1 - p0) - (6.0 * v1 + 6.0 * v0) * t - (a0 - a1) * t2) / (2.0 * t5);
        Self { c: [p0, v0, a0 / 2.0, c3, c4, c5] }
    }

    /// Position, velocity and acceleration at `t`.
    pub fn eval(&self, t: f64) -> [f64; 3] {
        let c = &self.c;
        let p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        let v = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5])));
        let a = 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]));
        [p, v, a]
    }
}

/// One segment: x, y, z and yaw quintics over `duration_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Per axis.
    pub axes: [Quintic; 3],
    /// Yaw (unwrapped), rad.
    pub yaw: Quintic,
    /// Length in time, s.
    pub duration_s: f64,
}

impl Segment {
    /// The heading along the direction of travel at `u`: the planned yaw where the drone is slow
    /// (a turn on the spot), the direction of its horizontal velocity once it moves at
    /// [`ALONG_FULL_M_S`] (so a curve through a blended waypoint is faced exactly), and a smooth
    /// blend in between.
    fn yaw_along(&self, u: f64) -> f64 {
        let planned = self.yaw.eval(u)[0];
        let (vx, vy) = (self.axes[0].eval(u)[1], self.axes[1].eval(u)[1]);
        let speed = vx.hypot(vy);
        if speed < 1e-9 {
            return planned;
        }
        let s = (speed / ALONG_FULL_M_S).min(1.0);
        let w = s * s * (3.0 - 2.0 * s);
        planned + w * (unwrap_near(vy.atan2(vx), planned) - planned)
    }

    /// The rate of [`Self::yaw_along`] at `u`, by a central difference within the segment.
    fn yaw_along_rate(&self, u: f64) -> f64 {
        let (a, b) = ((u - 1e-4).max(0.0), (u + 1e-4).min(self.duration_s));
        if b <= a { 0.0 } else { (self.yaw_along(b) - self.yaw_along(a)) / (b - a) }
    }

    /// The heading flown at `u` and its rate, rad and rad/s: the planned yaw for a fixed
    /// heading, [`Self::yaw_along`] along the path, and exactly towards the target when locked on
    /// (through the segment, not only at its ends).
    fn heading_at(&self, u: f64, heading: Heading) -> (f64, f64) {
        let [yaw, yaw_rate, _] = self.yaw.eval(u);
        match heading {
            Heading::Fixed(_) => (yaw, yaw_rate),
            Heading::AlongPath => (self.yaw_along(u), self.yaw_along_rate(u)),
            Heading::LockedOn(target) => {
                let e: [[f64; 3]; 2] = std::array::from_fn(|k| self.axes[k].eval(u));
                let (dx, dy) = (target.x - e[0][0], target.y - e[1][0]);
                let r2 = dx * dx + dy * dy;
                if r2 <= 1e-9 {
                    return (yaw, 0.0);
                }
                (unwrap_near(dy.atan2(dx), yaw), (dy * e[0][1] - dx * e[1][1]) / r2)
            }
        }
    }
}

/// A sampled setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Position, m.
    pub position: Point3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Acceleration, m/s^2.
    pub acceleration: Vector3<f64>,
    /// Yaw, rad (unwrapped: continuous over the whole trajectory).
    pub yaw_rad: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
}

/// A whole trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Consecutive segments.
    pub segments: Vec<Segment>,
    heading: Heading,
}

/// The angle equal to `a` modulo 2 pi nearest to `reference`.
pub fn unwrap_near(a: f64, reference: f64) -> f64 {
    a + ((reference - a) / (2.0 * PI)).round() * 2.0 * PI
}

fn heading_of(v: &Vector3<f64>) -> Option<f64> {
    (v.x.hypot(v.y) > 1e-6).then(|| v.y.atan2(v.x))
}

/// Velocity at an interior waypoint: along the mean direction of its two segments, slower the sharper
/// the turn (zero for a reversal), never faster than the shorter segment allows to brake in.
fn waypoint_velocity(
    prev: &Point3<f64>,
    at: &Point3<f64>,
    next: &Point3<f64>,
    limits: &Limits,
) -> Vector3<f64> {
    let (a, b) = (at - prev, next - at);
    let (la, lb) = (a.norm(), b.norm());
    if la < 1e-9 || lb < 1e-9 {
        return Vector3::zeros();
    }
    let (ua, ub) = (a / la, b / lb);
    let cos = ua.dot(&ub);
    let dir = (ua + ub).try_normalize(1e-9).unwrap_or_else(Vector3::zeros);
    let brake = (limits.accel_m_s2 * la.min(lb)).sqrt();
    dir * limits.speed_m_s.min(brake) * f64::midpoint(1.0, cos).powi(2)
}

impl Trajectory {
    /// A trajectory through `path` from rest to rest within `limits`, heading `heading`, starting at
    /// `start_yaw_rad`.
    pub fn through(path: &[Point3<f64>], limits: &Limits, heading: Heading, start_yaw_rad: f64) -> Self {
        Self::through_with(path, limits, heading, start_yaw_rad, false)
    }

    /// The same, at rest at every waypoint: each segment then lies on the straight line between
    /// its waypoints, as free as the path, where the curve through them may bulge past a corner.
    pub fn stopping_at_waypoints(
        path: &[Point3<f64>],
        limits: &Limits,
        heading: Heading,
        start_yaw_rad: f64,
    ) -> Self {
        Self::through_with(path, limits, heading, start_yaw_rad, true)
    }

    fn through_with(
        path: &[Point3<f64>],
        limits: &Limits,
        heading: Heading,
        start_yaw_rad: f64,
        stop_at_waypoints: bool,
    ) -> Self {
        let n = path.len();
        if n < 2 {
            return Self { segments: Vec::new(), heading };
        }
        let velocity = |i: usize| {
            if stop_at_waypoints || i == 0 || i == n - 1 {
                Vector3::zeros()
            } else {
                waypoint_velocity(&path[i - 1], &path[i], &path[i + 1], limits)
            }
        };
        let mut knots = match heading {
            Heading::AlongPath => Self::along_path(path, start_yaw_rad, velocity),
            Heading::LockedOn(_) | Heading::Fixed(_) => {
                let mut yaw = start_yaw_rad;
                (0..n)
                    .map(|i| {
                        // The first knot is where the drone faces now; the others face the target.
                        let target = match heading {
                            _ if i == 0 => yaw,
                            Heading::LockedOn(target) => heading_of(&(target - path[i])).unwrap_or(yaw),
                            Heading::Fixed(y) => y,
                            Heading::AlongPath => yaw,
                        };
                        yaw = unwrap_near(target, yaw);
                        Knot { at: path[i], velocity: velocity(i), yaw_rad: yaw }
                    })
                    .collect()
            }
        };
        let build = |knots: &[Knot]| -> Vec<Segment> {
            knots.windows(2).map(|w| Self::segment(&w[0], &w[1], limits, heading)).collect()
        };
        let mut segments = build(&knots);
        // A segment lengthened beyond its distance's pace (a turn on the spot timed by the yaw
        // rate) cannot end at the speed its waypoint was given without first running backwards:
        // 5 cm in 5 s ending at 0.2 m/s swings 0.2 m the wrong way. Slow each waypoint to the mean
        // speed of its slower segment (a quintic from or to that speed stays on its segment), and
        // stop at the waypoints that still do not fit.
        let m = knots.len();
        for round in 0..SLOWING_ROUNDS {
            let mut slowed = false;
            let pace = |k: usize| (knots[k + 1].at - knots[k].at).norm() / segments[k].duration_s.max(1e-9);
            let caps: Vec<f64> = (1..m - 1).map(|i| pace(i - 1).min(pace(i))).collect();
            for (knot, cap) in knots[1..m - 1].iter_mut().zip(caps) {
                let speed = knot.velocity.norm();
                if speed > cap * 1.001 {
                    knot.velocity *= if round + 1 == SLOWING_ROUNDS { 0.0 } else { cap / speed };
                    slowed = true;
                }
            }
            if !slowed {
                break;
            }
            segments = build(&knots);
        }
        Self { segments, heading }
    }

    /// The knots of a path flown facing the direction of travel, from `start_yaw_rad`: at a turn
    /// sharper than [`BLEND_MAX_RAD`] the drone stops and turns on the spot (two knots at the
    /// waypoint), at a gentler one it keeps `velocity(i)` facing the bisector.
    fn along_path(
        path: &[Point3<f64>],
        start_yaw_rad: f64,
        velocity: impl Fn(usize) -> Vector3<f64>,
    ) -> Vec<Knot> {
        let n = path.len();
        let rest = |at: Point3<f64>, yaw_rad: f64| Knot { at, velocity: Vector3::zeros(), yaw_rad };
        let mut knots = vec![rest(path[0], start_yaw_rad)];
        let mut facing = start_yaw_rad;
        for k in 0..n - 1 {
            let d = path[k + 1] - path[k];
            // Segment k's heading: its direction, or (a climb) the heading the drone has.
            let along =
                if d.x.hypot(d.y) >= HEADING_MIN_M { unwrap_near(d.y.atan2(d.x), facing) } else { facing };
            let sharp = (along - facing).abs() > BLEND_MAX_RAD;
            if k == 0 {
                // At rest, a turn on the spot costs only its own time: the first segment then
                // starts facing no more than half a blended turn off its direction.
                if (along - facing).abs() > BLEND_MAX_RAD / 2.0 {
                    knots.push(rest(path[0], along));
                }
            } else if sharp {
                knots.push(rest(path[k], facing));
                knots.push(rest(path[k], along));
            } else {
                knots.push(Knot {
                    at: path[k],
                    velocity: velocity(k),
                    yaw_rad: f64::midpoint(facing, along),
                });
            }
            facing = along;
        }
        knots.push(rest(path[n - 1], facing));
        knots
    }

    /// The segment from `a` to `b` within `limits`, the yaw limits applying to the heading
    /// flown ([`Segment::heading_at`]), not only to the planned yaw.
    fn segment(a: &Knot, b: &Knot, limits: &Limits, heading: Heading) -> Segment {
        let d = (b.at - a.at).norm();
        let turn = (b.yaw_rad - a.yaw_rad).abs();
        // A rest-to-rest quintic peaks at 15/8 of the mean rate and 10/sqrt(3) of the change over
        // T^2 in acceleration: start there, then lengthen until the sampled segment respects every
        // limit.
        let mut t = (1.875 * d / limits.speed_m_s)
            .max((5.774 * d / limits.accel_m_s2).sqrt())
            .max(1.875 * turn / limits.yaw_rate_rad_s)
            .max((5.774 * turn / limits.yaw_accel_rad_s2).sqrt())
            .max(0.05);
        let build = |t: f64| Segment {
            axes: std::array::from_fn(|k| {
                Quintic::new([a.at[k], a.velocity[k], 0.0], [b.at[k], b.velocity[k], 0.0], t)
            }),
            yaw: Quintic::new([a.yaw_rad, 0.0, 0.0], [b.yaw_rad, 0.0, 0.0], t),
            duration_s: t,
        };
        for _ in 0..60 {
            let s = build(t);
            let dt = t / f64::from(LIMIT_STEPS);
            let yaw_rate = |u: f64| s.heading_at(u, heading).1;
            let within = (0..=LIMIT_STEPS).all(|k| {
                let u = dt * f64::from(k);
                let v = Vector3::from(std::array::from_fn(|i| s.axes[i].eval(u)[1]));
                let acc = Vector3::from(std::array::from_fn(|i| s.axes[i].eval(u)[2]));
                let yaw_accel = match heading {
                    Heading::Fixed(_) => s.yaw.eval(u)[2],
                    _ => (yaw_rate((u + dt / 2.0).min(t)) - yaw_rate((u - dt / 2.0).max(0.0))) / dt,
                };
                v.norm() <= limits.speed_m_s * 1.001
                    && acc.norm() <= limits.accel_m_s2 * 1.001
                    && yaw_rate(u).abs() <= limits.yaw_rate_rad_s * 0.99
                    && yaw_accel.abs() <= limits.yaw_accel_rad_s2 * 0.99
            });
            if within {
                return s;
            }
            t *= 1.1;
        }
        build(t)
    }

    /// A trajectory from its segments (as a plan reply carries them).
    pub fn from_segments(segments: Vec<Segment>, heading: Heading) -> Self {
        Self { segments, heading }
    }

    /// The segments.
    pub fn heading(&self) -> Heading {
        self.heading
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.segments.iter().map(|s| s.duration_s).sum()
    }

    /// The setpoint at `t` (clamped to the trajectory).
    pub fn sample(&self, t: f64) -> Option<Sample> {
        let mut rest = t.max(0.0);
        let last = self.segments.len().checked_sub(1)?;
        for (i, s) in self.segments.iter().enumerate() {
            if rest <= s.duration_s || i == last {
                let u = rest.min(s.duration_s);
                let e: [[f64; 3]; 3] = std::array::from_fn(|k| s.axes[k].eval(u));
                let position = Point3::new(e[0][0], e[1][0], e[2][0]);
                let velocity = Vector3::new(e[0][1], e[1][1], e[2][1]);
                let acceleration = Vector3::new(e[0][2], e[1][2], e[2][2]);
                let (yaw_rad, yaw_rate_rad_s) = s.heading_at(u, self.heading);
                return Some(Sample { position, velocity, acceleration, yaw_rad, yaw_rate_rad_s });
            }
            rest -= s.duration_s;
        }
        None
    }
}
