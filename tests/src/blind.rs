//! Did the drone fly into space its map had not seen? Judged from outside the navigator, from the
//! streams a recorder sees: the map deltas the mapping node publishes and the setpoints the
//! navigator sends. A voxel counts as seen from the first delta that gives it a state (free or
//! occupied). A moving setpoint's voxel must have been seen by the time the drone, in the same
//! motion, first came within its stopping distance (braking at the trajectory's acceleration
//! limit) plus a voxel of it; space within 0.15 m of where the drone set off is exempt (it was
//! in it: the navigator's `BODY_M`). The same holds for the leading half of the drone's sphere
//! (the navigator's `leading_edge`), less what the sphere held where the drone set off.

use std::collections::{HashMap, VecDeque};

use nalgebra::Point3;
use tokio::sync::watch;
use uav_autonomy::map::{Grid, VoxelKey};
// The rule's own figures (the drone's body, a voxel beyond the stopping distance); the judging is
// this module's.
use uav_drone::nodes::seen_ahead::{BODY_M, SEEN_BEYOND_M, leading_edge, stopping_distance_m};
use uav_protocol::msg::{MapDelta, Setpoint, VoxelState};
use uav_protocol::{Bus, Id, keys};

/// A setpoint slower than this is at rest, m/s.
const REST_M_S: f64 = 0.05;
/// Moving setpoints kept to look back on (30 Hz: 20 s).
const KEPT: usize = 600;
/// Blind voxels listed.
const LISTED: usize = 10;

/// What the watcher found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BlindReport {
    /// Moving setpoints checked.
    pub moving: u64,
    /// Distinct voxels flown into unseen.
    pub voxels: u32,
    /// The first of them: when (s) and where (voxel centre, m).
    pub first: Vec<(f64, [f64; 3])>,
}

/// Subscribes now and returns the watching task (aborted at the run's end) and its report so far.
pub async fn start(
    bus: &Bus,
    id: &Id,
    accel_m_s2: f64,
    radius_m: f64,
) -> anyhow::Result<(tokio::task::JoinHandle<()>, watch::Receiver<BlindReport>)> {
    let deltas = bus.subscriber::<MapDelta>(&keys::map_delta(id)).await?;
    let setpoints = bus.subscriber::<Setpoint>(&keys::setpoint(id)).await?;
    let (tx, rx) = watch::channel(BlindReport::default());
    let task = tokio::spawn(async move {
        let mut w = Watcher::new(accel_m_s2, radius_m);
        loop {
            tokio::select! {
                biased;
                d = deltas.recv_valid() => match d {
                    Ok(d) => w.delta(&d.msg),
                    Err(e) => {
                        eprintln!("blind: map deltas: {e}");
                        break;
                    }
                },
                s = setpoints.recv_valid() => match s {
                    Ok(s) => {
                        w.setpoint(&s.msg);
                        tx.send_replace(w.report.clone());
                    }
                    Err(e) => {
                        eprintln!("blind: setpoints: {e}");
                        break;
                    }
                },
            }
        }
    });
    Ok((task, rx))
}

/// The watcher's state.
struct Watcher {
    accel_m_s2: f64,
    /// The drone's sphere, m.
    radius_m: f64,
    grid: Option<Grid>,
    /// When each voxel was first seen, ns (the newest setpoint's stamp when its delta came).
    seen_ns: HashMap<VoxelKey, u64>,
    now_ns: u64,
    /// Moving setpoints since the last rest: stamp, position, speed.
    motion: VecDeque<(u64, Point3<f64>, f64)>,
    /// Where the drone last stood.
    rest: Option<Point3<f64>>,
    blind: std::collections::HashSet<VoxelKey>,
    report: BlindReport,
}

impl Watcher {
    fn new(accel_m_s2: f64, radius_m: f64) -> Self {
        Self {
            accel_m_s2,
            radius_m,
            grid: None,
            seen_ns: HashMap::new(),
            now_ns: 0,
            motion: VecDeque::new(),
            rest: None,
            blind: std::collections::HashSet::new(),
            report: BlindReport::default(),
        }
    }

    fn delta(&mut self, d: &MapDelta) {
        if self.grid.is_none() && d.resolution_m > 0.0 {
            self.grid = Some(Grid::new(d.resolution_m));
        }
        for (k, s) in d.keys.chunks_exact(3).zip(&d.states) {
            if *s != VoxelState::Unknown {
                self.seen_ns.entry([k[0], k[1], k[2]]).or_insert(self.now_ns);
            }
        }
    }

