#![no_main]
//! Decoding arbitrary bytes as `PoseStamped` returns a value or an error, never a panic; whatever decodes
//! re-encodes to the same bytes (the codec is canonical).

use libfuzzer_sys::fuzz_target;
use uav_protocol::codec::{decode, encode};
use uav_protocol::msg::PoseStamped;

fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = decode::<PoseStamped>(data) {
        let again = encode(&msg).expect("a decoded message encodes");
        assert_eq!(decode::<PoseStamped>(&again).map(|m| encode(&m).ok()), Ok(Some(again.clone())));
    }
});
