//! `mission.json`: the machine-readable result of a mission, for scripts and CI. What the drone
//! believed (its targets, its captures' estimated poses, its executive's verdicts) next to the
//! simulator's truth (the vehicle's true pose at each capture, collisions), in the world frame of
//! the world file. Its schema is `schemas/mission.schema.json`.
//!
//! Times: `mission_time_s` is the drone's own mission time (from the accepted start to the
//! mission's end, `MissionStatus::elapsed_s`), and an event `*_at_s` is mission time at the
//! event's stamp: the stamp less `MissionStatus::started`. The report and `watch` say the same.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, UnitQuaternion};
use serde::Serialize;
use uav_autonomy::executive::Mission;
use uav_autonomy::executive::library::Source;
use uav_autonomy::fleet::Area;
use uav_autonomy::inspection::viewpoints::ideal;
use uav_autonomy::world::{World, marker_frame};
use uav_protocol::msg::{
    Collision, ExecutiveState, InspectionCapture, InspectionTarget, MarkerDetectionArray, MissionStatus,
    PoseStamped, TaskState,
};

/// Steps of the true path under this are noise, not flight, m.
const PATH_STEP_M: f64 = 0.05;

/// What the ground saw of one mission, as it happened.
#[derive(Debug, Default)]
pub struct Observer {
    /// True poses (stamp ns, pose), in order.
    truth: Vec<(u64, Isometry3<f64>)>,
    path_m: f64,
    path_anchor: Option<Point3<f64>>,
    captures: Vec<InspectionCapture>,
    targets: BTreeMap<u32, InspectionTarget>,
    executive: Option<ExecutiveState>,
    status: Option<MissionStatus>,
    collisions: u64,
    /// Each contact as the simulator reported it.
    contacts: Vec<Collision>,
    /// When the drone accepted the start (its status's `started`; until one is heard, when the
    /// start command was sent), ns.
    start_ns: u64,
    /// Stamp of each marker's first detection, ns.
    first_seen_ns: BTreeMap<u32, u64>,
    /// CPU time of the onboard process over the mission, s.
    onboard_cpu_s: Option<f64>,
}

impl Observer {
    /// A true pose from the simulator.
    pub fn truth(&mut self, pose: &PoseStamped) {
        let Some(p) = pose.pose.to_isometry() else { return };
        let here = Point3::from(p.translation.vector);
        match self.path_anchor {
            Some(a) if (here - a).norm() < PATH_STEP_M => {}
            Some(a) => {
                self.path_m += (here - a).norm();
                self.path_anchor = Some(here);
            }
            None => self.path_anchor = Some(here),
        }
        self.truth.push((pose.header.stamp.as_ns(), p));
    }

    /// A capture from the drone (its image is not kept).
    pub fn capture(&mut self, capture: &InspectionCapture) {
        let mut c = capture.clone();
        c.image.data = Vec::new();
        self.captures.push(c);
    }

    /// A target from the drone (the latest per marker is kept).
    pub fn target(&mut self, target: &InspectionTarget) {
        self.targets.insert(target.marker_id, target.clone());
    }

    /// The executive's state (the latest is kept).
    pub fn executive(&mut self, state: &ExecutiveState) {
        self.executive = Some(state.clone());
    }

    /// The mission status (the latest is kept).
    pub fn status(&mut self, status: &MissionStatus) {
        if status.started.as_ns() > 0 {
            self.start_ns = status.started.as_ns();
        }
        self.status = Some(status.clone());
    }

    /// The start command went out at `now_ns` (simulated time): mission time counts from here
    /// until the drone's status says when it accepted it.
    pub fn started(&mut self, now_ns: u64) {
        if self.start_ns == 0 {
            self.start_ns = now_ns;
        }
    }

    /// The markers of one image from the drone.
    pub fn detections(&mut self, array: &MarkerDetectionArray) {
        for d in &array.detections {
            self.first_seen_ns.entry(d.marker_id).or_insert(array.header.stamp.as_ns());
        }
    }

    /// The onboard process used `cpu_s` of CPU during the mission.
    pub fn onboard_cpu(&mut self, cpu_s: f64) {
        self.onboard_cpu_s = Some(cpu_s);
    }

    /// Seconds of mission time at stamp `ns`.
    fn mission_s(&self, ns: u64) -> f64 {
        ns.saturating_sub(self.start_ns) as f64 * 1e-9
    }

