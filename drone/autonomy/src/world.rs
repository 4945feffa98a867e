//! The world file (`config/worlds/*.json`): bounds, boxes with yaw, markers, exploration points.
//!
//! Loading validates what a simulator and a planner rely on, with errors naming the item: every box
//! inside the bounds, every marker centred on a face of its box with the face's outward normal, every
//! exploration point inside the bounds and outside every box.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// How far a marker centre may be from its face plane, metres.
const ON_FACE_TOLERANCE_M: f64 = 0.02;

/// Room the drone keeps around it where it starts and on its way up, m: a take-off drifts by a few
/// centimetres.
pub const START_CLEARANCE_M: f64 = 0.05;

/// A world that failed to load.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WorldError {
    /// Not valid JSON for the schema.
    #[error("{file}: {reason}")]
    Parse {
        /// Source.
        file: String,
        /// Parser message with line and column.
        reason: String,
    },
    /// Parsed, but geometrically wrong.
    #[error("{file}: {item}: {reason}")]
    Invalid {
        /// Source.
        file: String,
        /// The offending item, e.g. `boxes[3] (wall_W1)`.
        item: String,
        /// What is wrong.
        reason: String,
    },
}

/// Axis-aligned bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Minimum corner, m.
    pub min: [f64; 3],
    /// Maximum corner, m.
    pub max: [f64; 3],
}

impl Bounds {
    /// True if `p` lies inside (boundary included).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] - 1e-9 && p[i] <= self.max[i] + 1e-9)
    }
}

/// A box obstacle rotated by `yaw_deg` about z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldBox {
    /// Unique name.
    pub name: String,
    /// Kind (tank, wall, ...), informative.
    #[serde(default)]
    pub kind: String,
    /// Centre, m.
    pub center: [f64; 3],
    /// Full edge lengths, m.
    pub size: [f64; 3],
    /// Rotation about z, degrees.
    #[serde(default)]
    pub yaw_deg: f64,
}

impl WorldBox {
    /// World-from-box rotation.
    pub fn rotation(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians())
    }

    /// Half extents.
    pub fn half_extents(&self) -> Vector3<f64> {
        Vector3::from(self.size) * 0.5
    }

    /// The point expressed in the box frame.
    pub fn to_local(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rotation().inverse() * (p - Point3::from(self.center))
    }

    /// True if `p` is strictly inside the box.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let local = self.to_local(p);
        let h = self.half_extents();
        (0..3).all(|i| local[i].abs() < h[i] - 1e-9)
    }

    /// Signed distance from `p` to the box surface: positive outside, negative inside.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let q = self.to_local(p).abs() - self.half_extents();
        let outside = q.map(|c| c.max(0.0)).norm();
        outside + q.max().min(0.0)
    }

    /// The eight corners in the world frame.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let h = self.half_extents();
        let r = self.rotation();
        let c = Point3::from(self.center);
        std::array::from_fn(|i| {
            let s = Vector3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            c + r * h.component_mul(&s)
        })
    }
}

/// A square fiducial marker on a box face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldMarker {
    /// Dictionary id.
    pub id: u32,
    /// Centre on the face, m.
    pub center: [f64; 3],
    /// Outward unit normal of the face.
    pub normal: [f64; 3],
    /// Printed side (black square), m.
    pub side_m: f64,
    /// Name of the box carrying it.
    pub on_box: String,
}

/// Drone parameters the world assumes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldDrone {
    /// Collision radius, m.
    pub radius_m: f64,
}

impl Default for WorldDrone {
    fn default() -> Self {
        Self { radius_m: 0.35 }
    }
}

/// A whole world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Name (goes into results).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Flight volume.
    pub bounds: Bounds,
    /// Obstacles.
    pub boxes: Vec<WorldBox>,
    /// Inspection spots.
    pub markers: Vec<WorldMarker>,
    /// Points the mission explores, in order of definition.
    pub exploration_points: Vec<[f64; 3]>,
    /// Drone shape.
    #[serde(default)]
    pub drone: WorldDrone,
    /// Where vehicle 0 stands on the floor before take-off (x, y), m; without it, the free floor
    /// place nearest below the first exploration point ([`World::start_xy`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<[f64; 2]>,
    /// How a generated world was made and what it expects of a mission
    /// ([`crate::worldgen`]); absent from hand-made worlds. The simulator and the drone ignore it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generated: Option<Generated>,
}

/// How a generated world was made, and the outcome each of its markers should have.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Generated {
    /// `plant` or `arena`.
    pub site: String,
    /// The generator's seed.
    pub seed: u64,
    /// Every exploration point is at least this far from every box and the bounds, m.
    pub min_clearance_m: f64,
    /// The radius every point was shown reachable with, through free space, m.
    pub reach_radius_m: f64,
    /// The standoff the outcomes assume, m.
    pub standoff_m: f64,
    /// The square side the outcomes assume, m.
    pub square_side_m: f64,
    /// Per marker, what a mission with those sizes should come to.
    pub expected: Vec<ExpectedMarker>,
}

