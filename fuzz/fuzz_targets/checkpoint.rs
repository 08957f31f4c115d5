//! libFuzzer target: `locoref::fuzz::checkpoint`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::checkpoint(data));
