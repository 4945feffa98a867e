#![no_main]
//! `uav_fuzz::decode_camera_info` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_camera_info(data));
