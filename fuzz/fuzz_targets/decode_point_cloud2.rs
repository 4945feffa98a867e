#![no_main]
//! `uav_fuzz::decode_point_cloud2` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_point_cloud2(data));
