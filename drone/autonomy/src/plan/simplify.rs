//! Path simplification under the planner's termination condition, as OMPL's `PathSimplifier`: vertex
//! reduction (drop every waypoint the path can skip) and random shortcutting between points anywhere
//! on the path (not only waypoints), alternated until nothing improves or the condition stops it.
//! Deterministic for a seed; the result is never longer than the input and stays valid.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::env::Validity;
use super::{Termination, path_length};

/// Rounds of shortcutting without improvement before giving up.
const IDLE_ROUNDS: u32 = 50;

/// Drops waypoints: from each kept waypoint, jump to the farthest one reachable in a straight line.
pub fn reduce_vertices(path: &[Point3<f64>], validity: &Validity<'_>) -> Vec<Point3<f64>> {
    if path.len() <= 2 {
        return path.to_vec();
    }
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !validity.motion_valid(&path[i], &path[j]) {
            j -= 1;
        }
        out.push(path[j]);
        i = j;
    }
    out
}

/// A point at arc length `s` along `path`, and the index of the segment it lies on.
fn at_length(path: &[Point3<f64>], mut s: f64) -> (Point3<f64>, usize) {
    for (k, w) in path.windows(2).enumerate() {
        let len = (w[1] - w[0]).norm();
        if s <= len || k + 2 == path.len() {
            let t = if len > 0.0 { (s / len).clamp(0.0, 1.0) } else { 0.0 };
            return (w[0] + (w[1] - w[0]) * t, k);
        }
        s -= len;
    }
    (path[0], 0)
}

/// Simplifies `path` until `stop` (or until rounds stop improving it).
pub fn simplify(
    path: &[Point3<f64>],
    validity: &Validity<'_>,
    stop: &Termination<'_>,
    seed: u64,
) -> Vec<Point3<f64>> {
    let mut best = reduce_vertices(path, validity);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut idle, mut rounds) = (0, 0u64);
    while idle < IDLE_ROUNDS && best.len() > 2 && !stop.done(rounds, path_length(&best)) {
        rounds += 1;
        let total = path_length(&best);
        let (a, b) = (rng.random_range(0.0..total), rng.random_range(0.0..total));
        let (a, b) = if a < b { (a, b) } else { (b, a) };
        let ((pa, ka), (pb, kb)) = (at_length(&best, a), at_length(&best, b));
        if kb <= ka || !validity.motion_valid(&pa, &pb) {
            idle += 1;
            continue;
        }
        let mut candidate = best[..=ka].to_vec();
        candidate.push(pa);
        candidate.push(pb);
        candidate.extend_from_slice(&best[kb + 1..]);
        candidate.dedup_by(|x, y| (*x - *y).norm() < 1e-9);
        if path_length(&candidate) + 1e-9 < total {
            best = reduce_vertices(&candidate, validity);
            idle = 0;
        } else {
            idle += 1;
        }
    }
    best
}