    /// A contact the simulator reported (with its count so far).
    pub fn collision(&mut self, contact: &Collision) {
        self.collisions = self.collisions.max(contact.count);
        self.contacts.push(contact.clone());
    }

    /// The contacts, for `mission.json`.
    fn contacts_json(&self) -> Vec<ContactJson> {
        self.contacts
            .iter()
            .map(|c| ContactJson {
                obstacle: c.obstacle.clone(),
                position_m: [c.position.x, c.position.y, c.position.z],
                penetration_m: c.penetration_m,
                at_s: self.mission_s(c.header.stamp.as_ns()),
            })
            .collect()
    }

    /// The closest the drone's sphere came to a box of `world` on the true poses, m.
    fn min_clearance_m(&self, world: &World) -> Option<f64> {
        self.truth
            .iter()
            .map(|(_, p)| {
                let at = Point3::from(p.translation.vector);
                world.boxes.iter().map(|b| b.signed_distance(&at)).fold(f64::INFINITY, f64::min)
            })
            .reduce(f64::min)
            .map(|d| d - world.drone.radius_m)
    }

    /// The true pose nearest `stamp_ns`.
    fn truth_at(&self, stamp_ns: u64) -> Option<Isometry3<f64>> {
        let i = self.truth.partition_point(|(t, _)| *t < stamp_ns);
        [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| self.truth.get(k))
            .min_by_key(|(t, _)| t.abs_diff(stamp_ns))
            .map(|(_, p)| *p)
    }

    /// The vehicle's true speed at `stamp_ns`, from the true poses a tenth of a second either
    /// side, m/s.
    fn true_speed_at(&self, stamp_ns: u64) -> Option<f64> {
        const HALF_NS: u64 = 50_000_000;
        let (a, b) = (self.truth_at(stamp_ns.saturating_sub(HALF_NS))?, self.truth_at(stamp_ns + HALF_NS)?);
        Some((b.translation.vector - a.translation.vector).norm() * 1e9 / (2 * HALF_NS) as f64)
    }
}

/// A pose as JSON: position and quaternion.
#[derive(Debug, Clone, Serialize)]
pub struct PoseJson {
    /// Position in the world frame, m.
    pub position_m: [f64; 3],
    /// Orientation, x, y, z, w.
    pub quaternion_xyzw: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseJson {
    fn from(p: &Isometry3<f64>) -> Self {
        let q = p.rotation.quaternion();
        Self {
            position_m: [p.translation.x, p.translation.y, p.translation.z],
            quaternion_xyzw: [q.i, q.j, q.k, q.w],
        }
    }
}

/// One viewpoint as flown.
#[derive(Debug, Clone, Serialize)]
pub struct ViewpointJson {
    /// `approach`, `TL`, `TR`, `BR` or `BL`.
    pub name: String,
    /// The vehicle's true position at the capture (simulator truth), m.
    pub true_position_m: Option<[f64; 3]>,
    /// Its true yaw then, rad.
    pub true_yaw_rad: Option<f64>,
    /// Its true speed then, m/s (a corner captured in passing is not at rest).
    pub true_speed_m_s: Option<f64>,
    /// Where the drone believed it was, m.
    pub estimated_position_m: Option<[f64; 3]>,
    /// Mission time of the capture, s.
    pub at_s: f64,
    /// A capture was published there.
    pub captured: bool,
    /// The marker (as the drone estimated it) was entirely in the image.
    pub marker_in_view: bool,
}

/// One marker of the world, or one the drone reported that the world does not have.
#[derive(Debug, Clone, Serialize)]
pub struct MarkerJson {
    /// Marker id.
    pub id: u32,
    /// `inspected`, `skipped` or `not_found`.
    pub status: String,
    /// Why it was skipped (or not finished).
    pub reason: String,
    /// The drone's fused estimate.
    pub estimated_pose: Option<PoseJson>,
    /// From the world file (`None` for a marker the world does not have: a false detection).
    pub true_pose: Option<PoseJson>,
    /// The printed side the drone placed it by (stated, else measured), m.
    pub side_m: Option<f64>,
    /// Its true side, from the world file, m.
    pub true_side_m: Option<f64>,
    /// Approach and square, in the order flown.
    pub viewpoints: Vec<ViewpointJson>,
    /// Mission time of its first detection, s.
    pub first_seen_at_s: Option<f64>,
    /// "Inspected at": mission time of its last capture (the inspection's end), s.
    pub inspected_at_s: Option<f64>,
    /// The drone whose verdict this is.
    pub drone: String,
}

/// Plans by where they were computed.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerJson {
    /// On the drone.
    pub onboard: u32,
    /// On a ground station.
    pub ground: u32,
    /// Meant for the ground, computed onboard (the ground was late, gone, or its path refused).
    pub fallbacks: u32,
    /// The ground planner's last round trip as the drone measured it (reply time less compute
    /// time), ms; absent if the ground never answered.
    pub ground_rtt_ms: Option<f64>,
}

