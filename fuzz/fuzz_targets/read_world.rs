#![no_main]
//! `uav_fuzz::read_world` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::read_world(data));
