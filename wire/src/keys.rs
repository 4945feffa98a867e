//! The only place key expressions exist.
//!
//! Every drone key is `uav/<id>/<suffix>`, so many drones share one Zenoh network; ground stations use
//! `ground/<gid>/...` and the simulator `sim/...`. [`TABLE`] holds each key's message type, nominal
//! rate, QoS, size limit and who may send on it (the access control is generated from it); typed
//! builders ([`pose`], [`setpoint`], ...) return a [`Key<T>`] whose message type is fixed at compile
//! time, and [`parse`] turns a concrete key back into its drone id and table entry.

use std::fmt;
use std::marker::PhantomData;

use crate::msg::{self, Message};

/// How samples on a key are delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Qos {
    /// High-rate state: only the newest sample matters; dropped under congestion, sent express.
    LatestWins,
    /// Commands, missions, detections, map deltas: never dropped; the publisher blocks instead.
    Reliable,
}

/// What kind of Zenoh entity serves a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Publisher/subscriber.
    Topic,
    /// Queryable/querier (request type is the spec's type; the reply type is in `reply_type`).
    Service,
    /// Liveliness token.
    Liveliness,
}

/// Who owns the key space a key lives in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// `uav/<id>/<suffix>`.
    Drone,
    /// `ground/<gid>/<suffix>`.
    Ground,
    /// `sim/<suffix>`.
    Sim,
    /// `sim/truth/<id>/<suffix>`.
    SimVehicle,
}

/// The largest message a key carries, request or reply: a receiver treats a larger one as
/// malformed before decoding it, and a sender refuses to build one, so no peer can make a node
/// decode (and allocate for) more than the key needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    /// States, commands, stamps: 256 KiB.
    Small,
    /// Lists that grow with the site (detections, targets, plans, the executive's memory): 4 MiB.
    Medium,
    /// Camera frames, up to 4K RGBA with room to spare: 48 MiB.
    Frame,
    /// The occupancy map, its deltas and clouds: 128 MiB (a 20 x 10 m plant's snapshot is a few MB).
    Map,
}

impl Size {
    /// The limit in bytes, CDR encapsulation header included.
    pub const fn max_bytes(self) -> usize {
        match self {
            Self::Small => 256 << 10,
            Self::Medium => 4 << 20,
            Self::Frame => 48 << 20,
            Self::Map => 128 << 20,
        }
    }
}

/// The largest message any key carries (`Size::Map`): the limit of keys outside the table, and
/// the Zenoh transport's reassembly limit in the embedded configuration.
pub const MAX_BYTES: usize = Size::Map.max_bytes();

/// The size limit of the samples on concrete key `key`: its row's, or [`MAX_BYTES`] for a key
/// outside the table (the ROS 2 face's).
pub fn max_bytes(key: &str) -> usize {
    parse(key).map_or(MAX_BYTES, |(_, spec)| spec.size.max_bytes())
}

/// A member of the fleet, as the key table names who may send on a key (Zenoh's access control is
/// generated from these columns: `security::access_control` in uav-protocol).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Member {
    /// Any member of the fleet.
    Anyone,
    /// The drone whose id the key carries (`uav/<id>/...`).
    Drone,
    /// The operator: the ground station.
    Operator,
    /// The simulator (in flight, the drone's own drivers, which speak for the drone).
    Sim,
}

/// One row of the key table.
#[derive(Debug, PartialEq)]
pub struct KeySpec {
    /// Key space.
    pub scope: Scope,
    /// Suffix after the id (or after `sim/`).
    pub suffix: &'static str,
    /// ROS 2 type name of the samples (or of the request for services).
    pub type_name: &'static str,
    /// Reply type for services, empty otherwise.
    pub reply_type: &'static str,
    /// Nominal rate; 0 for event-driven keys.
    pub rate_hz: f64,
    /// Delivery.
    pub qos: Qos,
    /// Entity kind.
    pub kind: Kind,
    /// Largest message.
    pub size: Size,
    /// Who publishes (topic), holds the token (liveliness) or answers (service).
    pub sender: Member,
    /// Who may call a service; `Anyone` for topics and tokens, which anyone may hear.
    pub asker: Member,
}

