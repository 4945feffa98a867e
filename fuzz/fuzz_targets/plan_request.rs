#![no_main]
//! `uav_fuzz::plan_request` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::plan_request(data));
