//! Our own messages (`uav_msgs`); each mirrors `wire/msg/uav_msgs/<Name>.msg` field by field.

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;
use serde_repr::{Deserialize_repr, Serialize_repr};

use super::{Header, Image, Point, Pose, Time, Vector3};

/// PX4 flight mode as reported in HEARTBEAT (`FcState.MODE_*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
#[allow(missing_docs)]
pub enum FlightMode {
    #[default]
    Unknown = 0,
    Manual = 1,
    Altctl = 2,
    Posctl = 3,
    Hold = 4,
    Takeoff = 5,
    Land = 6,
    Rtl = 7,
    Mission = 8,
    Offboard = 9,
    Stabilized = 10,
    Descend = 11,
    Termination = 12,
    Acro = 13,
}

/// Landed state from EXTENDED_SYS_STATE (`FcState.LANDED_*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
#[allow(missing_docs)]
pub enum LandedState {
    #[default]
    Undefined = 0,
    OnGround = 1,
    InAir = 2,
    Takeoff = 3,
    Landing = 4,
}

/// `uav_msgs/msg/FcState`: what the fc node knows about the flight controller.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FcState {
    /// Stamp of the latest flight-controller message.
    pub header: Header,
    /// Autopilot heartbeat seen within the last 3 s.
    pub connected: bool,
    /// Motors armed.
    pub armed: bool,
    /// Decoded flight mode.
    pub mode: FlightMode,
    /// Raw PX4 `custom_mode` from HEARTBEAT.
    pub custom_mode: u32,
    /// Landed state.
    pub landed_state: LandedState,
    /// Battery voltage.
    pub battery_voltage_v: f32,
    /// Remaining charge 0..1; NaN when unknown.
    pub battery_remaining: f32,
    /// The offboard setpoint stream is alive.
    pub offboard_signal_ok: bool,
    /// A failsafe is active.
    pub failsafe: bool,
    /// Estimator reset counter (jumps in the estimate).
    pub estimator_reset_counter: u8,
    /// Round trip of the last TIMESYNC with the autopilot, ms; NaN until measured.
    pub link_rtt_ms: f32,
    /// Last STATUSTEXT or refusal reason.
    pub status_text: String,
}

/// `uav_msgs/msg/Setpoint`: world-frame (ENU) trajectory setpoint; NaN components are not controlled.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Setpoint {
    /// Stamp and frame (`world`).
    pub header: Header,
    /// Position, m.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector3,
    /// Acceleration, m/s².
    pub acceleration: Vector3,
    /// Heading, rad (ENU: 0 = east, counter-clockwise).
    pub yaw_rad: f64,
    /// Heading rate, rad/s.
    pub yaw_rate_rad_s: f64,
}

/// Flight-controller commands (`FcCommand.*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum FcCommandKind {
    /// Arm the motors.
    Arm = 0,
    /// Disarm on the ground.
    Disarm = 1,
    /// Take off through offboard and hold.
    Takeoff = 2,
    /// Land where the vehicle is.
    Land = 3,
    /// Hold the current position.
    Hold = 4,
    /// Switch to offboard.
    Offboard = 5,
}

/// `uav_msgs/msg/FcCommand`: a request to the fc node's `uav/<id>/fc/cmd` service.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FcCommand {
    /// Send time.
    pub header: Header,
    /// What to do.
    pub command: FcCommandKind,
    /// Takeoff height above the current position, m.
    pub altitude_m: f64,
}

/// `uav_msgs/msg/FcCommandAck`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FcCommandAck {
    /// Answer time.
    pub header: Header,
    /// The command answered.
    pub command: FcCommandKind,
    /// Done.
    pub accepted: bool,
    /// Why not, or empty.
    pub reason: String,
}

/// `uav_msgs/msg/MarkerDetection`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerDetection {
    /// Dictionary id.
    pub marker_id: u32,
    /// Dictionary name, e.g. `DICT_4X4_50`.
    pub dictionary: String,
    /// Printed side length used for the pose.
    pub side_m: f64,
    /// Corners TL, TR, BR, BL as (x, y) pixel pairs.
    pub corners_px: [f64; 8],
    /// Marker pose in the camera's optical frame.
    pub camera_from_marker: Pose,
    /// Marker pose in the world frame through the body pose at the image stamp; NaN position when
    /// that pose is unknown.
    pub world_from_marker: Pose,
    /// RMS reprojection error of the corners.
    pub reprojection_error_px: f64,
    /// Row-major 6x6 covariance of `camera_from_marker`.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

