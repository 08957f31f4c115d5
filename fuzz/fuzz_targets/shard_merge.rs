//! libFuzzer target: `locoref::fuzz::shard_merge`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::shard_merge(data));