/// What a mission should make of one marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedMarker {
    /// The marker's id.
    pub id: u32,
    /// The outcome.
    pub outcome: Outcome,
    /// Why it is adjusted or not inspectable (empty when ideal).
    #[serde(default)]
    pub reason: String,
}

/// A marker's expected outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Inspected from where eqs. 3-4 put the viewpoints with the configured standoff and square.
    Ideal,
    /// Inspected, from viewpoints the geometry makes the drone adjust.
    Adjusted,
    /// Not inspectable (no reachable place sees it whole): the mission must refuse it, with a reason.
    NotInspectable,
}

impl Outcome {
    /// True if the mission should inspect the marker.
    pub fn inspectable(self) -> bool {
        self != Self::NotInspectable
    }
}

impl World {
    /// Parses and validates a world; `file` names the source in errors.
    pub fn from_json(text: &str, file: &str) -> Result<Self, WorldError> {
        let world: Self = serde_json::from_str(text)
            .map_err(|e| WorldError::Parse { file: file.into(), reason: e.to_string() })?;
        world.validate(file)?;
        Ok(world)
    }

    /// Reads, parses and validates a world file.
    pub fn load(path: &std::path::Path) -> Result<Self, WorldError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| WorldError::Parse { file: file.clone(), reason: format!("cannot read: {e}") })?;
        Self::from_json(&text, &file)
    }

    /// The box named `name`.
    pub fn find_box(&self, name: &str) -> Option<&WorldBox> {
        self.boxes.iter().find(|b| b.name == name)
    }

    /// Clearance of the drone's sphere centred at `p`: its distance to the nearest box or wall of
    /// the bounds less its radius, m (negative when it touches or is inside).
    pub fn clearance_m(&self, p: &Point3<f64>) -> f64 {
        let walls = (0..3)
            .map(|i| (p[i] - self.bounds.min[i]).min(self.bounds.max[i] - p[i]))
            .fold(f64::INFINITY, f64::min);
        let boxes = self.boxes.iter().map(|b| b.signed_distance(p)).fold(f64::INFINITY, f64::min);
        walls.min(boxes) - self.drone.radius_m
    }

    /// Where vehicle 0 stands before take-off (x, y): the world's `start` if it gives one, else the
    /// free floor place nearest below the first exploration point (the bounds' corner plus a metre
    /// without points), with the column above it free up to that point's height.
    pub fn start_xy(&self) -> [f64; 2] {
        if let Some(s) = self.start {
            return s;
        }
        let below = self.exploration_points.first().copied().unwrap_or([
            self.bounds.min[0] + 1.0,
            self.bounds.min[1] + 1.0,
            self.bounds.min[2] + 1.0,
        ]);
        self.free_floor_near([below[0], below[1]], below[2]).unwrap_or([below[0], below[1]])
    }

    /// The free floor place nearest `xy` (within 10 m, on a 5 cm grid) where the drone stands with
    /// [`START_CLEARANCE_M`] to spare and rises straight up to `up_to_z_m` as freely.
    pub fn free_floor_near(&self, xy: [f64; 2], up_to_z_m: f64) -> Option<[f64; 2]> {
        const STEP_M: f64 = 0.05;
        let r = self.drone.radius_m;
        let floor = self.bounds.min[2] + r;
        let top = up_to_z_m.max(floor);
        let free = |x: f64, y: f64| {
            let mut z = floor;
            loop {
                // Off the floor: the sphere resting on it touches it by construction.
                let walls_xy = (x - self.bounds.min[0])
                    .min(self.bounds.max[0] - x)
                    .min(y - self.bounds.min[1])
                    .min(self.bounds.max[1] - y);
                let p = Point3::new(x, y, z);
                let boxes = self.boxes.iter().map(|b| b.signed_distance(&p)).fold(f64::INFINITY, f64::min);
                if walls_xy.min(boxes) - r < START_CLEARANCE_M {
                    return false;
                }
                if z >= top {
                    return true;
                }
                z = (z + STEP_M).min(top);
            }
        };
        let n = (10.0 / STEP_M) as i32;
        let mut cells: Vec<(i32, i32)> = (-n..=n).flat_map(|i| (-n..=n).map(move |j| (i, j))).collect();
        cells.retain(|&(i, j)| i * i + j * j <= n * n);
        cells.sort_by_key(|&(i, j)| (i * i + j * j, i, j));
        cells
            .into_iter()
            .map(|(i, j)| [xy[0] + f64::from(i) * STEP_M, xy[1] + f64::from(j) * STEP_M])
            .find(|c| free(c[0], c[1]))
    }

    fn validate(&self, file: &str) -> Result<(), WorldError> {
        let invalid = |item: String, reason: String| WorldError::Invalid { file: file.into(), item, reason };
        if (0..3).any(|i| self.bounds.max[i] <= self.bounds.min[i]) {
            return Err(invalid("bounds".into(), "max must exceed min on every axis".into()));
        }
        for (i, b) in self.boxes.iter().enumerate() {
            let item = format!("boxes[{i}] ({})", b.name);
            if b.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(invalid(item, "size must be positive".into()));
            }
            if self.boxes[..i].iter().any(|o| o.name == b.name) {
                return Err(invalid(item, "duplicate box name".into()));
            }
            if let Some(c) = b.corners().iter().find(|c| !self.bounds.contains(c)) {
                return Err(invalid(
                    item,
                    format!("corner ({:.2}, {:.2}, {:.2}) is outside the bounds", c.x, c.y, c.z),
                ));
            }
        }
        for (i, m) in self.markers.iter().enumerate() {
            let item = format!("markers[{i}] (id {})", m.id);
            let Some(b) = self.find_box(&m.on_box) else {
                return Err(invalid(item, format!("on_box `{}` names no box", m.on_box)));
            };
            if !(m.side_m.is_finite() && m.side_m > 0.0) {
                return Err(invalid(item, "side_m must be positive".into()));
            }
            marker_on_face(b, m).map_err(|reason| invalid(item, reason))?;
            if self.markers[..i].iter().any(|o| o.id == m.id) {
                return Err(invalid(format!("markers[{i}] (id {})", m.id), "duplicate marker id".into()));
            }
        }
        if let Some([x, y]) = self.start {
            let r = self.drone.radius_m;
            let stand = Point3::new(x, y, self.bounds.min[2] + r);
            if !(x.is_finite() && y.is_finite() && self.bounds.contains(&stand)) {
                return Err(invalid("start".into(), "outside the bounds".into()));
            }
            if let Some(b) = self.boxes.iter().find(|b| b.signed_distance(&stand) < r) {
                return Err(invalid(
                    "start".into(),
                    format!("the drone standing there touches `{}`", b.name),
                ));
            }
        }
        for (i, p) in self.exploration_points.iter().enumerate() {
            let item = format!("exploration_points[{i}]");
            let p = Point3::from(*p);
            if !self.bounds.contains(&p) {
                return Err(invalid(item, "outside the bounds".into()));
            }
            if let Some(b) = self.boxes.iter().find(|b| b.contains(&p)) {
                return Err(invalid(item, format!("inside obstacle `{}`", b.name)));
            }
        }
        Ok(())
    }
}

