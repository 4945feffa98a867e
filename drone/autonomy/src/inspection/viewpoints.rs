//! Eqs. 3-4: the approach viewpoint `standoff` in front of the marker along its normal, heading
//! at it, and four viewpoints on a square of side `square_side` around the approach point in the
//! plane parallel to the marker (top-left, top-right, bottom-right, bottom-left as the drone sees
//! them), heading locked on the marker. Where a viewpoint is in collision, out of the flight
//! volume, or cannot see the marker past an obstacle, the standoff and the square shrink, the
//! least that makes every viewpoint work; failing that, the viewpoints in trouble move one by one
//! to the nearest place that works (first within a metre, then anywhere the camera sees the whole
//! marker from: `max_view_m` away at most), and failing that the target is flagged with the reason.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::plan::env::Validity;

/// The names of the square's corners, in flying order.
pub const SQUARE_NAMES: [&str; 4] = ["TL", "TR", "BR", "BL"];
/// The approach viewpoint's name.
pub const APPROACH: &str = "approach";

/// Viewpoint settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewpointParams {
    /// Distance in front of the marker, m (the paper: 2).
    pub standoff_m: f64,
    /// Side of the inspection square, m (the paper: 1).
    pub square_side_m: f64,
    /// Smallest standoff an adjustment may use, m.
    pub min_standoff_m: f64,
    /// Smallest square an adjustment may use, m.
    pub min_square_side_m: f64,
    /// Candidate sizes tried between the configured and the smallest, each.
    pub steps: usize,
    /// Sight lines stop this short of the marker's face (the face itself is occupied), m.
    pub sight_stop_m: f64,
    /// The marker's edge farthest from the horizontal may be at most this far above or below it
    /// from a viewpoint, deg: the camera is level, and the whole marker must stay in its vertical
    /// field of view (the simulator's and a D435's colour camera: 27 deg each side; the rest
    /// leaves room for the flight's position error, which matters most at a short standoff).
    pub max_elevation_deg: f64,
    /// Side of the marker, m (its edges, not only its centre, must stay in view).
    pub marker_side_m: f64,
    /// How far ahead of the drone's centre the camera sits, m (the mount's 0.1 m): at a short
    /// standoff the marker's edge is that much steeper from the camera than from the centre.
    pub camera_ahead_m: f64,
    /// Unseen space within this of a viewpoint (across; up and down within
    /// `UNSEEN_HALF_HEIGHT_M`) is trouble, m: the drone's body (the simulated drone's 0.35 m).
    pub unseen_radius_m: f64,
    /// A moved viewpoint is at most this far from the marker, m: where a 0.1 m marker still spans
    /// the ~24 px the detector needs of a 640 px, 69 deg camera is 2 m; a 0.2 m one, 3.9 m.
    pub max_view_m: f64,
}

impl Default for ViewpointParams {
    fn default() -> Self {
        Self {
            standoff_m: 2.0,
            square_side_m: 1.0,
            min_standoff_m: 0.8,
            min_square_side_m: 0.3,
            steps: 7,
            sight_stop_m: 0.2,
            max_elevation_deg: 22.0,
            marker_side_m: 0.2,
            camera_ahead_m: 0.1,
            unseen_radius_m: 0.35,
            max_view_m: 4.0,
        }
    }
}

/// Where a viewpoint stands relative to its ideal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// As eqs. 3-4 put it.
    Ideal,
    /// Moved closer (smaller standoff or square) to be safe and see the marker.
    Adjusted,
    /// No safe place that sees the marker.
    Infeasible,
}

/// One viewpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Viewpoint {
    /// `approach`, `TL`, `TR`, `BR` or `BL`.
    pub name: &'static str,
    /// World position, m.
    pub position: Point3<f64>,
    /// Heading at the marker, rad (ENU, from +x counter-clockwise).
    pub yaw_rad: f64,
}