impl KeySpec {
    /// The key expression matching this row for every drone (`uav/*/pose`).
    pub fn pattern(&self) -> String {
        match self.scope {
            Scope::Drone => format!("uav/*/{}", self.suffix),
            Scope::Ground => format!("ground/*/{}", self.suffix),
            Scope::Sim => format!("sim/{}", self.suffix),
            Scope::SimVehicle => format!("sim/truth/*/{}", self.suffix),
        }
    }

    /// The concrete key of this row for one owner id (ignored for `Scope::Sim`).
    pub fn key_for(&self, id: &Id) -> String {
        match self.scope {
            Scope::Drone => format!("uav/{id}/{}", self.suffix),
            Scope::Ground => format!("ground/{id}/{}", self.suffix),
            Scope::Sim => format!("sim/{}", self.suffix),
            Scope::SimVehicle => format!("sim/truth/{id}/{}", self.suffix),
        }
    }
}

macro_rules! specs {
    ($($(#[$doc:meta])* $name:ident: $scope:ident, $suffix:literal, $ty:ty, $reply:ty, $rate:expr,
        $qos:ident, $kind:ident, $size:ident, $sender:ident, $asker:ident;)*) => {
        $($(#[$doc])* pub static $name: KeySpec = KeySpec {
            scope: Scope::$scope,
            suffix: $suffix,
            type_name: <$ty as Message>::TYPE_NAME,
            reply_type: <$reply as Message>::TYPE_NAME,
            rate_hz: $rate,
            qos: Qos::$qos,
            kind: Kind::$kind,
            size: Size::$size,
            sender: Member::$sender,
            asker: Member::$asker,
        };)*
        /// Every key the system uses.
        pub static TABLE: &[&KeySpec] = &[$(&$name),*];
    };
}

/// Marker type for liveliness tokens, which carry no payload.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct Alive;
impl Message for Alive {
    const TYPE_NAME: &'static str = "";
}

/// The reply type of a row that is not a service.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct NoReply;
impl Message for NoReply {
    const TYPE_NAME: &'static str = "";
}

specs! {
    /// Liveliness token of a drone.
    DRONE_ALIVE: Drone, "alive", Alive, NoReply, 0.0, Reliable, Liveliness, Small, Drone, Anyone;
    /// Estimated body pose in the world frame.
    POSE: Drone, "pose", msg::PoseStamped, NoReply, 50.0, LatestWins, Topic, Small, Drone, Anyone;
    /// Estimated odometry (pose and velocity).
    ODOM: Drone, "odom", msg::Odometry, NoReply, 50.0, LatestWins, Topic, Small, Drone, Anyone;
    /// External VIO odometry to forward to PX4 (real hardware).
    VIO_ODOM: Drone, "vio/odom", msg::Odometry, NoReply, 30.0, LatestWins, Topic, Small, Drone, Anyone;
    /// Flight-controller state.
    FC_STATE: Drone, "fc/state", msg::FcState, NoReply, 5.0, LatestWins, Topic, Small, Drone, Anyone;
    /// Setpoints from the executive to the fc node.
    SETPOINT: Drone, "fc/setpoint", msg::Setpoint, NoReply, 50.0, LatestWins, Topic, Small, Drone, Anyone;
    /// Flight-controller commands for the fc node (arm, take off, land, hold), acked when done.
    FC_CMD: Drone, "fc/cmd", msg::FcCommand, msg::FcCommandAck, 0.0, Reliable, Service,
        Small, Drone, Operator;
    /// RGB image.
    RGB: Drone, "sensor/rgb", msg::Image, NoReply, 30.0, LatestWins, Topic, Frame, Sim, Anyone;
    /// RGB camera intrinsics.
    RGB_INFO: Drone, "sensor/rgb/info", msg::CameraInfo, NoReply, 1.0, LatestWins, Topic, Small, Sim, Anyone;
    /// Depth image.
    DEPTH: Drone, "sensor/depth", msg::Image, NoReply, 15.0, LatestWins, Topic, Frame, Sim, Anyone;
    /// Depth camera intrinsics.
    DEPTH_INFO: Drone, "sensor/depth/info", msg::CameraInfo, NoReply, 1.0, LatestWins, Topic,
        Small, Sim, Anyone;
    /// Versioned map deltas.
    MAP_DELTA: Drone, "map", msg::MapDelta, NoReply, 0.0, Reliable, Topic, Map, Drone, Anyone;
    /// Full map on request (late joiners).
    MAP_SNAPSHOT: Drone, "map/snapshot", msg::MapSnapshot, msg::MapSnapshot, 0.0, Reliable, Service,
        Map, Drone, Anyone;
    /// Occupied voxel centres for viewers.
    MAP_CLOUD: Drone, "map/cloud", msg::PointCloud2, NoReply, 1.0, LatestWins, Topic, Map, Drone, Anyone;
    /// Marker detections per image.
    DETECTIONS: Drone, "detections", msg::MarkerDetectionArray, NoReply, 0.0, Reliable, Topic,
        Medium, Drone, Anyone;
    /// Inspection targets (fused markers with viewpoints).
    TARGETS: Drone, "targets", msg::InspectionTarget, NoReply, 0.0, Reliable, Topic, Medium, Drone, Anyone;
    /// Operator commands, answered with an ack.
    CMD: Drone, "cmd", msg::MissionCommand, msg::MissionCommandAck, 0.0, Reliable, Service,
        Medium, Drone, Operator;
    /// Mission phase and progress.
    MISSION_STATUS: Drone, "mission/status", msg::MissionStatus, NoReply, 2.0, Reliable, Topic,
        Small, Drone, Anyone;
    /// Executive working memory.
    EXECUTIVE: Drone, "executive", msg::ExecutiveState, NoReply, 2.0, Reliable, Topic, Medium, Drone, Anyone;
    /// Onboard planner service.
    PLAN_ONBOARD: Drone, "plan/onboard", msg::PlanRequest, msg::PlanReply, 0.0, Reliable, Service,
        Medium, Drone, Anyone;
    /// Ground planner service for this drone.
    PLAN_GROUND: Drone, "plan/ground", msg::PlanRequest, msg::PlanReply, 0.0, Reliable, Service,
        Medium, Operator, Anyone;
    /// The trajectory being flown (for viewers and the recording).
    TRAJECTORY: Drone, "trajectory", msg::PlanReply, NoReply, 0.0, Reliable, Topic, Medium, Drone, Anyone;
    /// Where the drone's cameras sit on its body (static; republished for late joiners).
    TF_STATIC: Drone, "tf_static", msg::TFMessage, NoReply, 1.0, LatestWins, Topic, Small, Drone, Anyone;
    /// Process health.
    HEALTH: Drone, "health", msg::Health, NoReply, 1.0, Reliable, Topic, Small, Drone, Anyone;
    /// Inspection captures for the report.
    CAPTURE: Drone, "capture", msg::InspectionCapture, NoReply, 0.0, Reliable, Topic, Frame, Drone, Anyone;
    /// Liveliness token of a ground station.
    GROUND_ALIVE: Ground, "alive", Alive, NoReply, 0.0, Reliable, Liveliness, Small, Operator, Anyone;
    /// Simulation time.
    SIM_CLOCK: Sim, "clock", msg::Clock, NoReply, 100.0, LatestWins, Topic, Small, Sim, Anyone;
    /// True vehicle pose (tests only; the drone never reads it).
    TRUTH_POSE: SimVehicle, "pose", msg::PoseStamped, NoReply, 50.0, LatestWins, Topic, Small, Sim, Anyone;
    /// Collision events (tests only).
    TRUTH_COLLISION: SimVehicle, "collision", msg::Collision, NoReply, 0.0, Reliable, Topic,
        Small, Sim, Anyone;
    /// The markers truly visible in each RGB frame, with true corners and poses (tests only).
    TRUTH_MARKERS: SimVehicle, "markers", msg::MarkerDetectionArray, NoReply, 30.0, Reliable, Topic,
        Medium, Sim, Anyone;
}

/// A drone, ground-station or vehicle id: one key chunk of `[A-Za-z0-9_-]`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Id(String);

/// An id or key that does not fit the key space.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum KeyError {
    /// Empty, or contains characters outside `[A-Za-z0-9_-]`.
    #[error("invalid id `{0}`: use 1-64 characters from A-Z, a-z, 0-9, '_' and '-'")]
    BadId(String),
}

