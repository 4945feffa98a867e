//! MAVLink 2 frames to and from bytes, for transports that carry datagrams (the simulator's UDP
//! endpoint, tests). Decoding never panics: bad bytes are skipped and counted.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, Message as _, SigningConfig, SigningData};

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
    /// Frames with a valid checksum dropped under signing: unsigned, forged, or replayed.
    pub rejected: u32,
}

/// Decodes every frame in `bytes` (MAVLink 1 or 2); garbage between frames is skipped.
pub fn decode(bytes: &[u8]) -> Decoded {
    decode_signed(bytes, None)
}

/// Like [`decode`]; with `signing` (as [`signing`] makes it), unsigned and wrongly signed frames
/// are dropped and counted as well.
pub fn decode_signed(bytes: &[u8], signing: Option<&SigningData>) -> Decoded {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Decoded::default();
    // Every read consumes at least one byte, so this bound is never reached on real input; it
    // only guarantees termination.
    for _ in 0..=bytes.len() {
        // The frames whose checksum holds, the signature checked here: the crate's signed read
        // skips a refused frame without a word, and refusals are counted.
        let Ok(raw) = reader.read_any_raw_message::<MavMessage>() else { break };
        if let Some(signing) = signing
            && !signed_by(&raw, signing)
        {
            out.rejected += 1;
            continue;
        }
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
            Ok(msg) => out.frames.push((header, msg)),
            Err(_) => out.errors += 1,
        }
    }
    out
}

/// True if `raw` carries a valid signature under `signing` (a MAVLink 1 frame cannot: [`signing`]
/// accepts no unsigned frame).
fn signed_by(raw: &MAVLinkMessageRaw, signing: &SigningData) -> bool {
    match raw {
        MAVLinkMessageRaw::V1(_) => false,
        MAVLinkMessageRaw::V2(frame) => signing.verify_signature(frame),
    }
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

/// The signature's clock now: 10 us units since 2015-01-01 00:00 UTC (the MAVLink signing epoch).
#[expect(
    clippy::disallowed_methods,
    reason = "the signature's clock is UTC by the MAVLink spec, as the mavlink crate's own signing"
)]
pub fn signing_timestamp_now() -> u64 {
    const EPOCH_2015_S: u64 = 1_420_070_400;
    let since_unix = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    u64::try_from(since_unix.as_micros() / 10).unwrap_or(u64::MAX).saturating_sub(EPOCH_2015_S * 100_000)
}

/// A MAVLink 2 signing key that stays out of logs and debug output.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SigningKey(pub [u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

/// SETUP_SIGNING for autopilot `target_system`: the key PX4 keeps and signs with from then on.
pub fn setup_signing(target_system: u8, key: [u8; 32]) -> MavMessage {
    MavMessage::SETUP_SIGNING(mavlink::dialects::common::SETUP_SIGNING_DATA {
        initial_timestamp: signing_timestamp_now(),
        target_system,
        target_component: 1,
        secret_key: key,
    })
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
        assert_eq!(decode_signed(&signed, Some(&other)).rejected, 1, "counted");
        let unsigned = encode(MavHeader::default(), &msg);
        let refused = decode_signed(&unsigned, Some(&signing(key)));
        assert!(refused.frames.is_empty() && refused.rejected == 1, "unsigned refused and counted");
        assert_eq!(decode_signed(&unsigned, None).rejected, 0);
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