/// The five viewpoints of a marker and how they were placed.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetViewpoints {
    /// The approach viewpoint.
    pub approach: Viewpoint,
    /// TL, TR, BR, BL.
    pub square: [Viewpoint; 4],
    /// Standoff used, m.
    pub standoff_m: f64,
    /// Square side used, m.
    pub square_side_m: f64,
    /// Ideal, adjusted or infeasible.
    pub placement: Placement,
    /// Why it was adjusted or is infeasible (empty when ideal).
    pub reason: String,
}

/// The heading from `from` towards `to`.
fn yaw_towards(from: &Point3<f64>, to: &Point3<f64>) -> f64 {
    (to.y - from.y).atan2(to.x - from.x)
}

/// The square's axes for a marker: horizontal to the drone's right as it faces the marker, and up.
/// For a marker on a vertical face these are the marker's own x and y; for one facing up or down
/// (no horizontal normal) the marker's axes are used as they are.
fn square_axes(world_from_marker: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let n = world_from_marker.rotation * Vector3::z();
    let right = Vector3::z().cross(&n);
    if right.norm() < 0.3 {
        return (world_from_marker.rotation * Vector3::x(), world_from_marker.rotation * Vector3::y());
    }
    let right = right.normalize();
    (right, n.cross(&right).normalize())
}

/// The ideal viewpoints for `standoff_m` and `side_m`.
pub fn ideal(
    world_from_marker: &Isometry3<f64>,
    standoff_m: f64,
    side_m: f64,
) -> (Viewpoint, [Viewpoint; 4]) {
    let marker = Point3::from(world_from_marker.translation.vector);
    let n = world_from_marker.rotation * Vector3::z();
    let centre = marker + n * standoff_m;
    let (right, up) = square_axes(world_from_marker);
    let h = side_m / 2.0;
    let offsets = [-right + up, right + up, right - up, -right - up];
    let approach = Viewpoint { name: APPROACH, position: centre, yaw_rad: yaw_towards(&centre, &marker) };
    let square = std::array::from_fn(|i| {
        let position = centre + offsets[i] * h;
        Viewpoint { name: SQUARE_NAMES[i], position, yaw_rad: yaw_towards(&position, &marker) }
    });
    (approach, square)
}

/// Why `vp` does not work (outside the bounds, in collision, or the marker hidden from it), if it
/// does not.
pub fn problem(
    vp: &Viewpoint,
    marker: &Point3<f64>,
    normal: &Vector3<f64>,
    validity: &Validity<'_>,
    params: &ViewpointParams,
) -> Option<String> {
    let p = &vp.position;
    if !validity.env().bounds().contains(p) {
        return Some(format!(
            "{} viewpoint at ({:.2}, {:.2}, {:.2}) is outside the flight volume",
            vp.name, p.x, p.y, p.z
        ));
    }
    if !validity.is_valid(p) {
        return Some(format!(
            "{} viewpoint at ({:.2}, {:.2}, {:.2}) is in collision",
            vp.name, p.x, p.y, p.z
        ));
    }
    let to = marker - p;
    // The edge farther from the horizontal (an upright marker's; any other is no taller).
    let flat_m = (to.xy().norm() - params.camera_ahead_m).max(1e-3);
    let elevation_deg = (to.z.abs() + params.marker_side_m / 2.0).atan2(flat_m).to_degrees();
    if elevation_deg > params.max_elevation_deg {
        return Some(format!(
            "the marker's edge is {elevation_deg:.0} deg {} the {} viewpoint, out of the level camera's view",
            if to.z < 0.0 { "below" } else { "above" },
            vp.name
        ));
    }
    // The sight line, to just in front of the face: clear if no obstacle comes closer than a few
    // centimetres to it (sphere tracing on the obstacle distance).
    let end = marker + normal * params.sight_stop_m;
    let length = (end - p).norm();
    let dir = (end - p) / length.max(1e-9);
    let mut t = 0.0;
    while t < length {
        let q = p + dir * t;
        let d = validity.env().obstacle_distance(&q, 1.0);
        if d < 0.03 {
            return Some(format!(
                "the marker is hidden from the {} viewpoint by an obstacle {:.2} m along the sight line",
                vp.name, t
            ));
        }
        t += d.max(0.02);
    }
    None
}