impl Id {
    /// Validates an id.
    pub fn new(id: impl Into<String>) -> Result<Self, KeyError> {
        let id = id.into();
        let ok = (1..=64).contains(&id.len())
            && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if ok { Ok(Self(id)) } else { Err(KeyError::BadId(id)) }
    }

    /// The id text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for Id {
    type Err = KeyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// A concrete key whose samples are `T`.
pub struct Key<T> {
    expr: String,
    spec: &'static KeySpec,
    _type: PhantomData<fn() -> T>,
}

impl<T> Clone for Key<T> {
    fn clone(&self) -> Self {
        Self { expr: self.expr.clone(), spec: self.spec, _type: PhantomData }
    }
}

impl<T> fmt::Debug for Key<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Key({})", self.expr)
    }
}

impl<T: Message> Key<T> {
    fn new(spec: &'static KeySpec, expr: String) -> Self {
        debug_assert_eq!(spec.type_name, T::TYPE_NAME, "key table type for {}", spec.suffix);
        Self { expr, spec, _type: PhantomData }
    }

    /// The row's key for one owner.
    pub fn of(spec: &'static KeySpec, id: &Id) -> Self {
        Self::new(spec, spec.key_for(id))
    }

    /// The row's pattern over every owner (`uav/*/pose`), for subscribers.
    pub fn all(spec: &'static KeySpec) -> Self {
        Self::new(spec, spec.pattern())
    }
}

