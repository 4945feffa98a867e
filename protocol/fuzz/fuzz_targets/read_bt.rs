#![no_main]
//! Arbitrary bytes as an OctoMap `.bt` file: a map or an error, never a panic; a map read back
//! writes and reads to the same labels.

use libfuzzer_sys::fuzz_target;
use uav_autonomy::map::{MapParams, bt};

fuzz_target!(|data: &[u8]| {
    if let Ok(map) = bt::read(&mut &data[..], &MapParams::default()) {
        let mut out = Vec::new();
        bt::write(&map, &mut out).expect("writing to memory");
        let again = bt::read(&mut out.as_slice(), map.params()).expect("our own file reads back");
        assert_eq!(again.checksum(), map.checksum());
    }
});
