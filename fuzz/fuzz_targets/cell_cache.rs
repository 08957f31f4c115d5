//! libFuzzer target: `locoref::fuzz::cell_cache`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::cell_cache(data));