/// Unseen space within the drone's stopping distance ahead, and what it did about it.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct UnseenJson {
    /// Times it stopped short of it.
    pub stops: u32,
    /// Of those, times it turned its camera there first.
    pub looks: u32,
    /// Times it flew on into space that stayed unseen after it looked.
    pub blind: u32,
}

/// `mission.json`.
#[derive(Debug, Clone, Serialize)]
pub struct MissionResult {
    /// The layout's version (`crate::json::SCHEMA_VERSION`).
    pub schema_version: u32,
    /// Every point reached, every marker inspected, no collision, the mission completed.
    pub success: bool,
    /// Why not, one line each (empty on success).
    pub failures: Vec<String>,
    /// The world's name.
    pub world: String,
    /// The simulator's seed.
    pub seed: u64,
    /// The mission's name.
    pub mission: String,
    /// Configured standoff, m.
    pub standoff_m: f64,
    /// Configured square side, m.
    pub square_side_m: f64,
    /// Mission time: simulated time from the accepted start to the mission's end, s.
    pub mission_time_s: f64,
    /// Length of the true path, m.
    pub distance_m: f64,
    /// Exploration points reached.
    pub exploration_points_reached: u32,
    /// Exploration points in the world.
    pub exploration_points_total: u32,
    /// Collisions on the simulator's truth.
    pub collisions: u64,
    /// Each of them: what was hit, where and when.
    pub contacts: Vec<ContactJson>,
    /// The closest the drone's sphere came to any box on the simulator's truth, m (negative:
    /// into it); absent without true poses.
    pub min_clearance_m: Option<f64>,
    /// The mission's final phase and last error.
    pub phase: String,
    /// The last error the drone reported.
    pub last_error: String,
    /// Every marker.
    pub markers: Vec<MarkerJson>,
    /// Plans by host.
    pub planner: PlannerJson,
    /// Unseen space ahead.
    pub unseen: UnseenJson,
    /// CPU time of the onboard process over the mission, s.
    pub onboard_cpu_s: Option<f64>,
    /// Of it, per simulated second.
    pub onboard_cpu_s_per_sim_s: Option<f64>,
    /// Each drone's share (one entry for a drone alone).
    pub drones: Vec<DroneJson>,
}

/// A contact on the simulator's truth.
#[derive(Debug, Clone, Serialize)]
pub struct ContactJson {
    /// `floor` (a hard impact), `bounds`, `uav/<id>` or a box's name.
    pub obstacle: String,
    /// Where the drone was, m.
    pub position_m: [f64; 3],
    /// How deep into it, m.
    pub penetration_m: f64,
    /// Mission time of the contact, s.
    pub at_s: f64,
}

/// One drone of the mission.
#[derive(Debug, Clone, Serialize)]
pub struct DroneJson {
    /// Drone id.
    pub id: String,
    /// The strip of the world it owned: its near corner (x, y), m.
    pub area_min_xy_m: [f64; 2],
    /// Its far corner, m.
    pub area_max_xy_m: [f64; 2],
    /// Its mission's final phase.
    pub phase: String,
    /// Its last error.
    pub last_error: String,
    /// Its mission time, s.
    pub mission_time_s: f64,
    /// Its true path, m.
    pub distance_m: f64,
    /// Points of its area reached.
    pub exploration_points_reached: u32,
    /// Points in its area.
    pub exploration_points_total: u32,
    /// Its collisions on the simulator's truth (with boxes, walls or other drones).
    pub collisions: u64,
    /// Markers it inspected.
    pub markers_inspected: Vec<u32>,
    /// Its plans by host.
    pub planner: PlannerJson,
    /// Unseen space ahead.
    pub unseen: UnseenJson,
    /// CPU time of its onboard process over the mission, s.
    pub onboard_cpu_s: Option<f64>,
}