/// `uav_msgs/msg/MarkerDetectionArray`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerDetectionArray {
    /// Image stamp and camera frame.
    pub header: Header,
    /// Markers found in the image.
    pub detections: Vec<MarkerDetection>,
}

/// How a viewpoint relates to its ideal placement (`Viewpoint.STATUS_*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum ViewpointStatus {
    /// Exactly where eqs. 3-4 put it.
    #[default]
    Ideal = 0,
    /// Moved to the nearest feasible place that sees the marker.
    Adjusted = 1,
    /// No feasible place found.
    Infeasible = 2,
}

/// `uav_msgs/msg/Viewpoint`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Viewpoint {
    /// `approach`, `TL`, `TR`, `BR` or `BL`.
    pub name: String,
    /// World position.
    pub position: Point,
    /// Heading facing the marker.
    pub yaw_rad: f64,
    /// Placement status.
    pub status: ViewpointStatus,
    /// Why it was adjusted or is infeasible.
    pub reason: String,
}

/// `uav_msgs/msg/InspectionTarget`: a marker turned into five viewpoints.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InspectionTarget {
    /// Stamp of the latest sighting.
    pub header: Header,
    /// Marker id.
    pub marker_id: u32,
    /// Fused marker pose.
    pub world_from_marker: Pose,
    /// Consistent sightings fused so far.
    pub sightings: u32,
    /// Standoff distance used.
    pub standoff_m: f64,
    /// Square side used.
    pub square_side_m: f64,
    /// Approach viewpoint.
    pub approach: Viewpoint,
    /// TL, TR, BR, BL.
    pub square: [Viewpoint; 4],
    /// All viewpoints feasible.
    pub feasible: bool,
    /// Why not.
    pub reason: String,
    /// The printed side the pose assumes, m: the mission's, else the depth camera's measurement,
    /// else the configured default.
    pub marker_side_m: f64,
    /// Non-empty: the mission's stated side and the measured one disagree (why); the spot is not
    /// to be inspected from where the stated side puts it.
    pub side_dispute: String,
    /// RMS distance of the agreeing sightings from the fused position, m: their scatter (the
    /// pose's drift adds to the estimate's error against the world).
    pub position_spread_m: f64,
}

/// Voxel classification on the wire (`MapDelta.STATE_*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum VoxelState {
    /// Never observed.
    #[default]
    Unknown = 0,
    /// Observed free.
    Free = 1,
    /// Observed occupied.
    Occupied = 2,
}

/// `uav_msgs/msg/MapDelta`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MapDelta {
    /// Stamp of the integration.
    pub header: Header,
    /// Version the delta applies to.
    pub from_version: u64,
    /// Version after applying it.
    pub to_version: u64,
    /// Voxel edge.
    pub resolution_m: f64,
    /// (x, y, z) key triples.
    pub keys: Vec<i32>,
    /// New state per key.
    pub states: Vec<VoxelState>,
}

/// `uav_msgs/msg/MapSnapshot`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Stamp.
    pub header: Header,
    /// Map version.
    pub version: u64,
    /// Voxel edge.
    pub resolution_m: f64,
    /// (x, y, z) key triples.
    pub keys: Vec<i32>,
    /// State per key.
    pub states: Vec<VoxelState>,
}

/// Operator commands (`MissionCommand.*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
pub enum CommandKind {
    /// Take off and run the mission.
    Start = 0,
    /// End the mission and land.
    Stop = 1,
    /// Hold, then land.
    Abort = 2,
    /// Hold position, keep the mission.
    Hold = 3,
    /// Continue after a hold.
    Resume = 4,
    /// Land now.
    Land = 5,
}

/// `uav_msgs/msg/MissionCommand`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionCommand {
    /// Send time.
    pub header: Header,
    /// What to do.
    pub command: CommandKind,
    /// Mission file text for `Start`; empty means the configured mission.
    pub mission: String,
    /// Sender id.
    pub issuer: String,
    /// Sender's sequence number, echoed in the ack.
    pub sequence: u64,
}

/// Mission phase (`MissionStatus.PHASE_*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
#[allow(missing_docs)]
pub enum MissionPhase {
    #[default]
    Idle = 0,
    TakingOff = 1,
    Exploring = 2,
    Inspecting = 3,
    Holding = 4,
    Landing = 5,
    Landed = 6,
    Completed = 7,
    Failed = 8,
    Aborted = 9,
}

impl MissionPhase {
    /// The mission is over in this phase (landed, completed, failed or aborted): mission time
    /// stops, and nothing more will happen until the next start.
    pub fn has_ended(self) -> bool {
        matches!(self, Self::Landed | Self::Completed | Self::Failed | Self::Aborted)
    }
}

