//! MAVLink 2 frames to and from bytes, for transports that carry datagrams (the simulator's UDP
//! endpoint, tests). Decoding never panics: bad bytes are skipped and counted.

use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader};

/// Encodes one MAVLink 2 frame.
pub fn encode(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    // Writing into a Vec cannot fail; a failure would mean a message longer than MAVLink allows,
    // which the generated types rule out.
    if let Err(e) = mavlink::write_v2_msg(&mut out, header, msg) {
        tracing::error!("cannot encode {msg:?}: {e}");
        out.clear();
    }
    out
}

/// What one datagram held.
#[derive(Debug, Default)]
pub struct Decoded {
    /// Valid frames in order.
    pub frames: Vec<(MavHeader, MavMessage)>,
    /// Frames that had a valid checksum but could not be parsed (unknown id, bad enum value).
    pub errors: u32,
}

/// Decodes every frame in `bytes` (MAVLink 1 or 2); garbage between frames is skipped.
pub fn decode(bytes: &[u8]) -> Decoded {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Decoded::default();
    // Every successful or failed read consumes at least one byte, so this bound is never reached
    // on real input; it only guarantees termination.
    for _ in 0..=bytes.len() {
        match reader.read_any_message::<MavMessage>() {
            Ok(frame) => out.frames.push(frame),
            Err(MessageReadError::Io(_)) => break,
            Err(MessageReadError::Parse(_)) => out.errors += 1,
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;
    use proptest::prelude::*;

    proptest! {
        // The fuzz target's property (protocol/fuzz: decode_mavlink), sampled on every test run.
        #[test]
        fn arbitrary_bytes_never_panic_and_frames_round_trip(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            for (header, msg) in decode(&bytes).frames {
                let again = decode(&encode(header, &msg));
                prop_assert_eq!(again.frames.len(), 1);
                prop_assert_eq!(&again.frames[0].1, &msg);
            }
        }

        #[test]
        fn corrupted_frames_are_skipped(flip in 0usize..30, bit in 0u8..8) {
            let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA { custom_mode: 7, ..Default::default() });
            let mut bytes = encode(MavHeader::default(), &msg);
            let i = flip % bytes.len();
            bytes[i] ^= 1 << bit;
            let d = decode(&bytes);
            // A flipped bit breaks the checksum (or the framing): never a wrong message.
            prop_assert!(d.frames.iter().all(|(_, m)| *m == msg));
        }
    }

    #[test]
    fn frames_round_trip_and_garbage_is_skipped() {
        let header = MavHeader { system_id: 1, component_id: 1, sequence: 7 };
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA { custom_mode: 393_216, ..Default::default() });
        let mut bytes = vec![0x00, 0xfd, 0x13];
        bytes.extend(encode(header, &msg));
        bytes.extend(encode(header, &msg));
        let d = decode(&bytes);
        assert_eq!(d.frames.len(), 2);
        assert_eq!(d.frames[0].0, header);
        assert_eq!(d.frames[0].1, msg);
        assert!(decode(&[]).frames.is_empty());
        assert!(decode(&[0xfd; 300]).frames.is_empty());
    }
}
