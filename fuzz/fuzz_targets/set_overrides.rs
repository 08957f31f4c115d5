//! libFuzzer target: `locoref::fuzz::set_overrides`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::set_overrides(data));
