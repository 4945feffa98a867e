#![no_main]
//! `uav_fuzz::parse_mission` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::parse_mission(data));
