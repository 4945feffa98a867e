//! Worlds nobody tuned for: a seeded generator of plant-like halls and arenas in the world file's
//! schema, each validated as it is made and carrying what a mission should make of it.
//!
//! A world is laid out ([`layout`]), its markers (0.1 to 0.3 m, on vertical faces at varied
//! heights) are put where an exploration point's look-around sees them, and its exploration
//! points (at the mission's height, each at least `min_clearance_m` from every box and wall) are
//! spread over the free space. Then it is checked: every point, the take-off column above the
//! start and the inspection viewpoints are reached through free space by a sphere of the planning
//! radius ([`reach`]); a layout that fails is drawn again. Each marker's expected outcome comes from
//! the same viewpoint placement the drone runs ([`crate::inspection::viewpoints::place`]), on the
//! true geometry: ideal, adjusted, or not inspectable with the reason.
//!
//! ```
//! use uav_autonomy::worldgen::{GenParams, Site, generate};
//! let world = generate(&GenParams::new(Site::Arena, 7)).unwrap();
//! assert!(world.markers.len() >= 2);
//! assert_eq!(world.generated.as_ref().unwrap().expected.len(), world.markers.len());
//! ```

mod layout;
pub mod reach;

use nalgebra::{Point3, Vector3};
use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::inspection::viewpoints::{Placement, ViewpointParams, place};
use crate::plan::env::{DroneShape, Environment, Validity};
use crate::world::{
    ExpectedMarker, Generated, Outcome, World, WorldBox, WorldDrone, WorldMarker, marker_frame,
};
use reach::Reach;

/// What kind of site.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Site {
    /// A plant-like hall: tanks, pipe racks on posts, walls, columns, skids, yawed blocks.
    Plant,
    /// A small arena of cardboard boxes and stacks.
    Arena,
}

impl Site {
    /// `plant` or `arena`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Arena => "arena",
        }
    }
}

impl std::str::FromStr for Site {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "plant" => Ok(Self::Plant),
            "arena" => Ok(Self::Arena),
            other => Err(format!("unknown site `{other}` (plant or arena)")),
        }
    }
}

/// How to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct GenParams {
    /// The kind of site.
    pub site: Site,
    /// The seed: the same seed, the same world.
    pub seed: u64,
    /// The mission's inspection sizes, which the expected outcomes assume.
    pub viewpoints: ViewpointParams,
    /// The mission's flight height, m (exploration points are there).
    pub flight_height_m: f64,
    /// The heights, relative to a point, the drone looks around at, m.
    pub look_heights_m: Vec<f64>,
    /// Every exploration point is at least this far from every box and wall, m.
    pub min_clearance_m: f64,
    /// The sphere shown to reach every point, m (the navigator's planning radius).
    pub reach_radius_m: f64,
    /// The drone's own radius, m.
    pub drone_radius_m: f64,
}

impl GenParams {
    /// The defaults for `site`, with the inspection sizes and heights of the shipped missions
    /// (`explore_inspect.toml` for a plant, `arena.toml` for an arena).
    pub fn new(site: Site, seed: u64) -> Self {
        let viewpoints = match site {
            Site::Plant => ViewpointParams::default(),
            Site::Arena => ViewpointParams {
                standoff_m: 1.0,
                square_side_m: 0.4,
                min_standoff_m: 0.6,
                min_square_side_m: 0.2,
                ..ViewpointParams::default()
            },
        };
        Self {
            site,
            seed,
            viewpoints,
            flight_height_m: 1.5,
            look_heights_m: match site {
                Site::Plant => vec![0.0],
                Site::Arena => vec![0.0, -0.6],
            },
            min_clearance_m: 0.5,
            reach_radius_m: 0.45,
            drone_radius_m: 0.35,
        }
    }
}

/// No valid world came of a seed.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("no valid {site} world from seed {seed} in {tries} layouts: the last failed as {last}")]
pub struct GenError {
    /// The site.
    pub site: &'static str,
    /// The seed.
    pub seed: u64,
    /// Layouts tried.
    pub tries: u32,
    /// Why the last one failed.
    pub last: String,
}

/// Layouts tried per seed before giving up.
const TRIES: u32 = 40;
/// The printed sides markers get, m.
const MARKER_SIDES_M: [f64; 5] = [0.1, 0.15, 0.2, 0.25, 0.3];
/// A marker is found from where its side spans at least this many pixels of the colour camera
/// (640 px over 69 deg: 466 px focal length); the detector needs its 6x6 cells resolved.
const SIGHTING_MIN_PX: f64 = 24.0;
/// The colour camera's focal length, px.
const FOCAL_PX: f64 = 466.0;
/// Sightings from farther than this do not count, m.
const SIGHTING_MAX_M: f64 = 4.0;
/// Nor from nearer, m.
const SIGHTING_MIN_M: f64 = 1.0;
/// Nor from more than this above or below the marker's centre, deg (the level camera sees 27).
const SIGHTING_ELEVATION_DEG: f64 = 18.0;
/// Nor more than this off the marker's normal, deg.
const SIGHTING_OBLIQUE_DEG: f64 = 50.0;

