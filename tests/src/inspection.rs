//! The acceptance check of the inspections in a `mission.json`, against the true geometry:
//! every marker inspected, its approach and four viewpoints within 0.2 m and 10 degrees of where
//! the same placement puts them from the true marker pose in the true geometry (or, where that
//! geometry needs them adjusted, at a place that is free, sees the marker (its edges within the
//! camera's field of view) and lies within 0.5 m and 30 degrees of where the true geometry moves
//! them), each captured with
//! the true marker entirely in the true camera's image.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde_json::Value;
use uav_autonomy::camera::CameraModel;
use uav_autonomy::executive::Mission;
use uav_autonomy::inspection::viewpoints::{Placement, Viewpoint, ViewpointParams, place, problem};
use uav_autonomy::plan::env::{DroneShape, Environment, Validity};
use uav_autonomy::world::World;

/// What is wrong with the inspections in `result` (a `mission.json`) of `mission` on `world`;
/// empty if nothing is.
pub fn inspection_problems(result: &Value, world: &World, mission: &Mission) -> Vec<String> {
    let mut why = Vec::new();
    if result["world"] != world.name.as_str() {
        why.push(format!("the result is of world {}, not {}", result["world"], world.name));
    }
    if result["collisions"] != 0 {
        why.push(format!("{} collision(s)", result["collisions"]));
    }
    if result["standoff_m"] != mission.viewpoints.standoff_m {
        why.push(format!(
            "standoff {} m, the mission says {} m",
            result["standoff_m"], mission.viewpoints.standoff_m
        ));
    }
    let no_markers = Vec::new();
    let markers = result["markers"].as_array().unwrap_or(&no_markers);
    if markers.len() != world.markers.len() {
        why.push(format!("{} markers reported, the world has {}", markers.len(), world.markers.len()));
    }
    let env = Environment::world(world);
    let validity = Validity::new(&env, DroneShape::Sphere { radius_m: 0.35 }, 0.1, 0.1);
    for truth in &world.markers {
        let Some(m) = markers.iter().find(|m| m["id"] == truth.id) else {
            why.push(format!("marker {} not reported", truth.id));
            continue;
        };
        if m["status"] != "inspected" {
            why.push(format!("marker {} {}: {}", truth.id, m["status"], m["reason"]));
            continue;
        }
        why.extend(marker_problems(m, truth, mission, &validity, Adjusted::NearTruths));
    }
    why
}

/// An adjusted viewpoint may be this far from where the true geometry moves it, m and degrees:
/// the drone moves it in its own map, from its own estimate of the marker.
const ADJUSTED_OFF_M: f64 = 0.5;
/// See [`ADJUSTED_OFF_M`].
const ADJUSTED_TURNED_DEG: f64 = 30.0;

/// The simulator's colour camera (config/sim.toml: 640x480, 69 deg across) on its default mount.
fn colour_camera() -> (CameraModel, Isometry3<f64>) {
    let f = 320.0 / (69.0f64.to_radians() / 2.0).tan();
    let mount = uav_autonomy::camera_mount::forward_camera(Vector3::new(0.1, 0.0, 0.0), 0.0);
    (CameraModel::pinhole(640, 480, f, f, 319.5, 239.5), mount)
}

/// Where an adjusted viewpoint may be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Adjusted {
    /// Near where the true geometry moves it (a shipped world, whose adjustments are known).
    NearTruths,
    /// Anywhere free in truth that sees the whole marker (a site nobody tuned for: the drone's map
    /// may find another good place than the true geometry's nearest one).
    AnyGoodPlace,
}

/// What is wrong with the inspection of one marker (`m`, its entry in a `mission.json` whose
/// status is `inspected`) of `world`: the checks of [`inspection_problems`], adjusted viewpoints
/// judged as `adjusted` says.
pub fn inspected_marker_problems(
    m: &Value,
    truth: &uav_autonomy::world::WorldMarker,
    mission: &Mission,
    world: &World,
    adjusted: Adjusted,
) -> Vec<String> {
    let env = Environment::world(world);
    let validity = Validity::new(&env, DroneShape::Sphere { radius_m: 0.35 }, 0.1, 0.1);
    marker_problems(m, truth, mission, &validity, adjusted)
}

