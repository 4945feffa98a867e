//! MAVLink 2 frames to and from bytes, for transports that carry datagrams (the simulator's UDP
//! endpoint, tests). Decoding never panics: bad bytes are skipped and counted.

use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader, SigningConfig, SigningData};

/// Encodes one MAVLink 2 frame.
pub fn encode(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    encode_signed(header, msg, None)
}

/// Encodes one MAVLink 2 frame, signed when `signing` says so.
pub fn encode_signed(header: MavHeader, msg: &MavMessage, signing: Option<&SigningData>) -> Vec<u8> {
    let mut out = Vec::with_capacity(80);
    // Writing into a Vec cannot fail; a failure would mean a message longer than MAVLink allows,
    // which the generated types rule out.
    if let Err(e) = mavlink::write_v2_msg_signed(&mut out, header, msg, signing) {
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
    decode_signed(bytes, None)
}

/// Like [`decode`]; with `signing`, unsigned and wrongly signed frames are dropped as well (unless
/// the configuration allows unsigned ones).
pub fn decode_signed(bytes: &[u8], signing: Option<&SigningData>) -> Decoded {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Decoded::default();
    // Every successful or failed read consumes at least one byte, so this bound is never reached
    // on real input; it only guarantees termination.
    for _ in 0..=bytes.len() {
        match reader.read_any_message_signed::<MavMessage>(signing) {
            Ok(frame) => out.frames.push(frame),
            Err(MessageReadError::Io(_)) => break,
            Err(MessageReadError::Parse(_)) => out.errors += 1,
        }
    }
    out
}

/// A 32-byte MAVLink 2 signing key from 64 hexadecimal digits (the form PX4's and MAVProxy's tools
/// print).
pub fn parse_signing_key(hex: &str) -> Result<[u8; 32], String> {
    let bad = || "expected 64 hexadecimal digits (a 32-byte key)".to_string();
    if hex.len() != 64 || !hex.is_ascii() {
        return Err(bad());
    }
    let mut key = [0u8; 32];
    for (i, byte) in key.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
    }
    Ok(key)
}

/// Signing as PX4 does it once a key is set: sign everything sent, accept only signed frames.
pub fn signing(key: [u8; 32]) -> SigningData {
    SigningData::from_config(SigningConfig::new(key, 0, true, false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;
    use proptest::prelude::*;

    #[test]
    fn signed_frames_need_the_key() {
        let key = parse_signing_key(&"2a".repeat(32)).unwrap();
        let ours = signing(key);
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        let signed = encode_signed(MavHeader::default(), &msg, Some(&ours));
        assert_eq!(signed.len(), encode(MavHeader::default(), &msg).len() + 13, "13-byte signature");
        assert_eq!(decode_signed(&signed, Some(&signing(key))).frames.len(), 1);
        let other = signing(parse_signing_key(&"2b".repeat(32)).unwrap());
        assert!(decode_signed(&signed, Some(&other)).frames.is_empty(), "wrong key");
        let unsigned = encode(MavHeader::default(), &msg);
        assert!(decode_signed(&unsigned, Some(&signing(key))).frames.is_empty(), "unsigned refused");
        assert!(parse_signing_key("abc").is_err());
        assert!(parse_signing_key(&"zz".repeat(32)).is_err());
    }

    proptest! {
        // The fuzz target's property (`uav_fuzz::decode_mavlink`), sampled on every test run.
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