impl<T> Key<T> {
    /// The key expression.
    pub fn as_str(&self) -> &str {
        &self.expr
    }

    /// The table row.
    pub fn spec(&self) -> &'static KeySpec {
        self.spec
    }
}

/// A service's key: its request type `Req` and its reply type `Rep` are fixed at compile time, so a
/// caller cannot expect the wrong reply nor a server send one.
pub struct ServiceKey<Req, Rep> {
    key: Key<Req>,
    _reply: PhantomData<fn() -> Rep>,
}

impl<Req, Rep> Clone for ServiceKey<Req, Rep> {
    fn clone(&self) -> Self {
        Self { key: self.key.clone(), _reply: PhantomData }
    }
}

impl<Req, Rep> fmt::Debug for ServiceKey<Req, Rep> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ServiceKey({})", self.key.as_str())
    }
}

impl<Req: Message, Rep: Message> ServiceKey<Req, Rep> {
    /// The service row's key for one owner.
    pub fn of(spec: &'static KeySpec, id: &Id) -> Self {
        debug_assert_eq!(spec.reply_type, Rep::TYPE_NAME, "key table reply type for {}", spec.suffix);
        Self { key: Key::of(spec, id), _reply: PhantomData }
    }
}

impl<Req, Rep> ServiceKey<Req, Rep> {
    /// The key expression.
    pub fn as_str(&self) -> &str {
        self.key.as_str()
    }

    /// The table row.
    pub fn spec(&self) -> &'static KeySpec {
        self.key.spec()
    }
}

