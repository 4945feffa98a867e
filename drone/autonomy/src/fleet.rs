//! Several drones in one world: each gets an area of its own.
//!
//! The world's floor is cut across its longer horizontal axis into one strip per drone, each with
//! about as many exploration points, the cuts placed in wide gaps between points. A drone flies
//! inside its strip less [`AREA_GAP_M`] at every inner edge (its flight bounds: the geofence, the
//! planner's volume), so two drones keep at least twice the gap plus twice their planning radius
//! apart by construction: no negotiation at run time, no link between drones needed, and a drone
//! that loses the network still cannot stray into another's space. A drone explores the points in
//! its strip and inspects the markers whose ideal approach viewpoint lies in it, so each marker has
//! one owner (a marker on a strip's edge facing the other strip belongs to the other drone).

use nalgebra::Point3;

use crate::world::{Bounds, World};

/// Room left empty on each side of a cut between two strips, m.
pub const AREA_GAP_M: f64 = 0.25;

/// How far a flight bound keeps an exploration point from a cut at least: the gap plus the
/// planner's radius (the drone's plus its margin), m.
const POINT_CLEARANCE_M: f64 = AREA_GAP_M + 0.45;

/// One drone's part of a world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Area {
    /// The strip it owns (the world's heights), m.
    pub claim: Bounds,
    /// The whole world's bounds.
    pub world: Bounds,
}

/// Why an area cannot be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AreaError {
    /// Its max is not above its min (or not finite).
    #[error("the area's max must exceed its min ({lo} .. {hi})")]
    Inverted {
        /// The min, m.
        lo: f64,
        /// The max, m.
        hi: f64,
    },
    /// It leaves the world.
    #[error("the area {lo} .. {hi} leaves the world's bounds {min} .. {max} on {axis}")]
    OutsideWorld {
        /// The area's min, m.
        lo: f64,
        /// The area's max, m.
        hi: f64,
        /// The world's min, m.
        min: f64,
        /// The world's max, m.
        max: f64,
        /// `x` or `y`.
        axis: &'static str,
    },
    /// Too narrow once the gap to its neighbours is kept free.
    #[error(
        "the area is too narrow to fly in: {x_m:.2} x {y_m:.2} m once {AREA_GAP_M} m is kept free beside each neighbour"
    )]
    TooNarrow {
        /// Flight width along x, m.
        x_m: f64,
        /// Flight width along y, m.
        y_m: f64,
    },
    /// More drones than exploration points (or none).
    #[error("{drones} drone(s) for {points} exploration point(s): give each drone at least one point")]
    TooManyDrones {
        /// Drones asked for.
        drones: usize,
        /// Exploration points in the world.
        points: usize,
    },
}

impl Area {
    /// The whole world: a drone alone.
    pub fn whole(world: &Bounds) -> Self {
        Self { claim: *world, world: *world }
    }