/// Places the viewpoints of `world_from_marker` for `params`, checked against `validity`.
pub fn place(
    world_from_marker: &Isometry3<f64>,
    params: &ViewpointParams,
    validity: &Validity<'_>,
) -> TargetViewpoints {
    let marker = Point3::from(world_from_marker.translation.vector);
    let normal = world_from_marker.rotation * Vector3::z();
    let steps = params.steps.max(1);
    // From the configured size down to the smallest allowed, evenly.
    let between =
        |from: f64, smallest: f64, k: usize| from + (smallest.min(from) - from) * k as f64 / steps as f64;
    let standoffs: Vec<f64> =
        (0..=steps).map(|k| between(params.standoff_m, params.min_standoff_m, k)).collect();
    let sides: Vec<f64> =
        (0..=steps).map(|k| between(params.square_side_m, params.min_square_side_m, k)).collect();
    // Every pair of sizes, the nearest to eqs. 3-4 first: by how far the farthest-moved viewpoint
    // (a corner, unless the square keeps its size) is from where the configured sizes put it, the
    // larger standoff first among equals. Nearness, not an order of shrinking, is what keeps one
    // stray voxel from costing much: in the plant, one beside the 1 m square at a 1.66 m standoff
    // shrank it to 0.3 m (corners 0.6 m from their ideal) where a 1.49 m standoff kept it whole
    // (0.51 m).
    let mut sizes: Vec<(f64, f64, f64)> = standoffs
        .iter()
        .flat_map(|&standoff| sides.iter().map(move |&side| (standoff, side)))
        .map(|(standoff, side)| {
            let closer = params.standoff_m - standoff;
            let corner_in = (params.square_side_m - side) / 2.0;
            // A corner moves in along both square axes and along the normal.
            let moved = (closer * closer + 2.0 * corner_in * corner_in).sqrt();
            (moved, standoff, side)
        })
        .collect();
    sizes.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
    let mut first_problem: Option<String> = None;
    // Why the candidate tried just before failed: what kept the chosen set from being nearer.
    let mut last_problem: Option<String> = None;
    // The sizes with the fewest viewpoints in trouble (the nearest among equals), for the fallback.
    let mut fewest = (usize::MAX, params.standoff_m, params.square_side_m);
    for &(_, standoff, side) in &sizes {
        let (approach, square) = ideal(world_from_marker, standoff, side);
        let mut troubles = std::iter::once(&approach)
            .chain(&square)
            .filter_map(|vp| problem(vp, &marker, &normal, validity, params));
        match troubles.next() {
            None => {
                // The configured sizes come first: only they have no problem before them.
                let ideal_sizes = first_problem.is_none();
                let reason = match (first_problem, last_problem) {
                    (Some(why), Some(last)) if !last.ends_with(why.as_str()) => {
                        format!("standoff {standoff:.2} m, square {side:.2} m: {why}; {last}")
                    }
                    (Some(why), _) => format!("standoff {standoff:.2} m, square {side:.2} m: {why}"),
                    (None, _) => String::new(),
                };
                return TargetViewpoints {
                    approach,
                    square,
                    standoff_m: standoff,
                    square_side_m: side,
                    placement: if ideal_sizes { Placement::Ideal } else { Placement::Adjusted },
                    reason,
                };
            }
            Some(why) => {
                // Counted only as far as it could beat the fewest so far.
                let count = 1 + troubles.take(fewest.0 - 1).count();
                if count < fewest.0 {
                    fewest = (count, standoff, side);
                }
                last_problem = Some(format!("at {standoff:.2} m and {side:.2} m, {why}"));
                first_problem.get_or_insert(why);
            }
        }
    }
    // No square fits whole: move each troubled viewpoint of the set that needs the fewest moves on
    // its own. (In the arena, the gap beside marker 2 fits the drone only where the map's floor
    // keeps the smallest square's lower corner out: moving that one beats moving three of the
    // configured set across the gap.)
    let (_, standoff, side) = fewest;
    place_each(world_from_marker, params, (standoff, side), validity, first_problem.unwrap_or_default())
}

