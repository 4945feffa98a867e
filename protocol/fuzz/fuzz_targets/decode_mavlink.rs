#![no_main]
//! Arbitrary bytes as MAVLink datagrams (what uav-sim's UDP endpoint decodes): frames or counted
//! errors, never a panic; every decoded frame re-encodes and decodes to itself.

use libfuzzer_sys::fuzz_target;
use uav_fc::wire;

fuzz_target!(|data: &[u8]| {
    let decoded = wire::decode(data);
    for (header, msg) in decoded.frames {
        let again = wire::decode(&wire::encode(header, &msg));
        assert_eq!(again.frames.len(), 1);
        assert_eq!(again.frames[0].1, msg);
    }
});
