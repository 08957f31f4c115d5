//! libFuzzer target: `locoref::fuzz::results_json`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::results_json(data));
