//! libFuzzer target: `locoref::fuzz::plan_file`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::plan_file(data));
