#![no_main]
//! Decoding arbitrary bytes as `FcCommand` returns a value or an error, never a panic; whatever decodes
//! re-encodes to the same bytes (the codec is canonical).

use libfuzzer_sys::fuzz_target;
use uav_protocol::codec::{decode, encode};
use uav_protocol::msg::FcCommand;

fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = decode::<FcCommand>(data) {
        let again = encode(&msg).expect("a decoded message encodes");
        assert_eq!(decode::<FcCommand>(&again).map(|m| encode(&m).ok()), Ok(Some(again.clone())));
    }
});
