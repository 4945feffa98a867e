#![no_main]
//! `uav_fuzz::decode_mission_command_ack` under libFuzzer.

libfuzzer_sys::fuzz_target!(|data: &[u8]| uav_fuzz::decode_mission_command_ack(data));
