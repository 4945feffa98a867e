//! Every message on the wire, shaped like its ROS 2 counterpart.
//!
//! Standard ROS 2 types keep their package and field names (`geometry_msgs/msg/PoseStamped`, ...); our
//! own live in the `uav_msgs` package with a `.msg` definition under `wire/msg/uav_msgs/`. Enumerations
//! are `uint8` on the wire (ROS 2 constants) and Rust enums here, so an unknown value fails to decode
//! instead of being misread.

mod builtin;
mod geometry;
mod sensor;
mod srv;
mod uav;
mod viz;

pub use builtin::{Clock, ColorRGBA, Duration, Header, Time};
pub use geometry::{
    Point, Pose, PoseStamped, PoseWithCovariance, Quaternion, TFMessage, Transform, TransformStamped, Twist,
    TwistWithCovariance, Vector3,
};
pub use sensor::{
    CameraInfo, CompressedImage, Image, Odometry, Path, PointCloud2, PointField, RegionOfInterest,
};
pub use srv::{TriggerRequest, TriggerResponse};
pub use uav::*;
pub use viz::{Marker, MarkerArray, MeshFile, UVCoordinate};

/// A type that travels on the bus: it has a ROS 2 type name and a `.msg` definition.
pub trait Message: serde::Serialize + serde::de::DeserializeOwned + Send + Sync + 'static {
    /// ROS 2 type name, e.g. `geometry_msgs/msg/PoseStamped`.
    const TYPE_NAME: &'static str;
}

macro_rules! impl_message {
    ($($ty:ty => $name:literal),* $(,)?) => {
        $(impl $crate::msg::Message for $ty {
            const TYPE_NAME: &'static str = $name;
        })*
        /// Every message type name this crate defines, in declaration order.
        pub const ALL_TYPE_NAMES: &[&str] = &[$($name),*];
    };
}

impl_message! {
    Clock => "rosgraph_msgs/msg/Clock",
    PoseStamped => "geometry_msgs/msg/PoseStamped",
    Odometry => "nav_msgs/msg/Odometry",
    Image => "sensor_msgs/msg/Image",
    CameraInfo => "sensor_msgs/msg/CameraInfo",
    PointCloud2 => "sensor_msgs/msg/PointCloud2",
    FcState => "uav_msgs/msg/FcState",
    Setpoint => "uav_msgs/msg/Setpoint",
    FcCommand => "uav_msgs/msg/FcCommand",
    FcCommandAck => "uav_msgs/msg/FcCommandAck",
    MarkerDetectionArray => "uav_msgs/msg/MarkerDetectionArray",
    InspectionTarget => "uav_msgs/msg/InspectionTarget",
    MapDelta => "uav_msgs/msg/MapDelta",
    MapSnapshot => "uav_msgs/msg/MapSnapshot",
    MissionCommand => "uav_msgs/msg/MissionCommand",
    MissionCommandAck => "uav_msgs/msg/MissionCommandAck",
    MissionStatus => "uav_msgs/msg/MissionStatus",
    ExecutiveState => "uav_msgs/msg/ExecutiveState",
    PlanRequest => "uav_msgs/msg/PlanRequest",
    PlanReply => "uav_msgs/msg/PlanReply",
    Health => "uav_msgs/msg/Health",
    InspectionCapture => "uav_msgs/msg/InspectionCapture",
    Collision => "uav_msgs/msg/Collision",
    TFMessage => "tf2_msgs/msg/TFMessage",
    Path => "nav_msgs/msg/Path",
    CompressedImage => "sensor_msgs/msg/CompressedImage",
    MarkerArray => "visualization_msgs/msg/MarkerArray",
    TriggerRequest => "std_srvs/srv/Trigger_Request",
    TriggerResponse => "std_srvs/srv/Trigger_Response",
}
