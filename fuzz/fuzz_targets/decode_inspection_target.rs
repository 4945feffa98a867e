#![no_main]
//! `uav_fuzz::decode_inspection_target` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_inspection_target(data));