/// Checks that the marker's normal is a face normal of `b` and its centre lies on that face, with the
/// whole marker within the face.
fn marker_on_face(b: &WorldBox, m: &WorldMarker) -> Result<(), String> {
    let n_world = Vector3::from(m.normal);
    if (n_world.norm() - 1.0).abs() > 1e-3 {
        return Err("normal must be a unit vector".into());
    }
    let n_local = b.rotation().inverse() * n_world;
    let axis = (0..3)
        .find(|&a| (n_local[a].abs() - 1.0).abs() < 1e-3)
        .ok_or("normal is not a face normal of its box")?;
    let local = b.to_local(&Point3::from(m.center));
    let h = b.half_extents();
    let face = h[axis] * n_local[axis].signum();
    if (local[axis] - face).abs() > ON_FACE_TOLERANCE_M {
        return Err(format!(
            "centre is {:.3} m from the face its normal points out of",
            (local[axis] - face).abs()
        ));
    }
    let half_side = m.side_m * 0.5;
    for other in (0..3).filter(|&a| a != axis) {
        if local[other].abs() + half_side > h[other] + 1e-9 {
            return Err("marker extends past the edge of its face".into());
        }
    }
    Ok(())
}

/// The marker frame (x right as seen from the front, y up, z out of the face) for a face normal.
pub fn marker_frame(center: Vector3<f64>, normal: Vector3<f64>) -> Isometry3<f64> {
    let z = normal.normalize();
    let up = if z.z.abs() > 0.9 { Vector3::y() } else { Vector3::z() };
    let x = up.cross(&z).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(Translation3::from(center), UnitQuaternion::from_rotation_matrix(&r))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> String {
        std::fs::read_to_string(format!("{}/../../config/worlds/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    #[test]
    fn shipped_worlds_load() {
        let plant = World::from_json(&shipped("plant_20x10.json"), "plant").unwrap();
        assert_eq!((plant.boxes.len(), plant.markers.len(), plant.exploration_points.len()), (10, 3, 10));
        let arena = World::from_json(&shipped("arena_5x5.json"), "arena").unwrap();
        assert_eq!(arena.markers.len(), 2);
    }

    fn edit(f: impl FnOnce(&mut serde_json::Value)) -> Result<World, WorldError> {
        let mut v: serde_json::Value = serde_json::from_str(&shipped("arena_5x5.json")).unwrap();
        f(&mut v);
        World::from_json(&v.to_string(), "arena")
    }

    #[test]
    fn errors_name_the_item() {
        let err = edit(|v| v["boxes"][1]["center"][0] = 4.9.into()).unwrap_err().to_string();
        assert!(err.contains("boxes[1] (box_east)") && err.contains("outside the bounds"), "{err}");
        let err = edit(|v| v["markers"][0]["center"][1] = 2.0.into()).unwrap_err().to_string();
        assert!(err.contains("markers[0] (id 1)") && err.contains("from the face"), "{err}");
        let err =
            edit(|v| v["markers"][0]["normal"] = serde_json::json!([0.0, 1.0, 0.0])).unwrap_err().to_string();
        assert!(err.contains("from the face"), "{err}");
        let err = edit(|v| v["exploration_points"][0] = serde_json::json!([2.5, 2.5, 0.5]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("exploration_points[0]") && err.contains("stack_center"), "{err}");
        let err = edit(|v| v["boxes"][0]["colour"] = "red".into()).unwrap_err().to_string();
        assert!(err.contains("unknown field `colour`"), "{err}");
    }

    #[test]
    fn the_start_is_the_free_floor_nearest_below_the_first_point() {
        // The arena's first point (1.5, 1.5) has the floor below it free: the start is there.
        let arena = World::from_json(&shipped("arena_5x5.json"), "arena").unwrap();
        assert_eq!(arena.start_xy(), [1.5, 1.5]);
        // A crate below it: the start moves beside the crate, with the take-off room to spare.
        let crated = edit(|v| {
            v["boxes"].as_array_mut().unwrap().push(serde_json::json!(
                {"name": "crate", "center": [1.5, 1.5, 0.3], "size": [0.6, 0.6, 0.6]}
            ));
        })
        .unwrap();
        let [x, y] = crated.start_xy();
        let standing = Point3::new(x, y, crated.drone.radius_m);
        let b = crated.find_box("crate").unwrap();
        let gap = b.signed_distance(&standing) - crated.drone.radius_m;
        assert!((START_CLEARANCE_M..START_CLEARANCE_M + 0.06).contains(&gap), "{x} {y}: {gap}");
        // A start the file gives wins, and one inside a box is refused.
        let given = edit(|v| v["start"] = serde_json::json!([3.0, 1.0])).unwrap();
        assert_eq!(given.start_xy(), [3.0, 1.0]);
        let err = edit(|v| v["start"] = serde_json::json!([2.5, 2.5])).unwrap_err().to_string();
        assert!(err.contains("start") && err.contains("stack_center"), "{err}");
    }

    #[test]
    fn signed_distance_to_a_yawed_box() {
        let b = WorldBox {
            name: "b".into(),
            kind: String::new(),
            center: [1.0, 1.0, 1.0],
            size: [2.0, 1.0, 2.0],
            yaw_deg: 90.0,
        };
        // Yawed by 90 degrees the 2 m side lies along y.
        assert!((b.signed_distance(&Point3::new(1.0, 2.5, 1.0)) - 0.5).abs() < 1e-9);
        assert!((b.signed_distance(&Point3::new(2.5, 1.0, 1.0)) - 1.0).abs() < 1e-9);
        assert!((b.signed_distance(&Point3::new(1.0, 1.0, 1.0)) + 0.5).abs() < 1e-9);
        let corner = b.signed_distance(&Point3::new(2.5, 3.0, 1.0));
        assert!((corner - (1.0f64 + 1.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn yawed_boxes_rotate_their_faces() {
        let b = WorldBox {
            name: "b".into(),
            kind: String::new(),
            center: [5.0, 5.0, 1.0],
            size: [2.0, 1.0, 2.0],
            yaw_deg: 90.0,
        };
        // After 90 degrees the 2 m side runs along y: the +x face is 0.5 m from the centre.
        let m = WorldMarker {
            id: 1,
            center: [5.5, 5.0, 1.0],
            normal: [1.0, 0.0, 0.0],
            side_m: 0.2,
            on_box: "b".into(),
        };
        assert_eq!(marker_on_face(&b, &m), Ok(()));
        assert!(b.contains(&Point3::new(5.0, 5.9, 1.0)));
        assert!(!b.contains(&Point3::new(5.9, 5.0, 1.0)));
    }
}
