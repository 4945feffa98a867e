#![no_main]
//! `uav_fuzz::read_bt` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::read_bt(data));
