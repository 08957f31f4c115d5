//! libFuzzer target: `locoref::fuzz::onnx_export`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| locoref::fuzz::onnx_export(data));