/// Generates the world of `params` (the same params, the same world).
pub fn generate(params: &GenParams) -> Result<World, GenError> {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0x0005_eed0_fa11_5175);
    let mut last = String::new();
    for _ in 0..TRIES {
        match attempt(params, &mut rng) {
            Ok(w) => return Ok(w),
            Err(why) => last = why,
        }
    }
    Err(GenError { site: params.site.name(), seed: params.seed, tries: TRIES, last })
}

/// One layout, or why it is no good.
fn attempt(params: &GenParams, rng: &mut ChaCha8Rng) -> Result<World, String> {
    let layout = match params.site {
        Site::Plant => layout::plant(rng),
        Site::Arena => layout::arena(rng),
    };
    let bounds = layout.bounds;
    let boxes = layout.boxes();
    let mut world = World {
        name: format!("{}_gen_{}", params.site.name(), params.seed),
        description: String::new(),
        bounds,
        boxes,
        markers: Vec::new(),
        exploration_points: Vec::new(),
        drone: WorldDrone { radius_m: params.drone_radius_m },
        start: None,
        generated: None,
    };
    let z = params.flight_height_m;
    let mut reach = Reach::new(&world, params.reach_radius_m);
    let candidates = free_points(&world, z, params.min_clearance_m);
    let Some(&first) = candidates.choose(rng) else { return Err("no free place at flight height".into()) };
    // The drone starts on the free floor nearest below the first point (no `start` in the file:
    // the simulator finds it as it would for a user's world) and rises to it.
    let start = world
        .free_floor_near([first.x, first.y], z)
        .ok_or_else(|| "no free floor place near the first point".to_string())?;
    if !reach.flood_from(&first) {
        return Err("the first point is not free".into());
    }
    if !reach.reaches(&Point3::new(start[0], start[1], z), &world) {
        return Err("the first point is not reached from above the start".into());
    }
    let reachable: Vec<Point3<f64>> =
        candidates.into_iter().filter(|p| reach.reaches(p, &world) && p != &first).collect();
    let (n_markers, n_points) = match params.site {
        Site::Plant => (rng.random_range(3..=5), rng.random_range(8..=10)),
        Site::Arena => (rng.random_range(2..=3), rng.random_range(4..=5)),
    };
    let mut points = vec![first];
    let mut ids: Vec<u32> = (0..50).collect();
    ids.shuffle(rng);
    let mut faces = marker_faces(&world);
    faces.shuffle(rng);
    for (b, normal, along) in faces {
        if world.markers.len() >= n_markers {
            break;
        }
        let side = *MARKER_SIDES_M.choose(rng).unwrap_or(&0.2);
        let Some(marker) = marker_on(&world, &world.boxes[b], normal, along, side, params, rng) else {
            continue;
        };
        // Too near another marker and the two fight over one look.
        if world.markers.iter().any(|m| (Point3::from(m.center) - Point3::from(marker.center)).norm() < 1.5) {
            continue;
        }
        let seen_from = points.iter().chain(&reachable).copied().filter(|p| sees(&world, p, &marker, params));
        let seen_from: Vec<Point3<f64>> = seen_from.collect();
        if seen_from.is_empty() {
            continue;
        }
        if !points.iter().any(|p| sees(&world, p, &marker, params)) {
            let Some(&p) = seen_from.choose(rng) else { continue };
            points.push(p);
        }
        let id = ids[world.markers.len()];
        world.markers.push(WorldMarker { id, ..marker });
    }
    if world.markers.len() < n_markers.min(2) {
        return Err(format!("only {} markers found a face seen from a point", world.markers.len()));
    }
    // The rest of the points: the farthest from those chosen, some near obstacles (a point with
    // only the stated clearance is what a user's site has).
    while points.len() < n_points {
        let near = rng.random_bool(0.3);
        let pool: Vec<&Point3<f64>> = reachable
            .iter()
            .filter(|p| !near || world.clearance_m(p) + world.drone.radius_m < params.min_clearance_m + 0.15)
            .collect();
        let far = pool.iter().max_by(|a, b| nearest(a, &points).total_cmp(&nearest(b, &points)));
        match far {
            Some(p) if nearest(p, &points) >= 1.5 => points.push(**p),
            _ if near => {}
            _ => break,
        }
    }
    if points.len() < n_points.min(4) {
        return Err(format!("only {} exploration points fit", points.len()));
    }
    world.exploration_points = points.iter().map(|p| [round_cm(p.x), round_cm(p.y), round_cm(p.z)]).collect();
    world.markers.sort_by_key(|m| m.id);
    let expected = world.markers.iter().map(|m| expect(&world, m, params, &reach)).collect();
    world.generated = Some(Generated {
        site: params.site.name().into(),
        seed: params.seed,
        min_clearance_m: params.min_clearance_m,
        reach_radius_m: params.reach_radius_m,
        standoff_m: params.viewpoints.standoff_m,
        square_side_m: params.viewpoints.square_side_m,
        expected,
    });
    world.description = describe(&world);
    // What loading checks, checked now: a generated world must load.
    let text = serde_json::to_string(&world).map_err(|e| e.to_string())?;
    World::from_json(&text, &world.name).map_err(|e| e.to_string())
}

