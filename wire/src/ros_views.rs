//! Our messages as the standard ROS 2 messages viewers read (rviz2, Foxglove, `ros2 bag`): the body's
//! transform from a pose, the plan as a `nav_msgs/Path`, an inspection target as markers, and the
//! topic names they go under (`/tf`, `/uav1/path`). One home for both places that show them: the
//! recorder's and live server's derived channels (`uav-ground`) and the drone's ROS 2 face.

use crate::frames;
use crate::keys::Id;
use crate::msg::{
    ColorRGBA, Header, InspectionTarget, Marker, MarkerArray, Path, PlanReply, Point, Pose, PoseStamped,
    Quaternion, TFMessage, TransformStamped, Vector3,
};

/// The `/tf` topic.
pub const TF: &str = "/tf";

/// The `/tf_static` topic.
pub const TF_STATIC: &str = "/tf_static";

/// Drone `id`'s ROS 2 namespace, `/uav<id>`.
pub fn namespace(id: &Id) -> String {
    format!("/uav{id}")
}

/// Drone `id`'s topic `/uav<id>/<suffix>`.
pub fn topic(id: &Id, suffix: &str) -> String {
    format!("{}/{suffix}", namespace(id))
}

/// A colour.
pub fn rgba(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

/// A marker of `kind` to add, with its header, namespace and id.
pub fn marker(header: &Header, ns: &str, id: i32, kind: i32) -> Marker {
    Marker { header: header.clone(), ns: ns.into(), id, kind, action: Marker::ADD, ..Marker::default() }
}

/// `world` to the body frame `child` at the pose's stamp.
pub fn body_transform(pose: &PoseStamped, child: String) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header { frame_id: frames::WORLD.into(), ..pose.header.clone() },
            child_frame_id: child,
            transform: pose.pose.into(),
        }],
    }
}

/// The planned path through the world, one pose per waypoint.
pub fn path(plan: &PlanReply) -> Path {
    let header = Header { frame_id: frames::WORLD.into(), ..plan.header.clone() };
    let poses = plan
        .path
        .iter()
        .map(|&position| PoseStamped {
            header: header.clone(),
            pose: Pose { position, orientation: Quaternion::default() },
        })
        .collect();
    Path { header, poses }
}

/// An inspection target as markers: the marker's square where it was estimated, its id, and an
/// arrow at each viewpoint pointing the camera's way (ns `target<marker id>`, so each new estimate
/// replaces the last).
pub fn target(t: &InspectionTarget) -> MarkerArray {
    let header = Header { frame_id: frames::WORLD.into(), ..t.header.clone() };
    let ns = format!("target{}", t.marker_id);
    let side = t.marker_side_m.max(0.05);
    let mut markers = vec![
        Marker {
            pose: t.world_from_marker,
            scale: Vector3 { x: side, y: side, z: 0.01 },
            color: rgba(1.0, 0.2, 0.2, 0.9),
            ..marker(&header, &ns, 0, Marker::CUBE)
        },
        Marker {
            pose: Pose {
                position: Point { z: t.world_from_marker.position.z + side, ..t.world_from_marker.position },
                orientation: Quaternion::default(),
            },
            scale: Vector3 { x: 0.0, y: 0.0, z: 0.25 },
            color: rgba(1.0, 0.3, 0.3, 1.0),
            text: format!("marker {}", t.marker_id),
            ..marker(&header, &ns, 1, Marker::TEXT_VIEW_FACING)
        },
    ];
    for (i, v) in std::iter::once(&t.approach).chain(&t.square).enumerate() {
        let q = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), v.yaw_rad);
        let p = v.position;
        markers.push(Marker {
            pose: Pose::new(nalgebra::Vector3::new(p.x, p.y, p.z), q),
            scale: Vector3 { x: 0.4, y: 0.05, z: 0.05 },
            color: rgba(1.0, 0.85, 0.0, 1.0),
            ..marker(&header, &ns, 2 + i as i32, Marker::ARROW)
        });
    }
    MarkerArray { markers }
}