    /// The strip `[min, max]` (x, y) of `world`, all its heights; an error says why it cannot be.
    pub fn new(world: &Bounds, min_xy: [f64; 2], max_xy: [f64; 2]) -> Result<Self, AreaError> {
        let mut claim = *world;
        for i in 0..2 {
            let (lo, hi) = (min_xy[i], max_xy[i]);
            if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
                return Err(AreaError::Inverted { lo, hi });
            }
            if lo < world.min[i] - 1e-9 || hi > world.max[i] + 1e-9 {
                let axis = ["x", "y"][i];
                return Err(AreaError::OutsideWorld { lo, hi, min: world.min[i], max: world.max[i], axis });
            }
            claim.min[i] = lo;
            claim.max[i] = hi;
        }
        let area = Self { claim, world: *world };
        let flight = area.flight_bounds();
        if (0..2).any(|i| flight.max[i] - flight.min[i] < 2.0 * (POINT_CLEARANCE_M - AREA_GAP_M)) {
            let (x_m, y_m) = (flight.max[0] - flight.min[0], flight.max[1] - flight.min[1]);
            return Err(AreaError::TooNarrow { x_m, y_m });
        }
        Ok(area)
    }

    /// True if the area is the whole world.
    pub fn is_whole(&self) -> bool {
        self.claim == self.world
    }

    /// Where the drone may fly: the strip less [`AREA_GAP_M`] on each side that borders another
    /// strip (not on the world's walls).
    pub fn flight_bounds(&self) -> Bounds {
        let mut b = self.claim;
        for i in 0..2 {
            if b.min[i] > self.world.min[i] + 1e-9 {
                b.min[i] += AREA_GAP_M;
            }
            if b.max[i] < self.world.max[i] - 1e-9 {
                b.max[i] -= AREA_GAP_M;
            }
        }
        b
    }

    /// True if the strip owns the horizontal position of `p`: half-open at inner edges, so a
    /// point on a cut has one owner; unbounded where the strip meets the world's walls, so every
    /// point (one outside the world too: the ideal approach of a marker facing a wall) has an
    /// owner, and a drone alone owns everything.
    pub fn claims(&self, p: &Point3<f64>) -> bool {
        (0..2).all(|i| {
            let above_min = self.claim.min[i] <= self.world.min[i] + 1e-9 || p[i] >= self.claim.min[i];
            let below_max = self.claim.max[i] >= self.world.max[i] - 1e-9 || p[i] < self.claim.max[i];
            above_min && below_max
        })
    }

    /// `world` as this drone sees it: its flight bounds and the exploration points it owns. The
    /// boxes and markers stay (the drone uses neither; the simulator does).
    pub fn apply(&self, world: &World) -> World {
        let mut w = world.clone();
        w.bounds = self.flight_bounds();
        w.exploration_points.retain(|p| self.claims(&Point3::from(*p)));
        // Another drone's start is not this one's: it starts below its own first point.
        w.start = world.start.filter(|s| self.claims(&Point3::new(s[0], s[1], world.bounds.min[2])));
        w
    }
}