/// `uav_msgs/msg/MissionCommandAck`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionCommandAck {
    /// Answer time.
    pub header: Header,
    /// Echo of the command's sequence.
    pub sequence: u64,
    /// Echo of the command.
    pub command: CommandKind,
    /// Accepted or refused.
    pub accepted: bool,
    /// Why it was refused, or what it changed.
    pub reason: String,
    /// Phase after the command.
    pub phase: MissionPhase,
}

/// `uav_msgs/msg/MissionStatus`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MissionStatus {
    /// Stamp.
    pub header: Header,
    /// Current phase.
    pub phase: MissionPhase,
    /// Mission name.
    pub mission_name: String,
    /// Exploration points reached.
    pub exploration_points_reached: u32,
    /// Exploration points in the mission.
    pub exploration_points_total: u32,
    /// Inspection spots found.
    pub spots_found: u32,
    /// Spots inspected.
    pub spots_inspected: u32,
    /// Spots skipped with a reason.
    pub spots_skipped: u32,
    /// Distance flown.
    pub distance_m: f64,
    /// Mission time: from the accepted start command to now, or to the mission's end once it has
    /// ended (landed, completed, failed or aborted: then it stays), s. The one definition every
    /// output uses (mission.json, status.json, the report, `watch`).
    pub elapsed_s: f64,
    /// When the start command was accepted, on the drone's clock (the header's); zero before a
    /// start. Mission time of a stamp `t` is `t - started`.
    pub started: Time,
    /// Last error, empty if none.
    pub last_error: String,
    /// Ground station seen.
    pub ground_link_ok: bool,
    /// Plans computed onboard.
    pub plans_onboard: u32,
    /// Plans computed on the ground.
    pub plans_ground: u32,
    /// Plans meant for the ground that were computed onboard (late, gone, no path, refused).
    pub plan_fallbacks: u32,
    /// The ground planner's last measured round trip (reply time less its compute time), ms; NaN
    /// before one was measured.
    pub ground_rtt_ms: f64,
    /// Times the drone stopped short of unseen space within its stopping distance ahead.
    pub unseen_stops: u32,
    /// Of those, times it turned its camera there first.
    pub unseen_looks: u32,
    /// Times it flew on into space that stayed unseen after it looked.
    pub unseen_blind: u32,
    /// The printed side of every marker not listed below that the running mission states, m; 0
    /// if it states none.
    pub stated_marker_side_m: f64,
    /// Markers the running mission states a side for, by id.
    pub stated_marker_ids: Vec<u32>,
    /// Their sides, m, in the order of `stated_marker_ids`.
    pub stated_marker_sides_m: Vec<f64>,
}

/// Task-node state (`TaskNode.STATE_*`).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
#[allow(missing_docs)]
pub enum TaskState {
    #[default]
    Waiting = 0,
    Enabled = 1,
    Running = 2,
    Postponed = 3,
    Accomplished = 4,
    Failed = 5,
}

/// `uav_msgs/msg/TaskNode`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TaskNode {
    /// Node id.
    pub id: u32,
    /// Parent id, -1 for the root.
    pub parent: i32,
    /// Task name, e.g. `inspect(DMG3)`.
    pub name: String,
    /// Bound to a behaviour.
    pub concrete: bool,
    /// State.
    pub state: TaskState,
    /// Attentional emphasis.
    pub emphasis: f64,
    /// Behaviour name for concrete nodes.
    pub behaviour: String,
    /// Why it waits.
    pub reason: String,
}

/// `uav_msgs/msg/ExecutiveState`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExecutiveState {
    /// Stamp.
    pub header: Header,
    /// Working memory.
    pub nodes: Vec<TaskNode>,
    /// Running node, -1 if none.
    pub active_node: i32,
}

impl ExecutiveState {
    /// The running node, if any.
    pub fn active(&self) -> Option<&TaskNode> {
        self.nodes.iter().find(|n| i64::from(n.id) == i64::from(self.active_node))
    }
}

/// `uav_msgs/msg/TrajectorySegment`: quintic per axis and yaw over `[0, duration_s]`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajectorySegment {
    /// Segment duration.
    pub duration_s: f64,
    /// Coefficients a0..a5 of x(t).
    pub x: [f64; 6],
    /// Coefficients of y(t).
    pub y: [f64; 6],
    /// Coefficients of z(t).
    pub z: [f64; 6],
    /// Coefficients of yaw(t).
    pub yaw: [f64; 6],
}