fn round_cm(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn nearest(p: &Point3<f64>, points: &[Point3<f64>]) -> f64 {
    points.iter().map(|q| (p - q).norm()).fold(f64::INFINITY, f64::min)
}

/// Places at flight height `z_m` on a 0.25 m lattice with at least `clearance_m` to every box and
/// wall (the drone's radius included in neither).
fn free_points(world: &World, z_m: f64, clearance_m: f64) -> Vec<Point3<f64>> {
    let b = &world.bounds;
    let step = 0.25;
    let (nx, ny) = (((b.max[0] - b.min[0]) / step) as i32, ((b.max[1] - b.min[1]) / step) as i32);
    (1..nx)
        .flat_map(|i| (1..ny).map(move |j| (i, j)))
        .map(|(i, j)| Point3::new(b.min[0] + f64::from(i) * step, b.min[1] + f64::from(j) * step, z_m))
        .filter(|p| world.clearance_m(p) + world.drone.radius_m >= clearance_m)
        .collect()
}

/// Vertical faces a marker may go on: (box index, outward normal, half extent across the face).
fn marker_faces(world: &World) -> Vec<(usize, Vector3<f64>, f64)> {
    let mut faces = Vec::new();
    for (i, b) in world.boxes.iter().enumerate() {
        // Posts are too thin, and a pipe's face is no place for a crack check here.
        if b.kind == "post" || b.kind == "pipe_rack" {
            continue;
        }
        let h = b.half_extents();
        let r = b.rotation();
        for (axis, across) in [(0, h.y), (1, h.x)] {
            for sign in [-1.0, 1.0] {
                let mut n = Vector3::zeros();
                n[axis] = sign;
                if across * 2.0 >= 0.45 && b.size[2] >= 0.5 {
                    faces.push((i, r * n, across));
                }
            }
        }
    }
    faces
}

/// A marker of `side_m` on `b`'s face with outward `normal`, at a random place across it and a
/// random height the mission's look-arounds can see; none if the face is too small for it.
fn marker_on(
    world: &World,
    b: &WorldBox,
    normal: Vector3<f64>,
    across_m: f64,
    side_m: f64,
    params: &GenParams,
    rng: &mut ChaCha8Rng,
) -> Option<WorldMarker> {
    let half = side_m / 2.0 + 0.05;
    let (zlo, zhi) = (b.center[2] - b.size[2] / 2.0 + half, b.center[2] + b.size[2] / 2.0 - half);
    // The heights a look-around sees a marker at from a metre or two away.
    let looks = params.look_heights_m.iter().map(|h| params.flight_height_m + h);
    let (lo, hi) =
        looks.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| (lo.min(z - 0.6), hi.max(z + 0.5)));
    let (zlo, zhi) = (zlo.max(lo).max(0.3), zhi.min(hi).min(world.bounds.max[2] - 0.3));
    if zlo > zhi || across_m < half {
        return None;
    }
    let z = rng.random_range(zlo..=zhi);
    let across = rng.random_range(-(across_m - half)..=(across_m - half));
    let face_centre = Point3::from(b.center) + normal * face_half(b, &normal);
    let tangent = Vector3::z().cross(&normal).normalize();
    let c = face_centre + tangent * across;
    // The normal is a face normal turned by the box's yaw: unit as it is, rounding kept off it.
    Some(WorldMarker {
        id: 0,
        center: [round_mm(c.x), round_mm(c.y), round_mm(z)],
        normal: [normal.x, normal.y, 0.0],
        side_m,
        on_box: b.name.clone(),
    })
}

fn round_mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// How far `b`'s face with outward `normal` is from its centre.
fn face_half(b: &WorldBox, normal: &Vector3<f64>) -> f64 {
    let local = b.rotation().inverse() * normal;
    let h = b.half_extents();
    (local.x.abs() * h.x + local.y.abs() * h.y).max(1e-3)
}

