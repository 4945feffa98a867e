#![no_main]
//! `uav_fuzz::apply_map_delta` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::apply_map_delta(data));
