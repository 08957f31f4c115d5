//! libFuzzer target: `locoref::fuzz::config_toml`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::config_toml(data));
