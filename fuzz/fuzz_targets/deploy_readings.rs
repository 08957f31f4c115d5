//! libFuzzer target: `locoref::fuzz::deploy_readings`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::deploy_readings(data));