macro_rules! builders {
    ($($(#[$doc:meta])* $fn:ident => $spec:ident : $ty:ty;)*) => {
        $($(#[$doc])* pub fn $fn(id: &Id) -> Key<$ty> { Key::of(&$spec, id) })*
    };
}

builders! {
    /// `uav/<id>/pose`.
    pose => POSE: msg::PoseStamped;
    /// `uav/<id>/odom`.
    odom => ODOM: msg::Odometry;
    /// `uav/<id>/vio/odom`.
    vio_odom => VIO_ODOM: msg::Odometry;
    /// `uav/<id>/fc/state`.
    fc_state => FC_STATE: msg::FcState;
    /// `uav/<id>/fc/setpoint`.
    setpoint => SETPOINT: msg::Setpoint;
    /// `uav/<id>/sensor/rgb`.
    rgb => RGB: msg::Image;
    /// `uav/<id>/sensor/rgb/info`.
    rgb_info => RGB_INFO: msg::CameraInfo;
    /// `uav/<id>/sensor/depth`.
    depth => DEPTH: msg::Image;
    /// `uav/<id>/sensor/depth/info`.
    depth_info => DEPTH_INFO: msg::CameraInfo;
    /// `uav/<id>/map`.
    map_delta => MAP_DELTA: msg::MapDelta;
    /// `uav/<id>/map/cloud`.
    map_cloud => MAP_CLOUD: msg::PointCloud2;
    /// `uav/<id>/detections`.
    detections => DETECTIONS: msg::MarkerDetectionArray;
    /// `uav/<id>/targets`.
    targets => TARGETS: msg::InspectionTarget;
    /// `uav/<id>/mission/status`.
    mission_status => MISSION_STATUS: msg::MissionStatus;
    /// `uav/<id>/executive`.
    executive => EXECUTIVE: msg::ExecutiveState;
    /// `uav/<id>/trajectory`.
    trajectory => TRAJECTORY: msg::PlanReply;
    /// `uav/<id>/health`.
    health => HEALTH: msg::Health;
    /// `uav/<id>/tf_static`.
    tf_static => TF_STATIC: msg::TFMessage;
    /// `uav/<id>/capture`.
    capture => CAPTURE: msg::InspectionCapture;
    /// `uav/<id>/alive` (liveliness).
    drone_alive => DRONE_ALIVE: Alive;
    /// `ground/<gid>/alive` (liveliness).
    ground_alive => GROUND_ALIVE: Alive;
    /// `sim/truth/<id>/pose`.
    truth_pose => TRUTH_POSE: msg::PoseStamped;
    /// `sim/truth/<id>/collision`.
    truth_collision => TRUTH_COLLISION: msg::Collision;
    /// `sim/truth/<id>/markers`.
    truth_markers => TRUTH_MARKERS: msg::MarkerDetectionArray;
}

macro_rules! services {
    ($($(#[$doc:meta])* $fn:ident => $spec:ident : $req:ty => $rep:ty;)*) => {
        $($(#[$doc])* pub fn $fn(id: &Id) -> ServiceKey<$req, $rep> { ServiceKey::of(&$spec, id) })*
    };
}

services! {
    /// `uav/<id>/fc/cmd`: a flight command, acked when done.
    fc_cmd => FC_CMD: msg::FcCommand => msg::FcCommandAck;
    /// `uav/<id>/map/snapshot`: the whole map (the request is an empty `MapSnapshot`).
    map_snapshot => MAP_SNAPSHOT: msg::MapSnapshot => msg::MapSnapshot;
    /// `uav/<id>/cmd`: an operator command, acked.
    cmd => CMD: msg::MissionCommand => msg::MissionCommandAck;
    /// `uav/<id>/plan/onboard`: a plan from the onboard planner.
    plan_onboard => PLAN_ONBOARD: msg::PlanRequest => msg::PlanReply;
    /// `uav/<id>/plan/ground`: a plan from a ground station's planner.
    plan_ground => PLAN_GROUND: msg::PlanRequest => msg::PlanReply;
}

/// `sim/clock`.
pub fn sim_clock() -> Key<msg::Clock> {
    Key::new(&SIM_CLOCK, SIM_CLOCK.pattern())
}

/// Splits a concrete key into its owner id (if any) and table row.
pub fn parse(key: &str) -> Option<(Option<Id>, &'static KeySpec)> {
    let chunks: Vec<&str> = key.split('/').collect();
    let (scope, id, suffix) = match chunks.as_slice() {
        ["uav", id, rest @ ..] => (Scope::Drone, Some(*id), rest.join("/")),
        ["ground", id, rest @ ..] => (Scope::Ground, Some(*id), rest.join("/")),
        ["sim", "truth", id, rest @ ..] => (Scope::SimVehicle, Some(*id), rest.join("/")),
        ["sim", rest @ ..] => (Scope::Sim, None, rest.join("/")),
        _ => return None,
    };
    let id = match id {
        Some(id) => Some(Id::new(id).ok()?),
        None => None,
    };
    TABLE.iter().copied().find(|s| s.scope == scope && s.suffix == suffix).map(|s| (id, s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use zenoh::key_expr::KeyExpr;

    #[test]
    fn service_keys_carry_their_rows_reply_type() {
        fn check<Req: Message, Rep: Message>(service: &ServiceKey<Req, Rep>) {
            let spec = service.spec();
            assert_eq!(
                (spec.kind, spec.type_name, spec.reply_type),
                (Kind::Service, Req::TYPE_NAME, Rep::TYPE_NAME)
            );
        }
        let id = Id::new("1").unwrap();
        check(&fc_cmd(&id));
        check(&map_snapshot(&id));
        check(&cmd(&id));
        check(&plan_onboard(&id));
        check(&plan_ground(&id));
        assert_eq!(TABLE.iter().filter(|s| s.kind == Kind::Service).count(), 5, "a builder for each service");
        assert!(TABLE.iter().filter(|s| s.kind != Kind::Service).all(|s| s.reply_type.is_empty()));
    }

    fn id(s: &str) -> Id {
        Id::new(s).unwrap()
    }

    #[test]
    fn each_key_has_a_size_limit_and_unknown_keys_the_largest() {
        assert_eq!(max_bytes("uav/1/pose"), 256 << 10);
        assert_eq!(max_bytes("uav/7/sensor/rgb"), 48 << 20);
        assert_eq!(max_bytes("uav/7/map/snapshot"), MAX_BYTES);
        // The ROS 2 face's keys are not in the table.
        assert_eq!(max_bytes("0/uav1/drone/pose/geometry_msgs::msg::dds_::PoseStamped_/H"), MAX_BYTES);
        assert_eq!(TABLE.iter().map(|spec| spec.size.max_bytes()).max(), Some(MAX_BYTES));
        // A 640 x 480 RGB frame and a 4K RGBA one fit a frame's limit; a pose is far below its own.
        assert!(640 * 480 * 3 < Size::Frame.max_bytes() && 3840 * 2160 * 4 < Size::Frame.max_bytes());
    }

    #[test]
    fn ids_are_single_safe_chunks() {
        assert!(Id::new("uav1").is_ok());
        assert!(Id::new("a-b_3").is_ok());
        for bad in ["", "a/b", "*", "**", "a b", "$x", &"x".repeat(65)] {
            assert!(Id::new(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn every_row_round_trips_through_parse() {
        for spec in TABLE {
            let key = spec.key_for(&id("7"));
            let (parsed_id, parsed) = parse(&key).unwrap_or_else(|| panic!("{key}"));
            assert_eq!(parsed, *spec, "{key}");
            if spec.scope != Scope::Sim {
                assert_eq!(parsed_id, Some(id("7")));
            }
        }
    }

    #[test]
    fn suffixes_are_unique_per_scope() {
        for (i, a) in TABLE.iter().enumerate() {
            for b in &TABLE[i + 1..] {
                assert!(!(a.scope == b.scope && a.suffix == b.suffix), "{}", a.suffix);
            }
        }
    }

    #[test]
    fn subscriber_patterns_match_every_drone_and_only_their_row() {
        for spec in TABLE {
            let pattern = KeyExpr::try_from(spec.pattern()).unwrap();
            for drone in ["1", "uav2", "x-9"] {
                let concrete = KeyExpr::try_from(spec.key_for(&id(drone))).unwrap();
                assert!(pattern.intersects(&concrete), "{pattern} vs {concrete}");
            }
            for other in TABLE.iter().filter(|o| o.suffix != spec.suffix || o.scope != spec.scope) {
                let concrete = KeyExpr::try_from(other.key_for(&id("1"))).unwrap();
                assert!(!pattern.intersects(&concrete), "{pattern} must not match {concrete}");
            }
        }
    }

    #[test]
    fn drones_do_not_see_each_other() {
        let a = KeyExpr::try_from(pose(&id("1")).as_str().to_string()).unwrap();
        let b = KeyExpr::try_from(pose(&id("2")).as_str().to_string()).unwrap();
        assert!(!a.intersects(&b));
    }

    #[test]
    fn typed_builders_match_the_table() {
        let d = id("1");
        assert_eq!(pose(&d).as_str(), "uav/1/pose");
        assert_eq!(setpoint(&d).as_str(), "uav/1/fc/setpoint");
        assert_eq!(truth_collision(&d).as_str(), "sim/truth/1/collision");
        assert_eq!(sim_clock().as_str(), "sim/clock");
        assert_eq!(ground_alive(&d).as_str(), "ground/1/alive");
        assert_eq!(Key::<msg::PoseStamped>::all(&POSE).as_str(), "uav/*/pose");
    }

    #[test]
    fn unknown_keys_do_not_parse() {
        assert!(parse("uav/1/nope").is_none());
        assert!(parse("other/1/pose").is_none());
        assert!(parse("uav/a b/pose").is_none());
    }
}
