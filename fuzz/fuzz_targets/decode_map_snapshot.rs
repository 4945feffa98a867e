#![no_main]
//! `uav_fuzz::decode_map_snapshot` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_map_snapshot(data));