/// The executive's verdict on marker `id`: its instance node's state and reason.
fn verdict(state: Option<&ExecutiveState>, param: &str, id: u32) -> Option<(TaskState, String)> {
    let suffix = format!("({param}[{id}])");
    let nodes = &state?.nodes;
    // The instance root: bound to the marker, its parent not.
    nodes
        .iter()
        .find(|n| {
            n.name.ends_with(&suffix)
                && nodes
                    .iter()
                    .find(|p| i64::from(p.id) == i64::from(n.parent))
                    .is_none_or(|p| !p.name.ends_with(&suffix))
        })
        .map(|n| (n.state, n.reason.clone()))
}

impl MissionResult {
    /// The result of `mission` flown by drone `drone_id` in `area` of `world`, from what `seen` saw.
    pub fn build(
        world: &World,
        area: &Area,
        drone_id: &str,
        mission: &Mission,
        seed: u64,
        seen: &Observer,
    ) -> Self {
        let param = mission
            .library
            .params
            .iter()
            .find(|(_, s)| **s == Source::Targets)
            .map_or_else(|| "DMG".to_string(), |(p, _)| p.clone());
        let mut ids: Vec<u32> = world.markers.iter().map(|m| m.id).collect();
        ids.extend(seen.targets.keys().filter(|id| !ids.contains(id)).copied().collect::<Vec<_>>());
        let markers: Vec<MarkerJson> = ids
            .into_iter()
            .map(|id| {
                let true_marker = world.markers.iter().find(|m| m.id == id);
                let truth = true_marker.map(|m| {
                    PoseJson::from(&marker_frame(
                        nalgebra::Vector3::from(m.center),
                        nalgebra::Vector3::from(m.normal),
                    ))
                });
                let estimated = seen.targets.get(&id).and_then(|t| t.world_from_marker.to_isometry());
                let (status, reason) = match verdict(seen.executive.as_ref(), &param, id) {
                    Some((TaskState::Accomplished, _)) => ("inspected", String::new()),
                    Some((TaskState::Failed, why)) => ("skipped", why),
                    Some((_, why)) => ("skipped", format!("the mission ended first ({why})")),
                    None if estimated.is_some() => ("skipped", "a target, but never allocated".into()),
                    None => ("not_found", String::new()),
                };
                let viewpoints = seen
                    .captures
                    .iter()
                    .filter(|c| c.marker_id == id)
                    .map(|c| {
                        let truth = seen.truth_at(c.header.stamp.as_ns());
                        let estimate = c.world_from_body.position;
                        ViewpointJson {
                            name: c.viewpoint.clone(),
                            true_position_m: truth
                                .map(|p| [p.translation.x, p.translation.y, p.translation.z]),
                            true_yaw_rad: truth.map(|p| yaw(&p.rotation)),
                            true_speed_m_s: seen.true_speed_at(c.header.stamp.as_ns()),
                            estimated_position_m: Some([estimate.x, estimate.y, estimate.z]),
                            at_s: seen.mission_s(c.header.stamp.as_ns()),
                            captured: true,
                            marker_in_view: c.marker_in_view,
                        }
                    })
                    .collect();
                let inspected_at_s = (status == "inspected")
                    .then(|| {
                        seen.captures
                            .iter()
                            .filter(|c| c.marker_id == id)
                            .map(|c| c.header.stamp.as_ns())
                            .max()
                    })
                    .flatten()
                    .map(|ns| seen.mission_s(ns));
                MarkerJson {
                    id,
                    first_seen_at_s: seen.first_seen_ns.get(&id).map(|&ns| seen.mission_s(ns)),
                    inspected_at_s,
                    status: status.to_string(),
                    reason,
                    estimated_pose: estimated.as_ref().map(PoseJson::from),
                    true_pose: truth,
                    side_m: seen.targets.get(&id).map(|t| t.marker_side_m),
                    true_side_m: true_marker.map(|m| m.side_m),
                    viewpoints,
                    drone: drone_id.to_string(),
                }
            })
            .collect();
        let status = seen.status.clone().unwrap_or_default();
        let planner = PlannerJson {
            onboard: status.plans_onboard,
            ground: status.plans_ground,
            fallbacks: status.plan_fallbacks,
            ground_rtt_ms: status.ground_rtt_ms.is_finite().then_some(status.ground_rtt_ms),
        };
        let unseen =
            UnseenJson { stops: status.unseen_stops, looks: status.unseen_looks, blind: status.unseen_blind };
        let points_total = area.apply(world).exploration_points.len() as u32;
        let drone = DroneJson {
            id: drone_id.to_string(),
            area_min_xy_m: [area.claim.min[0], area.claim.min[1]],
            area_max_xy_m: [area.claim.max[0], area.claim.max[1]],
            phase: format!("{:?}", status.phase),
            last_error: status.last_error.clone(),
            mission_time_s: status.elapsed_s,
            distance_m: seen.path_m,
            exploration_points_reached: status.exploration_points_reached,
            exploration_points_total: points_total,
            collisions: seen.collisions,
            markers_inspected: markers
                .iter()
                .filter(|m: &&MarkerJson| m.status == "inspected")
                .map(|m| m.id)
                .collect(),
            planner: planner.clone(),
            unseen,
            onboard_cpu_s: seen.onboard_cpu_s,
        };
        Self {
            schema_version: crate::json::SCHEMA_VERSION,
            success: false,
            failures: Vec::new(),
            world: world.name.clone(),
            seed,
            mission: mission.library.name.clone(),
            standoff_m: mission.viewpoints.standoff_m,
            square_side_m: mission.viewpoints.square_side_m,
            mission_time_s: status.elapsed_s,
            distance_m: seen.path_m,
            exploration_points_reached: status.exploration_points_reached,
            exploration_points_total: points_total,
            collisions: seen.collisions,
            contacts: seen.contacts_json(),
            min_clearance_m: seen.min_clearance_m(world),
            phase: format!("{:?}", status.phase),
            last_error: status.last_error,
            markers,
            planner,
            unseen,
            onboard_cpu_s: seen.onboard_cpu_s,
            onboard_cpu_s_per_sim_s: seen
                .onboard_cpu_s
                .filter(|_| status.elapsed_s > 0.0)
                .map(|c| c / status.elapsed_s),
            drones: vec![drone],
        }
        .judged()
    }