fn marker_problems(
    m: &Value,
    truth: &uav_autonomy::world::WorldMarker,
    mission: &Mission,
    validity: &Validity<'_>,
    adjusted: Adjusted,
) -> Vec<String> {
    let mut why = Vec::new();
    let frame = uav_autonomy::world::marker_frame(Vector3::from(truth.center), Vector3::from(truth.normal));
    let params = ViewpointParams { marker_side_m: truth.side_m, ..mission.viewpoints };
    let expected = place(&frame, &params, validity);
    let (marker, normal) = (Point3::from(truth.center), Vector3::from(truth.normal));
    if expected.placement == Placement::Infeasible {
        return vec![format!(
            "marker {}: the true geometry has no viewpoints: {}",
            truth.id, expected.reason
        )];
    }
    let no_viewpoints = Vec::new();
    let flown = m["viewpoints"].as_array().unwrap_or(&no_viewpoints);
    let names: Vec<&str> = flown.iter().map(|v| v["name"].as_str().unwrap_or("?")).collect();
    if names != ["approach", "TL", "TR", "BR", "BL"] {
        return vec![format!("marker {}: viewpoints {names:?}", truth.id)];
    }
    let (camera, mount) = colour_camera();
    // A flown viewpoint sees the marker if its edge is within the camera's vertical half field of
    // view: the placement keeps 5 degrees less, for the flight's position error.
    let half_vfov_deg = (f64::from(camera.height) / 2.0 / camera.fy).atan().to_degrees();
    let in_view = ViewpointParams { max_elevation_deg: half_vfov_deg, ..params };
    for (v, want) in flown.iter().zip(std::iter::once(&expected.approach).chain(&expected.square)) {
        let number = |x: &Value| x.as_f64().unwrap_or(f64::NAN);
        let position = Point3::new(
            number(&v["true_position_m"][0]),
            number(&v["true_position_m"][1]),
            number(&v["true_position_m"][2]),
        );
        let yaw = number(&v["true_yaw_rad"]);
        let off = (position - want.position).norm();
        let turned = uav_fc::frames::wrap_pi(yaw - want.yaw_rad).abs().to_degrees();
        // Where the true geometry needs no adjustment, the viewpoint is where eqs. 3-4 put it;
        // where it does, the drone's map may adjust differently: a place that is free, sees the
        // marker and is near where the true geometry moves it will do.
        let feasible = problem(&Viewpoint { position, ..*want }, &marker, &normal, validity, &in_view);
        let near =
            adjusted == Adjusted::AnyGoodPlace || (off <= ADJUSTED_OFF_M && turned <= ADJUSTED_TURNED_DEG);
        // On a site nobody tuned for, the drone's map (a voxel generous) may adjust what the true
        // geometry would not: any good place is an inspection from the right place.
        let may_adjust = expected.placement != Placement::Ideal || adjusted == Adjusted::AnyGoodPlace;
        let adjusted_ok = may_adjust && feasible.is_none() && near;
        if !((off <= 0.2 && turned <= 10.0) || adjusted_ok) {
            why.push(format!(
                "marker {} {}: {off:.2} m, {turned:.1} deg off the ideal ({:?}: {feasible:?})",
                truth.id, want.name, expected.placement
            ));
        }
        if v["captured"] != true {
            why.push(format!("marker {} {}: no capture", truth.id, want.name));
        }
        // The true marker in the true camera at the true pose.
        let body =
            Isometry3::from_parts(position.coords.into(), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw));
        let camera_from_marker = (body * mount).inverse() * frame;
        let half = truth.side_m / 2.0;
        for c in [[-half, half], [half, half], [half, -half], [-half, -half]] {
            let px = camera.project(&(camera_from_marker * Point3::new(c[0], c[1], 0.0)));
            if !px.is_some_and(|[x, y]| (0.0..640.0).contains(&x) && (0.0..480.0).contains(&y)) {
                why.push(format!("marker {} out of view at {}: corner at {px:?}", truth.id, want.name));
                break;
            }
        }
    }
    why
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

    #[test]
    fn a_result_that_missed_finds_its_problems_named() {
        let world =
            World::load(std::path::Path::new(&format!("{ROOT}/config/worlds/arena_5x5.json"))).unwrap();
        let text = std::fs::read_to_string(format!("{ROOT}/config/missions/arena.toml")).unwrap();
        let mission = Mission::parse(&text, "arena.toml").unwrap();
        let result = serde_json::json!({
            "world": world.name,
            "collisions": 1,
            "standoff_m": mission.viewpoints.standoff_m,
            "markers": [
                {"id": 1, "status": "skipped", "reason": "no way there", "viewpoints": []},
                {"id": 2, "status": "inspected", "viewpoints": [
                    {"name": "approach", "true_position_m": [0.5, 0.5, 1.5], "true_yaw_rad": 0.0, "captured": true},
                    {"name": "TL", "true_position_m": [0.5, 0.5, 1.5], "true_yaw_rad": 0.0, "captured": false},
                    {"name": "TR", "true_position_m": [0.5, 0.5, 1.5], "true_yaw_rad": 0.0, "captured": true},
                    {"name": "BR", "true_position_m": [0.5, 0.5, 1.5], "true_yaw_rad": 0.0, "captured": true},
                    {"name": "BL", "true_position_m": [0.5, 0.5, 1.5], "true_yaw_rad": 3.0, "captured": true}
                ]}
            ]
        });
        let problems = inspection_problems(&result, &world, &mission);
        let has = |s: &str| problems.iter().any(|p| p.contains(s));
        assert!(has("1 collision"), "{problems:#?}");
        assert!(has("marker 1 \"skipped\": \"no way there\""), "{problems:#?}");
        assert!(has("marker 2 approach:") && has("marker 2 TL: no capture"), "{problems:#?}");
        assert!(has("marker 2 out of view at BL"), "{problems:#?}");
    }
}
