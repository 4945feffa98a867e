//! ROS 2 type hashes (REP-2011, `RIHS01_<sha256>`) of the `.msg` definitions, computed from the
//! files as rosidl does, never typed in: rmw_zenoh puts them in every data key and liveliness token,
//! so a ROS 2 peer only matches a topic whose hash it computes the same way.
//!
//! The hashed text is the type's description (its fields in order, each with a numeric type id,
//! capacities and the nested type's name; no constants, comments or default values) and those of
//! every type it refers to, once each, sorted by name, written as Python's `json.dumps` with `", "`
//! and `": "` separators writes it (rosidl_generator_type_description). A `.msg` `char` is a
//! uint8, as rosidl_adapter maps it.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use crate::schema::{self, FieldLine, SchemaError};

/// `type_description_interfaces/msg/FieldType` ids of the element types.
fn base_type_id(ty: &str) -> Option<u8> {
    Some(match ty {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// A nested type's id.
const NESTED_TYPE: u8 = 1;
/// Added to an element's id for a bounded sequence (`T[<=N]`).
const BOUNDED_SEQUENCE: u8 = 96;

/// rosidl's full name of a type: `pkg/msg/Name` for `pkg/Name` or `pkg/msg/Name`, and
/// `pkg/srv/Name` (or one of its synthesized `_Request`, `_Response`, `_Event`) as it is.
fn full_name(type_name: &str) -> String {
    match type_name.split('/').collect::<Vec<_>>().as_slice() {
        [package, name] => format!("{package}/msg/{name}"),
        _ => type_name.to_string(),
    }
}

/// One member of a type description.
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    /// rosidl's full name of a nested type, empty for primitives.
    nested: String,
}

impl Field {
    fn nested(name: &str, nested: String, type_id: u8, capacity: u64) -> Self {
        Self { name: name.into(), type_id, capacity, nested }
    }
}

/// One `.msg` field line's description.
fn field(package: &str, line: &FieldLine) -> Result<Field, SchemaError> {
    let nested = schema::resolve(package, &line.ty);
    let base = match &nested {
        Some(_) => NESTED_TYPE,
        None => base_type_id(&line.ty)
            .ok_or_else(|| SchemaError::Unknown(package.to_string(), line.ty.clone()))?,
    };
    let bound = |digits: &str| digits.parse::<u64>().ok();
    let (offset, capacity) = match line.array.as_str() {
        "" => (0, 0),
        "[]" => (144, 0),
        a => {
            let inner = &a[1..a.len() - 1];
            match inner.strip_prefix("<=") {
                Some(n) => (BOUNDED_SEQUENCE, bound(n).unwrap_or(0)),
                None => (48, bound(inner).unwrap_or(0)),
            }
        }
    };
    Ok(Field::nested(
        &line.name,
        nested.as_deref().map(full_name).unwrap_or_default(),
        base + offset,
        capacity,
    ))
}

/// The members of `.msg` text in `package`, constants left out.
fn message_fields(package: &str, label: &str, text: &str) -> Result<Vec<Field>, SchemaError> {
    schema::parse(label, text)?.iter().filter(|f| !f.constant).map(|f| field(package, f)).collect()
}

/// The members of the type rosidl calls `full` (`pkg/msg/Name`, or a service and its parts).
fn fields_of(full: &str) -> Result<Vec<Field>, SchemaError> {
    let unknown = || SchemaError::Unknown(full.to_string(), full.to_string());
    let [package, kind, name] = full.split('/').collect::<Vec<_>>()[..] else { return Err(unknown()) };
    if kind == "msg" {
        let short = format!("{package}/{name}");
        return message_fields(package, &short, schema::definition(&short).ok_or_else(unknown)?);
    }
    let part =
        |suffix: &str| format!("{package}/srv/{}{suffix}", name.rsplit_once('_').map_or(name, |(n, _)| n));
    let service = |base: &str| schema::service_definition(&format!("{package}/{base}")).ok_or_else(unknown);
    match name.rsplit_once('_') {
        Some((base, "Request")) => message_fields(package, full, service(base)?.0),
        Some((base, "Response")) => message_fields(package, full, service(base)?.1),
        // What rosidl synthesizes for service introspection, and so hashes with the service.
        Some((base, "Event")) => {
            service(base)?;
            Ok(vec![
                Field::nested("info", "service_msgs/msg/ServiceEventInfo".into(), NESTED_TYPE, 0),
                Field::nested("request", part("_Request"), NESTED_TYPE + BOUNDED_SEQUENCE, 1),
                Field::nested("response", part("_Response"), NESTED_TYPE + BOUNDED_SEQUENCE, 1),
            ])
        }
        _ => {
            service(name)?;
            let own = |suffix: &str| format!("{full}{suffix}");
            Ok(vec![
                Field::nested("request_message", own("_Request"), NESTED_TYPE, 0),
                Field::nested("response_message", own("_Response"), NESTED_TYPE, 0),
                Field::nested("event_message", own("_Event"), NESTED_TYPE, 0),
            ])
        }
    }
}

/// The description of `full` as JSON, and the types its fields refer to.
fn description(full: &str) -> Result<(String, Vec<String>), SchemaError> {
    let mut fields = fields_of(full)?;
    if fields.is_empty() {
        // rosidl gives an empty message one member, as C structs cannot be empty.
        fields.push(Field::nested("structure_needs_at_least_one_member", String::new(), 3, 0));
    }
    let mut json = format!("{{\"type_name\": \"{full}\", \"fields\": [");
    for (i, f) in fields.iter().enumerate() {
        let _ = write!(
            json,
            "{}{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
            if i == 0 { "" } else { ", " },
            f.name,
            f.type_id,
            f.capacity,
            f.nested
        );
    }
    json.push_str("]}");
    let nested = fields.into_iter().map(|f| f.nested).filter(|n| !n.is_empty()).collect();
    Ok((json, nested))
}

/// The exact text REP-2011 hashes for `type_name` (`pkg/msg/Name`, `pkg/Name` or `pkg/srv/Name`).
pub fn hashed_text(type_name: &str) -> Result<String, SchemaError> {
    let (root_json, mut queue) = description(&full_name(type_name))?;
    // Every type referred to, directly or not, once, by rosidl's full name.
    let mut referenced: BTreeMap<String, String> = BTreeMap::new();
    let mut seen = BTreeSet::new();
    while let Some(full) = queue.pop() {
        if !seen.insert(full.clone()) {
            continue;
        }
        let (json, more) = description(&full)?;
        referenced.insert(full, json);
        queue.extend(more);
    }
    let list: Vec<&str> = referenced.values().map(String::as_str).collect();
    Ok(format!(
        "{{\"type_description\": {root_json}, \"referenced_type_descriptions\": [{}]}}",
        list.join(", ")
    ))
}

/// The type's hash, `RIHS01_` and 64 lowercase hex digits.
pub fn type_hash(type_name: &str) -> Result<String, SchemaError> {
    let digest = Sha256::digest(hashed_text(type_name)?.as_bytes());
    Ok(digest.iter().fold(String::from("RIHS01_"), |mut out, b| {
        let _ = write!(out, "{b:02x}");
        out
    }))
}

/// The type's DDS name, as rmw_zenoh writes it in keys: `geometry_msgs::msg::dds_::PoseStamped_`,
/// `std_srvs::srv::dds_::Trigger_`.
pub fn dds_type_name(type_name: &str) -> String {
    let full = full_name(type_name);
    let mut parts: Vec<&str> = full.split('/').collect();
    let name = parts.pop().unwrap_or_default();
    format!("{}::dds_::{name}_", parts.join("::"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hashes from ROS-generated sources (rosidl's generated `*__description.c` for Kilted, equal to
    /// Jazzy's; rmw_zenoh's design document for String): the independent judge.
    const GOLDEN: &[(&str, &str)] = &[
        ("builtin_interfaces/msg/Time", "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"),
        (
            "builtin_interfaces/msg/Duration",
            "e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b",
        ),
        ("std_msgs/msg/Header", "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"),
        ("std_msgs/msg/ColorRGBA", "77a7a5b9ae477306097665106e0413ba74440245b1f3d0c6d6405fe5c7813fe8"),
        ("geometry_msgs/msg/PoseStamped", "10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"),
        ("geometry_msgs/msg/Pose", "d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa"),
        ("geometry_msgs/msg/Point", "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"),
        ("geometry_msgs/msg/Quaternion", "8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684"),
        ("geometry_msgs/msg/Vector3", "cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d"),
        ("geometry_msgs/msg/Twist", "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
        ("geometry_msgs/msg/Transform", "beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc"),
        (
            "geometry_msgs/msg/TransformStamped",
            "0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206",
        ),
        (
            "geometry_msgs/msg/PoseWithCovariance",
            "9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb",
        ),
        (
            "geometry_msgs/msg/TwistWithCovariance",
            "49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18",
        ),
        ("nav_msgs/msg/Odometry", "3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"),
        ("nav_msgs/msg/Path", "1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b"),
        ("sensor_msgs/msg/Image", "d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"),
        (
            "sensor_msgs/msg/CompressedImage",
            "15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
        ),
        ("sensor_msgs/msg/CameraInfo", "b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275"),
        (
            "sensor_msgs/msg/RegionOfInterest",
            "ad16bcba5f9131dcdba6fbded19f726f5440e3c513b4fb586dd3027eeed8abb1",
        ),
        ("sensor_msgs/msg/PointCloud2", "9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"),
        ("sensor_msgs/msg/PointField", "5c6a4750728c2bcfbbf7037225b20b02d4429634732146b742dee1726637ef01"),
        ("tf2_msgs/msg/TFMessage", "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
        (
            "visualization_msgs/msg/UVCoordinate",
            "f27f7ed21fe360c6066944f856b801a0c0d1e94e815b6886444b42d90b196a26",
        ),
        (
            "visualization_msgs/msg/MeshFile",
            "7710ece15a148fb7c9b546364cfb215bb06098087bd6394fe5b73a493508f8c4",
        ),
        ("visualization_msgs/msg/Marker", "45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0"),
        (
            "visualization_msgs/msg/MarkerArray",
            "86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
        ),
        // Services hash with their synthesized messages (rmw_zenoh puts the service's in its keys).
        ("std_srvs/srv/Trigger", "eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"),
        ("std_srvs/srv/Trigger_Event", "ec4a1d26b0575e61906890342aba9523a2360e9845857c5590fa6e23bc39e1c2"),
        // Third-party tables of Jazzy's share/rosgraph_msgs/msg/Clock.json; no generated source found.
        ("rosgraph_msgs/msg/Clock", "692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"),
    ];

    #[test]
    fn every_standard_type_hashes_as_ros_2_does() {
        let wrong: Vec<String> = GOLDEN
            .iter()
            .filter_map(|(name, hex)| {
                let got = type_hash(name).unwrap();
                (got != format!("RIHS01_{hex}")).then(|| format!("{name}: {got}"))
            })
            .collect();
        assert!(wrong.is_empty(), "{wrong:#?}");
    }

    #[test]
    fn the_hashed_text_is_rosidls_to_the_byte() {
        // rosidl_generator_type_description's text for std_msgs/msg/Header.
        let header = r#"{"type_description": {"type_name": "std_msgs/msg/Header", "fields": [{"name": "stamp", "type": {"type_id": 1, "capacity": 0, "string_capacity": 0, "nested_type_name": "builtin_interfaces/msg/Time"}}, {"name": "frame_id", "type": {"type_id": 17, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}, "referenced_type_descriptions": [{"type_name": "builtin_interfaces/msg/Time", "fields": [{"name": "sec", "type": {"type_id": 6, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}, {"name": "nanosec", "type": {"type_id": 7, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}]}"#;
        assert_eq!(hashed_text("std_msgs/msg/Header").unwrap(), header);
        // Fixed arrays carry their length; unbounded sequences none (CameraInfo's d, k).
        let info = hashed_text("sensor_msgs/msg/CameraInfo").unwrap();
        assert!(info.contains(r#"{"name": "d", "type": {"type_id": 155, "capacity": 0,"#), "{info}");
        assert!(info.contains(r#"{"name": "k", "type": {"type_id": 59, "capacity": 9,"#), "{info}");
    }

    #[test]
    fn every_message_we_send_has_a_hash_and_a_dds_name() {
        for name in crate::msg::ALL_TYPE_NAMES {
            let hash = type_hash(name).unwrap();
            assert_eq!(hash.len(), 7 + 64, "{name}: {hash}");
        }
        assert_eq!(dds_type_name("geometry_msgs/msg/PoseStamped"), "geometry_msgs::msg::dds_::PoseStamped_");
        assert_eq!(dds_type_name("uav_msgs/msg/MissionStatus"), "uav_msgs::msg::dds_::MissionStatus_");
        assert_eq!(dds_type_name("std_srvs/srv/Trigger"), "std_srvs::srv::dds_::Trigger_");
    }
}