    /// One result for several drones, each part built for its own area (`build`): each marker
    /// with the verdict of the drone that inspected it, else of its owner (the area holding its
    /// true ideal approach), else of any drone that saw it; totals summed, time the longest.
    pub fn fleet(world: &World, areas: &[Area], mission: &Mission, mut parts: Vec<Self>) -> Option<Self> {
        if parts.len() <= 1 {
            return parts.pop();
        }
        let owner = |id: u32| {
            let m = world.markers.iter().find(|m| m.id == id)?;
            let frame = marker_frame(nalgebra::Vector3::from(m.center), nalgebra::Vector3::from(m.normal));
            let (approach, _) =
                ideal(&frame, mission.viewpoints.standoff_m, mission.viewpoints.square_side_m);
            areas.iter().position(|a| a.claims(&approach.position))
        };
        let mut ids: Vec<u32> = parts.iter().flat_map(|p| p.markers.iter().map(|m| m.id)).collect();
        ids.sort_unstable();
        ids.dedup();
        let markers = ids
            .into_iter()
            .filter_map(|id| {
                let entry = |k: usize| parts.get(k)?.markers.iter().find(|m| m.id == id);
                let inspected = (0..parts.len()).find_map(|k| entry(k).filter(|m| m.status == "inspected"));
                let seen = (0..parts.len()).find_map(|k| entry(k).filter(|m| m.status != "not_found"));
                inspected.or_else(|| owner(id).and_then(entry)).or(seen).or_else(|| entry(0)).cloned()
            })
            .collect();
        let failed = parts.iter().find(|p| p.phase != "Completed");
        let (phase, last_error) = failed.map_or_else(
            || ("Completed".to_string(), String::new()),
            |p| (p.phase.clone(), format!("drone {}: {}", p.drones[0].id, p.last_error)),
        );
        let mission_time_s = parts.iter().map(|p| p.mission_time_s).fold(0.0, f64::max);
        let cpu: Option<f64> = parts.iter().map(|p| p.onboard_cpu_s).sum();
        let first = &parts[0];
        Some(
            Self {
                schema_version: crate::json::SCHEMA_VERSION,
                success: false,
                failures: Vec::new(),
                world: first.world.clone(),
                seed: first.seed,
                mission: first.mission.clone(),
                standoff_m: first.standoff_m,
                square_side_m: first.square_side_m,
                mission_time_s,
                distance_m: parts.iter().map(|p| p.distance_m).sum(),
                exploration_points_reached: parts.iter().map(|p| p.exploration_points_reached).sum(),
                exploration_points_total: world.exploration_points.len() as u32,
                collisions: parts.iter().map(|p| p.collisions).sum(),
                contacts: parts.iter().flat_map(|p| p.contacts.iter().cloned()).collect(),
                min_clearance_m: parts.iter().filter_map(|p| p.min_clearance_m).reduce(f64::min),
                phase,
                last_error,
                markers,
                planner: PlannerJson {
                    onboard: parts.iter().map(|p| p.planner.onboard).sum(),
                    ground: parts.iter().map(|p| p.planner.ground).sum(),
                    fallbacks: parts.iter().map(|p| p.planner.fallbacks).sum(),
                    ground_rtt_ms: parts.iter().filter_map(|p| p.planner.ground_rtt_ms).reduce(f64::max),
                },
                unseen: UnseenJson {
                    stops: parts.iter().map(|p| p.unseen.stops).sum(),
                    looks: parts.iter().map(|p| p.unseen.looks).sum(),
                    blind: parts.iter().map(|p| p.unseen.blind).sum(),
                },
                onboard_cpu_s: cpu,
                // The fleet's onboard CPU per second of the mission.
                onboard_cpu_s_per_sim_s: cpu.filter(|_| mission_time_s > 0.0).map(|c| c / mission_time_s),
                drones: parts.into_iter().flat_map(|p| p.drones).collect(),
            }
            .judged(),
        )
    }
}

