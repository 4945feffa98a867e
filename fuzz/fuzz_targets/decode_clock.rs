#![no_main]
//! `uav_fuzz::decode_clock` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_clock(data));