/// The first of `placed`'s viewpoints with space the map has not observed within `radius_m` beside
/// it (at its height, within `UNSEEN_HALF_HEIGHT_M`), and how far: paths may cross unknown space,
/// checked again as the map grows, but the drone stops at a viewpoint, perhaps beside an obstacle
/// it has not seen. Space below does not count: a level camera seldom sees under a low viewpoint.
pub fn unseen_beside(
    placed: &TargetViewpoints,
    radius_m: f64,
    env: &crate::plan::env::Environment,
) -> Option<(&'static str, f64)> {
    std::iter::once(&placed.approach)
        .chain(&placed.square)
        .find_map(|vp| unseen_within(env, &vp.position, radius_m).map(|d| (vp.name, d)))
}

/// How far the nearest unseen space within `radius_m` beside `p` is, if there is any.
fn unseen_within(env: &crate::plan::env::Environment, p: &Point3<f64>, radius_m: f64) -> Option<f64> {
    let d = env.unknown_beside(p, radius_m, UNSEEN_HALF_HEIGHT_M);
    (d < radius_m).then_some(d)
}

/// Unseen space counts within this above and below a viewpoint, m.
const UNSEEN_HALF_HEIGHT_M: f64 = 0.1;

/// Offsets within `SEARCH_RADIUS_M` on a `SEARCH_STEP_M` grid, nearest first.
fn search_offsets() -> Vec<Vector3<f64>> {
    let n = (SEARCH_RADIUS_M / SEARCH_STEP_M).round() as i32;
    let mut offsets: Vec<Vector3<f64>> = (-n..=n)
        .flat_map(|i| (-n..=n).flat_map(move |j| (-n..=n).map(move |k| (i, j, k))))
        .map(|(i, j, k)| Vector3::new(f64::from(i), f64::from(j), f64::from(k)) * SEARCH_STEP_M)
        .filter(|o| o.norm() <= SEARCH_RADIUS_M + 1e-9)
        .collect();
    offsets.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    offsets
}

/// How far a single viewpoint moves from its ideal place in the first search, m.
const SEARCH_RADIUS_M: f64 = 1.0;
/// The lattice of the wide search (everywhere the camera sees the marker from), m.
const WIDE_STEP_M: f64 = 0.2;
/// Pixels the marker's side spans at the farthest moved viewpoint, at 466 px focal length (the
/// colour camera's): the detector's 6 x 6 cells each get 4.
const MIN_SIDE_PX: f64 = 24.0;
const FOCAL_PX: f64 = 466.0;

/// Every place on a `WIDE_STEP_M` lattice around `marker` the level camera sees all of it from:
/// between the smallest standoff and the farthest its size is still read at, within
/// `MAX_VIEW_ANGLE_RAD` of its normal, its edges within the vertical field of view; nearest
/// `from` first.
fn view_cone(
    marker: &Point3<f64>,
    normal: &Vector3<f64>,
    params: &ViewpointParams,
    from: &Point3<f64>,
) -> Vec<Point3<f64>> {
    let far = params.max_view_m.min(FOCAL_PX * params.marker_side_m / MIN_SIDE_PX);
    let n = (far / WIDE_STEP_M).ceil() as i32;
    let mut places: Vec<Point3<f64>> = (-n..=n)
        .flat_map(|i| (-n..=n).flat_map(move |j| (-n..=n).map(move |k| (i, j, k))))
        .map(|(i, j, k)| marker + Vector3::new(f64::from(i), f64::from(j), f64::from(k)) * WIDE_STEP_M)
        .filter(|p| {
            let to = p - marker;
            let d = to.norm();
            let flat_m = (to.xy().norm() - params.camera_ahead_m).max(1e-3);
            let elevation_deg = (to.z.abs() + params.marker_side_m / 2.0).atan2(flat_m).to_degrees();
            (params.min_standoff_m..=far).contains(&d)
                && to.angle(normal) <= MAX_VIEW_ANGLE_RAD
                && elevation_deg <= params.max_elevation_deg
        })
        .collect();
    places.sort_by(|a, b| (a - from).norm().total_cmp(&(b - from).norm()));
    places
}
/// The grid it moves on, m.
const SEARCH_STEP_M: f64 = 0.1;
/// A moved viewpoint still sees the marker's face within this of its normal, rad (60 deg).
const MAX_VIEW_ANGLE_RAD: f64 = 1.047;

