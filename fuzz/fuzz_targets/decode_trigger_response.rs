#![no_main]
//! `uav_fuzz::decode_trigger_response` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_trigger_response(data));
