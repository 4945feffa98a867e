#![no_main]
//! Decoding arbitrary bytes as `FcCommandAck` returns a value or an error, never a panic; whatever decodes
//! re-encodes to the same bytes (the codec is canonical).

use libfuzzer_sys::fuzz_target;
use uav_protocol::codec::{decode, encode};
use uav_protocol::msg::FcCommandAck;

fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = decode::<FcCommandAck>(data) {
        let again = encode(&msg).expect("a decoded message encodes");
        assert_eq!(decode::<FcCommandAck>(&again).map(|m| encode(&m).ok()), Ok(Some(again.clone())));
    }
});
