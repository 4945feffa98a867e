//! `.msg` definitions and the full `ros2msg` schema text the MCAP recorder writes.
//!
//! The definitions are the files under `wire/msg/<package>/<Type>.msg`. A full schema is the type's own
//! text followed by every type it uses, each after a line of 80 `=` and `MSG: package/Type`, which is
//! what rosbag2 and the MCAP `ros2msg` profile expect.

use std::collections::BTreeSet;

/// Every `.msg` file, keyed by `package/Type`.
pub const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/Duration", include_str!("../msg/builtin_interfaces/Duration.msg")),
    ("builtin_interfaces/Time", include_str!("../msg/builtin_interfaces/Time.msg")),
    ("geometry_msgs/Point", include_str!("../msg/geometry_msgs/Point.msg")),
    ("geometry_msgs/Pose", include_str!("../msg/geometry_msgs/Pose.msg")),
    ("geometry_msgs/PoseStamped", include_str!("../msg/geometry_msgs/PoseStamped.msg")),
    ("geometry_msgs/PoseWithCovariance", include_str!("../msg/geometry_msgs/PoseWithCovariance.msg")),
    ("geometry_msgs/Quaternion", include_str!("../msg/geometry_msgs/Quaternion.msg")),
    ("geometry_msgs/Transform", include_str!("../msg/geometry_msgs/Transform.msg")),
    ("geometry_msgs/TransformStamped", include_str!("../msg/geometry_msgs/TransformStamped.msg")),
    ("geometry_msgs/Twist", include_str!("../msg/geometry_msgs/Twist.msg")),
    ("geometry_msgs/TwistWithCovariance", include_str!("../msg/geometry_msgs/TwistWithCovariance.msg")),
    ("geometry_msgs/Vector3", include_str!("../msg/geometry_msgs/Vector3.msg")),
    ("nav_msgs/Odometry", include_str!("../msg/nav_msgs/Odometry.msg")),
    ("nav_msgs/Path", include_str!("../msg/nav_msgs/Path.msg")),
    ("rosgraph_msgs/Clock", include_str!("../msg/rosgraph_msgs/Clock.msg")),
    ("sensor_msgs/CameraInfo", include_str!("../msg/sensor_msgs/CameraInfo.msg")),
    ("sensor_msgs/CompressedImage", include_str!("../msg/sensor_msgs/CompressedImage.msg")),
    ("sensor_msgs/Image", include_str!("../msg/sensor_msgs/Image.msg")),
    ("sensor_msgs/PointCloud2", include_str!("../msg/sensor_msgs/PointCloud2.msg")),
    ("sensor_msgs/PointField", include_str!("../msg/sensor_msgs/PointField.msg")),
    ("sensor_msgs/RegionOfInterest", include_str!("../msg/sensor_msgs/RegionOfInterest.msg")),
    ("service_msgs/ServiceEventInfo", include_str!("../msg/service_msgs/ServiceEventInfo.msg")),
    ("std_msgs/ColorRGBA", include_str!("../msg/std_msgs/ColorRGBA.msg")),
    ("std_msgs/Header", include_str!("../msg/std_msgs/Header.msg")),
    ("tf2_msgs/TFMessage", include_str!("../msg/tf2_msgs/TFMessage.msg")),
    ("uav_msgs/Collision", include_str!("../msg/uav_msgs/Collision.msg")),
    ("uav_msgs/ExecutiveState", include_str!("../msg/uav_msgs/ExecutiveState.msg")),
    ("uav_msgs/FcCommand", include_str!("../msg/uav_msgs/FcCommand.msg")),
    ("uav_msgs/FcCommandAck", include_str!("../msg/uav_msgs/FcCommandAck.msg")),
    ("uav_msgs/FcState", include_str!("../msg/uav_msgs/FcState.msg")),
    ("uav_msgs/Health", include_str!("../msg/uav_msgs/Health.msg")),
    ("uav_msgs/InspectionCapture", include_str!("../msg/uav_msgs/InspectionCapture.msg")),
    ("uav_msgs/InspectionTarget", include_str!("../msg/uav_msgs/InspectionTarget.msg")),
    ("uav_msgs/MapDelta", include_str!("../msg/uav_msgs/MapDelta.msg")),
    ("uav_msgs/MapSnapshot", include_str!("../msg/uav_msgs/MapSnapshot.msg")),
    ("uav_msgs/MarkerDetection", include_str!("../msg/uav_msgs/MarkerDetection.msg")),
    ("uav_msgs/MarkerDetectionArray", include_str!("../msg/uav_msgs/MarkerDetectionArray.msg")),
    ("uav_msgs/MissionCommand", include_str!("../msg/uav_msgs/MissionCommand.msg")),
    ("uav_msgs/MissionCommandAck", include_str!("../msg/uav_msgs/MissionCommandAck.msg")),
    ("uav_msgs/MissionStatus", include_str!("../msg/uav_msgs/MissionStatus.msg")),
    ("uav_msgs/NodeLoop", include_str!("../msg/uav_msgs/NodeLoop.msg")),
    ("uav_msgs/PlanReply", include_str!("../msg/uav_msgs/PlanReply.msg")),
    ("uav_msgs/PlanRequest", include_str!("../msg/uav_msgs/PlanRequest.msg")),
    ("uav_msgs/Setpoint", include_str!("../msg/uav_msgs/Setpoint.msg")),
    ("uav_msgs/TaskNode", include_str!("../msg/uav_msgs/TaskNode.msg")),
    ("uav_msgs/TrajectorySegment", include_str!("../msg/uav_msgs/TrajectorySegment.msg")),
    ("uav_msgs/Viewpoint", include_str!("../msg/uav_msgs/Viewpoint.msg")),
    ("visualization_msgs/Marker", include_str!("../msg/visualization_msgs/Marker.msg")),
    ("visualization_msgs/MarkerArray", include_str!("../msg/visualization_msgs/MarkerArray.msg")),
    ("visualization_msgs/MeshFile", include_str!("../msg/visualization_msgs/MeshFile.msg")),
    ("visualization_msgs/UVCoordinate", include_str!("../msg/visualization_msgs/UVCoordinate.msg")),
];

