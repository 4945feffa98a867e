#![no_main]
//! `uav_fuzz::detect_markers` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::detect_markers(data));