/// The set of `(standoff_m, side_m)` with every viewpoint that does not work moved to the nearest
/// place (on a grid, within `SEARCH_RADIUS_M`) that is free, inside the bounds, sees the marker
/// within `MAX_VIEW_ANGLE_RAD` of its normal and no closer than the smallest standoff; infeasible
/// if one has no such place.
fn place_each(
    world_from_marker: &Isometry3<f64>,
    params: &ViewpointParams,
    (standoff_m, side_m): (f64, f64),
    validity: &Validity<'_>,
    why: String,
) -> TargetViewpoints {
    let marker = Point3::from(world_from_marker.translation.vector);
    let normal = world_from_marker.rotation * Vector3::z();
    let (approach, square) = ideal(world_from_marker, standoff_m, side_m);
    let mut placed = TargetViewpoints {
        approach,
        square,
        standoff_m,
        square_side_m: side_m,
        placement: Placement::Adjusted,
        reason: String::new(),
    };
    let offsets = search_offsets();
    // A move goes where the map has room, and unseen space has room: a moved approach (where the
    // drone arrives before it can look around; the square gets a look first, `unseen_beside`) must
    // have none beside it. In the arena, one moved off a box into the unseen side of another came
    // 0.01 m from touching it.
    let beside_unseen = |vp: &Viewpoint| {
        vp.name == APPROACH && unseen_within(validity.env(), &vp.position, params.unseen_radius_m).is_some()
    };
    let mut moved = Vec::new();
    for vp in std::iter::once(&mut placed.approach).chain(placed.square.iter_mut()) {
        let Some(trouble) = problem(vp, &marker, &normal, validity, params) else { continue };
        let usable = |p: &Point3<f64>| {
            let to = p - marker;
            let d = to.norm();
            d >= params.min_standoff_m && to.angle(&normal) <= MAX_VIEW_ANGLE_RAD
        };
        let works = |p: &Point3<f64>| {
            let candidate = Viewpoint { position: *p, yaw_rad: yaw_towards(p, &marker), ..*vp };
            problem(&candidate, &marker, &normal, validity, params).is_none() && !beside_unseen(&candidate)
        };
        // Near its ideal place first; then anywhere the camera sees the marker from.
        let found = offsets
            .iter()
            .map(|o| vp.position + o)
            .find(|p| usable(p) && works(p))
            .or_else(|| view_cone(&marker, &normal, params, &vp.position).into_iter().find(|p| works(p)));
        let Some(p) = found else {
            placed.placement = Placement::Infeasible;
            placed.reason = format!(
                "{trouble}, and no free place sees the whole marker (within {:.1} m, {:.0} deg of its normal)",
                params.max_view_m.min(FOCAL_PX * params.marker_side_m / MIN_SIDE_PX),
                MAX_VIEW_ANGLE_RAD.to_degrees()
            );
            return placed;
        };
        moved.push(format!("{} moved {:.2} m ({trouble})", vp.name, (p - vp.position).norm()));
        *vp = Viewpoint { position: p, yaw_rad: yaw_towards(&p, &marker), ..*vp };
    }
    placed.reason = if moved.is_empty() { why } else { moved.join("; ") };
    placed
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::plan::env::{DroneShape, Environment};
    use crate::world::{World, marker_frame};

    fn world(extra_boxes: &str) -> World {
        let text = format!(
            r#"{{"name": "t", "bounds": {{"min": [0, 0, 0], "max": [10, 10, 4]}},
            "boxes": [{{"name": "wall", "center": [5, 9, 2], "size": [10, 0.4, 4]}}{extra_boxes}],
            "markers": [], "exploration_points": [], "drone": {{"radius_m": 0.3}}}}"#
        );
        World::from_json(&text, "t.json").unwrap()
    }

    fn close(a: &Point3<f64>, b: [f64; 3]) -> bool {
        (a - Point3::from(b)).norm() < 1e-9
    }

    #[test]
    fn ideal_viewpoints_for_each_face_direction() {
        // (marker centre, normal, approach, TL as the drone facing the marker sees it)
        let cases = [
            ([4.0, 6.0, 1.5], [0.0, -1.0, 0.0], [4.0, 4.0, 1.5], [3.5, 4.0, 2.0]),
            ([4.0, 6.0, 1.5], [0.0, 1.0, 0.0], [4.0, 8.0, 1.5], [4.5, 8.0, 2.0]),
            ([4.0, 6.0, 1.5], [1.0, 0.0, 0.0], [6.0, 6.0, 1.5], [6.0, 5.5, 2.0]),
            ([4.0, 6.0, 1.5], [-1.0, 0.0, 0.0], [2.0, 6.0, 1.5], [2.0, 6.5, 2.0]),
        ];
        for (centre, normal, approach, tl) in cases {
            let m = marker_frame(Vector3::from(centre), Vector3::from(normal));
            let (a, sq) = ideal(&m, 2.0, 1.0);
            assert!(close(&a.position, approach), "{normal:?}: approach {}", a.position);
            assert!(close(&sq[0].position, tl), "{normal:?}: TL {}", sq[0].position);
            // The heading looks back along the normal.
            let facing = Vector3::new(a.yaw_rad.cos(), a.yaw_rad.sin(), 0.0);
            assert!((facing + Vector3::from(normal)).norm() < 1e-9, "{normal:?}: yaw {}", a.yaw_rad);
            // TR is to the right of TL as the drone sees it.
            let right = facing.cross(&Vector3::z());
            assert!(
                ((sq[1].position - sq[0].position).normalize() - right).norm() < 1e-9,
                "{normal:?}: TL -> TR"
            );
            assert!(
                close(&sq[2].position, [2.0 * approach[0] - tl[0], 2.0 * approach[1] - tl[1], 1.0]),
                "{normal:?}: BR"
            );
            for vp in &sq {
                let to_marker = Point3::from(centre) - vp.position;
                assert!((vp.yaw_rad - to_marker.y.atan2(to_marker.x)).abs() < 1e-9, "locked on the marker");
            }
        }
    }

    #[test]
    fn blocked_viewpoints_are_moved_closer_or_flagged() {
        let shape = DroneShape::Sphere { radius_m: 0.3 };
        // Marker on the wall facing -y: free in front.
        let m = marker_frame(Vector3::new(5.0, 8.8, 1.5), Vector3::new(0.0, -1.0, 0.0));
        let open = Environment::world(&world(""));
        let v = place(&m, &ViewpointParams::default(), &Validity::new(&open, shape, 0.1, 0.1));
        assert_eq!(v.placement, Placement::Ideal, "{}", v.reason);
        assert!(close(&v.approach.position, [5.0, 6.8, 1.5]));
        // A pillar where the approach point would be: the viewpoints move.
        let pillar = Environment::world(&world(
            r#", {"name": "pillar", "center": [5, 6.6, 2], "size": [0.4, 0.4, 4]}"#,
        ));
        let v = place(&m, &ViewpointParams::default(), &Validity::new(&pillar, shape, 0.1, 0.1));
        assert_eq!(v.placement, Placement::Adjusted, "{v:?}");
        assert!(v.standoff_m < 2.0 && v.reason.contains("collision"), "{}", v.reason);
        // A screen between the marker and everywhere in front of it: flagged.
        let screen = Environment::world(&world(
            r#", {"name": "screen", "center": [5, 8.3, 2], "size": [10, 0.1, 4]}"#,
        ));
        let v = place(&m, &ViewpointParams::default(), &Validity::new(&screen, shape, 0.1, 0.1));
        assert_eq!(v.placement, Placement::Infeasible);
        assert!(v.reason.contains("hidden") || v.reason.contains("collision"), "{}", v.reason);
    }

    #[test]
    fn the_working_sizes_nearest_the_ideal_win_over_shrinking_the_square_first() {
        let shape = DroneShape::Sphere { radius_m: 0.3 };
        let (marker, normal) = (Point3::new(5.0, 8.8, 1.5), Vector3::new(0.0, -1.0, 0.0));
        let m = marker_frame(marker.coords, normal);
        // A thin slab 2.1 m up, in the plane of the configured square: at the configured standoff
        // only the 0.3 m square clears it (its corners 0.49 m from their ideal), at 1.66 m a
        // 0.6 m square does (0.44 m).
        let slab = world(r#", {"name": "slab", "center": [5, 6.8, 2.6], "size": [10, 0.1, 1.0]}"#);
        let env = Environment::world(&slab);
        let validity = Validity::new(&env, shape, 0.1, 0.1);
        let params = ViewpointParams::default();
        let v = place(&m, &params, &validity);
        assert_eq!(v.placement, Placement::Adjusted, "{}", v.reason);
        let (_, ideal_square) = ideal(&m, params.standoff_m, params.square_side_m);
        let farthest = |square: &[Viewpoint; 4]| {
            square
                .iter()
                .zip(&ideal_square)
                .map(|(a, b)| (a.position - b.position).norm())
                .fold(0.0, f64::max)
        };
        let chosen = farthest(&v.square);
        assert!(chosen < 0.45 && v.standoff_m < params.standoff_m, "{chosen} m: {}", v.reason);
        assert!(v.reason.contains("in collision"), "{}", v.reason);
        // No working set of the grid is nearer.
        let steps = params.steps as f64;
        for i in 0..=params.steps {
            for j in 0..=params.steps {
                let standoff =
                    params.standoff_m - (params.standoff_m - params.min_standoff_m) * i as f64 / steps;
                let side = params.square_side_m
                    - (params.square_side_m - params.min_square_side_m) * j as f64 / steps;
                let (approach, square) = ideal(&m, standoff, side);
                if farthest(&square) < chosen - 1e-9 {
                    assert!(
                        std::iter::once(&approach)
                            .chain(&square)
                            .any(|vp| problem(vp, &marker, &normal, &validity, &params).is_some()),
                        "{standoff} m, {side} m works and is nearer"
                    );
                }
            }
        }
    }

    #[test]
    fn a_low_rack_moves_only_the_lower_corners_that_it_hides() {
        let shape = DroneShape::Sphere { radius_m: 0.3 };
        let m = marker_frame(Vector3::new(5.0, 8.8, 1.5), Vector3::new(0.0, -1.0, 0.0));
        // A bar just behind the square's lower edge, too long to go round, and the drone may not
        // come closer than 1.6 m: no smaller square or standoff keeps the lower corners clear.
        let rack = world(r#", {"name": "rack", "center": [5, 7.2, 1.0], "size": [10, 0.3, 0.5]}"#);
        let env = Environment::world(&rack);
        let validity = Validity::new(&env, shape, 0.1, 0.1);
        let params = ViewpointParams { min_standoff_m: 1.6, ..ViewpointParams::default() };
        let (_, shrunk) = ideal(&m, 1.6, params.min_square_side_m);
        assert!(
            problem(
                &shrunk[2],
                &Point3::new(5.0, 8.8, 1.5),
                &Vector3::new(0.0, -1.0, 0.0),
                &validity,
                &params
            )
            .is_some()
        );
        let v = place(&m, &params, &validity);
        assert_eq!(v.placement, Placement::Adjusted, "{}", v.reason);
        let (_, ideal_square) = ideal(&m, 2.0, 1.0);
        for k in [0, 1] {
            assert!(
                close(&v.square[k].position, ideal_square[k].position.into()),
                "{} stays",
                SQUARE_NAMES[k]
            );
        }
        for k in [2, 3] {
            let d = (v.square[k].position - ideal_square[k].position).norm();
            assert!(d > 0.05 && d <= SEARCH_RADIUS_M, "{} moved {d}", SQUARE_NAMES[k]);
            assert!(v.reason.contains(SQUARE_NAMES[k]), "{}", v.reason);
        }
        for vp in std::iter::once(&v.approach).chain(&v.square) {
            let normal = Vector3::new(0.0, -1.0, 0.0);
            assert!(
                problem(vp, &Point3::new(5.0, 8.8, 1.5), &normal, &validity, &params).is_none(),
                "{}",
                vp.name
            );
        }
    }

    #[test]
    fn the_fallback_moves_the_fewest_viewpoints() {
        let shape = DroneShape::Sphere { radius_m: 0.3 };
        let (marker, normal) = (Point3::new(5.0, 8.8, 1.5), Vector3::new(0.0, -1.0, 0.0));
        let m = marker_frame(marker.coords, normal);
        // A wall 1.35 m in front of the marker leaves room for the smallest standoff only, and a
        // low slab under the right half of the square is too close to its lower right corner at
        // every size: no set fits whole. The smallest standoff with one corner moved is better
        // than the configured set moved across the wall (farther than a move may go).
        let gap = world(
            r#", {"name": "front", "center": [5, 6.95, 2], "size": [10, 1.0, 4]},
            {"name": "slab", "center": [6.06, 8.1, 0.5], "size": [1.88, 1.0, 1.0]}"#,
        );
        let env = Environment::world(&gap);
        let validity = Validity::new(&env, shape, 0.1, 0.1);
        let params = ViewpointParams::default();
        let v = place(&m, &params, &validity);
        assert_eq!(v.placement, Placement::Adjusted, "{}", v.reason);
        assert_eq!(v.standoff_m, params.min_standoff_m);
        let (approach, square) = ideal(&m, v.standoff_m, v.square_side_m);
        assert!(close(&v.approach.position, approach.position.into()), "the approach stays");
        for k in [0, 1, 3] {
            assert!(close(&v.square[k].position, square[k].position.into()), "{} stays", SQUARE_NAMES[k]);
        }
        let d = (v.square[2].position - square[2].position).norm();
        assert!(d > 0.05 && d <= 0.2, "BR moved {d}");
        assert!(v.reason.starts_with("BR moved"), "{}", v.reason);
        for vp in std::iter::once(&v.approach).chain(&v.square) {
            assert!(problem(vp, &marker, &normal, &validity, &params).is_none(), "{}", vp.name);
        }
    }

    #[test]
    fn unseen_space_beside_a_viewpoint_is_found_but_not_below_it() {
        use crate::map::{MapParams, OccupancyMap};
        use crate::plan::env::UnknownPolicy;
        let shape = DroneShape::Sphere { radius_m: 0.3 };
        let m = marker_frame(Vector3::new(5.0, 8.8, 1.5), Vector3::new(0.0, -1.0, 0.0));
        let bounds = world("").bounds;
        // Rays straight at the wall from y = 4 observe the space in front of it at heights
        // 0.8..2.2, but for a column at x 5.7..6.3 if `hole`.
        let observed = |hole: bool| {
            let mut map = OccupancyMap::new(MapParams::default()).unwrap();
            for i in 0..=80 {
                for k in 0..=27 {
                    let (x, z) = (3.0 + 0.05 * f64::from(i), 0.85 + 0.05 * f64::from(k));
                    if hole && (5.62..=6.25).contains(&x) {
                        continue;
                    }
                    let origin = Point3::new(x as f32, 4.0, z as f32);
                    map.insert_scan(&origin, &[Point3::new(x as f32, 8.8, z as f32)]);
                }
            }
            Environment::map(map, bounds, UnknownPolicy::Free)
        };
        // The 1 m square's lower corners at 1.0 m are 0.2 m above unseen space: no matter.
        let seen = observed(false);
        let validity = Validity::new(&seen, shape, 0.1, 0.1);
        let v = place(&m, &ViewpointParams::default(), &validity);
        assert_eq!(v.placement, Placement::Ideal, "{}", v.reason);
        assert_eq!(unseen_beside(&v, 0.3, &seen), None);
        // TR (x = 5.5) is 0.2 m or less from the unseen column, free for paths all the same.
        let holed = observed(true);
        let validity = Validity::new(&holed, shape, 0.1, 0.1);
        let v = place(&m, &ViewpointParams::default(), &validity);
        assert_eq!(v.placement, Placement::Ideal, "{}", v.reason);
        let (name, d) = unseen_beside(&v, 0.3, &holed).expect("TR is beside the unseen column");
        assert_eq!(name, "TR");
        assert!(d <= 0.2 + 1e-9, "{d}");
    }
}