impl MissionResult {
    /// With `success` and `failures` filled in from the rest.
    fn judged(mut self) -> Self {
        self.failures = self.why_not();
        self.success = self.failures.is_empty();
        self
    }

    /// Why the mission did not succeed: a point not reached, a marker not inspected (or one the
    /// world does not have), a collision. Empty if it did.
    fn why_not(&self) -> Vec<String> {
        let mut why = Vec::new();
        if self.phase != "Completed" {
            why.push(format!("the mission ended {} ({})", self.phase, self.last_error));
        }
        if self.exploration_points_reached < self.exploration_points_total {
            why.push(format!(
                "{} of {} exploration points reached",
                self.exploration_points_reached, self.exploration_points_total
            ));
        }
        for m in &self.markers {
            let reason = if m.reason.is_empty() { String::new() } else { format!(": {}", m.reason) };
            if m.true_pose.is_none() {
                why.push(format!("marker {} was reported but the world has none", m.id));
            } else if m.status != "inspected" {
                why.push(format!("marker {} {}{reason}", m.id, m.status));
            }
        }
        if self.collisions > 0 {
            why.push(format!("{} collision(s)", self.collisions));
        }
        why
    }
}

fn yaw(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().2
}

#[cfg(test)]
mod tests {
    use uav_protocol::msg::{Header, Pose, TaskNode};

    use super::*;

    fn world() -> World {
        World::from_json(include_str!("../../config/worlds/arena_5x5.json"), "arena").unwrap()
    }

    fn node(id: u32, parent: i32, name: &str, state: TaskState, reason: &str) -> TaskNode {
        TaskNode { id, parent, name: name.into(), state, reason: reason.into(), ..TaskNode::default() }
    }