    /// Takes in a setpoint; true if it was flown into unseen space.
    fn setpoint(&mut self, s: &Setpoint) -> bool {
        self.now_ns = self.now_ns.max(s.header.stamp.as_ns());
        if self.grid.is_none() {
            return false;
        }
        let p = Point3::new(s.position.x, s.position.y, s.position.z);
        let v = nalgebra::Vector3::new(s.velocity.x, s.velocity.y, s.velocity.z);
        let speed = v.norm();
        if !speed.is_finite() || speed <= REST_M_S {
            self.motion.clear();
            self.rest = Some(p);
            return false;
        }
        self.report.moving += 1;
        let mut blind = self.judge(&p, 0.0, BODY_M);
        for q in leading_edge(&p, &v, self.radius_m) {
            blind |= self.judge(&q, self.radius_m, self.radius_m);
        }
        if self.motion.len() >= KEPT {
            self.motion.pop_front();
        }
        self.motion.push_back((self.now_ns, p, speed));
        blind
    }

    /// Judges point `q` of the drone's body `offset_m` from its centre, exempt within `exempt_m`
    /// of where the drone set off: true if its voxel was not seen in time (counted once).
    fn judge(&mut self, q: &Point3<f64>, offset_m: f64, exempt_m: f64) -> bool {
        let Some(grid) = self.grid else { return false };
        let Some(key) = grid.key_f64(q) else { return false };
        // Back through this motion while the drone was within reach of `q`: the earliest time.
        let mut entered_ns = self.now_ns;
        for &(t, c, v) in self.motion.iter().rev() {
            if (c - q).norm() - offset_m > stopping_distance_m(v, self.accel_m_s2) + SEEN_BEYOND_M {
                break;
            }
            entered_ns = t;
        }
        let seen_in_time = self.seen_ns.get(&key).is_some_and(|&t| t <= entered_ns);
        let stood_in = self.rest.is_some_and(|r| (r - q).norm() <= exempt_m);
        if seen_in_time || stood_in || !self.blind.insert(key) {
            return false;
        }
        self.report.voxels += 1;
        if self.report.first.len() < LISTED {
            let c = grid.centre(&key);
            self.report.first.push((entered_ns as f64 * 1e-9, [c.x, c.y, c.z]));
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_protocol::msg::{Header, Point, Vector3};

    fn setpoint(t_s: f64, x: f64, vx: f64) -> Setpoint {
        Setpoint {
            header: Header::new((t_s * 1e9) as u64, "world"),
            position: Point { x, y: 0.05, z: 1.55 },
            velocity: Vector3 { x: vx, y: 0.0, z: 0.0 },
            ..Setpoint::default()
        }
    }

    /// The voxels from x = 0 to `to_m` (at y 0.05, z 1.55) seen free.
    fn seen_to(to_m: f64) -> MapDelta {
        let grid = Grid::new(0.1);
        let keys: Vec<VoxelKey> = (0..=(to_m / 0.1) as i32)
            .filter_map(|i| grid.key_f64(&Point3::new(0.05 + 0.1 * f64::from(i), 0.05, 1.55)))
            .collect();
        MapDelta {
            resolution_m: 0.1,
            states: vec![VoxelState::Free; keys.len()],
            keys: keys.into_iter().flatten().collect(),
            ..MapDelta::default()
        }
    }

    #[test]
    fn flying_on_into_space_seen_only_once_near_counts_and_seen_ahead_does_not() {
        let mut w = Watcher::new(0.5, 0.0);
        w.setpoint(&setpoint(0.0, 0.0, 0.0));
        w.delta(&seen_to(1.0));
        // Cruising at 0.5 m/s through the seen metre: nothing blind.
        let blind: Vec<bool> =
            (1..=20).map(|k| w.setpoint(&setpoint(0.1 * f64::from(k), 0.05 * f64::from(k), 0.5))).collect();
        assert!(blind.iter().all(|b| !b), "{blind:?}");
        assert_eq!(w.report.moving, 20);
        // On past it, the map seeing each voxel only as the drone is already upon it.
        for k in 21..=40 {
            let x = 0.05 * f64::from(k);
            w.delta(&seen_to(x));
            w.setpoint(&setpoint(0.1 * f64::from(k), x, 0.5));
        }
        assert!(w.report.voxels >= 5, "{:?}", w.report);
        assert!(w.report.first[0].1[0] > 1.0, "{:?}", w.report.first);
    }

    #[test]
    fn the_body_sweeping_unseen_space_beside_a_seen_centre_line_counts() {
        let mut w = Watcher::new(0.5, 0.3);
        w.setpoint(&setpoint(0.0, 0.0, 0.0));
        w.delta(&seen_to(2.0));
        for k in 1..=20 {
            w.setpoint(&setpoint(0.1 * f64::from(k), 0.05 * f64::from(k), 0.5));
        }
        assert!(w.report.voxels > 0, "{:?}", w.report);
        assert!(w.report.first.iter().all(|(_, c)| (c[1] - 0.05).abs() > 0.05), "{:?}", w.report.first);
    }
}
