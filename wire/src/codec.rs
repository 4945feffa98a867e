//! The one codec: CDR little-endian behind ROS 2's 4-byte encapsulation header.
//!
//! ROS 2 (and so zenoh-bridge-ros2dds, rosbag2 and Foxglove) puts `00 01 00 00` (CDR_LE, no options) in
//! front of every serialized message. The serde CDR crate leaves that header out, so it lives here.
//! Decoding is strict: a wrong header, short input or any trailing byte is an error naming the type.

use byteorder::LittleEndian;

use crate::msg::Message;

/// The encapsulation header for little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes did not decode into a message, or a message did not encode.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CodecError {
    /// Fewer than the 4 header bytes.
    #[error("{type_name}: payload of {len} bytes is shorter than the CDR encapsulation header")]
    Short {
        /// Expected type.
        type_name: &'static str,
        /// Bytes received.
        len: usize,
    },
    /// The header is not `00 01 00 00`.
    #[error(
        "{type_name}: unsupported CDR encapsulation header {header:02x?} (want 00 01 00 00, CDR little-endian)"
    )]
    Header {
        /// Expected type.
        type_name: &'static str,
        /// What was found.
        header: [u8; 4],
    },
    /// The body is malformed (truncated, bad bool, bad enum value, bad UTF-8...).
    #[error("{type_name}: malformed CDR body: {reason}")]
    Body {
        /// Expected type.
        type_name: &'static str,
        /// Decoder's explanation.
        reason: String,
    },
    /// Bytes remain after the message.
    #[error("{type_name}: {extra} trailing bytes after the message")]
    Trailing {
        /// Expected type.
        type_name: &'static str,
        /// Extra byte count.
        extra: usize,
    },
    /// Serialisation failed (a sequence longer than u32::MAX, for instance).
    #[error("{type_name}: cannot encode: {reason}")]
    Encode {
        /// Type being encoded.
        type_name: &'static str,
        /// Why.
        reason: String,
    },
}

/// Encodes a message with the encapsulation header.
pub fn encode<T: Message>(msg: &T) -> Result<Vec<u8>, CodecError> {
    let mut out = Vec::with_capacity(64);
    encode_into(msg, &mut out)?;
    Ok(out)
}

/// Encodes a message into `out` (cleared first), reusing its allocation.
pub fn encode_into<T: Message>(msg: &T, out: &mut Vec<u8>) -> Result<(), CodecError> {
    out.clear();
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *out, msg)
        .map_err(|e| CodecError::Encode { type_name: T::TYPE_NAME, reason: e.to_string() })
}

/// Decodes a message, rejecting anything but exactly one well-formed `T`.
pub fn decode<T: Message>(bytes: &[u8]) -> Result<T, CodecError> {
    let type_name = T::TYPE_NAME;
    let Some((header, body)) = bytes.split_first_chunk::<4>() else {
        return Err(CodecError::Short { type_name, len: bytes.len() });
    };
    // Options bytes 2..4 may announce up to 3 bytes of end padding (XCDR rule); accept only those, zeroed.
    if header[0] != 0x00 || header[1] != 0x01 || header[2] != 0x00 || header[3] > 3 {
        return Err(CodecError::Header { type_name, header: *header });
    }
    let padding = usize::from(header[3]);
    let (value, used) = cdr_encoding::from_bytes::<T, LittleEndian>(body)
        .map_err(|e| CodecError::Body { type_name, reason: e.to_string() })?;
    let extra = body.len() - used;
    if extra > padding || body[used..].iter().any(|&b| b != 0) {
        return Err(CodecError::Trailing { type_name, extra });
    }
    Ok(value)
}

