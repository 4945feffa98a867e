#![no_main]
//! `uav_fuzz::decode_mission_status` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_mission_status(data));