    #[test]
    fn markers_get_the_executives_verdict_and_captures_the_true_pose() {
        let mission = Mission::parse(uav_autonomy::executive::DEFAULT_MISSION, "built-in").unwrap();
        let mut seen = Observer::default();
        for k in 0..10u64 {
            let pose = PoseStamped {
                header: Header::new(k * 100_000_000, "world"),
                pose: Pose::new(nalgebra::Vector3::new(k as f64, 0.0, 1.5), UnitQuaternion::identity()),
            };
            seen.truth(&pose);
        }
        seen.capture(&InspectionCapture {
            header: Header::new(310_000_000, "world"),
            marker_id: 2,
            viewpoint: "approach".into(),
            world_from_body: Pose::new(nalgebra::Vector3::new(3.1, 0.0, 1.5), UnitQuaternion::identity()),
            marker_in_view: true,
            ..InspectionCapture::default()
        });
        seen.target(&InspectionTarget {
            marker_id: 2,
            world_from_marker: Pose::new(nalgebra::Vector3::new(4.0, 2.5, 0.7), UnitQuaternion::identity()),
            ..InspectionTarget::default()
        });
        seen.executive(&ExecutiveState {
            nodes: vec![
                node(0, -1, "mission", TaskState::Running, ""),
                node(1, 0, "inspect(DMG[2])", TaskState::Accomplished, ""),
                node(2, 1, "approach(DMG[2])", TaskState::Accomplished, ""),
            ],
            ..ExecutiveState::default()
        });
        let w = world();
        let r = MissionResult::build(&w, &Area::whole(&w.bounds), "1", &mission, 7, &seen);
        assert_eq!(r.seed, 7);
        assert!((r.distance_m - 9.0).abs() < 1e-9, "{}", r.distance_m);
        let m1 = r.markers.iter().find(|m| m.id == 1).unwrap();
        assert_eq!(m1.status, "not_found");
        let m2 = r.markers.iter().find(|m| m.id == 2).unwrap();
        assert_eq!(m2.status, "inspected");
        let v = &m2.viewpoints[0];
        assert_eq!(v.true_position_m, Some([3.0, 0.0, 1.5]), "the true pose nearest the capture's stamp");
        assert_eq!(v.estimated_position_m, Some([3.1, 0.0, 1.5]));
        assert!(m2.true_pose.is_some() && m2.estimated_pose.is_some());
        assert!(r.success == r.failures.is_empty() && !r.success, "points not reached: {:?}", r.failures);
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(crate::json::unitless_floats(&json), Vec::<String>::new(), "every number names its unit");
    }

    #[test]
    fn a_fleet_takes_each_markers_verdict_from_the_drone_that_inspected_it() {
        let w = world();
        let mission = Mission::parse(uav_autonomy::executive::DEFAULT_MISSION, "built-in").unwrap();
        let areas = uav_autonomy::fleet::split(&w, 2).unwrap();
        let part = |k: usize, inspected: u32, unclaimed: Option<u32>| {
            let mut seen = Observer::default();
            let mut nodes = vec![node(0, -1, "mission", TaskState::Running, "")];
            nodes.push(node(1, 0, &format!("inspect(DMG[{inspected}])"), TaskState::Accomplished, ""));
            seen.executive(&ExecutiveState { nodes, ..ExecutiveState::default() });
            for id in std::iter::once(inspected).chain(unclaimed) {
                seen.target(&InspectionTarget {
                    marker_id: id,
                    world_from_marker: Pose::new(
                        nalgebra::Vector3::new(2.0, 2.0, 1.0),
                        UnitQuaternion::identity(),
                    ),
                    ..InspectionTarget::default()
                });
            }
            seen.status(&MissionStatus {
                phase: uav_protocol::msg::MissionPhase::Completed,
                elapsed_s: 100.0 + k as f64,
                exploration_points_reached: 2,
                ..MissionStatus::default()
            });
            MissionResult::build(&w, &areas[k], &(k + 1).to_string(), &mission, 3, &seen)
        };
        // Drone 1 inspected marker 2 and saw marker 1 (another's); drone 2 inspected marker 1.
        let parts = vec![part(0, 2, Some(1)), part(1, 1, None)];
        assert_eq!(parts[0].exploration_points_total, 2, "its own area's points");
        assert_eq!(parts[0].markers.iter().find(|m| m.id == 1).unwrap().status, "skipped");
        let r = MissionResult::fleet(&w, &areas, &mission, parts).unwrap();
        assert!(r.failures.is_empty(), "{:?}", r.failures);
        for (id, drone) in [(1, "2"), (2, "1")] {
            let m = r.markers.iter().find(|m| m.id == id).unwrap();
            assert_eq!((m.status.as_str(), m.drone.as_str()), ("inspected", drone));
        }
        assert_eq!((r.exploration_points_reached, r.exploration_points_total), (4, 4));
        assert_eq!(r.mission_time_s, 101.0, "the longest drone's");
        assert_eq!(r.drones.len(), 2);
        assert_eq!(r.drones[1].markers_inspected, vec![1]);
    }
}
