//! libFuzzer target: `locoref::fuzz::replay_from_eval`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::replay_from_eval(data));