/// Every `.srv` file, keyed by `package/Type`: the request's lines, `---`, the response's.
pub const SERVICES: &[(&str, &str)] = &[("std_srvs/Trigger", include_str!("../srv/std_srvs/Trigger.srv"))];

/// The request and response halves of a `.srv`, by `package/srv/Type` or `package/Type`.
pub fn service_definition(type_name: &str) -> Option<(&'static str, &'static str)> {
    let short = type_name.replacen("/srv/", "/", 1);
    let text = SERVICES.iter().find(|(n, _)| *n == short).map(|(_, d)| *d)?;
    let at = text.lines().position(|l| l.trim() == "---")?;
    let split = text.lines().take(at).map(|l| l.len() + 1).sum::<usize>();
    let response = text[split..].split_once('\n').map_or("", |(_, rest)| rest);
    Some((&text[..split], response))
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
    "float32", "float64", "string", "wstring",
];

/// A problem in a `.msg` definition.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SchemaError {
    /// No definition for a referenced type.
    #[error("{0}: no definition for type {1}")]
    Unknown(String, String),
    /// A line that is neither a field, a constant, a comment nor blank.
    #[error("{0}, line {1}: cannot parse `{2}`")]
    Syntax(String, usize, String),
}

/// A parsed field or constant line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLine {
    /// Element type as written, without the array suffix.
    pub ty: String,
    /// Field name.
    pub name: String,
    /// Array suffix (`[]`, `[4]`, `[<=8]`) or empty.
    pub array: String,
    /// True for `TYPE NAME = VALUE`.
    pub constant: bool,
}

/// Converts `geometry_msgs/msg/Pose` or `geometry_msgs/Pose` to `geometry_msgs/Pose`.
pub fn short_name(type_name: &str) -> String {
    type_name.replacen("/msg/", "/", 1)
}

/// The `.msg` text of a type, by full or short name; for a service's `pkg/srv/Name_Request` or
/// `_Response`, that half of its `.srv`.
pub fn definition(type_name: &str) -> Option<&'static str> {
    if let Some((service, half)) =
        type_name.split_once("/srv/").and_then(|(p, n)| Some((p, n.rsplit_once('_')?)))
    {
        let (request, response) = service_definition(&format!("{service}/{}", half.0))?;
        return match half.1 {
            "Request" => Some(request),
            "Response" => Some(response),
            _ => None,
        };
    }
    let short = short_name(type_name);
    DEFINITIONS.iter().find(|(n, _)| *n == short).map(|(_, d)| *d)
}