/// `uav_msgs/msg/PlanRequest`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanRequest {
    /// Stamp.
    pub header: Header,
    /// Requester's id for matching the reply.
    pub request_id: u64,
    /// Requester (drone id).
    pub requester: String,
    /// Start position.
    pub start: Point,
    /// Start velocity.
    pub start_velocity: Vector3,
    /// Goal position.
    pub goal: Point,
    /// Goal region radius.
    pub goal_tolerance_m: f64,
    /// Map version the requester holds.
    pub map_version: u64,
    /// Reply deadline.
    pub deadline: Time,
    /// Planning budget.
    pub budget_ms: u32,
    /// Drone radius plus margin.
    pub radius_m: f64,
    /// Cruise speed for the trajectory.
    pub cruise_speed_m_s: f64,
    /// Planner seed.
    pub seed: u64,
    /// The requester's flight volume, minimum corner (all zero with `bounds_max`: none given).
    pub bounds_min: Point,
    /// Its maximum corner.
    pub bounds_max: Point,
}

/// Planner outcome (`PlanReply.STATUS_*`), as OMPL's `PlannerStatus`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize_repr, Deserialize_repr)]
#[repr(u8)]
#[allow(missing_docs)]
pub enum PlanStatus {
    #[default]
    Exact = 0,
    Approximate = 1,
    Timeout = 2,
    InvalidStart = 3,
    InvalidGoal = 4,
    NoSolution = 5,
    Rejected = 6,
}

/// `uav_msgs/msg/PlanReply`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanReply {
    /// Stamp.
    pub header: Header,
    /// Echo of the request id.
    pub request_id: u64,
    /// Outcome.
    pub status: PlanStatus,
    /// Geometric path.
    pub path: Vec<Point>,
    /// Time-parametrised trajectory.
    pub trajectory: Vec<TrajectorySegment>,
    /// Path length.
    pub cost_m: f64,
    /// Map version used.
    pub map_version: u64,
    /// `onboard` or `ground/<gid>`.
    pub planner_host: String,
    /// Planning time.
    pub compute_time_ms: f64,
    /// Planner iterations.
    pub iterations: u64,
}

/// `uav_msgs/msg/NodeLoop`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NodeLoop {
    /// Node name.
    pub name: String,
    /// Mean loop time.
    pub mean_ms: f32,
    /// Worst loop time.
    pub max_ms: f32,
    /// Loops in the window.
    pub count: u64,
}

/// `uav_msgs/msg/Health`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Health {
    /// Stamp.
    pub header: Header,
    /// Process name.
    pub process: String,
    /// Percent of one core.
    pub cpu_process_pct: f32,
    /// Percent of all cores.
    pub cpu_system_pct: f32,
    /// Resident set size.
    pub memory_rss_bytes: u64,
    /// System memory in use.
    pub memory_system_used_bytes: u64,
    /// System memory.
    pub memory_system_total_bytes: u64,
    /// Per-node loop times.
    pub loops: Vec<NodeLoop>,
    /// Flight-controller round trip; NaN when unknown.
    pub link_rtt_ms: f32,
    /// Frames dropped by nodes that fell behind.
    pub dropped_frames: u64,
    /// Colour images the detection node searched for markers.
    pub detection_frames: u64,
    /// Colour images it left (over its rate, or while still busy with the previous one).
    pub detection_skipped_frames: u64,
    /// Markers it found, all images together.
    pub markers_detected: u64,
    /// Samples and requests the process's nodes received that did not decode.
    pub malformed_inputs: u64,
}

/// `uav_msgs/msg/InspectionCapture`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InspectionCapture {
    /// Capture time.
    pub header: Header,
    /// Marker id.
    pub marker_id: u32,
    /// `approach`, `TL`, `TR`, `BR`, `BL`.
    pub viewpoint: String,
    /// The image.
    pub image: Image,
    /// Body pose at capture (estimate).
    pub world_from_body: Pose,
    /// Marker corners in the image.
    pub marker_corners_px: [f64; 8],
    /// All four marker corners (from the fused marker pose) fall inside the image.
    pub marker_in_view: bool,
}

/// `uav_msgs/msg/Collision` (simulator ground truth).
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Collision {
    /// Contact time.
    pub header: Header,
    /// Vehicle index.
    pub vehicle: u32,
    /// Obstacle name (`floor`, `bounds`, or a box name).
    pub obstacle: String,
    /// Contact position.
    pub position: Point,
    /// Penetration depth.
    pub penetration_m: f64,
    /// Collisions counted so far for this vehicle.
    pub count: u64,
}
