//! A reference optimum for tests and benchmarks: the shortest 26-connected path over the centres of
//! a fine grid of valid states (A*). A grid path is up to about 8% longer than the true shortest
//! path in the continuum, and never shorter than it by more than the snapping of its two ends.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use nalgebra::{Point3, Vector3};

use super::env::Validity;

/// Length of the shortest grid path from `a` to `b` at `resolution_m` (infinite when there is
/// none), the two ends joined to their nearest cell centres.
pub fn shortest_grid_path_m(
    validity: &Validity<'_>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    resolution_m: f64,
) -> f64 {
    shortest_grid_path(validity, a, b, resolution_m).map_or(f64::INFINITY, |p| super::path_length(&p))
}

/// The shortest grid path itself, from `a` to `b` (`None` when there is none).
pub fn shortest_grid_path(
    validity: &Validity<'_>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    resolution_m: f64,
) -> Option<Vec<Point3<f64>>> {
    let lo = Vector3::from(validity.env().bounds().min);
    let key = |p: &Point3<f64>| ((p.coords - lo) / resolution_m).map(|c| c.round() as i32);
    let centre = |k: &Vector3<i32>| Point3::from(lo + k.map(f64::from) * resolution_m);
    let (start, goal) = (key(a), key(b));
    let mut free: HashMap<Vector3<i32>, bool> = HashMap::new();
    let mut dist: HashMap<Vector3<i32>, f64> = HashMap::new();
    let mut came_from: HashMap<Vector3<i32>, Vector3<i32>> = HashMap::new();
    let mut heap = BinaryHeap::new();
    let h = |k: &Vector3<i32>| (centre(k) - centre(&goal)).norm();
    // Fixed-point priorities (micrometres) keep the heap on integers.
    let priority = |f: f64| Reverse((f * 1e6) as i64);
    dist.insert(start, 0.0);
    heap.push((priority(h(&start)), [start.x, start.y, start.z]));
    while let Some((_, [x, y, z])) = heap.pop() {
        let k = Vector3::new(x, y, z);
        let g = dist[&k];
        if k == goal {
            let mut path = vec![*b];
            let mut at = k;
            while at != start {
                path.push(centre(&at));
                at = came_from[&at];
            }
            path.push(centre(&start));
            path.push(*a);
            path.reverse();
            path.dedup_by(|x, y| (*x - *y).norm() < 1e-12);
            return Some(path);
        }
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let n = k + Vector3::new(dx, dy, dz);
                    if n == k || !*free.entry(n).or_insert_with(|| validity.is_valid(&centre(&n))) {
                        continue;
                    }
                    let ng = g + resolution_m * f64::from(dx * dx + dy * dy + dz * dz).sqrt();
                    if dist.get(&n).is_none_or(|&d| ng < d - 1e-12) {
                        dist.insert(n, ng);
                        came_from.insert(n, k);
                        heap.push((priority(ng + h(&n)), [n.x, n.y, n.z]));
                    }
                }
            }
        }
    }
    None
}
