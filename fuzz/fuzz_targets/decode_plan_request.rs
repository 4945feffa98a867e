#![no_main]
//! `uav_fuzz::decode_plan_request` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_plan_request(data));