/// The stamp of a message whose first field is a `std_msgs/Header`, ns, read from its first bytes
/// without decoding the rest (a viewer thinning a camera leaves most frames undecoded); `None` for
/// bytes that are not little-endian CDR or too short.
pub fn header_stamp_ns(bytes: &[u8]) -> Option<u64> {
    let (encapsulation, body) = (bytes.get(..2)?, bytes.get(4..12)?);
    if encapsulation != &CDR_LE_HEADER[..2] {
        return None;
    }
    let sec = i32::from_le_bytes(body[..4].try_into().ok()?);
    let nanosec = u32::from_le_bytes(body[4..].try_into().ok()?);
    Some(crate::msg::Time { sec, nanosec }.as_ns())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;
    use arbitrary::{Arbitrary, Unstructured};
    use proptest::prelude::*;

    fn round_trip<T: Message + for<'a> Arbitrary<'a> + std::fmt::Debug>(seed: &[u8]) {
        let Ok(value) = T::arbitrary(&mut Unstructured::new(seed)) else { return };
        let bytes = encode(&value).unwrap();
        let back: T = decode(&bytes).unwrap_or_else(|e| panic!("{e} for {value:?}"));
        // Byte equality of the canonical encoding also covers NaN fields, which PartialEq cannot.
        assert_eq!(encode(&back).unwrap(), bytes, "{}", T::TYPE_NAME);
    }

    fn never_panics<T: Message>(bytes: &[u8]) {
        let _ = decode::<T>(bytes);
        let mut framed = CDR_LE_HEADER.to_vec();
        framed.extend_from_slice(bytes);
        let _ = decode::<T>(&framed);
    }

    macro_rules! per_type {
        ($($name:ident => $ty:ty),* $(,)?) => {
            proptest! {
                #![proptest_config(ProptestConfig::with_cases(256))]
                $(
                    #[test]
                    fn $name(seed in proptest::collection::vec(any::<u8>(), 0..2048)) {
                        round_trip::<$ty>(&seed);
                        never_panics::<$ty>(&seed);
                    }
                )*
            }
        };
    }

    per_type! {
        clock => Clock,
        pose_stamped => PoseStamped,
        odometry => Odometry,
        image => Image,
        camera_info => CameraInfo,
        point_cloud2 => PointCloud2,
        fc_state => FcState,
        setpoint => Setpoint,
        fc_command => FcCommand,
        fc_command_ack => FcCommandAck,
        marker_detection_array => MarkerDetectionArray,
        inspection_target => InspectionTarget,
        map_delta => MapDelta,
        map_snapshot => MapSnapshot,
        mission_command => MissionCommand,
        mission_command_ack => MissionCommandAck,
        mission_status => MissionStatus,
        executive_state => ExecutiveState,
        plan_request => PlanRequest,
        plan_reply => PlanReply,
        health => Health,
        inspection_capture => InspectionCapture,
        collision => Collision,
        tf_message => TFMessage,
        path => Path,
        compressed_image => CompressedImage,
        marker_array => MarkerArray,
        trigger_request => TriggerRequest,
        trigger_response => TriggerResponse,
    }

    #[test]
    fn every_message_type_is_covered_by_the_round_trip_tests() {
        // Keep this list in step with `per_type!` above and `impl_message!` in msg/mod.rs.
        assert_eq!(ALL_TYPE_NAMES.len(), 29);
    }

    fn sample_pose() -> PoseStamped {
        PoseStamped {
            header: Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "w".into() },
            pose: Pose {
                position: Point { x: 1.0, y: 2.0, z: 3.0 },
                orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
            },
        }
    }

    #[test]
    fn pose_stamped_has_the_ros2_wire_layout() {
        let bytes = encode(&sample_pose()).unwrap();
        let mut want = vec![0x00, 0x01, 0x00, 0x00]; // encapsulation: CDR little-endian
        want.extend_from_slice(&1i32.to_le_bytes()); // stamp.sec
        want.extend_from_slice(&2u32.to_le_bytes()); // stamp.nanosec
        want.extend_from_slice(&2u32.to_le_bytes()); // frame_id length with NUL
        want.extend_from_slice(b"w\0");
        want.extend_from_slice(&[0, 0]); // align the first float64 to 8 from the body start
        for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(bytes, want);
    }

    #[test]
    fn strictness() {
        let bytes = encode(&sample_pose()).unwrap();
        assert!(matches!(decode::<PoseStamped>(&bytes[..3]), Err(CodecError::Short { .. })));
        let mut big_endian = bytes.clone();
        big_endian[1] = 0x00;
        assert!(matches!(decode::<PoseStamped>(&big_endian), Err(CodecError::Header { .. })));
        assert!(matches!(decode::<PoseStamped>(&bytes[..bytes.len() - 1]), Err(CodecError::Body { .. })));
        let mut trailing = bytes.clone();
        trailing.push(0);
        let err = decode::<PoseStamped>(&trailing).unwrap_err();
        assert_eq!(err, CodecError::Trailing { type_name: "geometry_msgs/msg/PoseStamped", extra: 1 });
        // Up to three zero padding bytes announced in the options field are ROS 2-legal.
        let mut padded = bytes.clone();
        padded[3] = 2;
        padded.extend_from_slice(&[0, 0]);
        assert_eq!(decode::<PoseStamped>(&padded).unwrap(), sample_pose());
    }

    #[test]
    fn bad_enum_and_bool_values_are_errors() {
        let ack = MissionCommandAck {
            header: Header::default(),
            sequence: 1,
            command: CommandKind::Start,
            accepted: true,
            reason: String::new(),
            phase: MissionPhase::Idle,
        };
        let bytes = encode(&ack).unwrap();
        let other =
            encode(&MissionCommandAck { command: CommandKind::Land, accepted: false, ..ack }).unwrap();
        let differing: Vec<usize> = (0..bytes.len()).filter(|&i| bytes[i] != other[i]).collect();
        let [command_at, accepted_at] = differing[..] else { panic!("{differing:?}") };
        let mut bad = bytes.clone();
        bad[command_at] = 77;
        let err = decode::<MissionCommandAck>(&bad).unwrap_err().to_string();
        assert!(err.contains("77") || err.contains("MissionCommandAck"), "{err}");
        let mut bad = bytes.clone();
        bad[accepted_at] = 2;
        assert!(decode::<MissionCommandAck>(&bad).is_err());
    }

    #[test]
    fn a_header_stamp_reads_without_decoding_the_message() {
        let bytes = encode(&sample_pose()).unwrap();
        assert_eq!(header_stamp_ns(&bytes), Some(1_000_000_002));
        assert_eq!(header_stamp_ns(&bytes[..11]), None);
        assert_eq!(header_stamp_ns(&[0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]), None, "big-endian");
    }

    #[test]
    fn errors_name_the_type() {
        let err = decode::<Image>(&[0, 1, 0, 0, 9]).unwrap_err().to_string();
        assert!(err.starts_with("sensor_msgs/msg/Image"), "{err}");
    }
}
