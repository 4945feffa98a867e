#![no_main]
//! `uav_fuzz::decode_rmw_attachment` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_rmw_attachment(data));