/// Parses the field and constant lines of one definition.
pub fn parse(type_name: &str, text: &str) -> Result<Vec<FieldLine>, SchemaError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let syntax = || SchemaError::Syntax(type_name.to_string(), i + 1, raw.to_string());
        let (decl, constant) = match line.split_once('=') {
            Some((lhs, rhs)) if !rhs.trim().is_empty() => (lhs.trim(), true),
            Some(_) => return Err(syntax()),
            None => (line, false),
        };
        let mut parts = decl.split_whitespace();
        let (Some(ty_full), Some(name)) = (parts.next(), parts.next()) else { return Err(syntax()) };
        // A third token is a default value (allowed for fields), never for constants.
        if constant && parts.next().is_some() {
            return Err(syntax());
        }
        let (ty, array) = match ty_full.find('[') {
            Some(b) if ty_full.ends_with(']') => (&ty_full[..b], &ty_full[b..]),
            Some(_) => return Err(syntax()),
            None => (ty_full, ""),
        };
        let name_ok = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        let ty_ok = !ty.is_empty() && ty.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
        let array_ok = array.is_empty()
            || array == "[]"
            || array[1..array.len() - 1].trim_start_matches("<=").parse::<usize>().is_ok();
        if !(name_ok && ty_ok && array_ok) || (constant && !array.is_empty()) {
            return Err(syntax());
        }
        out.push(FieldLine {
            ty: ty.to_string(),
            name: name.to_string(),
            array: array.to_string(),
            constant,
        });
    }
    Ok(out)
}

/// Resolves a field type used inside `package` to `package/Type`, or `None` for primitives.
pub(crate) fn resolve(package: &str, ty: &str) -> Option<String> {
    if PRIMITIVES.contains(&ty) {
        None
    } else if ty.contains('/') {
        Some(ty.to_string())
    } else if ty == "Header" {
        Some("std_msgs/Header".into())
    } else {
        Some(format!("{package}/{ty}"))
    }
}

/// The complete `ros2msg` schema text of a type: its definition plus every dependency.
pub fn full_schema(type_name: &str) -> Result<String, SchemaError> {
    let root = short_name(type_name);
    let mut text =
        definition(&root).ok_or_else(|| SchemaError::Unknown(root.clone(), root.clone()))?.to_string();
    let mut seen = BTreeSet::new();
    let mut order = Vec::new();
    collect(&root, &mut seen, &mut order)?;
    for dep in order.iter().filter(|d| **d != root) {
        let def = definition(dep).ok_or_else(|| SchemaError::Unknown(root.clone(), dep.clone()))?;
        text.push_str(
            "\n================================================================================\nMSG: ",
        );
        text.push_str(dep);
        text.push('\n');
        text.push_str(def);
    }
    Ok(text)
}

fn collect(ty: &str, seen: &mut BTreeSet<String>, order: &mut Vec<String>) -> Result<(), SchemaError> {
    if !seen.insert(ty.to_string()) {
        return Ok(());
    }
    order.push(ty.to_string());
    let def = definition(ty).ok_or_else(|| SchemaError::Unknown(ty.to_string(), ty.to_string()))?;
    let package = ty.split('/').next().unwrap_or_default();
    for field in parse(ty, def)?.into_iter().filter(|f| !f.constant) {
        if let Some(dep) = resolve(package, &field.ty) {
            collect(&dep, seen, order)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_definition_parses_and_resolves() {
        for (name, text) in DEFINITIONS {
            parse(name, text).unwrap();
            full_schema(name).unwrap();
        }
    }

    #[test]
    fn every_message_type_has_a_schema() {
        for name in crate::msg::ALL_TYPE_NAMES {
            let schema = full_schema(name).unwrap();
            assert!(!schema.is_empty(), "{name}");
        }
    }

    #[test]
    fn pose_stamped_schema_lists_dependencies_once() {
        let s = full_schema("geometry_msgs/msg/PoseStamped").unwrap();
        for dep in ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose", "geometry_msgs/Point"]
        {
            assert_eq!(s.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep} in\n{s}");
        }
    }

    #[test]
    fn a_service_splits_into_its_request_and_response() {
        let (request, response) = service_definition("std_srvs/srv/Trigger").unwrap();
        assert!(parse("std_srvs/Trigger_Request", request).unwrap().is_empty());
        let names: Vec<String> =
            parse("std_srvs/Trigger_Response", response).unwrap().into_iter().map(|f| f.name).collect();
        assert_eq!(names, ["success", "message"]);
        assert!(service_definition("std_srvs/srv/Nope").is_none());
    }

    #[test]
    fn syntax_errors_name_the_line() {
        let err = parse("x/Y", "int32 a\nfloat64[ b\n").unwrap_err();
        assert_eq!(err, SchemaError::Syntax("x/Y".into(), 2, "float64[ b".into()));
        assert!(parse("x/Y", "uint8 A =\n").is_err());
        assert!(parse("x/Y", "int32\n").is_err());
    }
}