/// True if a look-around at `p` (at any of the mission's look heights) sees `m`: near enough for
/// its size, not too steep or oblique, and nothing in between.
fn sees(world: &World, p: &Point3<f64>, m: &WorldMarker, params: &GenParams) -> bool {
    let centre = Point3::from(m.center);
    let normal = Vector3::from(m.normal);
    let max_m = (FOCAL_PX * m.side_m / SIGHTING_MIN_PX).min(SIGHTING_MAX_M);
    params.look_heights_m.iter().any(|h| {
        let eye = Point3::new(p.x, p.y, p.z + h);
        let to_eye = eye - centre;
        let d = to_eye.norm();
        let flat = to_eye.xy().norm();
        let elevation = to_eye.z.abs().atan2(flat).to_degrees();
        let oblique = (to_eye.dot(&normal) / d).clamp(-1.0, 1.0).acos().to_degrees();
        (SIGHTING_MIN_M..=max_m).contains(&d)
            && elevation <= SIGHTING_ELEVATION_DEG
            && oblique <= SIGHTING_OBLIQUE_DEG
            && clear_line(world, &(centre + normal * 0.05), &eye)
    })
}

/// True if no box comes within 2 cm of the segment `a`-`b`.
fn clear_line(world: &World, a: &Point3<f64>, b: &Point3<f64>) -> bool {
    let length = (b - a).norm();
    let dir = (b - a) / length.max(1e-9);
    let mut t = 0.0;
    while t <= length {
        let q = a + dir * t;
        let d = world.boxes.iter().map(|bx| bx.signed_distance(&q)).fold(f64::INFINITY, f64::min);
        if d < 0.02 {
            return false;
        }
        t += d.max(0.01);
    }
    true
}

/// What a mission with `params`' sizes should make of each marker of any `world` (a user's, or
/// a shipped one): as for a generated world, from the start the simulator takes.
pub fn expected_outcomes(world: &World, params: &GenParams) -> Vec<ExpectedMarker> {
    let mut reach = Reach::new(world, params.reach_radius_m);
    let [x, y] = world.start_xy();
    let above = Point3::new(x, y, world.exploration_points.first().map_or(params.flight_height_m, |p| p[2]));
    let flooded = reach.flood_from(&above);
    world
        .markers
        .iter()
        .map(|m| {
            if flooded {
                expect(world, m, params, &reach)
            } else {
                ExpectedMarker {
                    id: m.id,
                    outcome: Outcome::NotInspectable,
                    reason: "the drone cannot rise from its start".into(),
                }
            }
        })
        .collect()
}

/// What a mission should make of `m` in `world`: the viewpoint placement the drone runs, on the
/// true geometry, then every viewpoint reached from the start.
fn expect(world: &World, m: &WorldMarker, params: &GenParams, reach: &Reach) -> ExpectedMarker {
    let env = Environment::world(world);
    let validity = Validity::new(&env, DroneShape::Sphere { radius_m: params.drone_radius_m }, 0.1, 0.1);
    let frame = marker_frame(Vector3::from(m.center), Vector3::from(m.normal));
    let vp = ViewpointParams { marker_side_m: m.side_m, ..params.viewpoints };
    let placed = place(&frame, &vp, &validity);
    let (outcome, reason) = match placed.placement {
        Placement::Infeasible => (Outcome::NotInspectable, placed.reason),
        Placement::Ideal => (Outcome::Ideal, String::new()),
        Placement::Adjusted => (Outcome::Adjusted, placed.reason),
    };
    if outcome.inspectable() {
        let all = std::iter::once(&placed.approach).chain(&placed.square);
        if let Some(v) = all.clone().find(|v| !reach.reaches(&v.position, world)) {
            let p = v.position;
            return ExpectedMarker {
                id: m.id,
                outcome: Outcome::NotInspectable,
                reason: format!(
                    "the {} viewpoint at ({:.2}, {:.2}, {:.2}) cannot be reached",
                    v.name, p.x, p.y, p.z
                ),
            };
        }
    }
    ExpectedMarker { id: m.id, outcome, reason }
}

/// The world's description: what it holds and what it expects.
fn describe(world: &World) -> String {
    let g = world.generated.as_ref();
    let count = |o: Outcome| g.map_or(0, |g| g.expected.iter().filter(|e| e.outcome == o).count());
    format!(
        "Generated {} ({:.1} x {:.1} x {:.1} m): {} boxes, {} markers ({} ideal, {} adjusted, {} not inspectable), {} exploration points.",
        g.map_or("", |g| g.site.as_str()),
        world.bounds.max[0] - world.bounds.min[0],
        world.bounds.max[1] - world.bounds.min[1],
        world.bounds.max[2] - world.bounds.min[2],
        world.boxes.len(),
        world.markers.len(),
        count(Outcome::Ideal),
        count(Outcome::Adjusted),
        count(Outcome::NotInspectable),
        world.exploration_points.len()
    )
}

#[cfg(test)]
mod tests;
