#![no_main]
//! cargo fuzz target: see `hips_fuzz::model_file`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hips_fuzz::model_file(data));