/// Cuts `world` into `n` strips (see the module docs), in order along the longer axis. `n = 1` is
/// the whole world. Fails if there are more drones than exploration points.
pub fn split(world: &World, n: usize) -> Result<Vec<Area>, AreaError> {
    let points = world.exploration_points.len();
    if n == 0 || n > points.max(1) {
        return Err(AreaError::TooManyDrones { drones: n, points });
    }
    let b = &world.bounds;
    // 0 (x) or 1 (y), the longer.
    let axis = usize::from(b.max[1] - b.min[1] > b.max[0] - b.min[0]);
    let mut along: Vec<f64> = world.exploration_points.iter().map(|p| p[axis]).collect();
    along.sort_by(f64::total_cmp);
    let mut cuts = Vec::with_capacity(n - 1);
    for k in 1..n {
        let ideal = (k * points) as f64 / n as f64;
        let previous = cuts.last().copied().unwrap_or(b.min[axis]);
        // A cut between sorted points c-1 and c, with room for both: the one nearest the balanced
        // count, the widest gap on a tie; failing any, the equal split.
        let best = (1..points)
            .filter(|&c| along[c] - along[c - 1] >= 2.0 * POINT_CLEARANCE_M)
            .map(|c| (c, 0.5 * (along[c - 1] + along[c]), along[c] - along[c - 1]))
            .filter(|&(_, cut, _)| cut > previous + 2.0 * POINT_CLEARANCE_M)
            .min_by(|x, y| {
                let dx = (x.0 as f64 - ideal).abs();
                let dy = (y.0 as f64 - ideal).abs();
                dx.total_cmp(&dy).then(y.2.total_cmp(&x.2))
            });
        let equal = b.min[axis] + (b.max[axis] - b.min[axis]) * k as f64 / n as f64;
        cuts.push(best.map_or(equal, |(_, cut, _)| cut));
    }
    let mut edges = vec![b.min[axis]];
    edges.extend(cuts);
    edges.push(b.max[axis]);
    edges
        .windows(2)
        .map(|w| {
            let (mut lo, mut hi) = ([b.min[0], b.min[1]], [b.max[0], b.max[1]]);
            lo[axis] = w[0];
            hi[axis] = w[1];
            Area::new(b, lo, hi)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> World {
        World::from_json(include_str!("../../../config/worlds/plant_20x10.json"), "plant").unwrap()
    }

    #[test]
    fn one_drone_has_the_whole_world() {
        let w = plant();
        let areas = split(&w, 1).unwrap();
        assert_eq!(areas.len(), 1);
        assert!(areas[0].is_whole());
        assert_eq!(areas[0].flight_bounds(), w.bounds);
        assert_eq!(areas[0].apply(&w), w);
    }

    #[test]
    fn strips_share_the_points_and_keep_their_drones_apart() {
        let w = plant();
        for n in 2..=4 {
            let areas = split(&w, n).unwrap();
            assert_eq!(areas.len(), n);
            let owned: usize = areas.iter().map(|a| a.apply(&w).exploration_points.len()).sum();
            assert_eq!(owned, w.exploration_points.len(), "{n} drones: every point has one owner");
            for pair in areas.windows(2) {
                let (a, b) = (pair[0].flight_bounds(), pair[1].flight_bounds());
                assert!(b.min[0] - a.max[0] >= 2.0 * AREA_GAP_M - 1e-9, "{n} drones: {a:?} {b:?}");
            }
            for a in &areas {
                let f = a.flight_bounds();
                let mine = a.apply(&w);
                assert!(!mine.exploration_points.is_empty(), "{n} drones: an area without points");
                for p in &mine.exploration_points {
                    let room = (p[0] - f.min[0]).min(f.max[0] - p[0]);
                    assert!(room >= 0.45 - 1e-9, "{n} drones: point {p:?} is {room:.2} m from the edge");
                }
            }
        }
        // Two drones: the cut falls in the wide gap west of x = 10.5 (4 and 6 points).
        let two = split(&w, 2).unwrap();
        assert!((two[0].claim.max[0] - 8.65).abs() < 1e-9, "{:?}", two[0].claim);
        assert!(two[0].claims(&Point3::new(4.0, 6.0, 1.5)) && !two[1].claims(&Point3::new(4.0, 6.0, 1.5)));
    }

    #[test]
    fn a_cut_has_one_owner_and_bad_areas_are_refused() {
        let w = plant();
        let two = split(&w, 2).unwrap();
        let on_cut = Point3::new(two[0].claim.max[0], 5.0, 1.0);
        assert_eq!(two.iter().filter(|a| a.claims(&on_cut)).count(), 1);
        let far_edge = Point3::new(20.0, 10.0, 1.0);
        assert!(two[1].claims(&far_edge), "the world's own walls are inclusive");
        let beyond = Point3::new(25.0, -3.0, 1.0);
        assert!(two[1].claims(&beyond) && !two[0].claims(&beyond), "outside the world: the nearest strip");
        assert!(Area::whole(&w.bounds).claims(&beyond), "a drone alone owns everything");
        assert!(split(&w, 0).is_err());
        assert_eq!(split(&w, 11).unwrap_err(), AreaError::TooManyDrones { drones: 11, points: 10 });
        assert!(split(&w, 11).unwrap_err().to_string().contains("10 exploration point"));
        let area = |lo: f64, hi: f64| Area::new(&w.bounds, [lo, 0.0], [hi, 10.0]).unwrap_err();
        assert!(matches!(area(5.0, 4.0), AreaError::Inverted { .. }));
        assert!(area(5.0, 25.0).to_string().contains("world's bounds"));
        assert!(matches!(area(5.0, 5.8), AreaError::TooNarrow { .. }));
    }
}
